"""Run a sweep's variants on a Dask cluster and gather one row per variant as they finish.

Each variant is one Dask task (:func:`verify_variant`) that runs the variant's text through
:class:`cosmos.verify.Verifier` on a worker. A worker keeps one Verifier per thread (the arm
built and the compiled kernels loaded once, on its first task) in its own state, so that the
start-up is paid once per worker and not once per variant.

The client keeps a bounded number of tasks on the cluster (twice its threads), submits the next
as each one finishes (:class:`distributed.as_completed`), and turns each outcome into a row:
a variant that raises is an error row, and so is one whose worker died under it
(:class:`distributed.KilledWorker`) twice (:data:`KILLS`); the sweep goes on. Ctrl-C
(KeyboardInterrupt) cancels what is still on the cluster; the rows that finished are kept.
"""

from __future__ import annotations

import io
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TextIO

from cosmos.observers.progress import TerminalLine
from cosmos.sweep.variants import Sweep

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["ALLOWED_FAILURES", "ERROR", "Outcome", "SweepRun", "local_cluster", "run_sweep",
           "verify_variant"]

#: The ``status`` of a variant without a verdict: its check raised, or killed its worker.
ERROR = -1
#: How many of a worker's threads' worth of tasks the client keeps on the cluster.
AHEAD = 2

#: A local cluster's scheduler gives a task up at the first death of its worker
#: (:class:`distributed.KilledWorker`): the client decides what to try again (:data:`KILLS`).
ALLOWED_FAILURES = 0
#: A variant is an error row when this many workers died while it was on them. Every variant
#: on a worker that dies (running or only queued there) is tried again, and those tried again
#: go one at a time, so that a variant that was only queued beside the one that killed the
#: worker is not with it when it kills the next.
KILLS = 2

#: A task's outcome: (status, failing line or None, reason or None, margins).
Outcome = tuple[int, int | None, str | None, dict[str, Any]]
_DIED: Outcome = (ERROR, None, "its worker died", {})  # (tried again up to KILLS)

_OWN: dict[Any, Any] = {}  # the Verifiers of a process that is no Dask worker


def local_cluster(workers: int) -> Any:
    """A :class:`distributed.LocalCluster` of ``workers`` processes of one thread each.

    Without the dashboard, its log lines off the terminal, its workers deaf to Ctrl-C
    (:mod:`cosmos.sweep.local_worker`: the client stops the sweep and closes them), without
    Dask's statistical profiler, and the scheduler's retries of a task whose worker died left
    to the client (:data:`KILLS`).
    """
    import logging

    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
                          # (its sampling thread takes the interpreter's lock every 10 ms
                          # from the variant's: about 5 % of a variant here)
                          "distributed.worker.profile.enabled": False}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address=None, silence_logs=logging.CRITICAL,
                            scheduler_kwargs={"dashboard_address": ":0"},  # (its /health:
                            # on a free port, not a warning that 8787 is taken)
                            preload=["cosmos.sweep.local_worker"])  # (Ctrl-C: the client's)


def verify_variant(source: str, file: str, servo_rate: float, thresholds: Any,
                   robot: tuple[str, str | None] = ("puma560", None)) -> Outcome:
    """The task: check one variant's text on this worker with its Verifier.

    The Verifier (an arm built and its kernels loaded) is the worker's state, made on the
    worker's first task for each servo rate and thread and kept on the
    :class:`distributed.Worker` for the tasks after it.
    """
    from cosmos.verify import Verifier

    verifiers = _verifiers()
    key = (servo_rate, robot, threading.get_ident())
    verifier = verifiers.get(key)
    if verifier is None:
        verifier = verifiers[key] = Verifier(servo_rate, *robot)
    report = verifier.run(source, file, thresholds)
    return int(report.status), report.line, report.reason, dict(report.margins())


def _verifiers() -> dict[Any, Any]:
    """This worker's Verifiers by (servo rate, thread), kept on the worker object."""
    from distributed import get_worker

    try:
        worker = get_worker()
    except ValueError:  # (not in a task on a worker: this process's own)
        return _OWN
    verifiers = getattr(worker, "cosmos_verifiers", None)
    if verifiers is None:
        verifiers = {}
        worker.cosmos_verifiers = verifiers  # type: ignore[attr-defined]
    return verifiers


@dataclass
class SweepRun:
    """What a sweep gathered.

    Attributes:
        outcomes: each finished variant's outcome by its index.
        interrupted: Ctrl-C stopped the sweep before every variant finished.
        wall: wall time from the first task submitted to the last row [s].
        threads: the cluster's threads when the sweep started.
    """

    outcomes: dict[int, Outcome] = field(default_factory=dict)
    interrupted: bool = False
    wall: float = 0.0
    threads: int = 0


Task = Callable[..., Outcome]


