r"""Compiled contact of the simulator: the tool point against surfaces, the links' watch.

A surface is a row of :data:`SURFACE_ROW` floats: an obstacle row of
:mod:`cosmos.control.geometry` (its shape, whose signed distance :math:`\rho` and outward
normal :math:`n` the kernels reuse), then the contact's parameters at :data:`STIFFNESS`,
:data:`DAMPING` and :data:`FRICTION`. The tool point at depth :math:`\delta = -\rho > 0`
inside a surface meets

.. math::
    N = \max(0,\ k\,\delta + c\,\dot\delta), \qquad \dot\delta = -n \cdot v \\
    F_t = -\mu N \tanh(|v_t| / v_s)\, v_t / |v_t|, \qquad v_t = v - (n \cdot v)\, n \\
    F = N n + F_t, \qquad \Gamma_{contact} = J_p^T F

(a spring and a damper that only push, and regularised Coulomb friction against the sliding
velocity), summed over the surfaces the point is in. :math:`J_p` is the tool point's Jacobian
(:func:`cosmos.control._kinematics.point_jacobian`), :math:`v = J_p \dot q`.

The kinematics are those the articulated-body algorithm computed in the step's last
integration step (its placements and world-frame Jacobians, at the angles :math:`q^-` that
step started from), carried to the state by one first-order step,
:math:`p = p(q^-) + J_p(q^-)(q - q^-)`: the point's error is
:math:`O(|q - q^-|^2\, r)`, under 0.1 um while the tool moves slower than 0.5 m/s
(docs/controller.md, "Contact (simulator)"), and no kinematics are computed again. The regularising
velocity is :math:`v_s = \max(v_{s0},\ \mu N T / m_{ref})`: the friction's slope at zero slip,
:math:`\mu N / v_s`, is a viscous damper, and this bound keeps it within what an explicit step
of the period :math:`T` damps without reversing the slip of a point of mass :math:`m_{ref}`
(docs/controller.md, "Contact (simulator)").
"""

from __future__ import annotations

import math

import numpy as np

from cosmos._compiled import numba
from cosmos.control import _avoid, geometry
from cosmos.control._kinematics import point_jacobian
from cosmos.sim._integrate import integrate

#: Where the contact's parameters are in a surface row (after the shape's obstacle row).
STIFFNESS = geometry.ROW  # k [N/m]
DAMPING = geometry.ROW + 1  # c [N s/m]
FRICTION = geometry.ROW + 2  # mu
FORCE = geometry.ROW + 3  # output: the magnitude of the surface's force on the tool [N]
SURFACE_ROW = geometry.ROW + 4

#: What :func:`sense` returns, as bits: the tool point is within the skin of a surface, a
#: link is inside one, the tool point touches one; :func:`advance` returns :data:`BLOWN_UP`
#: for a step it did not take.
NEAR, COLLIDING, TOUCHING = 1, 2, 4
BLOWN_UP = -1

#: The rows of :attr:`Buffer.torques`: the actuators' limits, the contact torque held over the
#: period, and the step's outputs: the command saturated, and that plus the contact torque
#: (:func:`cosmos.sim._integrate.saturate`).
LIMIT, CONTACT, APPLIED, TOTAL = 0, 1, 2, 3

