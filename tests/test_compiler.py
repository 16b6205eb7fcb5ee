"""The compiler: units to SI, names, expansion, the pose it follows, and deferred values."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosmos.control import orientation as ori
from cosmos.errors import CosmosError, ProgramErrors
from cosmos.lang.compiler import (
    DEFAULT_SPEED,
    MAX_ERRORS,
    MAX_STEPS,
    UNROLL_WORK,
    Compiler,
    compile_program,
)
from cosmos.lang.parser import parse, parse_all
from cosmos.plan import plan as P
from cosmos.robot.spec import puma560_spec


def compiled(source: str) -> tuple[P.Plan, Compiler]:
    """The plan and the compiler that made it (for the work it did: statements compiled)."""
    compiler = Compiler(parse(source, "t.cos"), puma560_spec(), 1000.0)
    return compiler.compile(), compiler


def plan_of(source: str) -> P.Plan:
    return compile_program(parse(source, "t.cos"))


class Live:
    """A stand-in for the interpreter's context: a fixed HERE and slots."""

    def __init__(self, position, orientation=(1.0, 0.0, 0.0, 0.0)) -> None:
        self.position = np.array(position, dtype=float)
        self.orientation = np.array(orientation, dtype=float)
        self.slots: dict[int, object] = {}

    def here(self):
        return self.position, self.orientation

    def slot(self, index):
        return self.slots[index]


def test_units_are_converted_to_si():
    plan = plan_of("MOVE TO (550, 100, 400) MM IN 1500 MS\n"
                   "MOVE BY (0, 0, -5) CM SPEED 50 MM/S\n"
                   "WAIT 250 MS\n"
                   "MOVE JOINTS (0, 45, -180, 0, 45, 0) IN 2 S\n"
                   "MOVE JOINTS (0, 0.5, -3, 0, 0.5, 0) RAD IN 2 S\n")
    move, by, wait, joints, radians = plan.steps
    assert np.allclose(move.target, [0.55, 0.10, 0.40]) and move.duration == pytest.approx(1.5)
    assert np.allclose(by.target, [0, 0, -0.05]) and by.speed == pytest.approx(0.05)
    assert wait.duration == pytest.approx(0.25)
    assert np.allclose(joints.q, np.radians([0, 45, -180, 0, 45, 0]))
    assert np.allclose(radians.q, [0, 0.5, -3, 0, 0.5, 0])


def test_plain_numbers_take_the_default_unit_of_their_place():
    plan = plan_of("LET a = 30\nMOVE TO (0.55, 0.1, 0.4) ORIENT RPY (180, 0, a)\n"
                   "LET t = 2\nWAIT t\nSPEED 0.3\nMOVE BY (0, 0.01, 0)\n")
    move, wait, by = plan.steps
    assert np.allclose(move.target.orientation, ori.quat_from_rpy(math.pi, 0, math.radians(30)))
    assert wait.duration == 2.0
    assert by.speed == 0.3 and by.duration is None


def test_speed_defaults_and_settings_persist():
    plan = plan_of("MOVE BY (0, 0.01, 0)\nSPEED 0.1\nMOVE BY (0, 0.01, 0)\n"
                   "MOVE BY (0, 0.01, 0) SPEED 0.05\nMOVE BY (0, 0.01, 0)\n")
    assert [s.speed for s in plan.steps] == [DEFAULT_SPEED, 0.1, 0.05, 0.1]


def test_vector_arithmetic():
    plan = plan_of("POINT p1 = (0.55, 0.10, 0.40)\nPOINT p2 = p1 + (0, 0, -50) MM\n"
                   "POINT p3 = (p1 + p2) / 2 - 2 * (0.01, 0, 0)\nMOVE TO p3\n")
    assert np.allclose(plan.steps[0].target, [0.53, 0.10, 0.375])


def test_frames_and_their_orientations():
    plan = plan_of("FRAME f = (0.55, 0.1, 0.4) QUAT (0, 2, 0, 0)\nMOVE TO f\n"
                   "MOVE TO f + (0, 0, 0.05)\nMOVE TO f ORIENT FREE\n")
    pose, shifted, free = plan.steps
    assert np.allclose(pose.target.orientation, [0, 1, 0, 0])  # normalised on read
    assert np.allclose(shifted.target.position, [0.55, 0.1, 0.45])
    assert free.orientation is P.Orientation.FREE and np.allclose(free.target, [0.55, 0.1, 0.4])


