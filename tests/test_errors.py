"""Bad programs: exit status 2, the right line and column, words a user understands.

Each case goes through the command line's own entry point (``cosmos check``); a few go
through a real process too, to show that no Python traceback ever reaches the user. Runtime
failures exit 1 with the failing statement's line and leave a complete trace.
"""

from __future__ import annotations

import io
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosmos.cli import main
from cosmos.observers.trace import read_trace

HEADER = re.compile(r"^(?P<file>[^:]+):(?P<line>\d+):(?P<col>\d+): error: (?P<message>.*)$")

# (name, program, line, column, words in the message)
CASES = [
    ("unknown statement", "MOV TO (0.5, 0, 0.5)\n", 1, 1, "did you mean MOVE"),
    ("unknown statement later", "WAIT 1\nWAIT 1\nHOMEE\n", 3, 1,
     "unknown statement or procedure 'HOMEE' (did you mean HOME?)"),
    ("missing target", "MOVE TO\n", 1, 8, "after TO"),
    ("missing radius value", "COMPLY ON SPHERE CENTER (0.5, 0, 0.5) RADIUS\n", 1, 45, "RADIUS"),
    ("wrong unit kind for a target", "MOVE TO (0.5, 0, 0.5) S\n", 1, 9,
     "must be a length (units M, MM, CM), found a time (the unit S is for time)"),
    ("wrong unit kind for a duration", "WAIT 2 MM\n", 1, 6, "WAIT must be a time"),
    ("wrong unit kind for a speed", "SPEED 3 S\n", 1, 7, "SPEED must be a speed"),
    ("angle where a length goes", "TOOL (0, 0, 10) DEG\n", 1, 6, "TOOL must be a length"),
    ("unknown name with a near match", "POINT p1 = (0.5, 0, 0.5)\nMOVE TO p2\n", 2, 9,
     "unknown name 'p2' (did you mean 'p1'?)"),
    ("unknown name listing names", "POINT start = (0.5, 0, 0.5)\nMOVE TO xyz\n", 2, 9,
     "unknown name 'xyz' (defined so far: start)"),
    ("name used before it is defined", "MOVE TO p1\nPOINT p1 = (0.5, 0, 0.5)\n", 1, 9,
     "unknown name 'p1'"),
    ("redefinition with another kind", "POINT a = (0.5, 0, 0.5)\nLET a = 3\n", 2, 1,
     "'a' is already a point (line 1); it cannot be redefined as a number"),
    ("procedure defined twice", "DEFINE w\nWAIT 1\nEND\nDEFINE w\nWAIT 2\nEND\n", 4, 1,
     "procedure 'w' is already defined at line 1"),
    ("REPEAT without END", "REPEAT 2\n    WAIT 1\n", 1, 1, "no END"),
    ("END without a block", "WAIT 1\nEND\n", 2, 1, "END"),
    ("nested block left open", "REPEAT 2\nREPEAT 3\nWAIT 1\nEND\n", 1, 1, "no END"),
    ("joint vector of five", "MOVE JOINTS (0, 45, -180, 0, 45)\n", 1, 13,
     "MOVE JOINTS must be a vector of 6 components, found a vector of 5 components"),
    ("joint outside its range", "MOVE JOINTS (0, 250, -180, 0, 45, 0)\n", 1, 17,
     "joint 2 = 250.0 deg is outside its range -45 .. 225 deg"),
    ("target out of reach", "MOVE TO (1.5, 0, 0.6)\n", 1, 1,
     "target (1.500, 0.000, 0.600) is out of reach: its wrist centre would be"),
    ("target on the base axis", "MOVE TO (0, 0, 0.9)\n", 1, 1,
     "inside the arm's shoulder offset"),
    ("relative move out of reach", "MOVE BY (0.5, 0, 0)\n", 1, 1, "beyond the arm's reach"),
    ("line through the base axis", "MOVE TO (-0.5, 0.15, 0.6)\n", 1, 1,
     "passes 0.013 m from the axis of joint 1"),
    ("non-ASCII character", "MOVE TO (0.5, 0, 0.5) \u00b5\n", 1, 23, "character"),
    ("non-ASCII name", "POINT p\u00e9 = (0.5, 0, 0.5)\n", 1, 8, "character"),
    ("binary garbage", "\x00\x01\x02\xff\xfe", 1, 4, "not UTF-8 text: byte 0xff"),
    ("NUL bytes", "WAIT 1\nWAIT \x00 1\n", 2, 6, "character"),
    ("empty file", "", 1, 1, "the program has no statements"),
    ("only comments", "# nothing here\n\n# at all\n", 1, 1, "no statements"),
    ("zero duration", "MOVE BY (0, 0, 0.01) IN 0 S\n", 1, 25, "IN must be more than 0"),
    ("negative speed", "SPEED -0.1\n", 1, 7, "SPEED must be more than 0"),
    ("both IN and SPEED", "MOVE BY (0, 0, 0.01) IN 1 S SPEED 0.1\n", 1, 29,
     "IN or SPEED, not both"),
    ("negative wait", "WAIT -1 S\n", 1, 6, "WAIT must be at least 0"),
    ("negative stiffness", "GAINS KP -5\n", 1, 10, "KP must be more than 0"),
    ("too stiff for the servo", "GAINS KP 1e7\n", 1, 10, "too stiff for a 1000 Hz servo"),
    ("negative damping", "GAINS KP 400 KV -1\n", 1, 17, "KV must be at least 0"),
    ("frame without orientation", "FRAME f = (0.5, 0, 0.5)\n", 1, 1,
     "a FRAME needs an orientation"),
    ("zero quaternion", "FRAME f = (0.5, 0, 0.5) QUAT (0, 0, 0, 0)\n", 1, 30,
     "QUAT (0, 0, 0, 0) has zero length"),
    ("RPY of two angles", "MOVE TO (0.5, 0, 0.5) ORIENT RPY (180, 0)\n", 1, 34,
     "RPY must be a vector of 3 components"),
    ("fractional REPEAT", "REPEAT 2.5\nWAIT 1\nEND\n", 1, 8, "whole number of times"),
    ("negative REPEAT", "REPEAT -1\nWAIT 1\nEND\n", 1, 8, "whole number of times"),
    ("LET of a vector", "LET n = (1, 2, 3)\n", 1, 9, "LET defines a number"),
    ("POINT of a number", "POINT p = 5\n", 1, 11, "a POINT must be a vector of 3 components"),
    ("adding a number to a point", "POINT p = (0.5, 0, 0.5) + 2\n", 1, 11,
     "cannot add a number to a vector of 3 components"),
    ("product of two vectors", "POINT p = (1, 2, 3) * (1, 2, 3)\n", 1, 11,
     "cannot multiply two vectors"),
    ("division by zero", "POINT p = (1, 2, 3) / 0\n", 1, 23, "division by zero"),
    ("mixed kinds in a vector", "POINT p = (1 M, 2 DEG, 0)\n", 1, 11, "of one kind"),
    ("unit on a component and the vector", "POINT p = (0, 0, -50 MM) MM\n", 1, 18,
     "the vector's unit MM applies to every component"),
    ("time vector as a target", "LET a = 3 S\nMOVE TO (a, 0, 0)\n", 2, 9, "must be a length"),
    ("misspelt procedure", "DEFINE wiggle\nWAIT 1\nEND\nwigle\n", 4, 1,
     "unknown name 'wigle' (did you mean 'wiggle'?)"),
    ("recursive procedure", "DEFINE loop\nloop\nEND\nloop\n", 2, 1,
     "procedure 'loop' calls itself (loop -> loop)"),
    ("calling a point", "POINT p = (0.5, 0, 0.5)\np\n", 2, 1, "'p' is a point, not a procedure"),
    ("a procedure as a target", "DEFINE w\nWAIT 1\nEND\nMOVE TO w\n", 4, 9,
     "'w' is a procedure, not a value"),
    ("relative move from HERE", "MOVE BY HERE\n", 1, 9, "must be known before the program"),
    ("unterminated string", "PRINT \"at\n", 1, 7, "string"),
    ("keyword as a name", "POINT move = (0.5, 0, 0.5)\n", 1, 7, "move"),
    ("missing parenthesis", "MOVE TO (0.5, 0, 0.5\n", 1, 21, ")"),
    ("stray character", "MOVE TO @\n", 1, 9, "'@'"),
    ("unknown unit", "WAIT 5 KG\n", 1, 8, "KG"),
    # compliance and obstacles
    ("target inside an obstacle's margin",
     "AVOID SPHERE ball CENTER (0.55, 0.1, 0.45) RADIUS 0.05\nMOVE TO (0.55, 0.1, 0.35)\n",
     2, 1, "is 50 mm from obstacle 'ball': the hand (radius 40 mm) would be within its margin"),
    ("target inside an obstacle", "AVOID BOX crate CENTER (0.6, 0, 0.4) SIZE (0.2, 0.2, 0.2)\n"
     "MOVE TO (0.6, 0, 0.45)\n", 2, 1, "is inside obstacle 'crate'"),
    ("target near a shifted obstacle",
     "AVOID SPHERE ball CENTER (0.5, 0.4, 0.4) RADIUS 0.05\n"
     "SHIFT ball TO (0.55, 0.1, 0.45) IN 2 S\nMOVE TO (0.55, 0.1, 0.40)\n", 3, 1,
     "obstacle 'ball'"),
    ("non-positive radius", "AVOID SPHERE ball CENTER (0.5, 0, 0.4) RADIUS 0\n", 1, 47,
     "RADIUS must be more than 0"),
    ("non-positive box size", "AVOID BOX b CENTER (0.5, 0, 0.1) SIZE (0.2, -0.1, 0.2)\n", 1, 39,
     "a box needs three sizes more than 0"),
    ("cone too wide", "AVOID CONE c APEX (0.5, 0, 0.6) AXIS (0, 0, -1) ANGLE 90 LENGTH 0.3\n",
     1, 55, "half angle must be below 90 deg"),
    ("zero-length axis", "AVOID CYLINDER p BASE (0.5, 0, 0) AXIS (0, 0, 0) RADIUS 0.04 LENGTH 1\n",
     1, 40, "AXIS has zero length"),
    ("two obstacles of one name", "AVOID SPHERE a CENTER (0.5, 0.4, 0.4) RADIUS 0.05\n"
     "AVOID SPHERE a CENTER (0.5, -0.4, 0.4) RADIUS 0.05\n", 2, 1,
     "obstacle 'a' is already defined at line 1"),
    ("shift of an unknown obstacle", "AVOID SPHERE ball CENTER (0.5, 0.4, 0.4) RADIUS 0.05\n"
     "SHIFT bal TO (0.5, 0.3, 0.4) IN 1 S\n", 2, 1, "unknown name 'bal' (did you mean 'ball'?)"),
    ("shift of a point", "POINT p = (0.5, 0, 0.4)\nSHIFT p BY (0, 0.1, 0)\n", 2, 1,
     "'p' is a point, not an obstacle"),
    ("forget twice", "AVOID SPHERE b CENTER (0.5, 0.4, 0.4) RADIUS 0.05\nFORGET b\nFORGET b\n",
     3, 1, "unknown name 'b'"),
    ("VIA while complying", "COMPLY IN PLANE THROUGH HERE NORMAL (0, 0, 1)\n"
     "MOVE TO (0.5, 0, 0.6) VIA (0.5, 0.1, 0.6)\n", 2, 27, "VIA is not for a move along"),
    ("ORIENT FREE while complying", "COMPLY IN LINE THROUGH HERE ALONG (0, 1, 0)\n"
     "MOVE TO (0.5, 0, 0.6) ORIENT FREE\n", 2, 30, "ORIENT FREE needs STIFF first"),
    ("push too hard", "PUSH (0, 0, 1000) N FOR 1 S\n", 1, 6, "more than the 500 N"),
    ("push of a length", "PUSH (0, 0, 10) MM FOR 1 S\n", 1, 6, "PUSH must be a force"),
    ("zero radius circle", "COMPLY ON CIRCLE CENTER HERE NORMAL (0, 0, 1) RADIUS 0\n", 1, 54,
     "RADIUS must be more than 0"),
    # values out of range, and what overflows (issue 12)
    ("a target beyond any reach", "MOVE TO (1e155, 0, 0.5)\n", 1, 9,
     "has a component of 1e+155 m: lengths in a program are at most 1000 m"),
    ("a circle's radius beyond any reach",
     "COMPLY ON CIRCLE CENTER HERE NORMAL (0, 0, 1) RADIUS 1e308\n", 1, 54,
     "RADIUS is 1e+308 m: lengths in a program are at most 1000 m"),
    ("a sphere's radius beyond any reach", "COMPLY ON SPHERE CENTER HERE RADIUS 1e200\n", 1, 37,
     "RADIUS is 1e+200 m"),
    ("an angle that overflows", "MOVE TO (0.5, 0, 0.5) ORIENT RPY (1e308*10, 0, 0)\n", 1, 35,
     "too large (it is not a finite number)"),
    ("a count that overflows", "REPEAT 1e308*10\nEND\n", 1, 8, "too large"),
    ("infinity minus infinity", "REPEAT 1e308*10 - 1e308*10\nEND\n", 1, 8, "too large"),
    ("a literal too large", "WAIT 1e999\n", 1, 6, "too large"),
    ("a speed of nearly nothing", "SPEED 1e-320\n", 1, 7,
     "m/s is out of range: from 0.0001 (0.1 mm/s) to 10 m/s"),
    ("a move faster than a servo tick", "MOVE BY (0, 0, 0.01) IN 1e-300 S\n", 1, 25,
     "IN 1e-300 s is shorter than one servo period (1 ms at 1000 Hz)"),
    ("a wait longer than a day", "WAIT 1e9 S\n", 1, 6,
     "WAIT 1e+09 s is longer than the 86400 s (24 h) a statement may last"),
    ("too many steps", "REPEAT 1e9\n    WAIT 1\nEND\n", 1, 8,
     "REPEAT 1,000,000,000 of a body of 1 step runs 1,000,000,000 steps: a program may run "
     "at most 1,000,000"),
    ("metres meant as millimetres", "MOVE BY (0, 0, -50) IN 1 S\n", 1, 1,
     "(lengths without a unit are metres; did you mean MM?)"),
    ("millimetres written as such", "MOVE BY (0, 0, -50) M IN 1 S\n", 1, 1,
     "beyond the arm's reach"),
    ("a keyword spelt with a long s", "MOVE TO (0.5, 0, 0.5) \u017fPEED 0.1\n", 1, 23,
     "unexpected character U+017F"),
    ("a keyword spelt with a Kelvin sign", "GAINS \u212aP 400\n", 1, 7,
     "unexpected character U+212A"),
    ("a keyword spelt with a dotted I", "MOVE BY (0, 0, 0.01) \u0130N 1 S\n", 1, 22,
     "unexpected character U+0130"),
]


