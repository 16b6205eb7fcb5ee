"""Sweep benchmark: variants per second on 1 and 2 Dask workers, and the sweep's overhead.

The variants are those of bench/programs/sweep.cos (a 4.5 s tour past a ball to a target
(x, y); every variant passes), a grid of x and y. Three ways of running them:

  one process     one Verifier, the variants one after another (the floor: no Dask)
  1 worker        cosmos sweep's runner on a LocalCluster of 1 worker process
  2 workers       the same on a LocalCluster of 2 worker processes (this machine has 2)

Both clusters are started first and warmed (a first sweep, untimed, that builds each worker's
Verifier and loads its kernels; the workers are then checked to hold one Verifier each); the
one-process run is a process of its own each round, timed after its Verifier is built and has
run one variant untimed. Then each round times the three in turn,
and takes its ratios in the round (a busy minute on this shared machine slows the three of a
round alike): 2 workers' throughput over 1 worker's (target >= 1.6), and the sweep's
per-variant overhead on 1 worker over the one-process run (target <= 15 %). Printed: the
median wall time of each, its variants per second, the median of the rounds' ratios with
their range, and the part of the overhead that is Dask's own, which the machine's load
disturbs less: on 1 worker, the sweep's wall time less the time its tasks took on the worker.

    python bench/sweep.py [--quick]
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import cloudpickle

from cosmos.sweep.runner import Outcome, local_cluster, run_sweep, verify_variant
from cosmos.sweep.variants import Sweep, parse_setting

HERE = Path(__file__).resolve().parent
PROGRAM = HERE / "programs" / "sweep.cos"
TARGETS = {"speed-up": 1.6, "overhead": 0.15}


def variants(count: int) -> Sweep:
    """``count`` (even) variants: x over 0.45-0.65 m, y over 0.0 and 0.1 m."""
    return Sweep(PROGRAM.read_text(), PROGRAM.name,
                 [parse_setting(f"x=0.45:0.65:{count // 2}"), parse_setting("y=0.0:0.1:2")])


class OneProcess:
    """The variants one after another with one Verifier, in a process of their own.

    (Not in this one: the clusters' schedulers and clients live here, and their threads would
    take the interpreter's lock from the Verifier's.) Each round starts ``bench/sweep.py
    --alone N``, which builds its Verifier, runs one variant untimed and then times the N.
    """

    def time(self, sweep: Sweep) -> float:
        done = subprocess.run([sys.executable, __file__, "--alone", str(len(sweep))],
                              check=True, capture_output=True, text=True)
        return float(done.stdout.split()[-1])


def alone(count: int) -> float:
    """Wall time [s] of ``count`` variants one after another with one Verifier (warm)."""
    from cosmos.verify import Thresholds, Verifier

    sweep = variants(count)
    verifier = Verifier(servo_rate=1000.0)
    thresholds = Thresholds()
    verifier.run(sweep.variant(0), sweep.file, thresholds)  # (kernels loaded, caches warm)
    start = time.perf_counter()
    for index in range(len(sweep)):
        report = verifier.run(sweep.variant(index), sweep.file, thresholds)
        assert report.status == 0, (index, report.reason)
    return time.perf_counter() - start


def timed_variant(source: str, file: str, servo_rate: float, thresholds: object) -> Outcome:
    """:func:`verify_variant`, with the seconds it took on the worker as a margin, ``task_s``."""
    start = time.perf_counter()
    status, line, reason, margins = verify_variant(source, file, servo_rate, thresholds)
    margins["task_s"] = time.perf_counter() - start
    return status, line, reason, margins


class OnCluster:
    """The sweep's runner on a warm LocalCluster of ``workers`` processes."""

    def __init__(self, workers: int) -> None:
        from distributed import Client

        self.workers = workers
        self.cluster = local_cluster(workers)
        self.client = Client(self.cluster)
        warm = run_sweep(variants(4 * workers), self.client)  # (each worker's Verifier built)
        assert all(outcome[0] == 0 for outcome in warm.outcomes.values())
        built = self.client.run(lambda dask_worker: len(getattr(dask_worker,
                                                                "cosmos_verifiers", {})))
        assert sorted(built.values()) == [1] * workers, built

        self.outside: list[float] = []  # [s] a variant: the sweep's wall less its tasks'

    def time(self, sweep: Sweep) -> float:
        run = run_sweep(sweep, self.client, task=timed_variant)
        assert len(run.outcomes) == len(sweep)
        assert all(outcome[0] == 0 for outcome in run.outcomes.values())
        inside = sum(outcome[3]["task_s"] for outcome in run.outcomes.values())
        self.outside.append((run.wall - inside / self.workers) / len(sweep))
        return run.wall

    def close(self) -> None:
        self.client.close()
        self.cluster.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer variants and rounds")
    parser.add_argument("--alone", type=int, metavar="N", help=argparse.SUPPRESS)
    options = parser.parse_args()
    if options.alone:
        print(f"{alone(options.alone):.6f}")
        return
    logging.getLogger("distributed").setLevel(logging.ERROR)  # (two clusters: one closes first)
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # (timed_variant, to workers)
    count, rounds = (8, 2) if options.quick else (16, 5)
    sweep = variants(count)
    load = os.getloadavg()[0]  # (the machine is shared: 2 workers need 2 idle processors)
    ways = {"one process": OneProcess(), "1 worker": OnCluster(1), "2 workers": OnCluster(2)}
    times: dict[str, list[float]] = {name: [] for name in ways}
    speed_ups, overheads = [], []
    try:
        for _ in range(rounds):
            for name, way in ways.items():
                times[name].append(way.time(sweep))
            speed_ups.append(times["1 worker"][-1] / times["2 workers"][-1])
            overheads.append(times["1 worker"][-1] / times["one process"][-1] - 1.0)
    finally:
        for way in reversed(list(ways.values())):  # (the last made first: the logs' levels)
            if isinstance(way, OnCluster):
                way.close()
    print(f"{count} variants of {PROGRAM.name} a round, {rounds} rounds; median wall times "
          f"(load average {load:.1f} before, {os.getloadavg()[0]:.1f} after, "
          f"{os.cpu_count()} processors)")
    for name, values in times.items():
        median = statistics.median(values)
        spread = ", ".join(f"{t:.2f}" for t in values)
        print(f"  {name:<12} {median:6.2f} s  {count / median:6.2f} variants/s  "
              f"({1000 * median / count:.0f} ms a variant; rounds {spread} s)")
    print(f"  2 workers / 1 worker: {statistics.median(speed_ups):.2f} x the throughput "
          f"(median of the rounds' ratios, {min(speed_ups):.2f}-{max(speed_ups):.2f}; "
          f"target >= {TARGETS['speed-up']})")
    per_variant = [1000 * (one - alone) / count
                   for one, alone in zip(times["1 worker"], times["one process"], strict=True)]
    print(f"  sweep on 1 worker over one process: {100 * statistics.median(overheads):+.1f} % "
          f"(median of the rounds', {100 * min(overheads):+.1f} to "
          f"{100 * max(overheads):+.1f} %; {statistics.median(per_variant):+.1f} ms a variant; "
          f"target <= {100 * TARGETS['overhead']:.0f} %)")
    outside = statistics.median(ways["1 worker"].outside)  # type: ignore[attr-defined]
    print(f"  of which Dask's own (1 worker: the sweep's wall time less its tasks' on the "
          f"worker): {1000 * outside:.1f} ms a variant, "
          f"{100 * outside * count / statistics.median(times['one process']):.1f} %")


if __name__ == "__main__":
    main()