def test_repeat_and_procedures_expand_in_place():
    plan = plan_of("DEFINE step\n    MOVE BY (0, 0.01, 0) IN 0.1 S\n    WAIT 0.1\nEND\n"
                   "REPEAT 3\n    step\n    REPEAT 2\n        WAIT 0.2\n    END\nEND\n")
    leaves = list(plan.leaves())
    kinds = [type(s).__name__ for s in leaves]
    assert kinds == ["Move", "Hold", "Hold", "Hold"] * 3
    assert [s.line for s in leaves[:4]] == [2, 3, 8, 8]
    assert plan.size == 12


# -- the compiler's work is bounded by the program's text, not by its counts (issue 12) -------


def test_an_empty_loop_costs_nothing_whatever_its_count():
    plan, compiler = compiled("REPEAT 1e15\nEND\nREPEAT 1e9\n    SPEED 0.1\nEND\nPRINT \"x\"\n")
    assert plan.size == 1 and [type(s) for s in plan.steps] == [P.Print]
    assert compiler.work <= 6  # each statement compiled once or twice, not 1e9 times


def test_a_loop_that_returns_to_where_it_started_is_one_block():
    plan, compiler = compiled("MOVE TO (0.5, 0, 0.5)\nREPEAT 300000\n    MOVE BY (0, 0.1, 0)\n"
                              "    WAIT 0.1\n    MOVE BY (0, -0.1, 0)\nEND\n")
    assert plan.size == 1 + 3 * 300_000
    one_pass, block = plan.steps[1:4], plan.steps[4]
    assert type(block) is P.Block and block.count == 299_999 and block.body == one_pass
    assert all(step.checked for step in one_pass if type(step) is P.Move)
    leaves = list(itertools.islice(plan.leaves(), 8))
    assert [step.line for step in leaves] == [1, 3, 4, 5, 3, 4, 5, 3]
    assert compiler.work <= 12
    assert plan.motion_time == pytest.approx(300_000 * 0.1 + 2 * 300_000 * 1.875 * 0.1 / 0.2
                                             + 1.875 * math.dist((0.5, 0, 0.5), (0.5963, -0.1501,
                                                                                  0.6575)) / 0.2,
                                             rel=1e-3)


def test_blocks_nest_and_their_sizes_multiply():
    plan, compiler = compiled("REPEAT 1000\n    REPEAT 500\n        WAIT 0\n    END\n"
                              "    PRINT \"row\"\nEND\n")
    assert plan.size == 1000 * 501
    assert sum(1 for _ in plan.leaves()) == 1000 * 501
    assert compiler.work <= 12


def test_a_loop_whose_passes_drift_is_checked_pass_by_pass_then_left_to_the_run_time():
    plan, compiler = compiled("MOVE TO (0.5, 0, 0.5)\nREPEAT 100000\n"
                              "    MOVE BY (0, 0, 1e-7)\nEND\n")
    assert plan.size == 100_001
    moves = [s for s in plan.leaves() if type(s) is P.Move][1:]
    checked = [m.checked for m in moves]
    unrolled = checked.index(False)  # the passes compiled one by one were checked statically
    assert UNROLL_WORK <= unrolled <= UNROLL_WORK + 2 and not any(checked[unrolled:])
    assert type(plan.steps[-1]) is P.Block and compiler.work <= UNROLL_WORK + 10


def test_a_count_over_the_cap_is_an_error_at_its_line_before_expanding():
    with pytest.raises(ProgramErrors) as info:
        compiled("MOVE TO (0.5, 0, 0.5)\nREPEAT 2e6\n    MOVE BY (0, 0, 1e-7)\nEND\n")
    (error,) = info.value.errors
    assert (error.line, error.column) == (2, 8)
    assert f"runs 2,000,000 steps: a program may run at most {MAX_STEPS:,}" in error.message


def test_a_loop_that_counts_with_a_name_is_unrolled():
    plan = plan_of("LET n = 0\nREPEAT 3\n    LET n = n + 1\n    PRINT \"pass\", n\nEND\n")
    assert [step.items[1] for step in plan.leaves()] == [1.0, 2.0, 3.0]
    with pytest.raises(ProgramErrors) as info:
        plan_of("LET n = 0\nREPEAT 1e9\n    LET n = n + 1\nEND\n")
    (error,) = info.value.errors
    assert error.line == 2 and "changes 'n' on every pass" in error.message