def check(source: str | bytes, tmp_path: Path, name: str = "bad.cos") -> tuple[int, str]:
    path = tmp_path / name
    path.write_bytes(source.encode("utf-8") if isinstance(source, str) else source)
    out, err = io.StringIO(), io.StringIO()
    status = main(["check", str(path)], stdout=out, stderr=err)
    return status, err.getvalue()


def positions(err: str) -> list[tuple[int, int]]:
    """The (line, column) of every error header in a report, in order."""
    headers = [HEADER.match(line) for line in err.splitlines()]
    return [(int(h["line"]), int(h["col"])) for h in headers if h]


@pytest.mark.parametrize("name, source, line, column, words", CASES,
                         ids=[c[0] for c in CASES])
def test_bad_program_is_reported_at_its_line_and_column(tmp_path, name, source, line, column,
                                                        words):
    data = source.encode("latin-1") if name == "binary garbage" else source
    status, err = check(data, tmp_path)
    assert status == 2, err
    first = err.splitlines()[0]
    match = HEADER.match(first)
    assert match, first
    assert (int(match["line"]), int(match["col"])) == (line, column), first
    assert words in match["message"], first
    assert "Traceback" not in err


def test_corpus_is_large_enough():
    assert len(CASES) >= 40


def test_the_caret_points_at_the_offending_text(tmp_path):
    _, err = check("POINT p1 = (0.5, 0, 0.5)\nMOVE TO p2 IN 2 S\n", tmp_path)
    lines = err.splitlines()
    assert lines[1] == "    MOVE TO p2 IN 2 S"
    assert lines[2] == "            ^^"


