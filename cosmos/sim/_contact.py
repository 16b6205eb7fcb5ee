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

from cosmos._compiled import numba
from cosmos.control import _avoid, geometry
from cosmos.control._kinematics import point_jacobian

#: Where the contact's parameters are in a surface row (after the shape's obstacle row).
STIFFNESS = geometry.ROW  # k [N/m]
DAMPING = geometry.ROW + 1  # c [N s/m]
FRICTION = geometry.ROW + 2  # mu
SURFACE_ROW = geometry.ROW + 3

#: What :func:`watch` returns, as bits: the tool point is near a surface (within the skin),
#: and a link is inside one.
NEAR, COLLIDING = 1, 2


@numba.njit(cache=True, nogil=True, inline="always")
def _transform(R, t, local, out):
    """``out = R local + t``: a point of a joint's frame in the base frame."""
    for i in range(3):
        out[i] = R[i, 0] * local[0] + R[i, 1] * local[1] + R[i, 2] * local[2] + t[i]


@numba.njit(cache=True, nogil=True)
def watch(surfaces, count, rotations, translations, tool_joint, tool_local, skin,
          frame_joints, frame_local, capsules, radii, points, normal, collision):
    r"""Whether the tool point is within ``skin`` of a surface, and whether a link is inside one.

    The joints' placements are Pinocchio's ``data.oMi`` (as views) from the last integration
    step's dynamics: one step old, so ``skin`` must exceed how far the tool point can move in
    a step and a servo period.

    Args:
        surfaces: surface rows (k, :data:`SURFACE_ROW`).
        count: how many of them are active (the first).
        rotations: each joint's rotation (3, 3) in the base frame, a tuple indexed by
            Pinocchio's joint index.
        translations: each joint's position (3,) [m], likewise.
        tool_joint: the joint that carries the tool point.
        tool_local: the tool point in that joint's frame (3,) [m].
        skin: [m].
        frame_joints: the joint carrying each frame that a capsule runs between (f,).
        frame_local: those frames' origins in their joints' frames (f, 3) [m].
        capsules: (c, 2) integers, the start and end frames of each capsule watched.
        radii: the capsules' radii (c,) [m].
        points: scratch (f + 1, 3): the frames' positions, then the tool point.
        normal: scratch (3,).
        collision: output (3,): the deepest link's depth [m], capsule, surface (when
            :data:`COLLIDING`).

    Returns:
        :data:`NEAR` | :data:`COLLIDING`, as they hold.
    """
    result = 0
    tool = points[points.shape[0] - 1]
    _transform(rotations[tool_joint], translations[tool_joint], tool_local, tool)
    for i in range(count):
        if geometry.distance(surfaces[i], tool, normal) < skin:
            result = NEAR
            break
    if capsules.shape[0] == 0:
        return result
    for f in range(frame_joints.shape[0]):
        j = frame_joints[f]
        _transform(rotations[j], translations[j], frame_local[f], points[f])
    deepest = 0.0
    for i in range(count):
        row = surfaces[i]
        for c in range(capsules.shape[0]):
            a, b = points[capsules[c, 0]], points[capsules[c, 1]]
            d, s = _avoid.closed_form(row, a, b, tool, normal)  # (tool: scratch from here on)
            if s < 0.0 and d - radii[c] < 0.0:  # a lower bound that may be inside: search
                d, s = _avoid.search_segment(row, a, b, tool, normal)
            depth = radii[c] - d
            if depth > deepest:
                deepest = depth
                collision[0], collision[1], collision[2] = depth, c, i
    if deepest > 0.0:
        result |= COLLIDING
    return result


@numba.njit(cache=True, nogil=True)
def tool_contact(surfaces, count, R, t, tool_local, J, dq, support, push, period, mass,
                 slip, work, force, sensed, tau, surface_force):
    r"""The surfaces' force on the tool point and its joint torques (the module's equations).

    Args:
        surfaces: surface rows (k, :data:`SURFACE_ROW`).
        count: how many of them are active (the first).
        R: the rotation (3, 3) of the joint carrying the tool point, base frame.
        t: its position (3,) [m].
        tool_local: the tool point in that joint's frame (3,) [m].
        J: Pinocchio's world-frame joint Jacobians, ``data.J`` (6, n), at the state.
        dq: the joint rates (n,) [rad/s].
        support: the joint (0-based) carrying the tool point.
        push: the PUSH force on the tool (3,) [N], base frame.
        period: :math:`T` [s], the time the force is held.
        mass: :math:`m_{ref}` [kg].
        slip: :math:`v_{s0}` [m/s].
        work: scratch (5, max(n, 3)): the point's Jacobian (rows 0-2), the point, a normal.
        force: output, the surfaces' force on the tool (3,) [N], base frame.
        sensed: output, ``force + push`` (3,) [N]: what a wrist sensor reads.
        tau: output, :math:`J_p^T F` (n,) [N m].
        surface_force: output, each surface's force's magnitude (k,) [N] (0: not touching).

    Returns:
        How many surfaces touch the tool point.
    """
    n = dq.size
    Jp = work[0:3, 0:n]
    p = work[3, 0:3]
    _transform(R, t, tool_local, p)
    point_jacobian(J, p, support, Jp)
    vx = vy = vz = 0.0
    for k in range(n):
        vx += Jp[0, k] * dq[k]
        vy += Jp[1, k] * dq[k]
        vz += Jp[2, k] * dq[k]
    fx = fy = fz = 0.0
    touching = 0
    normal = work[4, 0:3]
    for i in range(count):
        row = surfaces[i]
        rho = geometry.distance(row, p, normal)
        if rho >= 0.0:
            surface_force[i] = 0.0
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
        surface_force[i] = math.sqrt(sx * sx + sy * sy + sz * sz)
        if N > 0.0:
            touching += 1
    force[0], force[1], force[2] = fx, fy, fz
    sensed[0], sensed[1], sensed[2] = fx + push[0], fy + push[1], fz + push[2]
    for k in range(n):
        tau[k] = Jp[0, k] * fx + Jp[1, k] * fy + Jp[2, k] * fz  # Gamma = J_p^T F
    return touching