# The kernel's own arrays are views of one buffer (:class:`Buffer`), one argument: a compiled
# call costs 0.1-0.5 us an argument, more than the kernel's work when the tool is far from
# every surface. The buffer starts with the settings:
PUSH = slice(0, 3)  # the PUSH force on the tool (3,) [N], base frame
TOOL = slice(3, 6)  # the tool point in the frame of the joint that carries it (3,) [m]
PERIOD = 6  # T [s], the time the contact force is held
MASS = 7  # m_ref [kg]
SLIP = 8  # v_s0 [m/s]
SKIN = 9  # [m]
TOOL_JOINT = 10  # the joint (Pinocchio's index) that carries the tool point
COUNT = 11  # how many surfaces are active (the first rows)
FRAMES = 12  # how many of the rows of ``links`` are frames
CAPSULES = 13  # how many capsules follow them
LINKS = 14  # the rows of ``links`` (its layout, fixed)
ROWS = 15  # the rows of ``scratch`` (likewise)
JOINTS = 16  # n
#: How far [m] the links may move in a servo period (the fastest speed times the period).
REACH = 17
#: Servo periods left before the links are watched again (written by :func:`sense`).
WATCH = 18
#: The most servo periods the watch waits (no capsule, no surface: it need not watch at all).
WATCH_MOST = 1000.0
DT = 19  # the integration step [s]
MAX_RATE = 20  # the joint rate [rad/s] above which the state has blown up
SETTINGS = 21


class Buffer:
    """The kernel's arrays as views of one flat buffer: settings, output, torques, links, scratch.

    Args:
        n: the arm's joints.
        frames: how many frames the watched capsules run between.
        capsules: how many capsules are watched.

    Attributes:
        buffer: the whole (the kernel's argument).
        settings: (:data:`SETTINGS`,), the layout above.
        out: (6,): the surfaces' force on the tool (3,) [N], the sensor's reading (3,) [N].
        state: (5, n): the simulator's state (:func:`cosmos.sim._integrate.integrate`): the
            angles, the rates, the limits, the angles before the last integration step.
        torques: (4, n), the rows :data:`LIMIT`, :data:`CONTACT` (:math:`J_p^T F` [N m],
            written by :func:`sense`), :data:`APPLIED` and :data:`TOTAL`.
        links: (frames + capsules, 4) (see :func:`sense`).
        scratch: (frames + 6, max(n, 3)).
    """

    def __init__(self, n: int, frames: int, capsules: int) -> None:
        width = max(n, 3)
        sizes = [SETTINGS, 6, 4 * n, 5 * n, 4 * (frames + capsules), (frames + 6) * width]
        self.buffer = np.zeros(sum(sizes))
        ends = np.cumsum([0, *sizes])
        parts = [self.buffer[a:b] for a, b in zip(ends[:-1], ends[1:], strict=True)]
        self.settings, self.out = parts[0], parts[1]
        self.torques = parts[2].reshape(4, n)
        self.state = parts[3].reshape(5, n)
        self.links = parts[4].reshape(frames + capsules, 4)
        self.scratch = parts[5].reshape(frames + 6, width)
        self.settings[LINKS], self.settings[ROWS] = frames + capsules, frames + 6
        self.settings[JOINTS] = n


@numba.njit(cache=True, nogil=True, inline="always")
def _views(buffer):
    """The settings, output, contact torque, state, links and scratch of a :class:`Buffer`'s."""
    rows, scratch, n = int(buffer[LINKS]), int(buffer[ROWS]), int(buffer[JOINTS])
    width = max(n, 3)
    a = SETTINGS
    b = a + 6
    contact = b + CONTACT * n
    c = b + 4 * n
    d = c + 5 * n
    e = d + 4 * rows
    return (buffer[0:a], buffer[a:b], buffer[contact:contact + n], buffer[c:d].reshape((5, n)),
            buffer[d:e].reshape((rows, 4)), buffer[e:e + scratch * width].reshape((scratch, width)))


@numba.njit(cache=True, nogil=True, inline="always")
def _place(placements, joint, local, out):
    """``out = R local + t``: a point of a joint's frame in the base frame.

    ``placements[joint]`` holds the joint's placement as Pinocchio keeps an SE3: its rotation
    column-major (9), then its translation (3).
    """
    P = placements[joint]
    for i in range(3):
        out[i] = P[i] * local[0] + P[3 + i] * local[1] + P[6 + i] * local[2] + P[9 + i]


