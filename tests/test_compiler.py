"""The compiler: units to SI, names, expansion, the pose it follows, and deferred values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosmos.control import orientation as ori
from cosmos.errors import CosmosError, ProgramErrors
from cosmos.lang.compiler import DEFAULT_SPEED, compile_program
from cosmos.lang.parser import parse, parse_all
from cosmos.plan import plan as P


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
    kinds = [type(s).__name__ for s in plan.steps]
    assert kinds == ["Move", "Hold", "Hold", "Hold"] * 3
    assert [s.line for s in plan.steps[:4]] == [2, 3, 8, 8]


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
    assert plan.steps[1].offset.tolist() == [0.0, 0.0, 0.1]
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
