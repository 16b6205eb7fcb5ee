r"""Verification: run a program headless and report how near each line came to failing.

``cosmos check --simulate`` and ``cosmos sweep`` (on each Dask worker) use a
:class:`Verifier`: it builds the simulated arm and its servo loop once, loads the kernels,
and then runs program after program on it, each from the same start (the arm at rest at home,
no tool, obstacle, surface, compliance, PRESS, PUSH, and the default gains), exactly as
``cosmos run`` runs it headless. Each run gives a :class:`Report`: the exit status that
``cosmos run`` would give, the failing line and its reason, a :class:`LineMargins` per line
that ran (from :class:`cosmos.observers.margins.Margins`), and the margins over
:class:`Thresholds`.

A program's PRINT output is discarded (the report is what a verification prints).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple, TextIO, cast

import numpy as np

from cosmos.errors import ExecutionError, ProgramErrors, SourceError

#: Exit statuses (the language contract's).
OK, FAILED, BAD_PROGRAM = 0, 1, 2


class Thresholds(NamedTuple):
    """The limits a run's margins are held to; a margin outside its limit fails the check.

    Attributes:
        max_torque: the peak torque share of a joint's limit (``|tau| / limit``, as applied).
        min_clearance: the least clearance between the links and an obstacle [m].
        min_joint_margin: the least distance of a joint to an end of its range [rad].
        max_contact_force: the peak force of the surfaces on the tool [N].
        min_surface_margin: the least distance of the tool point to a surface it does not
            touch [m] (0: not checked).
        min_singular: the least singular value of the scaled Jacobian S J [m]
            (:mod:`cosmos.observers.margins`).
        max_tracking: the peak distance of the tool point from its set-point [m]; None: not
            checked (an obstacle's field or a PUSH while complying takes the tool off its
            set-point on purpose).
    """

    max_torque: float = 0.9
    min_clearance: float = 0.01
    min_joint_margin: float = 0.01
    max_contact_force: float = 50.0
    min_surface_margin: float = 0.0
    min_singular: float = 0.0
    max_tracking: float | None = None


#: The default thresholds.
DEFAULT = Thresholds()


class LineMargins(NamedTuple):
    """The margins of one program line, over every tick it ran (counted once per line).

    Attributes:
        line: the program line (from 1).
        ticks: how many servo ticks it ran.
        duration: how long [s] (ticks times the servo period).
        peak_torque: the peak torque share of a joint's limit (at most 1: saturated).
        peak_torque_joint: that joint (from 1).
        least_joint_margin: the least distance of a joint to an end of its range [rad].
        least_joint_margin_joint: that joint (from 1).
        least_clearance: the least clearance between the links and an obstacle [m]; None
            while there was no obstacle.
        least_surface_margin: the least distance of the tool point to the nearest surface
            while it touched none [m]; None without a surface (or always touching).
        peak_contact_force: the peak force of the surfaces on the tool [N]; None without a
            surface.
        capped_ticks: the ticks whose task inertia was capped (near a singularity).
        least_singular: the least singular value of the scaled Jacobian S J [m], over the
            ticks of an operational-space task; None for a line of joint moves only.
        peak_tracking: the peak distance of the tool point from its set-point [m].
    """

    line: int
    ticks: int
    duration: float
    peak_torque: float
    peak_torque_joint: int
    least_joint_margin: float
    least_joint_margin_joint: int
    least_clearance: float | None
    least_surface_margin: float | None
    peak_contact_force: float | None
    capped_ticks: int
    least_singular: float | None
    peak_tracking: float


class Violation(NamedTuple):
    """A margin of a line outside its threshold.

    Attributes:
        line: the program line.
        margin: the margin's name (a :class:`LineMargins` field, as in :meth:`Report.margins`).
        value: its value there.
        threshold: the :class:`Thresholds` field's name.
        limit: the threshold's value.
    """

    line: int
    margin: str
    value: float
    threshold: str
    limit: float
    joint: int | None = None

    def words(self) -> str:
        """The violation in a sentence: which margin, its value, the threshold (SI units)."""
        unit = _UNITS[self.margin]
        side = "over" if self.threshold.startswith("max") else "under"
        option = "--" + self.threshold.replace("_", "-")
        value = f"{self.value:.4g}{unit}"
        if self.margin == "peak_torque":
            value = f"{self.value:.4g} of joint {self.joint}'s limit"
        elif self.joint is not None:
            value += f" (joint {self.joint})"
        return f"{_LABELS[self.margin]} {value} is {side} {option} {self.limit:g}{unit}"


#: Which margin each threshold holds, and whether the margin is a peak (over is bad).
_CHECKS = (("peak_torque", "max_torque"), ("least_clearance", "min_clearance"),
           ("least_joint_margin", "min_joint_margin"),
           ("peak_contact_force", "max_contact_force"),
           ("least_surface_margin", "min_surface_margin"),
           ("least_singular", "min_singular"), ("peak_tracking", "max_tracking"))
#: Each margin's unit, as its threshold's option takes it.
_UNITS = {"peak_torque": "", "least_clearance": " m", "least_joint_margin": " rad",
          "peak_contact_force": " N", "least_surface_margin": " m", "least_singular": " m",
          "peak_tracking": " m"}
_LABELS = {"peak_torque": "peak torque", "least_clearance": "least clearance",
           "least_joint_margin": "least joint-limit margin",
           "peak_contact_force": "peak contact force",
           "least_surface_margin": "least surface margin",
           "least_singular": "least singular value of S J", "peak_tracking": "peak tracking error"}
#: The margins of :meth:`Report.margins` that are peaks (the others are leasts).
_PEAKS = ("peak_torque", "peak_contact_force", "peak_tracking")


@dataclass(frozen=True)
class Report:
    """What a verification found.

    Attributes:
        file: the program's name.
        status: 0 it ran and every margin is within its threshold; 1 a statement failed at
            run time or a margin is outside its threshold; 2 it has a syntax or compile error
            (it did not run).
        line: the failing line (the statement's, the error's, or the first line whose margin
            is outside its threshold), or None.
        reason: why, in words, or None.
        column: the column of a compile error, or None.
        lines: a :class:`LineMargins` per line that ran, in line order.
        violations: the margins outside their thresholds, in line order.
        thresholds: the thresholds held to.
        servo_rate: the servo rate [Hz].
        time: the simulated time [s] the run took.
    """

    file: str
    status: int
    line: int | None = None
    reason: str | None = None
    column: int | None = None
    lines: list[LineMargins] = field(default_factory=list)
    violations: list[Violation] = field(default_factory=list)
    thresholds: Thresholds = DEFAULT
    servo_rate: float = 1000.0
    time: float = 0.0

    def margins(self) -> dict[str, float | int | None]:
        """The worst of each margin over the run, flat: ``peak_torque``, ``peak_torque_line``...

        For each margin (a :class:`LineMargins` field) its worst value, and the line where it
        was (the first such line; None when no line had it), with the joint for the torque
        and the joint-limit margin; then ``capped_ticks`` and ``ticks`` summed and the
        run's ``duration`` [s]. The names are the sweep's result columns.
        """
        out: dict[str, float | int | None] = {}
        for name in ("peak_torque", "least_joint_margin", "least_clearance",
                     "least_surface_margin", "peak_contact_force", "least_singular",
                     "peak_tracking"):
            worst: LineMargins | None = None
            for row in self.lines:
                value = getattr(row, name)
                if value is None:
                    continue
                best = None if worst is None else getattr(worst, name)
                if best is None or (value > best if name in _PEAKS else value < best):
                    worst = row
            out[name] = None if worst is None else getattr(worst, name)
            out[f"{name}_line"] = None if worst is None else worst.line
            if name in ("peak_torque", "least_joint_margin"):
                out[f"{name}_joint"] = None if worst is None else getattr(worst, f"{name}_joint")
        out["capped_ticks"] = sum(row.capped_ticks for row in self.lines)
        out["ticks"] = sum(row.ticks for row in self.lines)
        out["duration"] = self.time
        return out

    def to_json(self) -> dict[str, Any]:
        """The report as JSON values: the fields, the lines and violations as objects, margins."""
        return {"file": self.file, "status": self.status, "line": self.line,
                "reason": self.reason, "column": self.column,
                "servo_rate": self.servo_rate, "time": self.time,
                "thresholds": self.thresholds._asdict(),
                "lines": [row._asdict() for row in self.lines],
                "violations": [v._asdict() for v in self.violations],
                "margins": self.margins()}


def violations(lines: list[LineMargins], thresholds: Thresholds) -> list[Violation]:
    """The margins of ``lines`` outside ``thresholds``, in line order."""
    found = []
    for row in lines:
        for margin, threshold in _CHECKS:
            value = getattr(row, margin)
            limit = getattr(thresholds, threshold)
            if value is None or limit is None:
                continue
            if value > limit if threshold.startswith("max") else value < limit:
                joint = getattr(row, f"{margin}_joint", None)
                found.append(Violation(row.line, margin, value, threshold, limit, joint))
    return found


class _Discard(io.TextIOBase):
    """Where a verified program's PRINT goes: nowhere."""

    def write(self, text: str) -> int:
        return len(text)


