"""``cosmos sweep``: its options, and the command run from them.

The command line is checked whole before any worker starts (the settings against the
program's definitions, the ranges, the number of variants, the output's suffix and folder):
a mistake there exits 2 with its message. Then the cluster: a :class:`distributed.LocalCluster`
of ``--workers`` processes of one thread each, or the scheduler of ``--scheduler``. The sweep's
exit status is 0 when every variant passed, 1 when one did not (failed, or no verdict) or the
results could not be written (the summary is printed all the same), and 130 after a Ctrl-C,
the rows that finished written all the same.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import secrets
import signal
from collections.abc import Iterator
from typing import Any, TextIO

from cosmos.errors import CosmosError

__all__ = ["add_arguments", "main"]

INTERRUPTED = 128 + int(signal.SIGINT)


def add_arguments(parser: argparse.ArgumentParser, rate: Any, count: Any) -> None:
    """The options of ``cosmos sweep`` (``rate`` and ``count``: the command line's types)."""
    parser.add_argument("program", help="the program file, or - for standard input")
    parser.add_argument("--set", metavar="NAME=LO:HI:COUNT", action="append", default=[],
                        dest="settings", help="a LET or POINT name and its values: a range "
                        "LO:HI:COUNT (inclusive) or a value; a POINT's X,Y,Z each a range or "
                        "a value [m]; repeat for more names (the variants: every combination)")
    parser.add_argument("--samples", type=count(1, 100_000), metavar="N",
                        help="draw N variants uniformly in the ranges (LO:HI) instead of the "
                        "grid")
    parser.add_argument("--seed", type=int, metavar="S",
                        help="the random draws' seed (default: a new one, printed)")
    parser.add_argument("--workers", type=count(1, 256), metavar="N",
                        default=os.cpu_count() or 1,
                        help="processes of the local cluster (default: one per processor)")
    parser.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                        help="run on this Dask scheduler's workers instead of a local cluster")
    parser.add_argument("-o", "--output", metavar="RESULTS.parquet",
                        help="one row per variant, as .parquet or .csv")
    parser.add_argument("--servo-rate", metavar="HZ", type=rate, default=1000.0,
                        help="servo rate [Hz] (default 1000)")
    parser.add_argument("--robot", metavar="ARM", default="puma560",
                        help="the arm: puma560 (default), panda, ur5, or the path of a .urdf "
                        "file")
    parser.add_argument("--tool-frame", metavar="NAME", default=None,
                        help="with --robot PATH.urdf, the URDF frame the flange is at")


def main(args: argparse.Namespace, stdin: TextIO, stdout: TextIO, stderr: TextIO) -> int:
    """Run ``cosmos sweep``; returns its exit status."""
    from cosmos.cli import load_robot, read_program, robot_choice
    from cosmos.sweep.results import Results, check_output, summary
    from cosmos.sweep.variants import Sweep, SweepError, parse_setting

    sampled = args.samples is not None
    if args.seed is not None and not sampled:
        raise SweepError("--seed draws the values of --samples: give --samples N too")
    settings = [parse_setting(text, sampled=sampled) for text in args.settings]
    output = check_output(args.output) if args.output else None
    # A bad arm is the command's error, and its warnings are said, before a cluster starts (the
    # workers load the arm again, each for itself, from its name).
    load_robot(args, stderr)
    robot = robot_choice(args)
    source, file = read_program(args.program, stdin)
    seed = args.seed if args.seed is not None else secrets.randbelow(2**31)
    sweep = Sweep(source, file, settings, samples=args.samples, seed=seed if sampled else None)

    from cosmos.sweep.runner import run_sweep
    from cosmos.verify import Thresholds

    thresholds = Thresholds(**{name: getattr(args, name) for name in Thresholds._fields
                               if getattr(args, name, None) is not None})
    with _cluster(args, stderr) as (client, workers):
        run = run_sweep(sweep, client, servo_rate=args.servo_rate, thresholds=thresholds,
                        progress=stderr, robot=robot)
        results = Results.of(sweep, run)
        unwritten = None
        if output is not None:  # (written before the cluster closes: a stuck close loses none)
            try:
                results.write(output)
            except CosmosError as error:
                unwritten = error
    summary(results, sweep, run, workers, output if unwritten is None else None, stdout)
    if unwritten is not None:
        stderr.write(f"cosmos: error: {unwritten}; the rows are lost, the summary above is "
                     "what is left\n")
        return 1
    if run.interrupted:
        return INTERRUPTED
    return 0 if all(row["status"] == 0 for row in results.rows) else 1


@contextlib.contextmanager
def _cluster(args: argparse.Namespace, stderr: TextIO) -> Iterator[tuple[Any, str]]:
    """A client of the local cluster or of ``--scheduler``, and the workers' description."""
    from distributed import Client

    from cosmos.sweep.runner import local_cluster

    quiet = _QuietLogs()
    if args.scheduler:
        try:
            client = Client(args.scheduler, timeout="10s")
        except (OSError, TimeoutError) as error:
            raise CosmosError(f"cannot reach the Dask scheduler at {args.scheduler}: "
                              f"{error}") from None
        try:
            threads = sum(client.nthreads().values())
            if not threads:
                stderr.write(f"cosmos sweep: the scheduler at {args.scheduler} has no workers "
                             "yet; the variants wait for them\n")
            yield client, f"{len(client.nthreads())} workers of {args.scheduler}"
        finally:
            client.close()
            quiet.close()
        return
    cluster = local_cluster(args.workers)
    try:
        client = Client(cluster)
        try:
            yield client, f"{args.workers} local worker{'s' if args.workers > 1 else ''}"
        finally:
            client.close()
    finally:
        cluster.close()
        quiet.close()


class _QuietLogs:
    """Dask's own log lines (a worker restarted, a task given up), kept off the terminal.

    The sweep's rows and summary say what happened. ``close`` puts the levels back.
    """

    NAMES = ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.worker",
             "distributed.core", "distributed.client")

    def __init__(self) -> None:
        self._levels = {name: logging.getLogger(name).level for name in self.NAMES}
        for name in self.NAMES:
            logging.getLogger(name).setLevel(logging.CRITICAL)

    def close(self) -> None:
        for name, level in self._levels.items():
            logging.getLogger(name).setLevel(level)
