r"""The margins of a run, per program line: how near each tick came to a limit, in one table.

Every tick one compiled call (:func:`_collect`) folds the tick into the row of its program
line (:attr:`ServoLoop.line`) of a table that lives as long as the run, so nothing is kept per
tick and nothing is reduced afterwards: each column holds a running count, least or peak.
The columns (:data:`COLUMNS`), for the ticks of one line:

- ``ticks``: how many;
- ``torque``, ``torque_joint``: the peak torque share, :math:`\max_i |\Gamma_i| / \Gamma_{max,i}`
  of the torques as applied (saturated, as the trace's ``tau`` columns: at most 1), and its
  joint (from 1);
- ``joint_margin``, ``joint_margin_joint``: the least distance of a joint to either end of its
  range [rad], and that joint;
- ``clearance``: the least clearance between the links and the obstacles [m] (the controller's,
  as the trace's ``clearance`` column; +inf while there is no obstacle);
- ``surface``: the least distance of the tool point to the nearest surface [m], over the ticks
  it is outside every surface (+inf while there is none, or while it touches one);
- ``surface_ticks``: the ticks with a surface about;
- ``contact``: the peak magnitude of the surfaces' force on the tool [N] (the trace's
  ``cfx..cfz``; -1 while there is no surface);
- ``capped``: the ticks of an operational-space task whose task inertia was capped (near a
  singularity: :attr:`ExactEEDP.capped`);
- ``singular``: the least singular value of the scaled Jacobian :math:`S J` [m] (below);
- ``tracking``: the peak distance of the tool point from its position set-point [m], as the
  trace's ``x - xd``.

The singular value: :math:`J` is the tool point's basic Jacobian (6, n) at the tick's state,
made from the joint Jacobians Pinocchio computed for the tick
(:func:`cosmos.control._kinematics.point_jacobian`, the tick's own formula), and
:math:`S = \operatorname{diag}(1, 1, 1, L, L, L)` the scale of the controller's inertia cap
(:attr:`ExactEEDP.scale`, :math:`L` = 0.1 m), so that every singular value is a length per
radian [m]: :math:`\sigma_{min}(S J) = 0` at a singular configuration. It is
:math:`\sqrt{\lambda_{min}(M)}` of :math:`M = (S J)^T S J` (:math:`(S J)(S J)^T` for more
than six joints), found by inverse iteration on the Cholesky factor of :math:`M`, started
from the last tick's eigenvector (nudged, so that it keeps a part along every direction) and
stopped when the Rayleigh quotient changes by less than :data:`SINGULAR_TOLERANCE` of itself
(at most :data:`SINGULAR_ITERATIONS` a tick): one or two solves of a 6x6 system a tick, where
the state moves little from one tick to the next. Where the Cholesky factorisation fails
(:math:`M` singular to rounding) it is 0.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from cosmos._compiled import numba, specialised
from cosmos.control import TaskMode, geometry
from cosmos.control._kinematics import point_jacobian
from cosmos.control._linalg import cholesky, cholesky_solve_vector

if TYPE_CHECKING:
    from cosmos.servo import ServoLoop

#: The table's columns, in order.
COLUMNS = ("ticks", "torque", "torque_joint", "joint_margin", "joint_margin_joint",
           "clearance", "surface", "surface_ticks", "contact", "capped", "singular",
           "tracking")
(TICKS, TORQUE, TORQUE_JOINT, JOINT_MARGIN, JOINT_MARGIN_JOINT, CLEARANCE, SURFACE,
 SURFACE_TICKS, CONTACT, CAPPED, SINGULAR, TRACKING) = range(len(COLUMNS))
#: A row before its line has run: counts 0, least values +inf, peak values -1.
EMPTY = np.array([0.0, -1.0, 0.0, np.inf, 0.0, np.inf, np.inf, 0.0, -1.0, 0.0, np.inf, -1.0])
#: The inverse iteration stops when the Rayleigh quotient changes by less than this share.
SINGULAR_TOLERANCE = 1e-9
#: ... or after this many solves in one tick (the next tick goes on from where it stopped).
SINGULAR_ITERATIONS = 8
#: The nudge added to the last tick's eigenvector before the iteration (relative).
NUDGE = 1e-4

# The sheet's rows: the limits, the scale, the Jacobian, the iteration's matrices and vectors.
_TORQUE_LIMIT, _LOWER, _UPPER, _SCALE, _J = 0, 1, 2, 3, 4  # J: 6 rows
_M = 10  # k rows, then L (k rows), then v, w, the nudge, the normal and the settings


def _sheet_rows(k: int) -> int:
    return _M + 2 * k + 5


@numba.njit(cache=True, nogil=True, inline="always")
def _least_singular(J, scale, n, k, M, L, v, w, nudge):
    """The least singular value of ``diag(scale) J`` ((6, n)) by warm inverse iteration.

    ``M``, ``L`` (k, k) scratch; ``v`` (k,) the last tick's unit eigenvector (updated).
    """
    if n <= 6:  # M = (S J)^T (S J), n x n
        for a in range(k):
            for b in range(a, k):
                s = 0.0
                for r in range(6):
                    s += scale[r] * scale[r] * J[r, a] * J[r, b]
                M[a, b] = s
                M[b, a] = s
    else:  # M = (S J)(S J)^T, 6 x 6
        for a in range(k):
            for b in range(a, k):
                s = 0.0
                for c in range(n):
                    s += J[a, c] * J[b, c]
                s *= scale[a] * scale[b]
                M[a, b] = s
                M[b, a] = s
    if not cholesky(M, k, L):
        return 0.0
    size = 0.0
    for a in range(k):
        v[a] += NUDGE * nudge[a]
        size += v[a] * v[a]
    size = math.sqrt(size)
    for a in range(k):
        v[a] /= size
    value = 0.0  # the Rayleigh quotient v^T M v
    for a in range(k):
        for b in range(k):
            value += v[a] * M[a, b] * v[b]
    for _ in range(SINGULAR_ITERATIONS):
        cholesky_solve_vector(L, k, v, w)
        size = 0.0
        for a in range(k):
            size += w[a] * w[a]
        size = math.sqrt(size)
        for a in range(k):
            v[a] = w[a] / size
        last = value
        value = 0.0
        for a in range(k):
            for b in range(k):
                value += v[a] * M[a, b] * v[b]
        if abs(last - value) <= SINGULAR_TOLERANCE * value:
            break
    return math.sqrt(max(value, 0.0))


@numba.njit(cache=True, nogil=True)
def _collect(table, line, weight, clearance, capped, surfaces, count, support, q, tau, position,
             target, contact, joint_jacobians, sheet):
    """Fold one tick into row ``line`` of ``table`` (:data:`COLUMNS`).

    ``weight`` 1 counts the tick (0: an observation of the state that is not a tick, the
    run's last); ``capped`` 1 if the tick's task inertia was capped; ``surfaces`` the
    simulator's surface rows, the first ``count`` in use; ``support`` the joint (from 0) that
    carries the tool; ``sheet`` the observer's limits, scale and scratch (:class:`Margins`).
    """
    n = q.size
    k = min(n, 6)
    row = table[line]
    row[TICKS] += weight
    limit, lower, upper = sheet[_TORQUE_LIMIT], sheet[_LOWER], sheet[_UPPER]
    for i in range(n):
        applied = min(abs(tau[i]), limit[i])
        share = applied / limit[i] if limit[i] < np.inf else 0.0
        if share > row[TORQUE]:
            row[TORQUE] = share
            row[TORQUE_JOINT] = i + 1
        margin = min(q[i] - lower[i], upper[i] - q[i])
        if margin < row[JOINT_MARGIN]:
            row[JOINT_MARGIN] = margin
            row[JOINT_MARGIN_JOINT] = i + 1
    if clearance < row[CLEARANCE]:  # (NaN without obstacles: never less)
        row[CLEARANCE] = clearance
    if count > 0:
        row[SURFACE_TICKS] += weight
        force = math.sqrt(contact[0] ** 2 + contact[1] ** 2 + contact[2] ** 2)
        if force > row[CONTACT]:
            row[CONTACT] = force
        normal = sheet[_M + 2 * k + 3, 0:3]
        nearest = np.inf
        for s in range(count):
            nearest = min(nearest, geometry.distance(surfaces[s], position, normal))
        if 0.0 < nearest < row[SURFACE]:
            row[SURFACE] = nearest
    row[CAPPED] += capped * weight
    off = math.sqrt((position[0] - target[0]) ** 2 + (position[1] - target[1]) ** 2
                    + (position[2] - target[2]) ** 2)
    if off > row[TRACKING]:
        row[TRACKING] = off
    J = sheet[_J:_J + 6, 0:n]
    point_jacobian(joint_jacobians, position, support, J)
    sigma = _least_singular(J, sheet[_SCALE], n, k, sheet[_M:_M + k, 0:k],
                            sheet[_M + k:_M + 2 * k, 0:k], sheet[_M + 2 * k, 0:k],
                            sheet[_M + 2 * k + 1, 0:k], sheet[_M + 2 * k + 2, 0:k])
    if sigma < row[SINGULAR]:
        row[SINGULAR] = sigma


_JOINT = TaskMode.JOINT


class Margins:
    """An observer that keeps the margins of each program line (the module's table).

    Args:
        lines: the highest line number expected (the table grows if a higher one comes).

    Attributes:
        table: (lines + 1, len(COLUMNS)), row ``l`` for program line ``l`` (0: no line).
    """

    def __init__(self, lines: int = 1) -> None:
        self.table = np.tile(EMPTY, (max(lines, 1) + 1, 1))
        self._sheet: np.ndarray | None = None
        self._arrays: tuple[Any, ...] | None = None  # what on_tick reads, gathered once
        self._kernel: Any = None
        self._surfaces: Any = None  # the simulator's table of surfaces (None: an arm without)
        self._support = 0

    def start(self, lines: int) -> None:
        """Empty the table for a new run of a program of ``lines`` lines."""
        if self.table.shape[0] < lines + 1:
            self.table = np.tile(EMPTY, (lines + 1, 1))
        else:
            self.table[:] = EMPTY
        if self._sheet is not None:
            self._start_vector(self._sheet)

    def _bind(self, loop: ServoLoop) -> None:
        """Gather the arrays a tick reads (they live as long as the loop) and the sheet."""
        controller, arm = loop.controller, loop.arm
        eedp = controller.eedp
        n = arm.q.size
        k = min(n, 6)
        if self._sheet is None or self._sheet.shape != (_sheet_rows(k), max(n, 6)):
            sheet = self._sheet = np.zeros((_sheet_rows(k), max(n, 6)))
            self._start_vector(sheet)
        sheet = self._sheet
        limit = np.asarray(controller.robot.torque_limit, dtype=float)
        sheet[_TORQUE_LIMIT, :n] = np.where(np.isfinite(limit) & (limit > 0.0), limit, np.inf)
        sheet[_LOWER, :n], sheet[_UPPER, :n] = controller.robot.lower, controller.robot.upper
        sheet[_SCALE, :6] = eedp.scale
        nudge = 1.0 / np.arange(1.0, k + 1.0)  # (no direction of M is orthogonal to all ticks')
        sheet[_M + 2 * k + 2, :k] = nudge / np.linalg.norm(nudge)
        # The simulator's surfaces (a real arm has none): their rows and names are public
        # attributes of its table, which is made once with the simulator.
        self._surfaces = getattr(arm, "_surfaces", None)
        self._support = int(eedp.support)
        self._arrays = (arm.q, controller.tau, eedp.position, controller.target,
                        arm.contact_force, eedp.data.J, sheet)
        rows = self._surfaces.rows if self._surfaces is not None else np.zeros((1, 1))
        self._kernel = specialised(_collect, self.table, 0, 1.0, 0.0, 0.0, rows, 0, 0,
                                   *self._arrays)

    def _start_vector(self, sheet: np.ndarray) -> None:
        """The inverse iteration's first vector: every direction alike."""
        k = (sheet.shape[0] - _M - 5) // 2
        sheet[_M + 2 * k, :k] = 1.0 / math.sqrt(k)

    def on_tick(self, loop: ServoLoop, weight: float = 1.0) -> None:
        """Fold the tick into its line's row (``weight`` 0: the state observed, not counted)."""
        arrays = self._arrays
        if arrays is None or arrays[0] is not loop.arm.q or arrays[1] is not loop.controller.tau:
            self._bind(loop)
            arrays = self._arrays
        line = loop.line
        if line >= self.table.shape[0]:
            grown = np.tile(EMPTY, (2 * line + 1, 1))
            grown[:self.table.shape[0]] = self.table
            self.table = grown
        controller = loop.controller
        surfaces = self._surfaces
        if surfaces is None:
            rows, count = self._no_rows, 0
        else:
            rows, count = surfaces.rows, len(surfaces.names)
        capped = 1.0 if controller.eedp.capped and loop.mode is not _JOINT else 0.0
        self._kernel(self.table, line, weight, controller.clearance, capped, rows, count,
                     self._support, *arrays)  # type: ignore[misc]

    _no_rows = np.zeros((1, 1))