class Verifier:
    """A simulated arm and its servo loop, built once, that runs programs and reports margins.

    Args:
        servo_rate: the servo rate [Hz] (``cosmos run``'s default, 1000).
        robot: the arm: a :class:`cosmos.robot.Robot`, a name or URDF path for
            :func:`cosmos.robot.load` (with ``tool_frame``), or None for the PUMA 560.
        tool_frame: with a URDF path, the frame of its flange.

    The kernels are loaded here (a short motion is run, and the arm put back at its start),
    so that every :meth:`run` costs the program's simulation and nothing more.
    """

    def __init__(self, servo_rate: float = 1000.0, robot: Any = None,
                 tool_frame: str | None = None) -> None:
        from cosmos.observers.margins import Margins
        from cosmos.robot.kinematics import kinematics_of
        from cosmos.session import simulated_loop

        if isinstance(robot, str):
            from cosmos.robot import load

            robot = load(robot, tool_frame) if robot != "puma560" else None
        self.servo_rate = float(servo_rate)
        self.loop = simulated_loop(self.servo_rate, robot)
        self.kinematics = kinematics_of(self.loop.controller.robot)
        self.margins = Margins()
        self._start = _Start(self.loop)
        self.run("MOVE BY (0, 0, 0.001) IN 0.05 S\n", "<warm-up>")

    def run(self, source: str, file: str = "<program>",
            thresholds: Thresholds = DEFAULT) -> Report:
        """Compile and run ``source`` headless from the start; its :class:`Report`.

        A compile error is a report of status 2 (its line, column and message); a statement
        that fails, status 1 (its line and the error's message); nothing is raised for
        either.
        """
        from cosmos.lang.compiler import compile_source

        try:
            plan = compile_source(source, file, self.servo_rate, self.kinematics)
        except ProgramErrors as errors:
            first = errors.errors[0]
            return Report(file, BAD_PROGRAM, first.line, first.message, first.column,
                          thresholds=thresholds, servo_rate=self.servo_rate)
        except SourceError as error:
            return Report(file, BAD_PROGRAM, error.line, error.message, error.column,
                          thresholds=thresholds, servo_rate=self.servo_rate)
        return self.run_plan(plan, file, source.count("\n") + 1, thresholds)

    def run_plan(self, plan: Any, file: str, lines: int,
                 thresholds: Thresholds = DEFAULT) -> Report:
        """Run a compiled ``plan`` (of a program of ``lines`` lines) from the start."""
        from cosmos.interp.interpreter import Interpreter

        loop = self.loop
        self._start.restore()
        self.margins.start(lines)
        loop.observers.append(self.margins)
        status, line, reason = OK, None, None
        try:
            interpreter = Interpreter(loop, stdout=cast(TextIO, _Discard()))
            interpreter.run(plan)
        except ExecutionError as error:
            status, line, reason = FAILED, error.line, error.message
        finally:
            loop.settle_observation()  # the final state, as the trace's last row
            self.margins.on_tick(loop, weight=0.0)
        rows = self._rows()
        found = violations(rows, thresholds)
        if found and status == OK:
            status, line = FAILED, found[0].line
            reason = found[0].words()
        return Report(file, status, line, reason, None, rows, found, thresholds,
                      self.servo_rate, round(loop.t, 9))

    def _rows(self) -> list[LineMargins]:
        """The margins table's rows of the lines that ran."""
        from cosmos.observers import margins as M

        table = self.margins.table
        period = 1.0 / self.servo_rate
        ran = (table[:, M.TICKS] > 0.0) | (table[:, M.TRACKING] >= 0.0)  # (or observed)
        rows = []
        for line in np.flatnonzero(ran[1:]) + 1:
            r = table[line]
            ticks = int(r[M.TICKS])
            rows.append(LineMargins(
                int(line), ticks, ticks * period, float(r[M.TORQUE]), int(r[M.TORQUE_JOINT]),
                float(r[M.JOINT_MARGIN]), int(r[M.JOINT_MARGIN_JOINT]),
                _finite(r[M.CLEARANCE]),
                _finite(r[M.SURFACE]) if r[M.SURFACE_TICKS] > 0 else None,
                float(r[M.CONTACT]) if r[M.CONTACT] >= 0.0 else None,
                int(r[M.CAPPED]), _finite(r[M.SINGULAR]), float(r[M.TRACKING])))
        return rows


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