def test_every_error_in_a_program_is_reported_in_one_pass(tmp_path):
    source = "\n".join([
        "POINT a = (0.5, 0, 0.5)",
        "MOVE TO b",                       # 2: unknown name
        "WAIT 1",
        "MOVE JOINTS (0, 0, 0, 0, 0)",     # 4: five joints
        "MOVE TO (0.5, 0, 0.5) S",         # 5: wrong unit
        "FRBME f = a",                     # 6: unknown statement
        "MOVE TO a",
    ]) + "\n"
    status, err = check(source, tmp_path)
    assert status == 2
    found = positions(err)
    assert found == [(2, 9), (4, 13), (5, 9), (6, 1)]
    assert err.rstrip().endswith("4 errors")


def test_a_block_without_end_does_not_hide_the_other_errors(tmp_path):
    source = "\n".join([
        "MOVE TO b",                         # 1: unknown name, before the block
        "REPEAT 2",                          # 2: no END
        "    MOVE JOINTS (0, 0, 0, 0, 0)",   # 3: five joints, inside it
        "    WAIT 1 M",                      # 4: wrong unit
    ]) + "\n"
    status, err = check(source, tmp_path)
    assert status == 2
    found = positions(err)
    assert found == [(1, 9), (2, 1), (3, 17), (4, 10)]
    assert "REPEAT at line 2 has no END" in err


