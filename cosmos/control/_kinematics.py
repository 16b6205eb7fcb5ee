r"""A point of a link: its Jacobian and its :math:`\dot J \dot q`, from the joint Jacobians.

Pinocchio's world-frame joint Jacobians (``data.J``, filled by ``computeAllTerms`` or
``computeJointJacobians``) give, in column k, joint k's twist :math:`(v_O, \omega)` at the world
origin. A point p carried by the link of joint ``support`` then moves at
:math:`v_p = v_O + \omega \times p`, i.e. :math:`J_p = J_v - [p]_\times J_\omega` over the
joints up to ``support`` (a serial chain), in base-frame axes (Pinocchio's
``LOCAL_WORLD_ALIGNED``); the joints after it do not move it.

Differentiating :math:`v_p = J_v \dot q + (J_\omega \dot q) \times p` at :math:`\ddot q = 0`,
with Pinocchio's time derivatives of the joint Jacobians (``data.dJ``, filled by
``computeAllTerms``), gives the point's classical acceleration at zero joint acceleration,
eq. (22)'s :math:`h = \dot J \dot q`:

.. math:: h_v = \dot J_v \dot q + (\dot J_\omega \dot q) \times p + \omega \times v_p,
          \qquad h_\omega = \dot J_\omega \dot q

(what ``getFrameClassicalAcceleration`` returns in ``LOCAL_WORLD_ALIGNED``, without a call
and a new array per tick).
"""

from __future__ import annotations

from cosmos._compiled import numba


@numba.njit(cache=True, nogil=True)
def point_jacobian(joint_jacobians, point, support, out):
    """The point's Jacobian into ``out``: (3, n) linear rows only, or (6, n) with the angular."""
    angular = out.shape[0] == 6
    for k in range(out.shape[1]):
        if k <= support:
            wx, wy, wz = joint_jacobians[3, k], joint_jacobians[4, k], joint_jacobians[5, k]
            out[0, k] = joint_jacobians[0, k] + wy * point[2] - wz * point[1]
            out[1, k] = joint_jacobians[1, k] + wz * point[0] - wx * point[2]
            out[2, k] = joint_jacobians[2, k] + wx * point[1] - wy * point[0]
            if angular:
                out[3, k], out[4, k], out[5, k] = wx, wy, wz
        else:
            for i in range(out.shape[0]):
                out[i, k] = 0.0


@numba.njit(cache=True, nogil=True, inline="always")
def _times_rates(jacobians, dq, support):
    """The columns up to ``support`` of a (6, n) joint Jacobian times ``dq``: six numbers."""
    x = y = z = u = v = w = 0.0
    for k in range(support + 1):
        r = dq[k]
        x += jacobians[0, k] * r
        y += jacobians[1, k] * r
        z += jacobians[2, k] * r
        u += jacobians[3, k] * r
        v += jacobians[4, k] * r
        w += jacobians[5, k] * r
    return x, y, z, u, v, w


@numba.njit(cache=True, nogil=True, inline="always")
def point_acceleration(joint_jacobians, joint_jacobians_dot, dq, point, support, out):
    r"""The point's :math:`\dot J \dot q` (6,) into ``out``: linear, then angular."""
    vx, vy, vz, wx, wy, wz = _times_rates(joint_jacobians, dq, support)  # (v_O, omega)
    ax, ay, az, bx, by, bz = _times_rates(joint_jacobians_dot, dq, support)  # dJ dq
    px, py, pz = point[0], point[1], point[2]
    vx, vy, vz = vx + wy * pz - wz * py, vy + wz * px - wx * pz, vz + wx * py - wy * px  # v_p
    out[0] = ax + by * pz - bz * py + wy * vz - wz * vy
    out[1] = ay + bz * px - bx * pz + wz * vx - wx * vz
    out[2] = az + bx * py - by * px + wx * vy - wy * vx
    out[3], out[4], out[5] = bx, by, bz


@numba.njit(cache=True, nogil=True, inline="always")
def point_acceleration_of_rates(joint_jacobians, dq, point, support, out):
    r"""The point's :math:`\dot J \dot q` (6,) into ``out``, from the joint Jacobians alone.

    Column k of the world-frame joint Jacobians is joint k's twist :math:`S_k` at the world
    origin; it moves with joint k's link, at :math:`V_k = \sum_{j \le k} S_j \dot q_j`, so
    :math:`\dot S_k = V_k \times S_k` (the motion cross product,
    :math:`(v, \omega) \times (v', \omega') = (\omega \times v' + v \times \omega',\
    \omega \times \omega')`; what Pinocchio's ``computeJointJacobiansTimeVariation`` puts in
    ``data.dJ``). Then :math:`\dot J \dot q` at the origin is
    :math:`\sum_k \dot q_k\, V_k \times S_k`, and the point's as :func:`point_acceleration`
    makes it. With ``computeJointJacobians`` alone (cheaper than its time variation), for
    the ticks that need no ``data.dJ``.
    """
    vx = vy = vz = wx = wy = wz = 0.0  # V_k at the origin
    ax = ay = az = bx = by = bz = 0.0  # sum_k dq_k V_k x S_k
    for k in range(support + 1):
        r = dq[k]
        sx, sy, sz = joint_jacobians[0, k], joint_jacobians[1, k], joint_jacobians[2, k]
        tx, ty, tz = joint_jacobians[3, k], joint_jacobians[4, k], joint_jacobians[5, k]
        vx, vy, vz = vx + sx * r, vy + sy * r, vz + sz * r
        wx, wy, wz = wx + tx * r, wy + ty * r, wz + tz * r
        ax += r * (wy * sz - wz * sy + vy * tz - vz * ty)
        ay += r * (wz * sx - wx * sz + vz * tx - vx * tz)
        az += r * (wx * sy - wy * sx + vx * ty - vy * tx)
        bx += r * (wy * tz - wz * ty)
        by += r * (wz * tx - wx * tz)
        bz += r * (wx * ty - wy * tx)
    px, py, pz = point[0], point[1], point[2]
    vx, vy, vz = vx + wy * pz - wz * py, vy + wz * px - wx * pz, vz + wx * py - wy * px  # v_p
    out[0] = ax + by * pz - bz * py + wy * vz - wz * vy
    out[1] = ay + bz * px - bx * pz + wz * vx - wx * vz
    out[2] = az + bx * py - by * px + wx * vy - wy * vx
    out[3], out[4], out[5] = bx, by, bz
