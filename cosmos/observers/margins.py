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
- ``singular``: the least singular value of the scaled Jacobian :math:`S J` [m] over the
  ticks of an operational-space task (below; +inf for a line of joint moves only, which
  servo the joints and do not go through :math:`J`);
- ``tracking``: the peak distance of the tool point from its position set-point [m], as the
  trace's ``x - xd``.

What a tick reads is in three arrays the servo loop keeps: the controller's workspace (the
torques as commanded, the limits, the set-point, the tool's Jacobian), the simulator's kernel
buffer (the angles, the contact force) and the tool point; one call a tick takes them, with
the line and the clearance, and its own sheet (the table and the iteration's scratch), since
a compiled call costs about 0.1 us an array argument.

The singular value: :math:`J` is the tool point's basic Jacobian (6, n) that the tick's
operational-space law used, and :math:`S = \operatorname{diag}(1, 1, 1, L, L, L)` the scale
of the controller's inertia cap (:attr:`ExactEEDP.scale`, :math:`L` = 0.1 m), so that every
singular value is a length per radian [m]: :math:`\sigma_{min}(S J) = 0` at a singular
configuration. It is :math:`\sqrt{\lambda_{min}(M)}` of :math:`M = (S J)^T S J`
(:math:`(S J)(S J)^T` for more than six joints), found by inverse iteration on the Cholesky
factor of :math:`M`, started from the last tick's eigenvector (nudged by :data:`NUDGE`
along a fixed direction, so that it keeps a part along every eigenvector) and stopped when
the Rayleigh quotient changes by less than :data:`SINGULAR_TOLERANCE` of itself (at most
:data:`SINGULAR_ITERATIONS` solves a tick): one or two solves of a 6x6 system a tick, the
state moving little from one tick to the next. Where the Cholesky factorisation fails
(:math:`M` singular to rounding) it is 0.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from cosmos._compiled import numba, specialised
from cosmos.control import TaskMode, geometry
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

# The sheet's rows: the iteration's vector v, its w and its nudge, where the arrays a tick
# reads are in the buffers (the settings), then M (k rows) and its Cholesky factor (k rows),
# a normal's scratch, and the table.
_V, _W, _NUDGE, _SETTINGS, _M = 0, 1, 2, 3, 4
# The settings: the joints; where the torques, the position set-point, the lower and upper
# joint limits, the torque limits, J (and its rows' stride) and the scale are in the flat
# workspace; where the angles and the contact force are in the simulator's buffer.
(_N, _TAU, _TARGET, _LOWER, _UPPER, _LIMIT, _J, _J_STRIDE, _SCALE, _Q, _CONTACT,
 _SETTINGS_SIZE) = range(12)