def test_a_form_feed_does_not_shift_the_quoted_line(tmp_path):
    """Lines end at newlines only (as Lark counts them), in messages from the compiler too."""
    status, err = check("LET a = 1\f\nWAIT b\n", tmp_path)
    assert status == 2
    lines = err.splitlines()
    assert lines[0].endswith(":2:6: error: unknown name 'b' (defined so far: a)")
    assert lines[1:3] == ["    WAIT b", "         ^"]


def test_a_mistake_at_the_end_of_a_100_000_line_file(tmp_path):
    body = "MOVE BY (0, 0.001, 0) IN 0.1 S\nMOVE BY (0, -0.001, 0) IN 0.1 S\n" * 49_999
    source = body + "WAIT 1\nMOVE TO (0.5, 0, 0.5) N\n"
    assert source.count("\n") == 100_000
    status, err = check(source, tmp_path)
    assert status == 2
    assert err.startswith("bad.cos:100000:9: error: the target of MOVE TO must be a length") \
        or HEADER.match(err.splitlines()[0])["line"] == "100000"


def test_deeply_nested_parentheses_are_an_error_not_a_crash(tmp_path):
    status, err = check("LET n = " + "(" * 3000 + "1" + ")" * 3000 + "\nWAIT n\n", tmp_path)
    assert status in (0, 2)
    assert "Traceback" not in err and "RecursionError" not in err