def test_a_name_bound_from_here_in_a_loop_reuses_its_slot():
    plan = plan_of("REPEAT 1000\n    POINT h = HERE\n    MOVE TO h + (0, 0, 0.01)\n"
                   "    MOVE TO h\nEND\n")
    # The first pass starts from the home pose, the second from a pose known only at run
    # time, as every pass after it: two passes, then a block of the rest.
    assert plan.slots == 1 and plan.size == 3000 and len(plan.steps) == 7
    assert type(plan.steps[-1]) is P.Block and plan.steps[-1].count == 998


def test_procedures_that_call_each_other_twice_are_compiled_once_per_state():
    levels = ["DEFINE p0\n    MOVE BY (0, 0, 0.001)\n    MOVE BY (0, 0, -0.001)\nEND\n"]
    levels += [f"DEFINE p{k}\n    p{k - 1}\n    p{k - 1}\nEND\n" for k in range(1, 19)]
    plan, compiler = compiled("".join(levels) + "p18\n")
    assert plan.size == 2 * 2**18
    assert compiler.work <= 200
    # A level more runs more steps than a program may: an error at the call, quickly.
    more = "".join(levels) + "DEFINE p19\n    p18\n    p18\nEND\np19\n"
    with pytest.raises(ProgramErrors) as info:
        compiled(more)
    assert "more than 1,000,000 steps" in info.value.errors[0].message


def test_drifting_procedures_are_left_to_the_run_time_when_they_expand_too_far():
    levels = ["DEFINE p0\n    MOVE BY (0, 0, 1e-9)\nEND\n"]
    levels += [f"DEFINE p{k}\n    p{k - 1}\n    p{k - 1}\nEND\n" for k in range(1, 19)]
    plan, compiler = compiled("".join(levels) + "p18\n")
    assert plan.size == 2**18
    assert compiler.work < 4 * 100_000


def test_a_chain_of_calls_too_deep_is_an_error_not_a_crash():
    chain = "".join(f"DEFINE p{k}\n    p{k + 1}\nEND\n" for k in range(150))
    with pytest.raises(ProgramErrors) as info:
        plan_of("DEFINE p150\n    WAIT 0\nEND\n" + chain.replace("DEFINE p0\n", "DEFINE p0\n", 1)
                + "p0\n")
    assert "procedures call each other more than 100 deep" in info.value.errors[0].message


def test_a_long_sum_compiles_without_recursion():
    (step,) = plan_of("PRINT " + " + ".join(["1"] * 5000) + "\n").steps
    assert step.items == (5000.0,)


def test_errors_are_capped_and_the_rest_counted():
    source = "POINT known = (0.5, 0, 0.5)\n" + "".join(f"MOVE TO nowhere{i}\n" for i in range(5000))
    with pytest.raises(ProgramErrors) as info:
        compiled(source)
    assert len(info.value.errors) == MAX_ERRORS and info.value.more == 5000 - MAX_ERRORS
    assert info.value.summary() == "5,000 errors (the first 100 shown)"


def test_a_name_whose_definition_failed_says_so_where_it_is_used():
    with pytest.raises(ProgramErrors) as info:
        plan_of("POINT q = (1, 2)\nMOVE TO q\n")
    first, second = info.value.errors
    assert first.line == 1 and "a vector of 2 components" in first.message
    assert (second.line, second.column) == (2, 9)
    assert second.message == "'q' has no value: its definition at line 1 has an error"


def test_a_direction_of_any_size_is_a_direction():
    (step,) = plan_of("COMPLY IN LINE THROUGH (0.6, 0, 0.5) ALONG (1e308, 1e308, 0)\n").steps
    assert np.allclose(step.constraint[4:7], [math.sqrt(0.5), math.sqrt(0.5), 0])


def test_the_compiler_follows_the_held_pose_for_relative_moves():
    # Each MOVE BY starts where the last one ended: the third is out of reach.
    with pytest.raises(ProgramErrors) as info:
        plan_of("MOVE TO (0.6, 0, 0.5)\nREPEAT 3\n    MOVE BY (0.1, 0, 0)\nEND\n")
    (error,) = info.value.errors
    assert error.line == 3 and "out of reach" in error.message
    assert "(0.900, 0.000, 0.500)" in error.message


def test_joint_moves_set_the_pose_the_compiler_follows():
    plan = plan_of("MOVE JOINTS (0, 45, -180, 0, -45, 0)\nMOVE BY (0, 0, -0.1)\n")
    assert plan.steps[1].checked
    with pytest.raises(ProgramErrors, match="out of reach"):
        plan_of("MOVE JOINTS (0, 0, -90, 0, 0, 0)\nMOVE BY (0.01, 0, 0)\n")  # stretched


