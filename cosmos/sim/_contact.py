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
(:func:`cosmos.control._kinematics.point_jacobian`), :math:`v = J_p \dot q`. The regularising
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

#: Where the contact's parameters are in a surface row (after the shape's obstacle row).
STIFFNESS = geometry.ROW  # k [N/m]
DAMPING = geometry.ROW + 1  # c [N s/m]
FRICTION = geometry.ROW + 2  # mu
FORCE = geometry.ROW + 3  # output: the magnitude of the surface's force on the tool [N]
SURFACE_ROW = geometry.ROW + 4

#: What :func:`sense` returns, as bits: the tool point is within the skin of a surface, a
#: link is inside one, the tool point touches one.
NEAR, COLLIDING, TOUCHING = 1, 2, 4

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
SETTINGS = 17


class Buffer:
    """The kernel's arrays as views of one flat buffer: settings, output, links, scratch.

    Args:
        n: the arm's joints.
        frames: how many frames the watched capsules run between.
        capsules: how many capsules are watched.

    Attributes:
        buffer: the whole (the kernel's argument).
        settings: (:data:`SETTINGS`,), the layout above.
        out: (6 + n,): the surfaces' force on the tool (3,) [N], the sensor's reading (3,)
            [N], :math:`J_p^T F` (n,) [N m].
        links: (frames + capsules, 4) (see :func:`sense`).
        scratch: (frames + 6, max(n, 3)).
    """

    def __init__(self, n: int, frames: int, capsules: int) -> None:
        width = max(n, 3)
        sizes = [SETTINGS, 6 + n, 4 * (frames + capsules), (frames + 6) * width]
        self.buffer = np.zeros(sum(sizes))
        ends = np.cumsum([0, *sizes])
        parts = [self.buffer[a:b] for a, b in zip(ends[:-1], ends[1:], strict=True)]
        self.settings, self.out = parts[0], parts[1]
        self.links = parts[2].reshape(frames + capsules, 4)
        self.scratch = parts[3].reshape(frames + 6, width)
        self.settings[LINKS], self.settings[ROWS] = frames + capsules, frames + 6
        self.settings[JOINTS] = n


@numba.njit(cache=True, nogil=True, inline="always")
def _views(buffer):
    """The settings, output, links and scratch of a :class:`Buffer`'s ``buffer``."""
    rows, scratch, n = int(buffer[LINKS]), int(buffer[ROWS]), int(buffer[JOINTS])
    width = max(n, 3)
    a = SETTINGS
    b = a + 6 + n
    c = b + 4 * rows
    return (buffer[0:a], buffer[a:b], buffer[b:c].reshape((rows, 4)),
            buffer[c:c + scratch * width].reshape((scratch, width)))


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
def sense(surfaces, placements, J, state, buffer, exact):
    r"""The watch of the links and the tool point, and the tool's contact force when ``exact``.

    Without ``exact`` the joints' placements are those of the last integration step's
    dynamics (one step old: the skin exceeds how far the tool point moves in a step and a
    servo period), and the tool's force is not evaluated: :data:`NEAR` says that it must be,
    with the kinematics at the state. With ``exact``, the placements and ``J`` are at the
    state, and the force is evaluated (the module's equations).

    Args:
        surfaces: surface rows (k, :data:`SURFACE_ROW`); the kernel writes their
            :data:`FORCE` (when ``exact``).
        placements: the joints' placements (joints, 12) (see :func:`_place`).
        J: Pinocchio's world-frame joint Jacobians, ``data.J`` (6, n) (read when ``exact``).
        state: the simulator's state rows (its second, the joint rates (n,) [rad/s]).
        buffer: a :class:`Buffer`'s: its ``settings``; its ``links``, the watched links:
            first :data:`FRAMES` rows of frames (the joint that carries it, its origin in
            that joint's frame [m]), then :data:`CAPSULES` rows (each capsule's start and
            end frames, as rows of ``links``, and its radius [m]); its ``scratch``: the
            frames' positions,
            the tool point, a normal, the deepest link (its depth [m], capsule and surface,
            when :data:`COLLIDING`), the tool point's Jacobian (3 rows); its ``out``,
            written when ``exact``.
        exact: whether the kinematics are at the state (and the force is wanted).

    Returns:
        :data:`NEAR` | :data:`COLLIDING` | :data:`TOUCHING`, as they hold.
    """
    settings, out, links, scratch = _views(buffer)
    dq = state[1]
    count, f = int(settings[COUNT]), int(settings[FRAMES])
    tool, normal, deepest_row = scratch[f, 0:3], scratch[f + 1, 0:3], scratch[f + 2, 0:3]
    joint = int(settings[TOOL_JOINT])
    _place(placements, joint, settings[TOOL], tool)
    result = 0
    skin = settings[SKIN]
    for i in range(count):
        if geometry.distance(surfaces[i], tool, normal) < skin:
            result = NEAR
            break
    # The links: each watched capsule against each surface.
    for k in range(f):
        _place(placements, int(links[k, 0]), links[k, 1:4], scratch[k, 0:3])
    deepest = 0.0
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
                deepest_row[0], deepest_row[1], deepest_row[2] = deepest, c - f, i
    if deepest > 0.0:
        result |= COLLIDING
    if exact and _tool_contact(surfaces, count, tool, joint - 1, J, dq, settings,
                               scratch[f + 3:f + 6, 0:dq.size], normal, out) > 0:
        result |= TOUCHING
    return result


@numba.njit(cache=True, nogil=True)
def _tool_contact(surfaces, count, p, support, J, dq, settings, Jp, normal, out):
    """The tool point's contact (the module's equations) into ``out``; how many touch it."""
    n = dq.size
    point_jacobian(J, p, support, Jp)  # (support: 0-based, as dq)
    vx = vy = vz = 0.0
    for k in range(n):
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
        out[6 + k] = Jp[0, k] * fx + Jp[1, k] * fy + Jp[2, k] * fz  # Gamma = J_p^T F
    return touching