def test_no_traceback_from_the_real_command(tmp_path):
    for name, source, *_ in CASES[::7]:
        path = tmp_path / "bad.cos"
        path.write_text(source, encoding="utf-8")
        result = subprocess.run([sys.executable, "-m", "cosmos", "check", str(path)],
                                capture_output=True, text=True, cwd=tmp_path, timeout=60)
        assert result.returncode == 2, name
        assert "Traceback" not in result.stderr and HEADER.match(result.stderr.splitlines()[0])


def test_command_line_mistakes_exit_2(tmp_path):
    err = io.StringIO()
    with pytest.raises(SystemExit) as info:
        main(["run"], stderr=err)
    assert info.value.code == 2
    assert main(["check", str(tmp_path / "missing.cos")], stderr=err) == 2
    assert "cannot read" in err.getvalue()


# -- run-time failures ---------------------------------------------------------------------


def run(source: str, tmp_path: Path) -> tuple[int, str, dict]:
    path = tmp_path / "prog.cos"
    path.write_text(source, encoding="utf-8")
    trace = tmp_path / "trace.csv"
    out, err = io.StringIO(), io.StringIO()
    status = main(["run", str(path), "--trace", str(trace)], stdout=out, stderr=err)
    return status, err.getvalue(), read_trace(trace)


RUNTIME = re.compile(r"^.*prog\.cos:(?P<line>\d+):(?P<col>\d+): runtime error: (?P<message>.*)$")


def test_unreachable_here_relative_target_fails_at_its_line(tmp_path):
    status, err, trace = run("WAIT 0.2 S\nMOVE BY (0, 0, 0.05) IN 0.5 S\n"
                             "MOVE TO HERE + (0.6, 0, 0)\nWAIT 1\n", tmp_path)
    assert status == 1
    match = RUNTIME.match(err.splitlines()[0])
    assert match and match["line"] == "3"
    assert "out of reach" in match["message"]
    # The trace holds every tick up to the failure, then stops: nothing of line 4.
    assert trace["line"][-1] == 3 or trace["line"][-1] == 2
    assert 4 not in trace["line"]
    assert np.allclose(np.diff(trace["t"]), 1e-3)
    assert trace["t"][-1] == pytest.approx(0.7, abs=0.05)


