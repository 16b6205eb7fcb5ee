"""Fuzzing: mutated example programs and extreme numbers never give a traceback or a hang.

Each example is the programs of programs/ with its numbers replaced by extreme ones
(1e308, 5e-324, 1e155, -0, ...), its tokens swapped, dropped or repeated, or its lines
shuffled. `cosmos check` must answer with exit 0 or 2 and no traceback, and within a bounded
amount of compiler work; a program that compiles is then run on the simulated arm for a
bounded number of servo ticks, and may only stop with the package's own errors (a runtime
error at its line). The work of every example is bounded (the programs are small, the
compiler's work is bounded by the text, the runs by a tick budget), so the whole file takes
well under a minute.
"""

from __future__ import annotations

import io
import re
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosmos.cli import main
from cosmos.errors import CosmosError, ProgramErrors
from cosmos.interp.interpreter import Interpreter
from cosmos.lang.compiler import compile_source
from cosmos.session import simulated_loop

PROGRAMS = sorted((Path(__file__).resolve().parents[1] / "programs").glob("*.cos"))
SOURCES = [path.read_text() for path in PROGRAMS]
EXTREME = ["1e308", "-1e308", "1e155", "5e-324", "1e-320", "1e999", "0", "-0", "0.0", "-1",
           "123456789", "1e9", "1e15", "2.5", ".5", "1e308*10", "(1e308 - 1e308*10)",
           "1e200 * 1e200", "0 * 1e308", "1 / 3", "-(-(-1))", "1" + " + 1" * 150]
NUMBER = re.compile(r"(?<![A-Za-z_0-9.])[0-9]+(?:\.[0-9]*)?(?:[eE][+-]?[0-9]+)?")
TOKEN = re.compile(r"\w+|\s+|.", re.S)
PIECES = ["REPEAT 1e9\n", "REPEAT 3\n", "END\n", "DEFINE q\n", "q\n", "HERE", "(", ")",
          ",", "-", "MM", "S", "N", "DEG", "MOVE BY (0, 0, -50)\n", "WAIT 1e9\n",
          "SPEED 1e-320\n", "TOOL (0, 0, 1e300)\n", "PUSH (499, 0, 0) N FOR 0.2 S\n",
          "COMPLY ON SPHERE CENTER HERE RADIUS 1e200\n", "\u212a", "\u017f", "\x00",
          "SURFACE t PLANE THROUGH HERE NORMAL (0, 0, 1)\n", "PRESS 1e9 N ALONG (0, 0, -1)\n",
          " UNTIL CONTACT", " UNTIL FORCE > 1e308 N", "STIFFNESS 1e-300 N/MM", "FRICTION 1e9",
          "FORGET t\n", "FORCE", "CONTACT", "STIFF\n"]

#: Servo ticks a fuzzed run may take (1.5 s of simulated time at 1000 Hz).
TICKS = 1500


class _Budget(BaseException):
    """The run used its ticks: it is stopped there, which is not a failure."""


#: Numbers for runs: odd, but in range often enough for the program to compile and move.
ODD = ["0", "-0", "1e-6", "0.001", "499", "0.9", "10", "2", "-1", "45", "1e3", "0.05"]


@st.composite
def odd_numbers(draw: st.DrawFn) -> str:
    """An example program with a few of its numbers replaced by odd ones."""
    text = draw(st.sampled_from(SOURCES))
    numbers = NUMBER.findall(text)
    for _ in range(draw(st.integers(1, 4))):
        old = draw(st.sampled_from(numbers))
        text = text.replace(old, draw(st.sampled_from(ODD)), 1)
    return text


@st.composite
def fuzzed(draw: st.DrawFn) -> str:
    """An example program, its numbers made extreme and its text mutated a few times."""
    text = draw(st.sampled_from(SOURCES))
    numbers = NUMBER.findall(text)
    for _ in range(draw(st.integers(0, 4))):
        if numbers:
            old = draw(st.sampled_from(numbers))
            text = text.replace(old, draw(st.sampled_from(EXTREME)), 1)
    for _ in range(draw(st.integers(0, 3))):
        tokens = TOKEN.findall(text)
        at = draw(st.integers(0, len(tokens) - 1))
        edit = draw(st.sampled_from(["drop", "swap", "piece", "repeat", "line"]))
        if edit == "drop":
            del tokens[at]
        elif edit == "swap":
            other = draw(st.integers(0, len(tokens) - 1))
            tokens[at], tokens[other] = tokens[other], tokens[at]
        elif edit == "piece":
            tokens.insert(at, draw(st.sampled_from(PIECES)))
        elif edit == "repeat":
            tokens.insert(at, tokens[at] * draw(st.integers(2, 5)))
        else:
            lines = "".join(tokens).split("\n")
            lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(lines)))
            tokens = ["\n".join(lines)]
        text = "".join(tokens)
    return text


def check(source: str, tmp_path: Path) -> tuple[int, str]:
    path = tmp_path / "fuzz.cos"
    path.write_text(source, encoding="utf-8")
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy warning is a defect too
        status = main(["check", str(path)], stdout=out, stderr=err)
    return status, err.getvalue()


FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[
    HealthCheck.too_slow, HealthCheck.function_scoped_fixture, HealthCheck.data_too_large])


@FUZZ
@given(fuzzed())
def test_check_of_a_fuzzed_program_is_a_clean_answer(tmp_path, source):
    status, err = check(source, tmp_path)
    assert status in (0, 2), err
    assert "Traceback" not in err and "Error:" not in err.split("error:")[0]
    if status == 2:
        assert re.match(r"^fuzz\.cos:\d+:\d+: error: |^.*fuzz\.cos:\d+:\d+: error: ", err), err


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.data_too_large])
@given(st.one_of(odd_numbers(), fuzzed()))
def test_a_fuzzed_program_that_compiles_runs_or_fails_at_a_line(source):
    try:
        plan = compile_source(source, "fuzz.cos")
    except ProgramErrors:
        return
    loop = simulated_loop()
    ticks = [0]

    def budget() -> None:
        ticks[0] += 1
        if ticks[0] >= TICKS:
            raise _Budget

    interpreter = Interpreter(loop, stdout=io.StringIO(), on_tick=budget)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            interpreter.run(plan)
    except _Budget:
        pass
    except CosmosError as error:  # a runtime error, at a line of the program
        assert getattr(error, "line", None), error
    assert loop.arm.q.size == 6 and all(abs(v) < 1e3 for v in loop.arm.dq)


@pytest.mark.parametrize("source", [
    "REPEAT 1e15\nEND\n", "REPEAT 1e9\n    WAIT 0\n", "REPEAT 1e308*10\nEND\n",
    "MOVE TO (1e155, 0, 0.5)\n", "PRINT " + "-" * 500 + "1\n",
    "PRINT " + " + ".join(["1"] * 500) + "\n", "REPEAT 1\n" * 500 + "END\n" * 500,
    "REPEAT 1\n" * 500, "MOVE TO (0.5, 0, 0.5) ORIENT RPY (1e308*10, 0, 0)\n",
    "COMPLY ON CIRCLE CENTER HERE NORMAL (0, 0, 1) RADIUS 1e308\n",
    "LET n = 0\nREPEAT 1e9\n    LET n = n + 1\nEND\n",
])
def test_the_issue_s_inputs_are_clean_answers(tmp_path, source):
    status, err = check(source, tmp_path)
    assert status in (0, 2) and "Traceback" not in err
