"""Fuzzing tally: how many inputs each part was tried on, and what came of them.

For `cosmos check`, `cosmos run`, the REPL, `cosmos plot` and the EEDP file loader, it draws
inputs from the fuzzers of the test suite (tests/test_fuzz.py, tests/test_repl.py,
tests/test_loaders.py), many more of them than the suite does, and counts each outcome:

- ran: the command did its work (exit 0, a plot written, a file loaded);
- clean error: an error in the package's own words (exit 1 or 2, a message at its line);
- traceback: any other exception, or "Traceback" or a numpy warning on standard error;
- hang: no answer within the time allowed (HANG seconds), stopped by an alarm.

    python bench/fuzz.py [--examples N]
"""

from __future__ import annotations

import argparse
import collections
import io
import signal
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

TESTS = Path(__file__).resolve().parents[1] / "tests"
sys.path.insert(0, str(TESTS))

import test_fuzz  # noqa: E402
import test_loaders  # noqa: E402
import test_repl  # noqa: E402

from cosmos.cli import main  # noqa: E402
from cosmos.control import approximation as A  # noqa: E402
from cosmos.errors import CosmosError, ProgramErrors  # noqa: E402
from cosmos.interp.interpreter import Interpreter  # noqa: E402
from cosmos.lang.compiler import compile_source  # noqa: E402
from cosmos.session import simulated_loop  # noqa: E402

#: Seconds an input may take before it counts as a hang.
HANG = 60


class _Hang(BaseException):
    pass


class _Budget(BaseException):
    pass


def _alarm(_signum: int, _frame: object) -> None:
    raise _Hang


def tally(name: str, strategy: st.SearchStrategy, attempt: Callable[[object], str],
          examples: int) -> collections.Counter:
    """Draw ``examples`` inputs and count what ``attempt`` makes of each."""
    counts: collections.Counter = collections.Counter()

    @settings(max_examples=examples, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(strategy)
    def each(example: object) -> None:
        signal.alarm(HANG)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                counts[attempt(example)] += 1
        except _Hang:
            counts["hang"] += 1
        except Exception as error:  # noqa: BLE001 (this is what is being counted)
            counts["traceback"] += 1
            print(f"  {name}: {type(error).__name__}: {error}", file=sys.stderr)
        finally:
            signal.alarm(0)

    each()
    return counts


#: Programs that between them use every kernel a fuzzed run may (run once before the tally).
WARMING = ("tour", "orient_free", "press_push", "avoid_cylinder", "moving_obstacle",
           "comply_plane", "comply_circle")


def _warm() -> None:
    """Compile (or load from numba's cache) the kernels before any input is timed.

    On a new install the first run of a kernel compiles it, a minute or more: under the
    alarm that would count as a hang, and interrupt numba mid-compilation.
    """
    programs = TESTS.parent / "programs"
    for name in WARMING:
        main(["run", str(programs / f"{name}.cos")], stdout=io.StringIO(), stderr=io.StringIO())


def _status(status: int, err: str) -> str:
    if "Traceback" in err or "Warning" in err:
        return "traceback"
    return "ran" if status == 0 else "clean error"


def main_bench(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=400, help="inputs per part")
    args = parser.parse_args(argv)
    n = args.examples
    _warm()
    signal.signal(signal.SIGALRM, _alarm)
    folder = Path(tempfile.mkdtemp())

    def check(source: object) -> str:
        path = folder / "fuzz.cos"
        path.write_text(str(source), encoding="utf-8")
        err = io.StringIO()
        return _status(main(["check", str(path)], stdout=io.StringIO(), stderr=err),
                       err.getvalue())

    def run(source: object) -> str:
        try:
            plan = compile_source(str(source), "fuzz.cos")
        except ProgramErrors:
            return "clean error"
        ticks = [0]

        def budget() -> None:
            ticks[0] += 1
            if ticks[0] >= 3000:
                raise _Budget

        try:
            Interpreter(simulated_loop(), stdout=io.StringIO(), on_tick=budget).run(plan)
        except _Budget:
            return "ran"
        except CosmosError:
            return "clean error"
        return "ran"

    def repl(entries: object) -> str:
        status, _, err = test_repl.scripted("\n".join(entries) + '\nPRINT "end"\n')  # type: ignore[arg-type]
        return _status(status, err)

    sources = test_loaders.fitted_arrays(folder)

    def loader(arrays: object) -> str:
        file = folder / "fuzz.npz"
        np.savez(file, **arrays)  # type: ignore[arg-type]
        try:
            A.load(file)
        except CosmosError:
            return "clean error"
        return "ran"

    (folder / "p.cos").write_text("PUSH (5, 0, 0) N FOR 0.02 S\nWAIT 0.02 S\n")
    main(["run", str(folder / "p.cos"), "--trace", str(folder / "t.csv")],
         stdout=io.StringIO(), stderr=io.StringIO())
    lines = (folder / "t.csv").read_text().splitlines()
    trace_text = "\n".join(lines[:41]) + "\n"

    def plot(content: object) -> str:
        trace = folder / "fuzz.csv"
        trace.write_bytes(content)  # type: ignore[arg-type]
        err = io.StringIO()
        return _status(main(["plot", str(trace), "-o", str(folder / "fuzz.png")],
                            stdout=io.StringIO(), stderr=err), err.getvalue())

    parts = [
        ("cosmos check", test_fuzz.fuzzed(), check, n),
        ("cosmos run", st.one_of(test_fuzz.odd_numbers(), test_fuzz.fuzzed()), run, n // 2),
        ("the REPL", test_repl._entries(), repl, n // 4),
        ("cosmos plot", test_loaders.mutated_traces(trace_text), plot, n // 4),
        ("the EEDP loader", test_loaders.mutated_arrays(sources), loader, n),
    ]
    print(f"  {'part':<16} {'tried':>6} {'ran':>6} {'clean error':>12} {'traceback':>10} "
          f"{'hang':>5}")
    for name, strategy, attempt, count in parts:
        counts = tally(name, strategy, attempt, count)
        tried = sum(counts.values())
        print(f"  {name:<16} {tried:>6} {counts['ran']:>6} {counts['clean error']:>12} "
              f"{counts['traceback']:>10} {counts['hang']:>5}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main_bench())