def test_move_that_cannot_complete_fails_with_the_reason(tmp_path):
    # From home, this orientation drives joint 4 into its stop: the move cannot finish.
    status, err, trace = run("WAIT 0.1 S\nMOVE TO (0.55, 0.10, 0.40) ORIENT RPY (180, 0, 0)\n"
                             "PRINT \"never\"\n", tmp_path)
    assert status == 1
    match = RUNTIME.match(err.splitlines()[0])
    assert match and match["line"] == "2"
    assert "the move did not complete" in match["message"]
    assert "joint 4" in match["message"] and "against its limit of 170 deg" in match["message"]
    assert set(np.unique(trace["line"])) == {1, 2}
    # The trace is complete: one row per tick, the last within the move's time allowance.
    assert np.allclose(np.diff(trace["t"]), 1e-3)
    rows = trace["line"] == 2
    assert rows.sum() > 5000  # the move's duration and the 5 s of settling


# -- protective stops: a joint over its speed limit, an obstacle inside a link -------------

SPEED_LIMIT = np.radians([100.0, 95.0, 100.0, 150.0, 130.0, 110.0])  # [rad/s], puma560.toml
STOP = re.compile(r"at t = (?P<t>[0-9.]+) s; the arm braked to rest in (?P<brake>[0-9.]+) s "
                  r"and holds its joints where it stopped")


def joint_speeds(trace: dict) -> np.ndarray:
    return np.column_stack([trace[f"dq{i}"] for i in range(1, 7)])


def assert_stopped_and_holding(message: str, trace: dict) -> float:
    """The trace goes on through the brake to the arm at rest; returns the stop's time."""
    stop = STOP.search(message)
    assert stop, message
    t_stop, braking = float(stop["t"]), float(stop["brake"])
    assert np.allclose(np.diff(trace["t"]), 1e-3)  # no row lost, none twice
    assert trace["t"][-1] == pytest.approx(t_stop + braking, abs=1.5e-3)  # the final row
    after = np.abs(joint_speeds(trace)[trace["t"] >= t_stop - 1e-9]).max(axis=1)
    assert np.all(np.diff(after) <= 1e-5)  # the brake only slows the arm (1e-5: the trace's)
    assert after[-1] <= 1e-3 + 1e-5  # at rest
    assert braking < 0.5
    return t_stop


def assert_within_speed_limits(trace: dict, t_stop: float) -> None:
    """Every joint within its limit up to the stop, and at most one tick's change over it.

    The watch reads the state once a tick, so a joint can pass its limit by the change of its
    speed over the last tick (the period times its acceleration) before it is seen; the brake
    then only slows it.
    """
    speeds = np.abs(joint_speeds(trace))
    before = trace["t"] < t_stop - 1e-9
    assert np.all(speeds[before] <= SPEED_LIMIT + 1e-5)
    tick = np.abs(np.diff(joint_speeds(trace)[before][-20:], axis=0)).max(axis=0)
    assert np.all(speeds.max(axis=0) <= SPEED_LIMIT + np.maximum(tick, 1e-5) + 1e-5)


def test_a_499_n_push_while_complying_is_a_protective_stop(tmp_path):
    # Before the stop existed joint 3 reached 25 rad/s here.
    status, err, trace = run("MOVE TO (0.50, -0.05, 0.45) IN 1.5 S\n"
                             "COMPLY IN PLANE THROUGH HERE NORMAL (0, 0, 1)\n"
                             "PUSH (499, 0, 0) N FOR 1 S\nPRINT \"never\"\n", tmp_path)
    assert status == 1
    match = RUNTIME.match(err.splitlines()[0])
    assert match and match["line"] == "3" and match["col"] == "1"
    assert match["message"].startswith("protective stop: joint 3 reached ")
    assert "over its speed limit of 1.745 rad/s (100 deg/s)" in match["message"]
    assert len(err.splitlines()) == 3  # the message, the line, the caret
    t_stop = assert_stopped_and_holding(match["message"], trace)
    assert_within_speed_limits(trace, t_stop)
    assert np.abs(joint_speeds(trace)).max() <= 1.15 * SPEED_LIMIT[2]  # 1.955 rad/s here
    assert 4 not in trace["line"]
    assert np.all(trace["fx"][trace["t"] >= t_stop] == 0.0)  # the push ended with the stop


