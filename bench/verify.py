"""Verification benchmark: what collecting the margins costs a run, against the plain run.

In one process, on one Verifier's servo loop, each round runs the same compiled programs
twice, in turn:
  plain     the arm put back at its start (the Verifier's reset), an Interpreter, no observer:
            what `cosmos run` does headless
  verified  Verifier.run_plan: the same reset, the margins observer at every tick, the
            report built at the end
and takes the ratio of their wall times in the round (a slow minute slows both alike; the
order alternates from round to round). Then
the observer's call alone: its on_tick a million times on a loop at rest (per tick, with
the state's arrays as the servo loop leaves them), beside the loop's tick.

Printed: the median wall time per tick of each, the median of the rounds' ratios with their
range, the target (verified <= 1.15 x plain: the sweep's per-variant overhead, issue 15), and
the observer's per-tick cost.

    python bench/verify.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from cosmos.interp.interpreter import Interpreter
from cosmos.lang.compiler import compile_source
from cosmos.verify import Verifier

HERE = Path(__file__).resolve().parent
PROGRAMS = [HERE.parent / "programs" / name for name in
            ("tour.cos", "avoid_cylinder.cos", "press_wipe.cos", "singular.cos")]
TARGET = 1.15


class _Null:
    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 rounds, not 7")
    args = parser.parse_args()
    rounds = 3 if args.quick else 7
    verifier = Verifier()
    plans = []
    for path in PROGRAMS:
        source = path.read_text()
        plans.append((path.name, compile_source(source, path.name), source.count("\n") + 1))
    loop = verifier.loop
    print(f"{'program':20s} {'plain us/tick':>14s} {'verified':>10s} {'ratio':>7s} "
          f"{'range':>13s}")
    for name, plan, lines in plans:
        plain, verified, ratios = [], [], []
        for k in range(rounds):
            a = b = 0.0
            for which in (("verified", "plain") if k % 2 else ("plain", "verified")):
                if which == "verified":
                    start = time.perf_counter()
                    report = verifier.run_plan(plan, name, lines)
                    b = (time.perf_counter() - start) / loop.ticks
                    assert report.reason is None or report.violations, report.reason
                else:
                    verifier._start.restore()
                    start = time.perf_counter()
                    Interpreter(loop, stdout=_Null()).run(plan)  # type: ignore[arg-type]
                    a = (time.perf_counter() - start) / loop.ticks
            plain.append(a)
            verified.append(b)
            ratios.append(b / a)
        print(f"{name:20s} {1e6 * statistics.median(plain):14.2f} "
              f"{1e6 * statistics.median(verified):10.2f} {statistics.median(ratios):7.3f} "
              f"{min(ratios):6.3f}-{max(ratios):.3f}")
    print(f"target: verified <= {TARGET} x plain")

    verifier._start.restore()
    margins = verifier.margins
    margins.start(1)
    loop.line = 1
    margins.on_tick(loop)
    count = 200_000 if args.quick else 1_000_000
    start = time.perf_counter()
    for _ in range(count):
        margins.on_tick(loop)
    observer = (time.perf_counter() - start) / count
    start = time.perf_counter()
    for _ in range(count // 10):
        loop.tick()
    tick = (time.perf_counter() - start) / (count // 10)
    print(f"the observer's on_tick: {1e6 * observer:.3f} us; the loop's tick at rest: "
          f"{1e6 * tick:.2f} us ({100 * observer / tick:.1f} %)")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