def test_here_is_deferred_to_run_time():
    plan = plan_of("POINT h = HERE\nMOVE TO h + (0, 0, 0.05)\nFRAME f = HERE\nMOVE TO f\n"
                   "PRINT \"at\", HERE\n")
    bind, move, bind_frame, move_frame, show = plan.steps
    live = Live([0.5, 0.1, 0.4], ori.quat_from_rpy(math.pi, 0, 0))
    live.slots[bind.slot] = bind.value.evaluate(live)
    assert np.allclose(P.resolve(move.target, live), [0.5, 0.1, 0.45])
    assert not move.checked  # the interpreter checks its reach when it runs
    live.slots[bind_frame.slot] = bind_frame.value.evaluate(live)
    pose = P.resolve(move_frame.target, live)
    assert np.allclose(pose.orientation, live.orientation)
    assert np.allclose(P.resolve(show.items[1], live), live.position)


def test_tool_offsets_move_the_held_point():
    plan = plan_of("MOVE JOINTS (0, 45, -180, 0, -45, 0)\nTOOL (0, 0, 0.1)\n"
                   "MOVE BY (0, 0, -0.05)\n")
    # Tool pointing down: the tool point is 0.1 m below the flange.
    assert plan.steps[1].offset == (0.0, 0.0, 0.1)
    assert plan.steps[2].checked


def test_gains_default_critical_damping():
    (gains,) = plan_of("GAINS KP 900\n").steps
    assert gains.kp == 900 and gains.kv == pytest.approx(60.0)


def test_motion_time_adds_up():
    plan = plan_of("MOVE BY (0, 0.1, 0) IN 2 S\nWAIT 1\nMOVE BY (0, 0.1, 0) SPEED 0.1875\n")
    assert plan.motion_time == pytest.approx(2 + 1 + 1.0)


def test_the_servo_rate_bounds_the_gains():
    assert compile_program(parse("GAINS KP 400\n"), rate=50.0).steps[0].kp == 400
    with pytest.raises(ProgramErrors, match="too stiff for a 50 Hz servo"):
        compile_program(parse("GAINS KP 900\n"), rate=50.0)


# -- only the package's own errors, whatever the input ----------------------------------

VALID = """\
POINT p1 = (0.55, 0.10, 0.40)
POINT p2 = p1 + (0, 0, -50) MM
FRAME f1 = (0.55, 0.10, 0.40) RPY (180, 0, 180)
LET n = 2
SPEED 0.2
GAINS KP 400 KV 40
TOOL (0, 0, 0.10)
MOVE TO p1
MOVE TO f1 IN 2 S
MOVE TO p2 VIA p1
MOVE BY (0, 0, -0.05)
MOVE JOINTS (0, 45, -180, 0, 45, 0) DEG IN 3 S
HOME
WAIT 1.5 S
REPEAT n
    MOVE BY (0, 0.1, 0)
END
DEFINE wiggle
    MOVE BY (0, 0, 0.02)
END
wiggle
PRINT "at", HERE
"""

TOKENS = ["MOVE", "TO", "BY", "(", ")", ",", "0.5", "-1", "MM", "DEG", "S", "p1", "f1", "HERE",
          "+", "*", "/", "REPEAT", "END", "DEFINE", "wiggle", "\n", "ORIENT", "FREE", "RPY",
          "IN", "SPEED", "VIA", "JOINTS", "=", "POINT", "LET", "n", "1e9", "0"]


def compile_any(source: str) -> None:
    """Parse and compile; only the package's own errors may come out."""
    try:
        program, errors = parse_all(source, "fuzz.cos")
        if program is not None:
            compile_program(program)
    except CosmosError:
        pass


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_mutated_programs_raise_only_cosmos_errors(data):
    lines = VALID.splitlines(keepends=True)
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(lines) - 1))
        words = lines[i].split(" ")
        j = data.draw(st.integers(0, len(words) - 1))
        action = data.draw(st.sampled_from(["drop", "swap", "insert", "line"]))
        if action == "drop":
            del words[j]
        elif action == "swap":
            words[j] = data.draw(st.sampled_from(TOKENS))
        elif action == "insert":
            words.insert(j, data.draw(st.sampled_from(TOKENS)))
        else:
            lines.insert(i, data.draw(st.sampled_from(lines)))
            continue
        lines[i] = " ".join(words)
    compile_any("".join(lines))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from(TOKENS), max_size=40))
def test_token_soup_raises_only_cosmos_errors(tokens):
    compile_any(" ".join(tokens))


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_random_text_raises_only_cosmos_errors(text):
    compile_any(text)
