r"""Compiled potential fields of the servo loop: obstacles (section 14) and joint limits.

The potential is the standard form of Khatib's 1986 paper rather than eq. (47) as printed,

.. math:: U(\rho) = \tfrac12 \eta \left(\frac1\rho - \frac1{\rho_0}\right)^2
          \ \text{for}\ \rho < \rho_0, \qquad 0 \ \text{beyond},

whose repulsion :math:`F^* = -\nabla U = \eta (1/\rho - 1/\rho_0)\,\rho^{-2}\, \nabla\rho`
grows as :math:`\rho^{-2}` at the surface and falls to zero, with zero slope, at
:math:`\rho_0`. The printed eq. (47), :math:`(1/\rho^2 - 1/\rho_0^2)^2`, grows as
:math:`\rho^{-5}`: at a 1 kHz servo a step of a millimetre near the surface then changes the
force by orders of magnitude, and the loop rings. :math:`F^*` is an acceleration; as in the
operational-space formulation it acts on the point through the point's own inertia,
:math:`\Gamma = J_p^T \Lambda_p F^*` with :math:`\Lambda_p = (J_p A^{-1} J_p^T)^{-1}` (capped
like the task's, since points near the shoulder have singular Jacobians).

Every link is protected: each is a capsule (a segment and a radius, from the robot's table);
for each obstacle the point of the segment nearest to it is found (the distance to a convex
obstacle is convex along a segment, so a coarse scan and a ternary search find it exactly),
and that point is subject to the potential. Its Jacobian is the joint Jacobian of the link
that carries it, transported to the point: :math:`J_p = J_v - [p]_\times J_\omega` over the
joints up to that link (Pinocchio's world-frame joint Jacobians, ``data.J``).

Joint limits get the same treatment in joint space: within :math:`\rho_{q0}` of a limit,
joint i gets :math:`\Gamma_i = A_{ii}\,\eta_q (1/\rho_q - 1/\rho_{q0})\,\rho_q^{-2}` away from
it.
"""

from __future__ import annotations

import math

import numpy as np

from cosmos._compiled import numba
from cosmos.control import geometry
from cosmos.control._kinematics import point_jacobian
from cosmos.control._linalg import capped_inverse3, cholesky, lower_solve

#: Nearest the potential is evaluated to a surface [m]: below it the force stops growing.
RHO_MIN = 1e-3


@numba.njit(cache=True, nogil=True, inline="always")
def repulsion(eta, rho, rho_0):
    r"""The potential's repulsion :math:`-dU/d\rho = \eta (1/\rho - 1/\rho_0) / \rho^2`.

    An acceleration: [m/s^2] for an obstacle (``eta`` [m^4/s^2], distances [m]), [rad/s^2] for
    a joint limit (``eta`` [rad^4/s^2], distances [rad]); zero from ``rho_0`` on.
    """
    if rho >= rho_0:
        return 0.0
    return eta * (1.0 / rho - 1.0 / rho_0) / (rho * rho)


@numba.njit(cache=True, nogil=True, inline="always")
def joint_limits(q, limits, A, eta, rho_0, tau, n):
    """Add the joint limits' repulsion to ``tau`` (``limits``: (2, n), lower then upper).

    Joint i gets :math:`A_{ii}` times :func:`repulsion` (``eta`` [rad^4/s^2]) away from its
    nearer limit.
    """
    if rho_0 <= 0.0:
        return
    for i in range(n):
        below = q[i] - limits[0, i]
        above = limits[1, i] - q[i]
        rho = min(below, above)
        if rho < rho_0:
            push = repulsion(eta, max(rho, RHO_MIN), rho_0)
            tau[i] += A[i, i] * (push if below < above else -push)


#: Golden-section steps of the search for a segment's point nearest to an obstacle: over the
#: whole segment (the distance to a convex obstacle is convex along it, so it has one minimum),
#: the bracket shrinks to 0.618^18 = 1.7e-4 of the segment, 75 um on a forearm; the distance is
#: 1-Lipschitz, so it is within that of the true least distance.
SEARCH = 18
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


@numba.njit(cache=True, nogil=True)
def _at(row, a, b, s, point, normal):
    """The distance (:func:`geometry.distance`) of the point ``a + s (b - a)``, into ``point``.

    Called, not inlined: its twelve call sites in the searches and the closed forms would
    each hold a copy of the five shapes' distance, about 40 s more to compile the contact's
    and the obstacles' kernels (their ticks measured the same either way).
    """
    for k in range(3):
        point[k] = a[k] + s * (b[k] - a[k])
    return geometry.distance(row, point, normal)