@numba.njit(cache=True, nogil=True)
def advance(ddq, surfaces, placements, J, buffer):
    """A servo period's last integration step, then :func:`sense`: one compiled call, not two.

    ``ddq`` is the articulated-body algorithm's, whose kinematics (``placements``, ``J``) the
    watch reads. The step is :func:`cosmos.sim._integrate.integrate` of the buffer's state
    with its :data:`DT` and :data:`MAX_RATE`.

    Returns:
        :data:`BLOWN_UP` (the state untouched) if the step would blow it up, else what
        :func:`sense` returns.
    """
    settings, out, contact, state, links, scratch = _views(buffer)
    if not integrate(state, ddq, settings[DT], settings[MAX_RATE]):
        return BLOWN_UP
    return _sense(surfaces, placements, J, settings, out, contact, state, links, scratch)


@numba.njit(cache=True, nogil=True)
def sense(surfaces, placements, J, buffer):
    r"""The watch of the links, and the tool point's contact force when it is near a surface.

    The joints' placements and ``J`` are those of the step's last integration step, at the
    angles it started from (the state's fifth row): the links are watched there (the skin
    exceeds how far the tool point moves in a step and a servo period); the tool point, once
    within the skin of a surface, is carried to the state (the module's first-order step) and
    its force evaluated (the module's equations).

    The links are watched again only when they may have come into a surface: after the
    least clearance ``c`` of a watched link, not before ``floor(c / REACH) - 1`` more servo
    periods (:data:`WATCH`), the time they take to cross it at the fastest speed.

    Args:
        surfaces: surface rows (k, :data:`SURFACE_ROW`); the kernel writes their
            :data:`FORCE`.
        placements: the joints' placements (joints, 12) (see :func:`_place`).
        J: Pinocchio's world-frame joint Jacobians, ``data.J`` (6, n), at the same angles.
        buffer: a :class:`Buffer`'s: its ``settings``; its ``state`` (the angles the
            placements are at, its fifth row); its ``links``, the watched links:
            first :data:`FRAMES` rows of frames (the joint that carries it, its origin in
            that joint's frame [m]), then :data:`CAPSULES` rows (each capsule's start and
            end frames, as rows of ``links``, and its radius [m]); its ``scratch``: the
            frames' positions, the tool point, a normal, the deepest link (its depth [m],
            capsule and surface, when :data:`COLLIDING`), the tool point's Jacobian (3
            rows); its ``out`` and contact torque (written).

    Returns:
        :data:`NEAR` | :data:`COLLIDING` | :data:`TOUCHING`, as they hold.
    """
    settings, out, contact, state, links, scratch = _views(buffer)
    return _sense(surfaces, placements, J, settings, out, contact, state, links, scratch)


@numba.njit(cache=True, nogil=True, inline="always")
def _sense(surfaces, placements, J, settings, out, contact, state, links, scratch):
    """:func:`sense` on the buffer's parts (:func:`_views`)."""
    count, f = int(settings[COUNT]), int(settings[FRAMES])
    tool, normal = scratch[f, 0:3], scratch[f + 1, 0:3]
    joint = int(settings[TOOL_JOINT])
    _place(placements, joint, settings[TOOL], tool)
    result = 0
    skin = settings[SKIN]
    for i in range(count):
        if geometry.distance(surfaces[i], tool, normal) < skin:
            result = NEAR
            break
    if settings[WATCH] >= 1.0:
        settings[WATCH] -= 1.0
    elif _watch(surfaces, count, placements, links, settings, scratch, normal) > 0.0:
        result |= COLLIDING
    if result & NEAR:
        if _tool_contact(surfaces, count, tool, joint - 1, J, state, settings,
                         scratch[f + 3:f + 6, 0:state.shape[1]], normal, out, contact) > 0:
            result |= TOUCHING
    else:  # (nothing near: no contact force)
        for i in range(count):
            surfaces[i, FORCE] = 0.0
        out[0] = out[1] = out[2] = 0.0
        out[3], out[4], out[5] = settings[0], settings[1], settings[2]
        contact[:] = 0.0
    return result