class _Start:
    """The servo loop as it was built, and how to put it back there before each run.

    What a program changes: the arm's state and time, its tool, PUSH and surfaces (the
    simulator); the controller's tool, obstacles, compliance, PRESS, gains, posture and the
    state its compiled tick keeps (one buffer: the workspace's); the loop's set-point, task,
    counters and observers. The simulator's and the workspace's buffers are copied as built
    and copied back; the rest is set through the objects' methods, or as their constructors
    set it.
    """

    def __init__(self, loop: Any) -> None:
        self.loop = loop
        controller, arm = loop.controller, loop.arm
        self.home = controller.robot.posture("home")
        self.controller = controller.snapshot()
        self.simulator = arm.snapshot()
        self.cartesian = loop.setpoint.cartesian.copy()
        self.speed_limit = loop.speed_limit.copy()
        self.mode = loop.mode

    def restore(self) -> None:
        """Put the loop back as it was built (the arm at rest at home at t = 0)."""
        loop = self.loop
        loop.controller.restore(self.controller)
        loop.arm.restore(self.simulator, self.home)
        loop.setpoint.cartesian[:] = self.cartesian
        loop.setpoint.joints[:] = 0.0
        loop.mode = self.mode
        loop.ticks = 0
        loop.line = 0
        loop.speed_limit[:] = self.speed_limit
        loop.watch = True
        loop.observers.clear()