@numba.njit(cache=True, nogil=True, inline="always")
def _least_singular(J, scale, n, k, M, L, v, w, nudge):
    r"""The least singular value of ``diag(scale) J`` ((6, n)) by warm inverse iteration.

    .. math::
        \sigma_{min}(S J) = \sqrt{\lambda_{min}(M)}, \quad M = (S J)^T (S J) \\
        w = M^{-1} v, \quad v \leftarrow w / \|w\|, \quad \lambda \leftarrow v^T M v

    (:math:`M = (S J)(S J)^T` for more than six joints), from the last tick's unit vector
    ``v`` nudged along ``nudge``, until :math:`\lambda` changes by less than
    :data:`SINGULAR_TOLERANCE` of itself. ``M``, ``L`` (k, k) scratch (M and its Cholesky
    factor); ``v`` (k,) is left holding the eigenvector, for the next tick; ``w`` scratch.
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
def _collect(sheet, workspace, simulator, position, surfaces, line, weight, clearance, task,
             count):
    """Fold one tick into the row of program ``line`` in ``sheet``'s table (:data:`COLUMNS`).

    Args:
        sheet: the observer's (:class:`Margins`): the inverse iteration's scratch, where the
            arrays read lie in the two buffers, then the table, a row per line from 0.
        workspace: the controller's workspace buffer (:class:`cosmos.control._law.Workspace`),
            flat: the torques (as commanded), the torque and joint limits, the position
            set-point, the scale and the tool's Jacobian (the tick's, for an
            operational-space task).
        simulator: the simulator's kernel buffer (:class:`cosmos.sim._contact.Buffer`): the
            angles, the surfaces' force on the tool.
        position: the tool point (3,) [m] at the tick's state.
        surfaces: the simulator's surface rows.
        line: the program line (row ``line`` of the table).
        weight: 1 to count the tick; 0 for an observation of the state that is not a tick
            (the run's last).
        clearance: the controller's least clearance to the obstacles [m] (NaN: none).
        task: 0 a joint-space tick, 1 an operational-space one, 2 one whose inertia was capped.
        count: how many of the surface rows are in use (the first).

    Returns:
        0, or -1 if the table has no row ``line`` (nothing was folded).
    """
    where = sheet[_SETTINGS]
    n = int(where[_N])
    k = min(n, 6)
    at = _M + 2 * k + 1  # the table's first row
    if at + line >= sheet.shape[0]:
        return -1
    tau, target = int(where[_TAU]), int(where[_TARGET])
    lower, upper, limit = int(where[_LOWER]), int(where[_UPPER]), int(where[_LIMIT])
    q, contact = int(where[_Q]), int(where[_CONTACT])
    row = sheet[at + line]
    row[TICKS] += weight
    for i in range(n):
        most = workspace[limit + i]
        share = min(abs(workspace[tau + i]), most) / most if most < np.inf else 0.0
        if share > row[TORQUE]:
            row[TORQUE] = share
            row[TORQUE_JOINT] = i + 1
        angle = simulator[q + i]
        margin = min(angle - workspace[lower + i], workspace[upper + i] - angle)
        if margin < row[JOINT_MARGIN]:
            row[JOINT_MARGIN] = margin
            row[JOINT_MARGIN_JOINT] = i + 1
    if clearance < row[CLEARANCE]:  # (NaN without obstacles: never less)
        row[CLEARANCE] = clearance
    if count > 0:
        row[SURFACE_TICKS] += weight
        force = math.sqrt(simulator[contact] ** 2 + simulator[contact + 1] ** 2
                          + simulator[contact + 2] ** 2)
        if force > row[CONTACT]:
            row[CONTACT] = force
        normal = sheet[_M + 2 * k, 0:3]
        nearest = np.inf
        for s in range(count):
            nearest = min(nearest, geometry.distance(surfaces[s], position, normal))
        if 0.0 < nearest < row[SURFACE]:
            row[SURFACE] = nearest
    off = math.sqrt((position[0] - workspace[target]) ** 2
                    + (position[1] - workspace[target + 1]) ** 2
                    + (position[2] - workspace[target + 2]) ** 2)
    if off > row[TRACKING]:
        row[TRACKING] = off
    if task == 0:
        return 0  # (a joint-space tick: neither J nor the task inertia was used)
    if task == 2:
        row[CAPPED] += weight
    j, stride, scale = int(where[_J]), int(where[_J_STRIDE]), int(where[_SCALE])
    J = workspace[j:j + 6 * stride].reshape((6, stride))
    sigma = _least_singular(J, workspace[scale:scale + 6], n, k, sheet[_M:_M + k, 0:k],
                            sheet[_M + k:_M + 2 * k, 0:k], sheet[_V, 0:k], sheet[_W, 0:k],
                            sheet[_NUDGE, 0:k])
    if sigma < row[SINGULAR]:
        row[SINGULAR] = sigma
    return 0


_JOINT = TaskMode.JOINT


def _offset(array: np.ndarray, buffer: np.ndarray) -> int:
    """Where ``array``'s first element is in ``buffer`` (flat, C order), in elements.

    Raises:
        ValueError: ``array`` is not a view of ``buffer`` with rows of its own width.
    """
    start = (array.__array_interface__["data"][0]
             - buffer.__array_interface__["data"][0]) // buffer.itemsize
    if not (np.shares_memory(array, buffer) and 0 <= start < buffer.size
            and array.dtype == buffer.dtype and array.strides[-1] == buffer.itemsize):
        raise ValueError("not a view of the buffer")
    return int(start)


class Margins:
    """An observer that keeps the margins of each program line (the module's table).

    It watches a simulated arm (:class:`cosmos.sim.Simulator`) and an
    :class:`cosmos.control.OperationalSpaceController`: it reads their buffers.

    Args:
        lines: the highest line number expected (the table grows if a higher one comes).

    Attributes:
        table: (lines + 1, len(COLUMNS)), row ``l`` for program line ``l`` (0: no line); a
            view of the observer's sheet.
    """

    def __init__(self, lines: int = 1) -> None:
        self._sheet = np.zeros((0, len(COLUMNS)))
        self.table = self._sheet
        self._n = 0
        self._lines = max(lines, 1)
        self._controller: Any = None  # the controller whose buffers are bound
        self._arrays: tuple[Any, ...] = ()  # the workspace and simulator buffers (flat), x
        self._eedp: Any = None
        self._kernel: Any = None
        self._surfaces: Any = _NO_SURFACES  # the simulator's table of surfaces

    def start(self, lines: int) -> None:
        """Empty the table for a new run of a program of ``lines`` lines."""
        self._lines = max(lines, 1)
        if self._n:
            self._allocate(self._n)
            self._controller = None  # (bound again at the first tick: the sheet is new)

    def _allocate(self, n: int) -> None:
        """A sheet for ``n`` joints and the table's lines; the iteration started afresh."""
        k = min(n, 6)
        at = _M + 2 * k + 1
        shape = (at + self._lines + 1, max(len(COLUMNS), n, 6, _SETTINGS_SIZE))
        if self._sheet.shape != shape:
            self._sheet = np.zeros(shape)
        sheet = self._sheet
        sheet[:at] = 0.0
        nudge = 1.0 / np.arange(1.0, k + 1.0)  # (no direction of M is orthogonal to all ticks')
        sheet[_NUDGE, :k] = nudge / np.linalg.norm(nudge)
        sheet[_V, :k] = 1.0 / math.sqrt(k)  # the first vector: every direction alike
        sheet[at:, :len(COLUMNS)] = EMPTY
        self.table = sheet[at:, :len(COLUMNS)]
        self._n = n

    def _bind(self, loop: ServoLoop) -> None:
        """Find where the arrays a tick reads lie in the two buffers; take the kernel."""
        controller, arm = loop.controller, loop.arm
        if arm.q.size != self._n or self._sheet.shape[0] == 0:
            self._allocate(arm.q.size)
        # What a tick reads, but the tool point, is in the controller's workspace and the
        # simulator's kernel buffer, which live as long as they do (found once, here); the
        # simulator's table of surfaces (rows and names: public attributes of it) is made
        # once with it.
        workspace = controller._ws.buffer.reshape(-1)
        simulator = arm._buffer.buffer  # type: ignore[attr-defined]
        where = self._sheet[_SETTINGS]
        where[_N] = arm.q.size
        where[_TAU] = _offset(controller.tau, workspace)
        where[_TARGET] = _offset(controller.target, workspace)
        where[_LOWER] = _offset(controller._ws.limits[0], workspace)
        where[_UPPER] = _offset(controller._ws.limits[1], workspace)
        where[_LIMIT] = _offset(controller.torque_limit, workspace)
        J = controller._ws.J
        where[_J] = _offset(J, workspace)
        where[_J_STRIDE] = J.strides[0] // J.itemsize
        where[_SCALE] = _offset(controller.eedp.scale, workspace)
        where[_Q] = _offset(arm.q, simulator)
        where[_CONTACT] = _offset(arm.contact_force, simulator)
        self._arrays = (workspace, simulator, controller.eedp.position)
        self._eedp = controller.eedp
        self._surfaces = getattr(arm, "_surfaces", _NO_SURFACES)
        self._kernel = specialised(_collect, self._sheet, *self._arrays, _NO_SURFACES.rows, 0,
                                   1.0, 0.0, 0, 0)
        self._controller = controller

    def on_tick(self, loop: ServoLoop, weight: float = 1.0) -> None:
        """Fold the tick into its line's row (``weight`` 0: the state observed, not counted)."""
        controller = loop.controller
        if controller is not self._controller:
            self._bind(loop)
        workspace, simulator, position = self._arrays
        surfaces = self._surfaces
        task = 0 if loop.mode is _JOINT else 2 if self._eedp.capped else 1
        if self._kernel(self._sheet, workspace, simulator, position, surfaces.rows, loop.line,
                        weight, controller.clearance, task, len(surfaces.names)) < 0:
            self._lines = 2 * loop.line  # (a line past the table: it grows, and goes on)
            table = self.table.copy()
            self._allocate(self._n)
            self.table[:table.shape[0]] = table
            self._bind(loop)
            self.on_tick(loop, weight)


class _NoSurfaces:
    """The surfaces of an arm without any (as the simulator's table of none)."""

    rows = np.zeros((1, 1))
    names: list[str] = []


_NO_SURFACES = _NoSurfaces()
