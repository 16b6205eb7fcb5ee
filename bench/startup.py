"""Start-up benchmark: `cosmos run` and `cosmos check` of a short program, each beside a baseline.

Each round starts six fresh processes, in turn:
  python -c "import pinocchio"      the baseline of `cosmos run` (its heaviest library)
  cosmos run bench/programs/short.cos     (two lines: a 0.2 s move and a PRINT)
  python -c "import lark"           the baseline of `cosmos check` (its parser library)
  cosmos check bench/programs/short.cos
  python -c "pass"                  Python's own start, for reference
  python -c "import pinocchio, numba"   less than any run can start in while its
                                    kernels are numba's (a bound under the target's reach)
and the ratio of each command to its baseline is taken in the round (a slow minute slows both
sides of a pair alike). Printed: the median wall time of each command, the median of the
rounds' ratios with their range, and the targets (run <= 2.5 x, check <= 2 x); then the same
for the processor time of each process (user + system, its threads included), which the
machine's other load disturbs less than the wall time.

The kernels are compiled into numba's cache by one untimed run first. With ``--first-compile``
it also times a run with an empty numba cache (NUMBA_CACHE_DIR set to a new directory), which
is what the first `cosmos run` after an install costs.

    python bench/startup.py [--quick] [--first-compile]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SHORT = HERE / "programs" / "short.cos"
TARGETS = {"run": 2.5, "check": 2.0}
#: Less than what any `cosmos run` can start in, its kernels being numba's: Pinocchio's and
#: numba's imports alone (a run also starts LLVM and loads its kernels from numba's cache).
FLOOR = "import pinocchio, numba"


def cosmos_command() -> list[str]:
    """The ``cosmos`` console script beside this Python, else ``python -m cosmos``."""
    script = Path(sys.executable).with_name("cosmos")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "cosmos"]


def timed(command: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall time and processor time [s] of one process running ``command`` (exit status 0)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, env=env)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def report(label: str, times: dict[str, list[float]], pairs: dict[str, str]) -> None:
    """Medians of ``times`` and of each pair's ratios, taken round by round."""
    median = {name: statistics.median(samples) for name, samples in times.items()}
    print(f"  {label}")
    print(f"      {'python -c pass':32s}{median['python']:6.3f} s")
    for name, baseline in pairs.items():
        ratios = [a / b for a, b in zip(times[name], times[baseline], strict=True)]
        print(f"      {f'python -c {baseline!r}':32s}{median[baseline]:6.3f} s")
        print(f"      {f'cosmos {name} {SHORT.name}':32s}{median[name]:6.3f} s   ratio "
              f"{statistics.median(ratios):4.2f} x (median of the rounds' ratios, "
              f"{min(ratios):.2f}-{max(ratios):.2f}; target <= {TARGETS[name]} x)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rounds (a smoke run)")
    parser.add_argument("--first-compile", action="store_true",
                        help="also time a run with an empty numba cache")
    args = parser.parse_args(argv)
    rounds = 5 if args.quick else 15

    cosmos = cosmos_command()
    commands = {
        "import pinocchio": [sys.executable, "-c", "import pinocchio"],
        "run": [*cosmos, "run", str(SHORT)],
        "import lark": [sys.executable, "-c", "import lark"],
        "check": [*cosmos, "check", str(SHORT)],
        "python": [sys.executable, "-c", "pass"],
    }
    pairs = {"run": "import pinocchio", "check": "import lark"}
    commands["floor"] = [sys.executable, "-c", FLOOR]
    timed(commands["run"])  # the kernels into numba's cache, the files into the OS's
    walls: dict[str, list[float]] = {name: [] for name in commands}
    cpus: dict[str, list[float]] = {name: [] for name in commands}
    for _ in range(rounds):
        for name, command in commands.items():
            wall, cpu = timed(command)
            walls[name].append(wall)
            cpus[name].append(cpu)

    statements = [line for line in SHORT.read_text().splitlines()
                  if line.strip() and not line.lstrip().startswith("#")]
    print(f"Start-up of a short program ({SHORT.name}: {len(statements)} statements), a fresh "
          f"process each, medians of {rounds} interleaved rounds")
    report("(a) wall time", walls, pairs)
    report("(b) processor time (user + system)", cpus, pairs)
    for label, times in (("wall", walls), ("processor", cpus)):
        ratios = [a / b for a, b in zip(times["floor"], times["import pinocchio"], strict=True)]
        print(f"  under any run ({label}): python -c {FLOOR!r}: "
              f"{statistics.median(times['floor']):.3f} s, "
              f"{statistics.median(ratios):.2f} x import pinocchio "
              f"({min(ratios):.2f}-{max(ratios):.2f})")

    if args.first_compile:
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            cold, cold_cpu = timed(commands["run"], env)
            warm, warm_cpu = timed(commands["run"], env)
        print(f"  (c) the first cosmos run after an install (numba's cache empty: the kernels "
              f"it uses compiled): {cold:.1f} s wall, {cold_cpu:.1f} s processor; the next, "
              f"from that cache: {warm:.2f} s, {warm_cpu:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