def test_a_499_n_push_up_stops_the_shoulder_before_the_elbow_flips(tmp_path):
    # Before the stop existed the elbow flipped at 17 rad/s.
    status, err, trace = run("MOVE TO (0.50, -0.05, 0.45) IN 1.5 S\n"
                             "PUSH (0, 0, 499) N FOR 1 S\n", tmp_path)
    assert status == 1
    match = RUNTIME.match(err.splitlines()[0])
    assert match and match["line"] == "2"
    # The shoulder or the elbow, whichever the push takes over its limit first (the
    # controller keeps its own command within 95 % of the limits; the push is not its own).
    assert re.match(r"protective stop: joint [23] reached [0-9.]+ rad/s \([0-9.]+ deg/s\), over "
                    r"its speed limit of 1\.(658|745) rad/s", match["message"]), match["message"]
    assert_within_speed_limits(trace, assert_stopped_and_holding(match["message"], trace))
    straight = np.radians(-87.31)  # the elbow's straight angle: never crossed
    assert np.all(trace["q3"] < straight) or np.all(trace["q3"] > straight)


def test_a_post_with_a_tiny_margin_is_named_when_the_arm_runs_into_it(tmp_path):
    # Before: the arm went through the post at 27 rad/s, and the error did not name it.
    status, err, trace = run(
        "AVOID CYLINDER post BASE (0.55, 0, 0) AXIS (0, 0, 1) RADIUS 0.04 LENGTH 0.8 "
        "MARGIN 1e-6\nMOVE TO (0.45, 0.25, 0.45) IN 2 S\n", tmp_path)
    assert status == 1
    match = RUNTIME.match(err.splitlines()[0])
    assert match and match["line"] == "2"
    assert re.match(r"protective stop: obstacle 'post' is [0-9.]+ mm inside the forearm",
                    match["message"]), match["message"]
    t_stop = assert_stopped_and_holding(match["message"], trace)
    assert_within_speed_limits(trace, t_stop)
    clearance = trace["clearance"]
    assert np.all(clearance[trace["t"] < t_stop - 1e-9] >= 0.0)  # no row inside it before
    assert clearance[trace["t"] >= t_stop - 1e-9][0] < 0.0  # the stop's row: inside it
    assert clearance[trace["t"] >= t_stop - 1e-9][0] > -1e-3  # by less than a millimetre


def test_a_ball_shifted_onto_the_tool_is_reported_not_passed_over(tmp_path):
    status, err, trace = run(
        "MOVE TO (0.55, -0.10, 0.55) IN 1.5 S\n"
        "AVOID SPHERE ball CENTER (0.55, -0.45, 0.55) RADIUS 0.05\n"
        "SHIFT ball TO (0.55, -0.10, 0.55) IN 0.05 S\nWAIT 1 S\nPRINT \"never\"\n", tmp_path)
    assert status == 1
    match = RUNTIME.match(err.splitlines()[0])
    assert match and match["line"] == "4"  # the WAIT the ball arrived in
    assert re.match(r"protective stop: obstacle 'ball' is [0-9.]+ mm inside the (hand|forearm)",
                    match["message"]), match["message"]
    assert_within_speed_limits(trace, assert_stopped_and_holding(match["message"], trace))


def test_a_straight_line_from_here_through_the_shoulder_axis_is_refused_at_run_time(tmp_path):
    # The compiler cannot know where the last move starts (after a move relative to HERE);
    # before, it ran, with joint 1 at 8.5 rad/s, and ended against joint 1's limit.
    status, err, trace = run("MOVE TO (0.35, 0.35, 0.5) IN 2 S\nPOINT p = HERE\n"
                             "MOVE TO p + (0, 0, 0.01) IN 0.5 S\n"
                             "MOVE TO (-0.35, -0.35, 0.5) IN 2 S\n", tmp_path)
    assert status == 1
    match = RUNTIME.match(err.splitlines()[0])
    assert match and match["line"] == "4"
    assert match["message"] == ("the straight line to (-0.350, -0.350, 0.500) passes 0.000 m "
                                "from the axis of joint 1, where the arm cannot reach (its "
                                "shoulder offset is 0.150 m); add a VIA point around it")
    assert (trace["line"] == 4).sum() == 1  # nothing moved: only the final row is line 4's
    assert np.all(np.abs(joint_speeds(trace)).max(axis=0) < SPEED_LIMIT)
    assert np.abs(joint_speeds(trace)[-1]).max() < 1e-3  # at rest where line 3 left it