@numba.njit(cache=True, nogil=True)
def _watch(surfaces, count, placements, links, settings, scratch, normal):
    """Each watched capsule against each surface (:func:`sense`): the deepest link's depth.

    Writes the deepest link's row of ``scratch`` when a link is inside, and :data:`WATCH`.
    """
    f = int(settings[FRAMES])
    for k in range(f):
        _place(placements, int(links[k, 0]), links[k, 1:4], scratch[k, 0:3])
    deepest = -np.inf
    deepest_row = scratch[f + 2, 0:3]
    for i in range(count):
        row = surfaces[i]
        for c in range(f, f + int(settings[CAPSULES])):
            a, b = scratch[int(links[c, 0]), 0:3], scratch[int(links[c, 1]), 0:3]
            radius = links[c, 2]
            d, s = _avoid.closed_form(row, a, b, scratch[f + 3, 0:3], normal)
            if s < 0.0 and d - radius < 0.0:  # a lower bound that may be inside: search
                d, s = _avoid.search_segment(row, a, b, scratch[f + 3, 0:3], normal)
            if radius - d > deepest:
                deepest = radius - d
                if deepest > 0.0:
                    deepest_row[0], deepest_row[1], deepest_row[2] = deepest, c - f, i
    if deepest < 0.0 and settings[REACH] > 0.0:  # (all clear: not before they could be in)
        periods = min(-deepest / settings[REACH], WATCH_MOST)  # (-deepest may be inf)
        settings[WATCH] = max(math.floor(periods) - 1.0, 0.0)
    return deepest


@numba.njit(cache=True, nogil=True)
def _tool_contact(surfaces, count, p, support, J, state, settings, Jp, normal, out, contact):
    """The tool point's contact (the module's equations) into ``out``; how many touch it.

    ``p`` is the point at the angles ``J`` is at (``state``'s fifth row), carried here to
    the state's angles.
    """
    dq = state[1]
    n = dq.size
    point_jacobian(J, p, support, Jp)  # (support: 0-based, as dq)
    vx = vy = vz = 0.0
    for k in range(n):
        step = state[0, k] - state[4, k]
        p[0] += Jp[0, k] * step
        p[1] += Jp[1, k] * step
        p[2] += Jp[2, k] * step
        vx += Jp[0, k] * dq[k]
        vy += Jp[1, k] * dq[k]
        vz += Jp[2, k] * dq[k]
    period, mass, slip = settings[PERIOD], settings[MASS], settings[SLIP]
    fx = fy = fz = 0.0
    touching = 0
    for i in range(count):
        row = surfaces[i]
        rho = geometry.distance(row, p, normal)
        if rho >= 0.0:
            row[FORCE] = 0.0
            continue
        nx, ny, nz = normal[0], normal[1], normal[2]
        along = vx * nx + vy * ny + vz * nz  # n . v = -(penetration rate)
        N = max(row[STIFFNESS] * -rho - row[DAMPING] * along, 0.0)
        tx, ty, tz = vx - along * nx, vy - along * ny, vz - along * nz
        speed = math.sqrt(tx * tx + ty * ty + tz * tz)
        mu = row[FRICTION]
        gx = gy = gz = 0.0
        if speed > 1e-12 and mu > 0.0 and N > 0.0:
            scale = max(slip, mu * N * period / mass)
            g = -mu * N * math.tanh(speed / scale) / speed
            gx, gy, gz = g * tx, g * ty, g * tz
        sx, sy, sz = N * nx + gx, N * ny + gy, N * nz + gz
        fx += sx
        fy += sy
        fz += sz
        row[FORCE] = math.sqrt(sx * sx + sy * sy + sz * sz)
        if N > 0.0:
            touching += 1
    out[0], out[1], out[2] = fx, fy, fz
    out[3], out[4], out[5] = fx + settings[0], fy + settings[1], fz + settings[2]
    for k in range(n):
        contact[k] = Jp[0, k] * fx + Jp[1, k] * fy + Jp[2, k] * fz  # Gamma = J_p^T F
    return touching
