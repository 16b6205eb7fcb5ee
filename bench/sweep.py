"""Sweep benchmark: variants per second on 1 and 2 Dask workers, and the sweep's overhead.

The variants are those of bench/programs/sweep.cos (a move to a target (x, y) past a ball, a
wait; every variant passes), a grid of x and y. Three ways of running them, in turn:

  one process     one Verifier, the variants one after another (the floor: no Dask)
  1 worker        cosmos sweep's runner on a LocalCluster of 1 worker process
  2 workers       the same on 2 worker processes (this machine has 2 processors)

Each cluster is started, then warmed (a first sweep, untimed, that builds each worker's
Verifier and loads its kernels), then timed ROUNDS times; the one-process runs are timed as
many times after one untimed variant. Printed: the median wall time of each and its variants
per second, then the ratios of the medians, taken in this run: 2 workers over 1 (target >= 1.6)
and the per-variant overhead of the sweep on 1 worker over the one-process run (target <= 15 %).

    python bench/sweep.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from cosmos.sweep.runner import local_cluster, run_sweep
from cosmos.sweep.variants import Sweep, parse_setting

HERE = Path(__file__).resolve().parent
PROGRAM = HERE / "programs" / "sweep.cos"
TARGETS = {"speed-up": 1.6, "overhead": 0.15}


def variants(count: int) -> Sweep:
    """``count`` (even) variants: x over 0.45-0.65 m, y over 0.0 and 0.1 m."""
    return Sweep(PROGRAM.read_text(), PROGRAM.name,
                 [parse_setting(f"x=0.45:0.65:{count // 2}"), parse_setting("y=0.0:0.1:2")])


def one_process(sweep: Sweep, rounds: int) -> list[float]:
    """Wall times [s] of the variants one after another with one Verifier."""
    from cosmos.verify import Thresholds, Verifier

    verifier = Verifier(servo_rate=1000.0)
    thresholds = Thresholds()
    verifier.run(sweep.variant(0), sweep.file, thresholds)  # (kernels loaded, caches warm)
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        for index in range(len(sweep)):
            report = verifier.run(sweep.variant(index), sweep.file, thresholds)
            assert report.status == 0, (index, report.reason)
        times.append(time.perf_counter() - start)
    return times


def on_cluster(sweep: Sweep, workers: int, rounds: int) -> list[float]:
    """Wall times [s] of the sweep on a warm LocalCluster of ``workers`` processes."""
    from distributed import Client

    with local_cluster(workers) as cluster, Client(cluster) as client:
        warm = run_sweep(variants(4 * workers), client)  # (each worker's Verifier built)
        assert all(outcome[0] == 0 for outcome in warm.outcomes.values())
        built = client.run(lambda dask_worker: len(getattr(dask_worker, "cosmos_verifiers",
                                                           {})))
        assert all(count == 1 for count in built.values()), built
        times = []
        for _ in range(rounds):
            run = run_sweep(sweep, client)
            assert len(run.outcomes) == len(sweep)
            assert all(outcome[0] == 0 for outcome in run.outcomes.values())
            times.append(run.wall)
        return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer variants and rounds")
    options = parser.parse_args()
    count, rounds = (8, 2) if options.quick else (24, 3)
    sweep = variants(count)
    print(f"{count} variants of {PROGRAM.name}, {rounds} rounds each; median wall times")
    results = {"one process": one_process(sweep, rounds),
               "1 worker": on_cluster(sweep, 1, rounds),
               "2 workers": on_cluster(sweep, 2, rounds)}
    medians = {name: statistics.median(times) for name, times in results.items()}
    for name, median in medians.items():
        spread = ", ".join(f"{t:.2f}" for t in results[name])
        print(f"  {name:<12} {median:6.2f} s  {count / median:6.2f} variants/s  "
              f"({1000 * median / count:.0f} ms a variant; rounds {spread} s)")
    speed_up = medians["1 worker"] / medians["2 workers"]
    overhead = medians["1 worker"] / medians["one process"] - 1.0
    per_variant = 1000 * (medians["1 worker"] - medians["one process"]) / count
    print(f"  2 workers / 1 worker: {speed_up:.2f} x the throughput "
          f"(target >= {TARGETS['speed-up']})")
    print(f"  sweep on 1 worker over one process: {100 * overhead:+.1f} % "
          f"({per_variant:+.1f} ms a variant; target <= {100 * TARGETS['overhead']:.0f} %)")


if __name__ == "__main__":
    main()