#: The table's columns: heading, the LineMargins field, the factor from SI, the format, and
#: whether the worst is the largest.
_TABLE = (("line", "line", 1, "d", None), ("time [s]", "duration", 1, ".3f", None),
          ("torque [%]", "peak_torque", 100, ".1f", True),
          ("joint", "peak_torque_joint", 1, "d", None),
          ("limit margin [deg]", "least_joint_margin", math.degrees(1), ".2f", False),
          ("joint", "least_joint_margin_joint", 1, "d", None),
          ("clearance [mm]", "least_clearance", 1e3, ".1f", False),
          ("surface [mm]", "least_surface_margin", 1e3, ".1f", False),
          ("contact [N]", "peak_contact_force", 1, ".1f", True),
          ("capped", "capped_ticks", 1, "d", True),
          ("sigma(SJ) [mm]", "least_singular", 1e3, ".1f", False),
          ("tracking [mm]", "peak_tracking", 1e3, ".2f", True))


def render(report: Report) -> str:
    """The report as text: a row per line that ran, then the verdict.

    The worst value of each column is marked ``*``, a margin outside its threshold ``!``,
    and the line of a failure ``!`` (in the line column).
    """
    if report.status == BAD_PROGRAM:
        return verdict(report) + "\n"
    worst: dict[str, float] = {}
    for _, name, _, _, largest in _TABLE:
        values = [getattr(r, name) for r in report.lines if getattr(r, name) is not None]
        if largest is not None and values:
            worst[name] = max(values) if largest else min(values)
    bad = {(v.line, v.margin) for v in report.violations}
    cells = [[heading for heading, *_ in _TABLE]]
    for row in report.lines:
        line = []
        for _, name, factor, form, largest in _TABLE:
            value = getattr(row, name)
            if value is None:
                line.append("-")
                continue
            text = format(value * factor, form)
            if name == "line" and report.status == FAILED and row.line == report.line:
                text += "!"  # (the line that failed)
            elif (row.line, name) in bad:
                text += "!"
            elif largest is not None and value == worst.get(name) and (
                    name != "capped_ticks" or value > 0):
                text += "*"
            line.append(text)
        cells.append(line)
    widths = [max(len(c[i]) for c in cells) for i in range(len(_TABLE))]
    text = "\n".join("  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)).rstrip()
                     for row in cells)
    return f"{text}\n{verdict(report)}\n"


def verdict(report: Report) -> str:
    """One line: ``FILE: ok ...`` or ``FILE:LINE: failed: REASON``."""
    if report.status == OK:
        ticks = sum(r.ticks for r in report.lines)
        return (f"{report.file}: ok: {len(report.lines)} lines ran, {report.time:.3f} s "
                f"simulated ({ticks:,} ticks), every margin within its threshold")
    where = f"{report.file}:{report.line}" if report.line is not None else report.file
    what = "compile error" if report.status == BAD_PROGRAM else "failed"
    text = f"{where}: {what}: {report.reason}"
    more = [f"line {v.line}: {v.words()}" for v in report.violations]
    if report.violations and report.reason == report.violations[0].words():
        more = more[1:]
    if more:
        text += "; and " + "; ".join(more)
    return text