def run_sweep(sweep: Sweep, client: Client, *, servo_rate: float = 1000.0,
              thresholds: Any = None, task: Task = verify_variant,
              on_outcome: Callable[[int, Outcome], None] | None = None,
              progress: TextIO | None = None,
              robot: tuple[str, str | None] = ("puma560", None)) -> SweepRun:
    """Run every variant of ``sweep`` on the cluster of ``client``; rows stream back.

    Args:
        sweep: the variants.
        client: a connected Dask client (a LocalCluster's or a remote scheduler's).
        servo_rate: the Verifier's servo rate [Hz].
        thresholds: the margins' thresholds (:class:`cosmos.verify.Thresholds`; its defaults
            when None).
        task: the function run per variant, ``task(source, file, servo_rate, thresholds)``
            returning an :data:`Outcome` (:func:`verify_variant`; another for tests).
        on_outcome: called with each variant's index and outcome as it arrives.
        progress: a terminal to draw a progress line on, or None.
        robot: the arm's name or URDF path and its tool frame (:func:`cosmos.robot.load`),
            passed to ``task`` as a fifth argument when it is not the PUMA 560.

    Returns:
        The outcomes gathered; after a Ctrl-C (``interrupted``), those that had finished.
    """
    from distributed import as_completed

    if thresholds is None:
        from cosmos.verify import Thresholds

        thresholds = Thresholds()
    threads = max(1, sum(client.nthreads().values()))
    run = SweepRun(threads=threads)
    token = uuid.uuid4().hex[:12]  # (keys unique to this sweep on a shared cluster)
    pending: dict[str, tuple[int, Any]] = {}  # key: (variant, future), on the cluster
    upcoming = iter(range(len(sweep)))
    deaths: dict[int, int] = {}  # variant: how many workers died while it was on them
    suspects: deque[int] = deque()  # variants to try again, one at a time
    retrying: list[int] = []  # the suspect on the cluster (at most one)
    line = _ProgressLine(progress, len(sweep))

    def submit() -> Any:
        index: int | None
        if suspects and not retrying:
            index = suspects.popleft()
            retrying.append(index)
        else:
            index = next(upcoming, None)
            if index is None:
                return None
        attempt = deaths.get(index, 0)
        arm = () if robot == ("puma560", None) else (robot,)
        future = client.submit(task, sweep.variant(index), sweep.file, servo_rate, thresholds,
                               *arm, key=f"cosmos-variant-{token}-{index}-{attempt}", pure=False)
        pending[str(future.key)] = (index, future)
        return future

    start = time.perf_counter()
    limit, looked = AHEAD * threads, start
    try:
        finished = as_completed([future for future in (submit() for _ in range(limit))
                                 if future is not None])
        for future in finished:
            index, _ = pending.pop(str(future.key))
            if retrying == [index]:
                retrying.clear()
            outcome: Outcome | None = _outcome(future)
            future.release()
            if outcome is _DIED:
                deaths[index] = deaths.get(index, 0) + 1
                if deaths[index] < KILLS:
                    suspects.append(index)
                    outcome = None
                else:
                    outcome = (ERROR, None, f"the variant's worker died while it ran ({KILLS} "
                               "workers, one after the other)", {})
            now = time.perf_counter()
            if now - looked > 1.0:  # (workers may have joined or left the cluster)
                limit, looked = AHEAD * max(1, sum(client.nthreads().values())), now
            while len(pending) < limit or (suspects and not retrying):
                following = submit()
                if following is None:
                    break
                finished.add(following)
            if outcome is not None:
                run.outcomes[index] = outcome
                if on_outcome is not None:
                    on_outcome(index, outcome)
                line.update(outcome)
    except KeyboardInterrupt:
        run.interrupted = True
        if pending:
            client.cancel([future for _, future in pending.values()])
    finally:
        line.close()
        run.wall = time.perf_counter() - start
    return run


def _outcome(future: Any) -> Outcome:
    """A finished task's outcome.

    An error row when it raised; :data:`_DIED` when its worker died under it, or after it
    finished but before its result was gathered (a variant queued or finished beside one that
    kills its worker is tried again, not made an error row).
    """
    from distributed import KilledWorker

    if future.status == "finished":
        try:
            status, failing, reason, margins = future.result()
        except Exception:  # noqa: BLE001 (it ran; its result was on a worker that then died)
            return _DIED
        return int(status), failing, reason, dict(margins)
    if future.status == "lost":  # (the same: the worker holding its result died)
        return _DIED
    if future.status == "cancelled":
        return ERROR, None, "the task was cancelled on the cluster", {}
    error = future.exception()
    if isinstance(error, KilledWorker):
        return _DIED
    text = str(error).strip().splitlines()
    detail = f": {text[0]}" if text else ""
    return ERROR, None, f"the check raised {type(error).__name__}{detail}", {}


class _ProgressLine(TerminalLine):
    """``  37/120 variants  31 passed  6 failed  0 errors  4.1/s`` on a terminal."""

    def __init__(self, stream: TextIO | None, total: int, interval: float = 0.2) -> None:
        super().__init__(stream if stream is not None else io.StringIO(), interval)
        self.total = total
        self._start = time.perf_counter()
        self._next = 0.0  # (the first outcome is drawn at once)
        self._done = self._passed = self._errors = 0

    def update(self, outcome: Outcome) -> None:
        """Count one more outcome; redraw when ``interval`` has passed, or at the last."""
        if not self.enabled:
            return
        self._done += 1
        self._passed += outcome[0] == 0
        self._errors += outcome[0] == ERROR
        now = time.perf_counter()
        if not self.due(now) and self._done < self.total:
            return
        rate = self._done / max(now - self._start, 1e-9)
        self.show(f"  {self._done}/{self.total} variants  {self._passed} passed  "
                  f"{self._done - self._passed - self._errors} failed  {self._errors} errors  "
                  f"{rate:.1f}/s ")