def test_a_joint_move_faster_than_the_joints_is_refused_before_it_moves(tmp_path):
    status, err, trace = run("WAIT 0.1 S\nMOVE JOINTS (0, 45, -180, 0, 45, 90) IN 0.5 S\n",
                             tmp_path)
    assert status == 1
    match = RUNTIME.match(err.splitlines()[0])
    assert match and match["line"] == "2"
    assert match["message"] == ("the joint move would turn joint 6 at 5.89 rad/s, over its "
                                "speed limit of 1.92 rad/s: give it IN 1.54 S or more")
    assert (trace["line"] == 2).sum() == 1 and np.abs(joint_speeds(trace)).max() < 1e-3


def test_a_move_faster_than_the_joints_can_go_is_slowed_to_their_limits(tmp_path):
    # The controller keeps its command within 95 % of the joints' speed limits (it was a
    # protective stop before it did): the move takes longer than its IN, and completes.
    status, err, trace = run("MOVE TO (0.5, 0.1, 0.5) IN 0.5 S\n", tmp_path)
    assert status == 0, err
    speeds = np.abs(joint_speeds(trace))
    assert np.all(speeds <= 0.95 * SPEED_LIMIT + 1e-3)
    assert speeds[:, 0].max() > 0.9 * SPEED_LIMIT[0]  # joint 1 went at its limit
    end = np.array([trace["x"][-1], trace["y"][-1], trace["z"][-1]])
    assert np.linalg.norm(end - [0.5, 0.1, 0.5]) < 1e-3
    assert trace["t"][-1] > 0.6  # later than its IN asked


def test_ctrl_c_while_a_program_compiles_is_a_message_not_a_traceback(tmp_path, monkeypatch):
    import cosmos.lang.compiler as compiler

    def interrupted(*_args, **_kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(compiler, "compile_source", interrupted)
    path = tmp_path / "prog.cos"
    path.write_text("WAIT 1\n")
    for command in ("check", "run"):
        err = io.StringIO()
        assert main([command, str(path)], stdout=io.StringIO(), stderr=err) == 130
        assert err.getvalue() == "cosmos: interrupted\n"



def test_a_run_whose_output_pipe_closes_stops_at_the_print_with_the_trace_written(tmp_path):
    """``cosmos run prog.cos | head -1``: the PRINT that cannot write fails at its line."""
    path = tmp_path / "talk.cos"
    path.write_text('MOVE BY (0, 0, 0.01) IN 0.2 S\nREPEAT 100000\n    PRINT "' + "x" * 60
                    + '"\nEND\n')
    trace = tmp_path / "talk.csv"
    process = subprocess.Popen([sys.executable, "-m", "cosmos", "run", str(path), "--trace",
                                str(trace)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               cwd=tmp_path)
    assert process.stdout is not None and process.stderr is not None
    assert process.stdout.readline().strip() == b"x" * 60
    process.stdout.close()  # (as head does after its line)
    err = process.stderr.read().decode()
    assert process.wait(timeout=120) == 1
    assert err.startswith(f"{path}:3:5: runtime error: PRINT cannot write to standard output")
    assert "Traceback" not in err
    assert read_trace(trace, ["t"])["t"].size >= 200  # the 0.2 s move's ticks, on disk


def test_a_command_whose_output_pipe_is_closed_exits_141_without_a_traceback(tmp_path):
    """The reader gone before the command writes (``cosmos check prog.cos | true``)."""
    path = tmp_path / "fine.cos"
    path.write_text("MOVE TO (0.5, 0.1, 0.4) IN 1 S\n")
    process = subprocess.Popen([sys.executable, "-m", "cosmos", "check", str(path)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path)
    assert process.stdout is not None and process.stderr is not None
    process.stdout.close()  # (long before the command has started)
    err = process.stderr.read().decode()
    assert process.wait(timeout=120) == 141  # 128 + SIGPIPE, as a shell reports it
    assert "Traceback" not in err and "Exception ignored" not in err and err == ""