@numba.njit(cache=True, nogil=True)
def search_segment(row, a, b, point, normal):
    """``(distance, s)`` of the nearest point of a segment, by golden-section search on it.

    The search's ends are looked at too: a minimum at an end (a plane, an edge-on face) is
    found exactly.
    """
    lo, hi = 0.0, 1.0
    x1 = hi - _GOLDEN * (hi - lo)
    x2 = lo + _GOLDEN * (hi - lo)
    d1 = _at(row, a, b, x1, point, normal)
    d2 = _at(row, a, b, x2, point, normal)
    for _ in range(SEARCH):
        if d1 < d2:
            hi, x2, d2 = x2, x1, d1
            x1 = hi - _GOLDEN * (hi - lo)
            d1 = _at(row, a, b, x1, point, normal)
        else:
            lo, x1, d1 = x1, x2, d2
            x2 = lo + _GOLDEN * (hi - lo)
            d2 = _at(row, a, b, x2, point, normal)
    best, best_s = (d1, x1) if d1 < d2 else (d2, x2)
    d0 = _at(row, a, b, 0.0, point, normal)
    if d0 < best:
        best, best_s = d0, 0.0
    d_end = _at(row, a, b, 1.0, point, normal)
    if d_end < best:
        best, best_s = d_end, 1.0
    return _at(row, a, b, best_s, point, normal), best_s


