"""The trace: one CSV row per servo tick, with the columns of the language contract.

Columns: ``t, line, x, y, z, xd, yd, zd, qw, qx, qy, qz, q1..qn, dq1..dqn, tau1..taun,
fx, fy, fz, clearance``. Each row is the state, set-point and command at the same instant
``t``: the tool point and its set-point [m], the tool orientation (w, x, y, z), the joints
[rad] and rates [rad/s], the commanded torques after saturation [N m], the external force of
a PUSH [N] and the smallest clearance to an obstacle [m], empty when there is none.

Rows are kept in a preallocated block filled by a compiled kernel and written out whenever
the block is full and when the trace is closed, so a run that fails still leaves every row up
to its failure on disk.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numba
import numpy as np

from cosmos.control import _law

if TYPE_CHECKING:
    from cosmos.servo import ServoLoop


def columns(n: int) -> list[str]:
    """The trace's column names for an arm of ``n`` joints."""
    names = ["t", "line", "x", "y", "z", "xd", "yd", "zd", "qw", "qx", "qy", "qz"]
    names += [f"q{i}" for i in range(1, n + 1)]
    names += [f"dq{i}" for i in range(1, n + 1)]
    names += [f"tau{i}" for i in range(1, n + 1)]
    return names + ["fx", "fy", "fz", "clearance"]


@numba.njit(cache=True, nogil=True)
def _record(row, t, line, position, setpoint, rotation, q, dq, tau, limit, force, clearance):
    n = q.size
    row[0] = t
    row[1] = line
    for i in range(3):
        row[2 + i] = position[i]
        row[5 + i] = setpoint[i]
    _law._quat_from_matrix(rotation, row[8:12])
    for i in range(n):
        row[12 + i] = q[i]
        row[12 + n + i] = dq[i]
        row[12 + 2 * n + i] = min(max(tau[i], -limit[i]), limit[i])
    for i in range(3):
        row[12 + 3 * n + i] = force[i]
    row[15 + 3 * n] = clearance


class Trace:
    """Writes a CSV trace of a run, one row per tick; use as a context manager or close() it.

    Args:
        path: the CSV file to write.
        n: number of joints.
        torque_limit: the arm's torque limits (n,) [N m], to report torques as applied.
        block: rows kept in memory between writes.
    """

    def __init__(self, path: str | Path, n: int, torque_limit: np.ndarray,
                 block: int = 4096) -> None:
        self.path = Path(path)
        self.names = columns(n)
        self._limit = np.asarray(torque_limit, dtype=float)
        self._rows = np.zeros((block, len(self.names)))
        self._count = 0
        self.rows_written = 0
        self._file: IO[str] | None = self.path.open("w", encoding="ascii", newline="\n")
        self._file.write(",".join(self.names) + "\n")
        # t, line, 3 + 3 positions, 4 quaternion, q, dq, tau, force: fixed-point formats.
        formats = ["%.6f", "%d"] + ["%.6f"] * 10 + ["%.6f"] * n + ["%.5f"] * n
        formats += ["%.4f"] * n + ["%.3f"] * 3
        self._format = ",".join(formats)

    def on_tick(self, loop: ServoLoop) -> None:
        """Record the tick's state, set-point and command."""
        eedp = loop.controller.eedp
        arm = loop.arm
        _record(self._rows[self._count], arm.t, loop.line, eedp.position,
                loop.setpoint.cartesian, eedp.rotation, arm.q, arm.dq, loop.controller.tau,
                self._limit, arm.force, loop.clearance)
        self._count += 1
        if self._count == len(self._rows):
            self.flush()

    def flush(self) -> None:
        """Write the rows recorded so far to the file."""
        if self._file is None or self._count == 0:
            return
        fmt = self._format
        lines = []
        for values in self._rows[:self._count].tolist():
            clearance = values.pop()
            tail = "" if math.isnan(clearance) else f"{clearance:.6f}"
            lines.append(f"{fmt % tuple(values)},{tail}\n")
        self._file.write("".join(lines))
        self.rows_written += self._count
        self._count = 0

    def close(self) -> None:
        """Write what is left and close the file."""
        if self._file is not None:
            self.flush()
            self._file.close()
            self._file = None

    def __enter__(self) -> Trace:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_trace(path: str | Path) -> dict[str, np.ndarray]:
    """Read a trace CSV back as columns (empty clearance cells become NaN)."""
    with Path(path).open(encoding="ascii") as f:
        names = f.readline().strip().split(",")
        data = np.genfromtxt(f, delimiter=",", ndmin=2, missing_values="", filling_values=np.nan)
    if data.size == 0:
        data = np.zeros((0, len(names)))
    return {name: data[:, i] for i, name in enumerate(names)}