@numba.njit(cache=True, nogil=True)
def segments_apart(p0, p1, q0, q1):
    """``(distance, s, t)``: the least distance between the segments p0-p1 and q0-q1.

    The nearest points are ``p0 + s (p1 - p0)`` and ``q0 + t (q1 - q0)`` (Ericson's closed
    form).
    """
    d1x, d1y, d1z = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    d2x, d2y, d2z = q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]
    rx, ry, rz = p0[0] - q0[0], p0[1] - q0[1], p0[2] - q0[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-18
    if a <= eps and e <= eps:
        s = t = 0.0
    elif a <= eps:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= eps:
            s, t = min(max(-c / a, 0.0), 1.0), 0.0
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denominator = a * e - b * b
            s = min(max((b * f - c * e) / denominator, 0.0), 1.0) if denominator > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t, s = 0.0, min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    dx = rx + s * d1x - t * d2x
    dy = ry + s * d1y - t * d2y
    dz = rz + s * d1z - t * d2z
    return math.sqrt(dx * dx + dy * dy + dz * dz), s, t


@numba.njit(cache=True, nogil=True, inline="always")
def _slope(l0, dl, h, s):
    """Half the slope in ``s`` of the squared distance of ``l0 + s dl`` to the box ``|x| <= h``."""
    slope = 0.0
    for k in range(3):
        at = l0[k] + s * dl[k]
        if at > h[k]:
            slope += dl[k] * (at - h[k])
        elif at < -h[k]:
            slope += dl[k] * (at + h[k])
    return slope


@numba.njit(cache=True, nogil=True)
def _segment_box(row, a, b):
    r"""The ``s`` of the point of segment a-b nearest to a box it does not meet, else -1.

    In the box's frame the segment is ``l(s) = l0 + s dl`` and its squared distance to the box
    is :math:`\sum_k \max(|l_k(s)| - h_k, 0)^2`: convex, with a slope that is continuous and
    linear between the (at most six) values of ``s`` where a coordinate crosses a face's
    plane. The slope's zero lies between the last of those with a slope <= 0 and the first
    with a slope > 0, where the slope is linear: found exactly, without sorting.
    """
    l0x = l0y = l0z = dlx = dly = dlz = 0.0
    for j in range(3):  # local = R^T (x - c), R row-major in row[13:22]
        u, v = a[j] - row[1 + j], b[j] - a[j]
        l0x += row[13 + 3 * j] * u
        l0y += row[14 + 3 * j] * u
        l0z += row[15 + 3 * j] * u
        dlx += row[13 + 3 * j] * v
        dly += row[14 + 3 * j] * v
        dlz += row[15 + 3 * j] * v
    l0, dl, h = (l0x, l0y, l0z), (dlx, dly, dlz), (row[10], row[11], row[12])
    lo, hi = 0.0, 1.0
    slope_lo, slope_hi = _slope(l0, dl, h, 0.0), _slope(l0, dl, h, 1.0)
    if slope_lo >= 0.0:
        s = 0.0
    elif slope_hi <= 0.0:
        s = 1.0
    else:
        for k in range(3):
            if dl[k] == 0.0:
                continue
            for face in (-h[k], h[k]):
                cut = (face - l0[k]) / dl[k]
                if lo < cut < hi:
                    slope = _slope(l0, dl, h, cut)
                    if slope <= 0.0:
                        lo, slope_lo = cut, slope
                    else:
                        hi, slope_hi = cut, slope
        s = lo - slope_lo * (hi - lo) / (slope_hi - slope_lo)
    squared = 0.0
    for k in range(3):
        at = l0[k] + s * dl[k]
        excess = max(abs(at) - h[k], 0.0)
        squared += excess * excess
    return s if squared > 1e-16 else -1.0  # (touching or inside: the signed search)


@numba.njit(cache=True, nogil=True)
def closed_form(row, a, b, point, normal):
    """``(distance, s)`` of a segment's nearest point where it has a closed form, else s < 0.

    A sphere: the segment's point nearest its centre. A plane: the distance is linear along
    the segment, so an end is nearest (or, if the ends are on both sides, the end deepest in).
    A cylinder, when the segment's point nearest the axis is nearest it between the caps and
    outside the radius: then the lateral surface is nearest, at that distance less the
    radius. A box the segment does not meet: :func:`_segment_box`. Otherwise
    ``(lower bound, -1)``: a cylinder or a cone lies inside the capsule of its axis and its
    largest radius, a box inside its circumscribed sphere.
    """
    kind = int(row[geometry.KIND])
    if kind == geometry.SPHERE:
        length2 = 0.0
        along = 0.0
        for k in range(3):
            length2 += (b[k] - a[k]) ** 2
            along += (row[1 + k] - a[k]) * (b[k] - a[k])
        s = 0.0 if length2 == 0.0 else min(max(along / length2, 0.0), 1.0)
        return _at(row, a, b, s, point, normal), s
    if kind == geometry.PLANE:
        d0 = _at(row, a, b, 0.0, point, normal)
        d1 = _at(row, a, b, 1.0, point, normal)
        return (d0, 0.0) if d0 <= d1 else (d1, 1.0)
    if kind == geometry.BOX:
        s = _segment_box(row, a, b)
        if s >= 0.0:
            return _at(row, a, b, s, point, normal), s
        half = math.sqrt(row[10] ** 2 + row[11] ** 2 + row[12] ** 2)
        return segments_apart(a, b, row[1:4], row[1:4])[0] - half, -1.0
    length = row[geometry.LENGTH]
    top = row[geometry.RADIUS] if kind == geometry.CYLINDER else \
        length * math.tan(row[geometry.ANGLE])
    for k in range(3):
        point[k] = row[1 + k] + length * row[4 + k]  # the axis' far end
    apart, s, t = segments_apart(a, b, row[1:4], point)
    if kind == geometry.CYLINDER and 0.0 < t < 1.0 and apart > top:
        return _at(row, a, b, s, point, normal), s  # (= apart - radius, with its normal)
    return apart - top, -1.0


@numba.njit(cache=True, nogil=True)
def nearest_on_segment(row, a, b, normal):
    """``(distance, s)``: the point ``a + s (b - a)`` of a segment nearest to an obstacle."""
    point = np.empty(3)
    d, s = closed_form(row, a, b, point, normal)
    if s >= 0.0:
        return d, s
    return search_segment(row, a, b, point, normal)


@numba.njit(cache=True, nogil=True)
def obstacles(t, rows, count, frames, capsules, radii, J, A, eta, max_inertia, tau, nearest):
    r"""Add the obstacles' repulsion of every link to ``tau``; returns the smallest clearance.

    Args:
        t: the time [s], to place moving obstacles.
        rows: obstacle rows (k, ROW) (:mod:`cosmos.control.geometry`); the first ``count``
            are active, and their origins are moved to where their SHIFTs have them at ``t``.
        count: how many rows are active.
        frames: the positions (3,) [m] of the frames the capsules run between, as a tuple.
        capsules: (c, 3) integers: start frame, end frame, and the joint (0-based) that
            carries the capsule.
        radii: the capsules' radii (c,) [m].
        J: Pinocchio's joint Jacobians in the world frame, ``data.J`` (6, n).
        A: the joint-space kinetic energy matrix (n, n).
        eta: the potential's gain [m^4/s^2].
        max_inertia: the cap on each point's effective inertia [kg].
        tau: torques (n,) [N m] to add the repulsion to.
        nearest: output (c, k): each capsule's clearance to each obstacle [m].

    Returns:
        The smallest clearance [m] between any capsule and any active obstacle (inf if none),
        exact (``nearest`` holds exact values for the pairs within their margin and for the
        nearest pair; the others may be lower bounds).
    """
    return _obstacles(t, rows, count, frames, capsules, radii, J, A, eta, max_inertia, tau,
                      nearest, A.shape[0])


@numba.njit(cache=True, nogil=True)
def obstacles6(t, rows, count, frames, capsules, radii, J, A, eta, max_inertia, tau, nearest):
    """:func:`obstacles` for six joints (the PUMA), the loops' bounds known when compiled."""
    return _obstacles(t, rows, count, frames, capsules, radii, J, A, eta, max_inertia, tau,
                      nearest, 6)


@numba.njit(cache=True, nogil=True, inline="always")
def _obstacles(t, rows, count, frames, capsules, radii, J, A, eta, max_inertia, tau, nearest,
               n):
    """:func:`obstacles` for ``n`` joints."""
    smallest = math.inf
    if count == 0:
        return smallest
    # One allocation for the scratch arrays, each a block of its rows.
    work = np.empty((2 * n + 17, max(n, 3)))
    LA = work[0:n, 0:n]
    if not cholesky(A, n, LA):
        return smallest
    Jp = work[n:n + 3, 0:n]
    Y = work[n + 3:2 * n + 3, 0:3]
    S = work[2 * n + 3:2 * n + 6, 0:3]
    Lp = work[2 * n + 6:2 * n + 9, 0:3]
    scratch = work[2 * n + 9:2 * n + 12, 0:3]
    vectors = work[2 * n + 12:2 * n + 15, 0:3]
    normal = work[2 * n + 15, 0:3]
    point = work[2 * n + 16, 0:3]
    exact = np.zeros((capsules.shape[0], count), dtype=np.bool_)  # nearest[c, o] not a bound
    for o in range(count):
        row = rows[o]
        geometry.place(row, t)
        margin = row[geometry.MARGIN]
        for c in range(capsules.shape[0]):
            a = frames[capsules[c, 0]]
            b = frames[capsules[c, 1]]
            d, s = closed_form(row, a, b, point, normal)
            if s < 0.0 and d - radii[c] < margin:  # d is a lower bound: search if it may
                d, s = search_segment(row, a, b, point, normal)  # be within the margin
            exact[c, o] = s >= 0.0
            clearance = d - radii[c]
            nearest[c, o] = clearance
            if clearance >= margin:
                continue
            push = repulsion(eta, max(clearance, RHO_MIN), margin)  # F* = -dU/d rho [m/s^2]
            for k in range(3):
                point[k] = a[k] + s * (b[k] - a[k])
            point_jacobian(J, point, capsules[c, 2], Jp)  # J_p = J_v - [p]x J_w
            # J_p A^-1 J_p^T = Y^T Y with Y = L^-1 J_p^T (A = L L^T): one triangular solve.
            lower_solve(LA, n, Jp.T, 3, Y)
            for i in range(3):
                for j in range(i, 3):
                    acc = 0.0
                    for k in range(n):
                        acc += Y[k, i] * Y[k, j]
                    S[i, j] = acc
                    S[j, i] = acc
            capped_inverse3(S, max_inertia, Lp, scratch, vectors)
            for k in range(n):
                acc = 0.0
                for i in range(3):
                    force = 0.0
                    for j in range(3):
                        force += Lp[i, j] * push * normal[j]
                    acc += Jp[i, k] * force
                tau[k] += acc  # Gamma = J_p^T Lambda_p F*
    # The smallest clearance, exact: search the pairs known only by a bound, lowest bound
    # first, while a bound is below the least exact clearance found (branch and bound).
    while True:
        smallest = math.inf
        lowest, lo_c, lo_o = math.inf, -1, -1
        for o in range(count):
            for c in range(capsules.shape[0]):
                if exact[c, o]:
                    smallest = min(smallest, nearest[c, o])
                elif nearest[c, o] < lowest:
                    lowest, lo_c, lo_o = nearest[c, o], c, o
        if lo_c < 0 or lowest >= smallest:
            break
        d, _ = nearest_on_segment(rows[lo_o], frames[capsules[lo_c, 0]],
                                  frames[capsules[lo_c, 1]], normal)
        nearest[lo_c, lo_o] = d - radii[lo_c]
        exact[lo_c, lo_o] = True
    return smallest
