r"""Compiled arithmetic of the servo tick (numba): EEDPs from the joint-space model, and the law.

Pinocchio computes the rigid-body quantities (``A``, ``b - g``, ``g``, the joint Jacobians and
their time derivatives, the tool pose), from which the tool's ``J`` and ``h = J̇ q̇`` follow
(:mod:`cosmos.control._kinematics`); what is left of a tick is arithmetic on 6x6 matrices,
which these kernels do in one compiled call each, so the tick costs a few Pinocchio calls and
not a few dozen NumPy calls. The formulas, with the paper's equation numbers, are those of
:mod:`cosmos.control.eedp` and :mod:`cosmos.control.controller`; the tests check the kernels
against plain NumPy and against independent computations.

Set-point rows use the layout of :mod:`cosmos.control.setpoint`:
``[p_d(3), q_d(4: w, x, y, z), v_d(3), omega_d(3), a_d(3), alpha_d(3)]``.
"""

from __future__ import annotations

import math
from typing import Any

import numba.extending
import numpy as np

from cosmos._compiled import numba
from cosmos.control import _avoid, _force, geometry
from cosmos.control._kinematics import point_acceleration, point_jacobian
from cosmos.control._linalg import (
    capped_inverse_into,
    cholesky,
    cholesky_solve,
    cholesky_solve_vector,
    eigh_into,
    least_norm,
)

#: Status of a tick: :func:`end_effector_dynamics` returns REGULAR, CAPPED or NOT_POSITIVE; a
#: whole tick (:func:`packed_tick`) adds the flags LIMITED, SLOWED and STRAYED to REGULAR or
#: CAPPED.
REGULAR = 0  # the exact inverse of J A^-1 J^T was used
CAPPED = 1  # near a singularity: some effective inertia was capped
LIMITED = 2  # the command was brought within the joints' rate or torque limits
STRAYED = 4  # complying, and the tool off the constraint where the arm cannot hold it
SLOWED = 8  # complying: the free directions gave way to the joints' limits, the others kept
#: The approximated tick's status (:mod:`cosmos.control.approximation`) where it did nothing:
#: the configuration is outside the approximation's domain.
OUTSIDE = 16
NOT_POSITIVE = -1  # A is not positive definite (the model or the state is broken)


@numba.njit(cache=True, nogil=True, inline="always")
def _scratch(work, n, m):
    """Views of a tick's scratch sheet (2 n + 24, max(n, 6)): LA, X, S, LS, a, V.

    LA (n, n) the Cholesky factor of A; X (n, m) = A^-1 J^T; S, LS, a, V (m, m): the scaled
    inverse task inertia, its Cholesky factor, and the eigen-decomposition's scratch.
    """
    return (work[0:n, 0:n], work[n:2 * n, 0:m], work[2 * n:2 * n + m, 0:m],
            work[2 * n + 6:2 * n + 6 + m, 0:m], work[2 * n + 12:2 * n + 12 + m, 0:m],
            work[2 * n + 18:2 * n + 18 + m, 0:m])


@numba.njit(cache=True, nogil=True, inline="always")
def end_effector_dynamics(A, b_minus_g, g_hold, J, h, m, scale, max_inertia,
                          Lam, Jbar, mu, p, work, n):
    r"""EEDPs of the first ``m`` rows of ``J``: eqs. (20), (25), (26) and (45), (46).

    Args:
        A: joint-space kinetic energy matrix (n, n).
        b_minus_g: :math:`b - g` of eq. (4) (n,).
        g_hold: torque that holds the arm against gravity, :math:`-g` (n,).
        J: basic Jacobian (6, n).
        h: :math:`\dot J \dot q` (6,).
        m: task size (6 or 3).
        scale: (6,) coordinate scale (1 for linear rows, a length for angular ones).
        max_inertia: cap on each effective inertia in scaled coordinates [kg].
        Lam: output :math:`\Lambda` (6, 6), leading (m, m) used.
        Jbar: output :math:`\bar J` (n, 6), leading (n, m) used.
        mu: output :math:`\mu` (6,), leading m used.
        p: output :math:`p` (6,), leading m used.
        work: scratch (2 n + 24, max(n, 6)) (:func:`_scratch`): on return its first n rows
            hold the Cholesky factor of A, which the limits (:func:`limit_command`) reuse.
        n: the number of joints (``A.shape[0]``), passed so that a caller that knows it
            (the six-joint kernels of :func:`tick_kernel`) gives the loops their bounds at
            compile time.

    Returns:
        REGULAR, CAPPED or NOT_POSITIVE.
    """
    LA, X, S, LS, a, V = _scratch(work, n, m)
    if not cholesky(A, n, LA):
        return NOT_POSITIVE
    cholesky_solve(LA, n, J.T, m, X)
    # Scaled inverse task inertia  S J A^-1 J^T S, eq. (20)/(45) before inversion.
    for i in range(m):
        for j in range(m):
            s = 0.0
            for k in range(n):
                s += J[i, k] * X[k, j]
            S[i, j] = s * scale[i] * scale[j]
    status = CAPPED if capped_inverse_into(S, m, max_inertia, Lam, LS, a, V) else REGULAR
    for i in range(m):
        for j in range(m):
            Lam[i, j] *= scale[i] * scale[j]
    # eq. (46): Jbar = A^-1 J^T Lambda
    for i in range(n):
        for j in range(m):
            s = 0.0
            for k in range(m):
                s += X[i, k] * Lam[k, j]
            Jbar[i, j] = s
    # eq. (25)/(45): mu = Jbar^T b - Lambda h;  eq. (26)/(45): p = Jbar^T g,  g = -g_hold
    for i in range(m):
        sb = 0.0
        sg = 0.0
        for k in range(n):
            sb += Jbar[k, i] * (b_minus_g[k] - g_hold[k])  # b = (b - g) + g
            sg -= Jbar[k, i] * g_hold[k]
        sh = 0.0
        for k in range(m):
            sh += Lam[i, k] * h[k]
        mu[i] = sb - sh
        p[i] = sg
    return status


@numba.njit(cache=True, nogil=True)
def _quat_from_matrix(R, out):
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method)."""
    t = R[0, 0] + R[1, 1] + R[2, 2]
    if t > 0.0:
        r = math.sqrt(1.0 + t)
        s = 0.5 / r
        out[0] = 0.5 * r
        out[1] = (R[2, 1] - R[1, 2]) * s
        out[2] = (R[0, 2] - R[2, 0]) * s
        out[3] = (R[1, 0] - R[0, 1]) * s
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        r = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        s = 0.5 / r
        out[0] = (R[2, 1] - R[1, 2]) * s
        out[1] = 0.5 * r
        out[2] = (R[0, 1] + R[1, 0]) * s
        out[3] = (R[0, 2] + R[2, 0]) * s
    elif R[1, 1] >= R[2, 2]:
        r = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        s = 0.5 / r
        out[0] = (R[0, 2] - R[2, 0]) * s
        out[1] = (R[0, 1] + R[1, 0]) * s
        out[2] = 0.5 * r
        out[3] = (R[1, 2] + R[2, 1]) * s
    else:
        r = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        s = 0.5 / r
        out[0] = (R[1, 0] - R[0, 1]) * s
        out[1] = (R[0, 2] + R[2, 0]) * s
        out[2] = (R[1, 2] + R[2, 1]) * s
        out[3] = 0.5 * r
    if out[0] < 0.0:
        for i in range(4):
            out[i] = -out[i]


@numba.njit(cache=True, nogil=True)
def _orientation_error(qc, sp, out):
    """Rotation vector of q_current (x) q_desired^*, shortest arc, into out[0:3]."""
    cw, cx, cy, cz = qc[0], qc[1], qc[2], qc[3]
    dw, dx, dy, dz = sp[3], -sp[4], -sp[5], -sp[6]  # conjugate of the desired
    w = cw * dw - cx * dx - cy * dy - cz * dz
    x = cw * dx + cx * dw + cy * dz - cz * dy
    y = cw * dy - cx * dz + cy * dw + cz * dx
    z = cw * dz + cx * dy - cy * dx + cz * dw
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 if s < 1e-12 else 2.0 * math.atan2(s, w) / s
    out[0] = k * x
    out[1] = k * y
    out[2] = k * z


@numba.njit(cache=True, nogil=True, inline="always")
def operational_law(A, b_minus_g, J, h, position, R, q, dq, sp, gains, m, posture, posture_kp,
                    null_kv, capped, Lam, Jbar, mu, p, state, tau, constraint, press, period,
                    a_max, work, u0, g0, n, sensor):
    r"""Joint torques of the decoupling law: Figure 1, eqs. (17), (16), and section 13.

    Args:
        A: joint-space kinetic energy matrix (n, n).
        b_minus_g: :math:`b - g` (n,).
        J: basic Jacobian (6, n).
        h: :math:`\dot J \dot q` (6,).
        position: tool position (3,) [m], base frame.
        R: tool rotation (3, 3), base frame.
        q: joint angles (n,) [rad].
        dq: joint rates (n,) [rad/s].
        sp: the set-point row (19,).
        gains: (6, 12), ``[K_p | K_v]``.
        m: task size (6 pose, 3 position only).
        posture: null-space rest posture (n,) [rad].
        posture_kp: the posture's stiffness per joint (n,) [1/s^2].
        null_kv: joint damping in the null space [1/s].
        capped: whether the EEDPs were capped (the projector is then not zero).
        Lam: :math:`\Lambda` from :func:`end_effector_dynamics`.
        Jbar: :math:`\bar J`.
        mu: :math:`\mu`.
        p: :math:`p`.
        state: output (33,): ``[e(6), de(6), F_m(6), F(6), x_dot(6), x_d(3)]``, ``x_d``
            the position set-point in effect (the constraint's nearest point when complying).
        tau: output torques (n,).
        constraint: a compliance constraint row (:mod:`cosmos.control.geometry`); kind 0
            for none. With one, the position set-point is the constraint's nearest point to
            the tool, and the selection acts on :math:`F_m`: its normal directions are servoed
            (with the curvature's acceleration as feed-forward), its tangent ones only damped,
            at the row's damping [1/s] (:data:`cosmos.control.shapes.DAMPING`).
        press: a PRESS row (:mod:`cosmos.control._force`); ON 0 for none. With one, the
            motion is servoed across its direction only and the force along it
            (:func:`cosmos.control._force.select`): :math:`F = \Lambda \Omega F_m + d F^*_f
            + \mu - p`.
        period: the servo period [s] (the press's integral).
        sensor: scratch (7, 6): complying, the sensed force
            (``press[8:11]``, which the controller fills while complying or pressing) is fed
            forward in the constraint's stiff directions: the acceleration it gives the tool,
            :math:`\Lambda^{-1} (F_s, 0)`, has its part :math:`a_n` normal to the constraint
            cancelled, :math:`F \mathrel{-}= \Lambda (a_n, 0)` (less its part along a PRESS's
            direction, which the force loop holds); the free directions feel it whole.
        a_max: the largest :math:`K_p e` of the position [m/s^2] (0 for no bound): with
            obstacles about, the goal's attraction is bounded, so that the repulsion wins near
            them; the feed-forward and the damping are kept.
        work: scratch (6, 6).
        u0: scratch (n,).
        g0: scratch (n,).
        n: the number of joints (as for :func:`end_effector_dynamics`).
    """
    e = state[0:6]
    de = state[6:12]
    F_m = state[12:18]
    F = state[18:24]
    xdot = state[24:30]
    x_d = state[30:33]
    for i in range(6):
        s = 0.0
        for k in range(n):
            s += J[i, k] * dq[k]
        xdot[i] = s  # eq. (3)
    complying = constraint[0] != 0.0
    free_kv = constraint[geometry.DAMPING]
    projector = work[0:3, 0:3]
    curvature = work[3, 0:3]
    stiff = work[3, 3:6]
    qc = work[4, 0:4]
    pull = work[5, 0:6]
    if complying:
        geometry.constrain(constraint, position, xdot, x_d, projector, curvature)
    else:
        for i in range(3):
            x_d[i] = sp[i]
    for i in range(3):
        e[i] = position[i] - x_d[i]
        de[i] = xdot[i] - (0.0 if complying else sp[7 + i])
    if m == 6:
        _quat_from_matrix(R, qc)
        _orientation_error(qc, sp, e[3:6])
        for i in range(3):
            de[3 + i] = xdot[3 + i] - sp[10 + i]
    else:
        for i in range(3, 6):
            e[i] = 0.0
            de[i] = 0.0
    # Figure 1: F_m = a_d - K_p e - K_v de; with obstacles about, |K_p e| <= a_max for the
    # position (the goal's attraction bounded; the feed-forward and the damping are kept).
    for i in range(m):
        s = 0.0
        for k in range(6):
            s += gains[i, k] * e[k]
        pull[i] = s
    if a_max > 0.0:
        size = math.sqrt(pull[0] * pull[0] + pull[1] * pull[1] + pull[2] * pull[2])
        if size > a_max:
            for i in range(3):
                pull[i] *= a_max / size
    for i in range(m):
        s = (sp[13 + i] if not (complying and i < 3) else curvature[i]) - pull[i]
        for k in range(6):
            s -= gains[i, 6 + k] * de[k]
        F_m[i] = s
    if complying:
        # The selection on F_m: Omega_n F_m in the normal directions, damping in the free ones.
        for i in range(3):
            stiff[i] = F_m[i]
        for i in range(3):
            s = 0.0
            for k in range(3):
                free = (1.0 if i == k else 0.0) - projector[i, k]
                s += projector[i, k] * stiff[k] - free_kv * free * xdot[k]
            F_m[i] = s
    pushing = 0.0
    if press[0] != 0.0:  # PRESS: Omega on the motion, the force along d
        pushing = _force.select(press, Lam, e, de, F_m, xdot, period)
    # eq. (17): F = Lambda F_m + mu - p (+ d F*_f, pressing)
    for i in range(m):
        s = mu[i] - p[i]
        for k in range(m):
            s += Lam[i, k] * F_m[k]
        F[i] = s
    sensor_L, sensor_y = sensor[0:6], sensor[6]
    if complying and cholesky(Lam, m, sensor_L):
        # A push's coupling off the constraint cancelled with the sensor: F -= Lambda (a_n, 0),
        # a_n = Omega_n (Lambda^-1 (F_s, 0))_lin (its part along a PRESS's d left to the loop).
        for i in range(m):
            sensor_y[i] = press[8 + i] if i < 3 else 0.0
        cholesky_solve_vector(sensor_L, m, sensor_y, sensor_y)
        for i in range(3):
            stiff[i] = (projector[i, 0] * sensor_y[0] + projector[i, 1] * sensor_y[1]
                        + projector[i, 2] * sensor_y[2])
        if press[0] != 0.0:
            s = stiff[0] * press[1] + stiff[1] * press[2] + stiff[2] * press[3]
            for i in range(3):
                stiff[i] -= s * press[1 + i]
        for i in range(m):
            F[i] -= Lam[i, 0] * stiff[0] + Lam[i, 1] * stiff[1] + Lam[i, 2] * stiff[2]
    if press[0] != 0.0:
        # d F*_f; and where the motion across d is servoed (not complying), the sensed force
        # across d (the surface's friction) taken out of it: F += d F*_f - Omega F_s.
        keep = 0.0 if complying else 1.0  # (complying, the free directions feel what acts)
        s = press[8] * press[1] + press[9] * press[2] + press[10] * press[3]
        for i in range(3):
            F[i] += pushing * press[1 + i] - keep * (press[8 + i] - s * press[1 + i])
    # eq. (16): Gamma = J^T F
    for k in range(n):
        s = 0.0
        for i in range(m):
            s += J[i, k] * F[i]
        tau[k] = s
    if m < n or capped:
        # Section 13: + (I - J^T Jbar^T) Gamma_0, Gamma_0 = A u_0 + b - g, with
        # u_0 = -k_v0 dq (- K_p0 (q - q_0) in the redundant case, fewer task coordinates than
        # joints): eqs. (34)-(37) at singularities.
        for k in range(n):
            u0[k] = -null_kv * dq[k]
            if m < n:
                u0[k] -= posture_kp[k] * (q[k] - posture[k])
        for i in range(n):
            s = b_minus_g[i]
            for k in range(n):
                s += A[i, k] * u0[k]
            g0[i] = s
        for i in range(m):
            s = 0.0
            for k in range(n):
                s += Jbar[k, i] * g0[k]
            F[i] = s  # reuse: Jbar^T Gamma_0
        for k in range(n):
            s = g0[k]
            for i in range(m):
                s -= J[i, k] * F[i]
            tau[k] += s


#: The share of a torque limit that the limits fill: just under it, so that a torque brought to
#: its limit is not over it after rounding (in the trace's six digits, say).
_FILL = 0.999


@numba.njit(cache=True, nogil=True, inline="always")
def _over(tau, limit, n):
    """Whether any ``|tau[k]|`` exceeds ``limit[k]``."""
    for k in range(n):
        if abs(tau[k]) > limit[k]:
            return True
    return False


#: Where the scaled task inertia's Frobenius norm is above this [kg], some direction is much
#: heavier than the others (about 10 deg from the PUMA's straight elbow or q5 = 0), and torques
#: over their limits shed the heaviest directions first; below it, the law's part as a whole.
_SHED_FROM = 1000.0


@numba.njit(cache=True, nogil=True, inline="always")
def _share(tau, part, torque, n):
    """The largest share s in [0, 1] of ``part`` with ``tau - part + s part`` within the limits.

    0 if there is none (the rest alone is over a limit that the part cannot bring back).
    """
    low, high = 0.0, 1.0
    for k in range(n):
        rest = tau[k] - part[k]
        bound = _FILL * torque[k]
        if part[k] == 0.0:
            if abs(rest) > bound:
                high = -1.0
            continue
        u1 = (bound - rest) / part[k]
        u2 = (-bound - rest) / part[k]
        low = max(low, min(u1, u2))
        high = min(high, max(u1, u2))
    return high if low <= high else 0.0


@numba.njit(cache=True, nogil=True, inline="always")
def _shed_whole(J, Lam, F_m, m, tau, torque, part, scratch, n):
    r"""Keep the largest share of :math:`J^T \Lambda F_m` (in ``tau``) that fits the limits."""
    for i in range(m):
        c = 0.0
        for j in range(m):
            c += Lam[i, j] * F_m[j]
        scratch[i] = c
    for k in range(n):
        c = 0.0
        for i in range(m):
            c += J[i, k] * scratch[i]
        part[k] = c
    keep = _share(tau, part, torque, n)
    for k in range(n):
        tau[k] += (keep - 1.0) * part[k]


@numba.njit(cache=True, nogil=True, inline="always")
def _shed_heaviest(J, Lt, F_m, scale, m, tau, torque, part, a, V, n):
    r"""Shed :math:`J^T \Lambda F_m`'s parts (in ``tau``) heaviest first, until torques fit.

    The parts are along the eigenvectors of the scaled task inertia ``Lt``.
    """
    eigh_into(Lt, m, a, V)
    for _ in range(m):
        heaviest, weight = -1, -math.inf
        for i in range(m):
            if a[i, i] > weight:
                heaviest, weight = i, a[i, i]
        a[heaviest, heaviest] = -math.inf  # (taken)
        c = 0.0
        for r in range(m):
            c += V[r, heaviest] * scale[r] * F_m[r]
        c *= weight
        for k in range(n):
            s = 0.0
            for r in range(m):
                s += J[r, k] * scale[r] * V[r, heaviest]
            part[k] = s * c
        keep = _share(tau, part, torque, n)
        for k in range(n):
            tau[k] += (keep - 1.0) * part[k]
        if not _over(tau, torque, n):
            return


@numba.njit(cache=True, nogil=True, inline="always")
def limit_command(A, b_minus_g, J, Lam, F_m, scale, m, dq, rate, torque, period, tau, LA, qdd,
                  part, Lt, a, V, n):
    r"""Bring the torques ``tau`` (n,) within the joints' rate and torque limits; True if it did.

    Where the law's command is within the limits it is left as it is, and the decoupling holds
    exactly. Complying, :func:`slow_free_directions` runs first, and this is the last safeguard,
    for what the free directions alone could not bring within the limits. Otherwise, in three
    steps:

    1. Torques over ``torque``: near a singularity (:math:`\|\tilde\Lambda\|_F` over
       :data:`_SHED_FROM`) :math:`J^T \Lambda F_m` is split along the eigenvectors :math:`v_i`
       of the scaled task inertia :math:`\tilde\Lambda = \sum_i \lambda_i v_i v_i^T`,
       :math:`J^T \Lambda F_m = \sum_i J^T S v_i \lambda_i (v_i^T S F_m)`, and the parts are
       shed heaviest first (each kept at the largest share in [0, 1] that fits, none if none
       does) until the torques fit: the direction that costs the most torque for the least
       motion gives way, and the others stay decoupled. Elsewhere :math:`J^T \Lambda F_m` is
       kept at the largest share that fits, as a whole (the response keeps its direction).
    2. Joint rates: the acceleration :math:`\ddot q = A^{-1}(\Gamma - (b - g))` is clamped,
       joint by joint, to what keeps :math:`|\dot q_k + T \ddot q_k| \le` ``rate[k]`` one servo
       period ``period`` [s] ahead (a joint already faster is brought back to its limit), and
       :math:`\Gamma = A \ddot q + b - g`.
    3. Torques still over (after step 2's braking, or from :math:`\mu - p`): :math:`\Gamma - (b
       - g)` is scaled down, uniformly, until they fit (or to zero, where :math:`b - g` alone
       is over).

    Args:
        A: joint-space kinetic energy matrix (n, n).
        b_minus_g: :math:`b - g` (n,).
        J: basic Jacobian (6, n).
        Lam: the task inertia the law used (6, 6), leading (m, m).
        F_m: the law's input (6,), leading m.
        scale: the coordinate scale (6,).
        m: task size (6 or 3).
        dq: joint rates (n,) [rad/s].
        rate: the joints' rate limits (n,) [rad/s].
        torque: their torque limits (n,) [N m].
        period: the servo period [s].
        tau: the torques (n,) [N m], changed in place.
        LA: the Cholesky factor of A (n, n).
        qdd: scratch (n,).
        part: scratch (n,).
        Lt: scratch (m, m).
        a: scratch (m, m).
        V: scratch (m, m).
        n: the number of joints.
    """
    limited = False
    if _over(tau, torque, n):
        limited = True
        heavy = 0.0  # ||Lambda~||_F, a bound on its largest eigenvalue [kg]
        for i in range(m):
            for j in range(m):
                Lt[i, j] = Lam[i, j] / (scale[i] * scale[j])
                heavy += Lt[i, j] * Lt[i, j]
        if heavy > _SHED_FROM * _SHED_FROM:
            _shed_heaviest(J, Lt, F_m, scale, m, tau, torque, part, a, V, n)
        else:
            _shed_whole(J, Lam, F_m, m, tau, torque, part, qdd, n)
    for k in range(n):
        qdd[k] = tau[k] - b_minus_g[k]
    cholesky_solve_vector(LA, n, qdd, qdd)
    clamped = False
    for k in range(n):
        high = (rate[k] - dq[k]) / period
        low = (-rate[k] - dq[k]) / period
        if qdd[k] > high:
            qdd[k], clamped = high, True
        elif qdd[k] < low:
            qdd[k], clamped = low, True
    if clamped:
        limited = True
        for i in range(n):
            s = b_minus_g[i]
            for k in range(n):
                s += A[i, k] * qdd[k]
            tau[i] = s
    if _over(tau, torque, n):
        limited = True
        share = 1.0
        for k in range(n):
            f = tau[k] - b_minus_g[k]
            if f > 0.0:
                share = min(share, (_FILL * torque[k] - b_minus_g[k]) / f)
            elif f < 0.0:
                share = min(share, (-_FILL * torque[k] - b_minus_g[k]) / f)
        share = max(share, 0.0)
        for k in range(n):
            tau[k] = b_minus_g[k] + share * (tau[k] - b_minus_g[k])
    return limited


#: The relative slack [-] by which the free directions keep the joints inside their rate limits,
#: so that :func:`limit_command`'s clamp, after them, finds nothing to do.
_INSIDE = 1e-6


@numba.njit(cache=True, nogil=True, inline="always")
def _residual(projector, basis, r, j):
    r"""Column ``j`` of :math:`I - \Omega_n` less its parts along the first ``r`` basis rows."""
    x = (1.0 if j == 0 else 0.0) - projector[0, j]
    y = (1.0 if j == 1 else 0.0) - projector[1, j]
    z = (1.0 if j == 2 else 0.0) - projector[2, j]
    for s in range(r):
        dot = basis[s, 0] * x + basis[s, 1] * y + basis[s, 2] * z
        x, y, z = x - dot * basis[s, 0], y - dot * basis[s, 1], z - dot * basis[s, 2]
    return x, y, z


@numba.njit(cache=True, nogil=True, inline="always")
def free_basis(projector, basis):
    r"""An orthonormal basis of the free directions, the complement of :math:`\Omega_n`.

    Gram-Schmidt on the columns of :math:`I - \Omega_n`, the longest residual first.

    Args:
        projector: :math:`\Omega_n` (3, 3), the projector onto the constraint's normal
            directions (:func:`cosmos.control.geometry.constrain`).
        basis: output (2, 3): the basis vectors, as rows.

    Returns:
        The number of free directions, :math:`3 - \operatorname{tr} \Omega_n` (a line and a
        circle have one, a plane and a sphere two).
    """
    d = int(round(3.0 - projector[0, 0] - projector[1, 1] - projector[2, 2]))
    d = min(max(d, 0), 2)
    for r in range(d):
        best, size = 0, -1.0
        for j in range(3):
            x, y, z = _residual(projector, basis, r, j)
            if x * x + y * y + z * z > size:
                best, size = j, x * x + y * y + z * z
        x, y, z = _residual(projector, basis, r, best)
        norm = math.sqrt(size)
        basis[r, 0], basis[r, 1], basis[r, 2] = x / norm, y / norm, z / norm
    return d


@numba.njit(cache=True, nogil=True, inline="always")
def _within_rates(dq, qdd, rate, period, n):
    """Whether every ``|dq[k] + period qdd[k]|`` is within ``rate[k]``."""
    for k in range(n):
        if abs(dq[k] + period * qdd[k]) > rate[k]:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def slow_free_directions(A, b_minus_g, J, Lam, F_m, projector, m, dq, rate, torque, period,
                         tau, LA, qdd, basis, H, G, rows, c, n):
    r"""Complying, bring the command within the joints' limits by the free directions alone.

    The free directions of a compliance have no set-point: their part of :math:`F_m` only
    damps them. Where the law's command would take a joint past its rate limit one servo
    period ahead, or a torque past its limit, that part is changed by the least acceleration
    that keeps every joint within its limits, and the directions normal to the constraint and
    the orientation keep their decoupled command. With :math:`U` (3, d) an orthonormal basis
    of the free directions (:func:`free_basis`), a change :math:`F_{m,v} \to F_{m,v} + U c`
    of the linear part changes the torques by :math:`H c` and the predicted joint
    accelerations :math:`\ddot q = A^{-1}(\Gamma - (b - g))` by :math:`G c`,

    .. math:: H = J^T \Lambda_{:, v} U \quad (n, d), \qquad G = A^{-1} H = \bar J_{:, v} U,

    and the task's acceleration (eq. 17, :math:`\ddot x = F_m` where :math:`\Lambda` is not
    capped) by :math:`U c` in the free directions only. ``c`` is the least-norm point of

    .. math:: |\dot q_k + T (\ddot q_k + G_k c)| \le r_k, \qquad
        |\Gamma_k + H_k c| \le 0.999\, \Gamma_{\max, k}, \qquad k = 1 \dots n,

    a polygon in ``c`` (:func:`cosmos.control._linalg.least_norm`). (Called, not inlined, by
    the tick: it runs on complying ticks only, and inlined it makes every tick's code longer,
    about 3 % slower here.) Where it is empty the
    free directions alone cannot keep the arm within its limits: ``c`` then meets the rate
    limits alone if it can (else it is 0), and :func:`limit_command`, after this, changes the
    rest of the command.

    Args:
        A: joint-space kinetic energy matrix (n, n).
        b_minus_g: :math:`b - g` (n,).
        J: basic Jacobian (6, n).
        Lam: the task inertia the law used (6, 6), leading (m, m).
        F_m: the law's input (6,), leading m; its linear part is changed in place.
        projector: :math:`\Omega_n` (3, 3) at this tick.
        m: task size (6 or 3).
        dq: joint rates (n,) [rad/s].
        rate: the joints' rate limits (n,) [rad/s].
        torque: their torque limits (n,) [N m].
        period: the servo period [s].
        tau: the torques (n,) [N m], changed in place.
        LA: the Cholesky factor of A (n, n).
        qdd: scratch (n,).
        basis: scratch (2, 3).
        H: scratch (2, n).
        G: scratch (2, n).
        rows: scratch (3, 4 n).
        c: scratch (2,).
        n: the number of joints.

    Returns:
        0 if the command was within the limits (and is left as it is), :data:`SLOWED` if the
        free directions brought it within them, :data:`LIMITED` if they could not.
    """
    for k in range(n):
        qdd[k] = tau[k] - b_minus_g[k]
    cholesky_solve_vector(LA, n, qdd, qdd)
    if _within_rates(dq, qdd, rate, period, n) and not _over(tau, torque, n):
        return 0
    d = free_basis(projector, basis)
    if d == 0:
        return LIMITED
    for r in range(d):
        w = rows[2]  # (scratch until the rows are written) Lambda_{:, v} u_r, (m,)
        for i in range(m):
            w[i] = Lam[i, 0] * basis[r, 0] + Lam[i, 1] * basis[r, 1] + Lam[i, 2] * basis[r, 2]
        for k in range(n):
            s = 0.0
            for i in range(m):
                s += J[i, k] * w[i]
            H[r, k] = s
        cholesky_solve_vector(LA, n, H[r], G[r])
    # The rows a . c <= b, each divided by its limit: the rates first, then the torques.
    for k in range(n):
        inside = rate[k] * (1.0 - _INSIDE)
        ahead = dq[k] + period * qdd[k]
        for r in range(2):
            a = period * G[r, k] / rate[k] if r < d else 0.0
            rows[r, k], rows[r, n + k] = a, -a
        rows[2, k] = (inside - ahead) / rate[k]
        rows[2, n + k] = (inside + ahead) / rate[k]
        bound = _FILL * torque[k]
        finite = bound < math.inf
        for r in range(2):
            a = H[r, k] / bound if r < d and finite else 0.0
            rows[r, 2 * n + k], rows[r, 3 * n + k] = a, -a
        rows[2, 2 * n + k] = (bound - tau[k]) / bound if finite else 1.0
        rows[2, 3 * n + k] = (bound + tau[k]) / bound if finite else 1.0
    status = SLOWED
    if not least_norm(rows, 4 * n, d, c):
        status = LIMITED
        if not least_norm(rows, 2 * n, d, c):
            return LIMITED
    for k in range(n):
        s = 0.0
        for r in range(d):
            s += H[r, k] * c[r]
        tau[k] += s
    for i in range(3):
        s = 0.0
        for r in range(d):
            s += basis[r, i] * c[r]
        F_m[i] += s
    return status


@numba.njit(cache=True, nogil=True)
def joint_law(A, b_minus_g, q, dq, joints, kp, kv, tau, u):
    r"""Computed torque in joint space, :math:`\Gamma = A(\ddot q_d - K_p e - K_v \dot e) + b - g`.

    Args:
        A: joint-space kinetic energy matrix (n, n).
        b_minus_g: :math:`b - g` (n,).
        q: joint angles (n,) [rad].
        dq: joint rates (n,) [rad/s].
        joints: (3, n) desired angles, rates and accelerations.
        kp: stiffness [1/s^2].
        kv: damping [1/s].
        tau: output torques (n,) [N m].
        u: scratch (n,).
    """
    n = A.shape[0]
    for k in range(n):
        u[k] = joints[2, k] - kp * (q[k] - joints[0, k]) - kv * (dq[k] - joints[1, k])
    for i in range(n):
        s = b_minus_g[i]
        for k in range(n):
            s += A[i, k] * u[k]
        tau[i] = s


# -- one call per tick ---------------------------------------------------------------------
# Calling a compiled kernel costs about 0.05-0.1 us per argument here, as much as the
# arithmetic of a tick; so a tick is one call, on one buffer that holds the controller's
# arrays, whose views the kernel takes (with the joint count known when compiled, for the
# PUMA, the loops over those views are as fast as over separate arrays). The buffer is a
# sheet: each vector one of its rows, each matrix a block of rows, so that every view is a
# slice (a reshape in a kernel costs a library call, 0.05 us each).

#: Indices into the workspace's ``params``.
MAX_INERTIA, NULL_KV, HOLD, A_MAX, LIMIT_ETA, LIMIT_RANGE, PERIOD, HOLD_TIME, OFF_FOR = range(9)
_PARAMS = 9
#: How far off its constraint, as a multiple of ``params[HOLD]``, the tool may be at once where
#: the arm cannot bring it back, before the tick says STRAYED.
_FAR = 5.0

_STATE = 33  # the length of the law's state row, the sheet's longest vector


@numba.njit(cache=True, nogil=True)
def _shape(n):
    """The shape (rows, width) of a :class:`Workspace`'s sheet for ``n`` joints."""
    return (84 + 3 * n + _APPROXIMATED + max(n, 6),
            max(_STATE, 12, geometry.CONSTRAINT_ROW, _force.ROW, 4 * n, _FRAMES))


#: The rows after the exact tick's that the approximated tick uses (:func:`approximated_views`),
#: less its last block's max(n, 6).
_APPROXIMATED = 32
#: The length of the approximated tick's row of frames.
_FRAMES = 22


@numba.njit(cache=True, nogil=True, inline="always")
def approximated_views(sheet, n):
    """The approximated tick's part of a :class:`Workspace`'s sheet (after the exact tick's).

    frames (22,): the tool point's placement in its joint's frame (translation [m], then the
    rotation's rows), the wrist centre in that joint's frame [m], the shoulder in the base
    frame [m], the tool offset in the flange frame [m] and the index of the tool's joint
    (from 0); values (153,): the flange's EEDPs at (0, q*) as evaluated, one contiguous
    vector over five rows of the sheet (its width is at least 33); p* (6,) and mu* (6,); and
    scratch: four (6, 6) and one (max(n, 6), 6) (ahead of the law, which has its own).
    """
    at = 84 + 3 * n
    width = sheet.shape[1]
    values = sheet.reshape(-1)[(at + 1) * width:(at + 1) * width + 153]
    return (sheet[at, 0:_FRAMES], values, sheet[at + 6, 0:6], sheet[at + 7, 0:6],
            sheet[at + 8:at + 14, 0:6], sheet[at + 14:at + 20, 0:6],
            sheet[at + 20:at + 26, 0:6], sheet[at + 26:at + 32, 0:6],
            sheet[at + 32:at + 32 + max(n, 6), 0:6])


@numba.njit(cache=True, nogil=True, inline="always")
def _views(sheet, n):
    """The arrays of a :class:`Workspace` of ``n`` joints, as views of its ``sheet``.

    In order: Lambda (6, 6), Jbar (n, 6), mu (6,), p (6,), state (33,), tau (n,), posture (n,),
    posture_kp (n,), gains (6, 12), scale (6,), params (8,), constraint, limits (2, n),
    J (6, n), h (6,), drives (2, n), and the scratch: the law's (6, 6), the EEDPs' and the
    limits' (2 n + 24, max(n, 6)), and four vectors (n,); then, after the free directions'
    scratch (:func:`_free_views`), the press row.
    """
    Lam = sheet[0:6, 0:6]
    Jbar = sheet[6:6 + n, 0:6]
    gains = sheet[6 + n:12 + n, 0:12]
    limits = sheet[12 + n:14 + n, 0:n]
    J = sheet[14 + n:20 + n, 0:n]
    drives = sheet[20 + n:22 + n, 0:n]
    law_work = sheet[22 + n:28 + n, 0:6]
    work = sheet[28 + n:52 + 3 * n, 0:max(n, 6)]
    at = 52 + 3 * n  # one row each from here
    return (Lam, Jbar, sheet[at, 0:6], sheet[at + 1, 0:6], sheet[at + 2, 0:_STATE],
            sheet[at + 3, 0:n], sheet[at + 4, 0:n], sheet[at + 5, 0:n], gains,
            sheet[at + 6, 0:6], sheet[at + 7, 0:_PARAMS],
            sheet[at + 8, 0:geometry.CONSTRAINT_ROW], limits, J, sheet[at + 9, 0:6], drives,
            law_work, work, sheet[at + 10, 0:n], sheet[at + 11, 0:n], sheet[at + 12, 0:n],
            sheet[at + 13, 0:n], sheet[at + 24, 0:_force.ROW])


@numba.njit(cache=True, nogil=True, inline="always")
def _free_views(sheet, n):
    """The scratch of :func:`slow_free_directions` in a :class:`Workspace`'s ``sheet``.

    basis (2, 3), H (2, n), G (2, n), rows (3, 4 n), c (2,).
    """
    at = 66 + 3 * n  # (after :func:`_views`' rows)
    return (sheet[at:at + 2, 0:3], sheet[at + 2:at + 4, 0:n], sheet[at + 4:at + 6, 0:n],
            sheet[at + 6:at + 9, 0:4 * n], sheet[at + 9, 0:2])


@numba.njit(cache=True, nogil=True, inline="always")
def _sensor_view(sheet, n):
    """The scratch of the sensed force's feed-forward while complying (7, 6): L, then y."""
    at = 77 + 3 * n  # (after the press row)
    return sheet[at:at + 7, 0:6]


# -- arrays by address ------------------------------------------------------------------------
# The approximated tick reads eight of Pinocchio's arrays, the buffer and its source: as
# arguments they would cost 0.1 us each (numba wraps every array it is handed), more than the
# approximation saves. They live as long as the controller (Pinocchio's data is its own, never
# reallocated), so the kernel is handed their addresses once, in one array, and views them.

@numba.extending.intrinsic
def _pointer(typingctx, address, kind):
    """A pointer to ``kind``'s numbers (a float64 or float32 array: only its type is read)."""
    target = numba.types.CPointer(kind.dtype)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(target))

    return target(address, kind), codegen


def address(array: np.ndarray, order: str) -> int:
    """The address of ``array``'s numbers, checked contiguous in ``order`` ('C' or 'F').

    Raises:
        ValueError: it is not (a view the kernels cannot read by address).
    """
    contiguous = array.flags.c_contiguous if order == "C" else array.flags.f_contiguous
    if not contiguous or array.dtype not in (np.float64, np.float32):
        raise ValueError(f"an array of shape {array.shape} is not {order}-contiguous numbers")
    return int(array.ctypes.data)


#: What the approximated tick's array of addresses holds, in order (:func:`addressed`).
ADDRESSES = ("J", "t_joint", "R_joint", "position", "R", "A", "b_minus_g", "g_hold",
             "buffer", "rows", "width", "source", "length")
_F64 = np.zeros(1)
_F32 = np.zeros(1, dtype=np.float32)


@numba.njit(cache=True, nogil=True, inline="always")
def addressed(addresses, n):
    """The arrays at ``addresses`` (:data:`ADDRESSES`), as views: ``n`` joints.

    Pinocchio's joint Jacobians (6, n), the tool joint's placement (3,) and (3, 3), the tool
    frame's (3,) and (3, 3), data.M (n, n), data.nle (n,) and data.g (n,) (Eigen's, in
    Fortran order), the buffer (rows, width) and the source's runtime array (float32).
    """
    f, f32 = _F64, _F32
    return (numba.farray(_pointer(addresses[0], f), (6, n)),
            numba.carray(_pointer(addresses[1], f), (3,)),
            numba.farray(_pointer(addresses[2], f), (3, 3)),
            numba.carray(_pointer(addresses[3], f), (3,)),
            numba.farray(_pointer(addresses[4], f), (3, 3)),
            numba.farray(_pointer(addresses[5], f), (n, n)),
            numba.carray(_pointer(addresses[6], f), (n,)),
            numba.carray(_pointer(addresses[7], f), (n,)),
            numba.carray(_pointer(addresses[8], f), (addresses[9], addresses[10])),
            numba.carray(_pointer(addresses[11], f32), (addresses[12],)))


class Workspace:
    r"""The arrays a tick reads and writes, allocated once, as views of one buffer.

    The compiled tick takes the buffer (:func:`packed_tick`), one argument where the arrays
    would be fifteen: a kernel call costs about 0.05-0.1 us per argument, as much as the
    arithmetic of a tick. The tick's scratch is in the buffer too, so that a tick allocates
    nothing.

    Attributes:
        buffer: the one buffer (a 2-d sheet) all the arrays below are views of.
        Lambda, Jbar, mu, p: the EEDPs, (6, 6), (n, 6), (6,), (6,).
        state: ``[e(6), de(6), F_m(6), F(6), x_dot(6), x_d(3)]``.
        tau: the commanded torques (n,).
        posture, posture_kp: the null-space posture (n,) and its stiffness per joint (n,).
        gains: ``[K_p | K_v]`` (6, 12).
        scale: the coordinate scale of the inertia cap (6,).
        params: ``[max_inertia, null_kv, hold, a_max, limit_eta, limit_range, period,
            hold_time, off_for]`` (:data:`MAX_INERTIA` ...): ``period`` [s] is the servo period
            the rate limits look ahead by; ``hold`` [m] and ``hold_time`` [s] how far off a
            compliance constraint, and for how long, the tool may be where the arm may not
            bring it back before the tick says STRAYED; ``off_for`` [s] how long it has been.
        constraint: the compliance constraint row (zeros: none).
        press: the PRESS row (:mod:`cosmos.control._force`; zeros: none).
        limits: the joint limits (2, n) [rad], lower then upper.
        J, h: the tool point's basic Jacobian (6, n) and :math:`\dot J \dot q` (6,).
        drives: the joints' rate limits [rad/s] and torque limits [N m] (2, n).
        work: the EEDPs' scratch (:func:`end_effector_dynamics`); the free directions' is
            after it (:func:`_free_views`).
        frames: the placements the approximated tick reads (:func:`approximated_views`).
    """

    def __init__(self, n: int) -> None:
        self.buffer = np.zeros(_shape(n))
        (self.Lambda, self.Jbar, self.mu, self.p, self.state, self.tau, self.posture,
         self.posture_kp, self.gains, self.scale, self.params, self.constraint, self.limits,
         self.J, self.h, self.drives, _, self.work, self.joint_work, _, _,
         _, self.press) = _views(self.buffer, n)
        self.frames = approximated_views(self.buffer, n)[0]
        self.scale[:] = 1.0
        self.drives[:] = np.inf
        self.params[PERIOD] = 1e-3


@numba.njit(cache=True, nogil=True, inline="always")
def _near_limit(q, limits, rho_0, n):
    """Whether a joint is within ``rho_0`` [rad] of one of its limits (``limits``: (2, n))."""
    for i in range(n):
        if min(q[i] - limits[0, i], limits[1, i] - q[i]) < rho_0:
            return True
    return False


@numba.njit(cache=True, nogil=True, inline="always")
def _packed(joint_jacobians, joint_jacobians_dot, support, A, b_minus_g, g_hold, position, R, q,
            dq, sp, m, given, buffer, n):
    """:func:`packed_tick` for ``n`` joints and ``m`` task coordinates.

    The tool's J and h, the exact EEDPs (unless ``given``: then Lambda, Jbar, mu and p are an
    approximation's, already in the buffer), the law (:func:`operational_law`), the joint
    limits' potential (:func:`cosmos.control._avoid.joint_limits`) and the joints' rate and
    torque limits (:func:`_limits`: complying, the free directions give way first). Returns
    the tick's status: REGULAR or CAPPED (REGULAR for given EEDPs), with SLOWED if the free
    directions gave way to the limits, LIMITED if the rest of the command had to, and STRAYED
    if, complying, the tool is off the constraint where the arm may not bring it back (capped
    at a singularity, the command LIMITED, or a joint within ``limit_range`` of its range's
    end, where the limit's potential pushes it off) by more than ``params[HOLD]`` for longer
    than ``params[HOLD_TIME]`` (``params[OFF_FOR]`` counts that time), or by more than
    :data:`_FAR` times it at once; or NOT_POSITIVE.
    """
    (_, _, _, _, _, _, _, _, _, _, _, _, _, J, h, _, _, _, _, _, _, _, _) = _views(buffer, n)
    point_jacobian(joint_jacobians, position, support, J)
    point_acceleration(joint_jacobians, joint_jacobians_dot, dq, position, support, h)
    return law_tick(A, b_minus_g, g_hold, position, R, q, dq, sp, m, given, buffer, n)


@numba.njit(cache=True, nogil=True)
def law_tick(A, b_minus_g, g_hold, position, R, q, dq, sp, m, given, buffer, n):
    """The tick of :func:`_packed` after the tool's J and h (in the buffer): EEDPs, law, limits.

    The exact EEDPs from ``A``, ``b_minus_g``, ``g_hold`` (unless ``given``), the law, the joint
    limits' potential, the rate and torque limits and the compliance's watch, as
    :func:`_packed` says. The approximated tick (:mod:`cosmos.control.approximation`) ends with
    it too, on the joint-space model its EEDPs imply.

    A compiled function of its own, called, not inlined: numba compiles it for the types of
    its arguments, and the six-joint ticks pass ``m`` and ``n`` as constants, so it is
    compiled for ``Literal[int](6)`` (and 3): its loops' bounds are constants as they were
    inlined. The exact and the approximated ticks of one task size then share one compiled
    law (numba's cache keeps it), where inlined each of the five kernels held its own copy,
    30-65 s of compiling each (numba's inlining copies the inlined code's IR block by block),
    for 2-4 % more on a tick (the call).
    """
    (Lam, Jbar, mu, p, state, tau, posture, posture_kp, gains, scale, params, constraint,
     limits, J, h, drives, law_work, work, u0, g0, qdd, part, press) = _views(buffer, n)
    status = REGULAR
    if not given:
        status = end_effector_dynamics(A, b_minus_g, g_hold, J, h, m, scale,
                                       params[MAX_INERTIA], Lam, Jbar, mu, p, work, n)
        if status == NOT_POSITIVE:
            return status
    LA = _scratch(work, n, m)[0]
    if given and not cholesky(A, n, LA):
        return NOT_POSITIVE
    operational_law(A, b_minus_g, J, h, position, R, q, dq, sp, gains, m, posture, posture_kp,
                    params[NULL_KV], status == CAPPED, Lam, Jbar, mu, p, state, tau,
                    constraint, press, params[PERIOD], params[A_MAX], law_work, u0, g0, n,
                    _sensor_view(buffer, n))
    _avoid.joint_limits(q, limits, A, params[LIMIT_ETA], params[LIMIT_RANGE], tau, n)
    if params[A_MAX] == 0.0:  # (with obstacles about, :func:`limit_packed` runs after their push)
        status |= _limits(A, b_minus_g, dq, m, buffer, n)
    if constraint[0] != 0.0:
        off = math.sqrt(state[0] * state[0] + state[1] * state[1] + state[2] * state[2])
        hold = params[HOLD]
        if off > hold and (status & (CAPPED | LIMITED)
                           or _near_limit(q, limits, params[LIMIT_RANGE], n)):
            params[OFF_FOR] += params[PERIOD]
            if off > _FAR * hold or params[OFF_FOR] > params[HOLD_TIME]:
                status |= STRAYED
        else:
            params[OFF_FOR] = 0.0
    return status


@numba.njit(cache=True, nogil=True, inline="always")
def _limits(A, b_minus_g, dq, m, buffer, n):
    """The joints' limits on the tick's torques: the free directions first, then the rest.

    Complying, :func:`slow_free_directions`; then :func:`limit_command`, the last safeguard,
    which finds nothing to do where the free directions brought the command within the limits.
    Returns the flags SLOWED and LIMITED (:func:`slow_free_directions`), or 0.
    """
    (Lam, _, _, _, state, tau, _, _, _, scale, params, constraint, _, J, _, drives, law_work,
     work, _, _, qdd, part, _) = _views(buffer, n)
    LA, _, S, _, a, V = _scratch(work, n, m)
    F_m = state[12:18]
    status = 0
    if constraint[0] != 0.0:
        basis, H, G, rows, c = _free_views(buffer, n)
        status = slow_free_directions(A, b_minus_g, J, Lam, F_m, law_work[0:3, 0:3], m, dq,
                                      drives[0], drives[1], params[PERIOD], tau, LA, qdd,
                                      basis, H, G, rows, c, n)
    if limit_command(A, b_minus_g, J, Lam, F_m, scale, m, dq, drives[0], drives[1],
                     params[PERIOD], tau, LA, qdd, part, S, a, V, n):
        status |= LIMITED
    return status


@numba.njit(cache=True, nogil=True)
def limit_packed(A, b_minus_g, dq, m, buffer):
    """The joints' limits (:func:`_limits`) on a :class:`Workspace`'s buffer, after its tick.

    With obstacles about the tick leaves the limits out, and the controller calls this once the
    obstacles' repulsion is in the torques, so that the limits bound the whole command (and
    shed the law's part before the repulsion's). Returns the flags SLOWED and LIMITED, or 0.
    """
    return _limits(A, b_minus_g, dq, m, buffer, dq.size)


@numba.njit(cache=True, nogil=True)
def packed_tick(joint_jacobians, joint_jacobians_dot, support, A, b_minus_g, g_hold, position, R,
                q, dq, sp, m, given, buffer):
    """One tick on a :class:`Workspace`'s buffer, the tool's J and h made with it.

    ``J`` and ``h`` (in the buffer) are made from Pinocchio's joint Jacobians and their time
    derivatives (:mod:`cosmos.control._kinematics`); the EEDPs are computed exactly for ``m``
    task coordinates, or, if ``given``, taken as they are in the buffer (an approximation's,
    for a pose task). The other arguments are Pinocchio's arrays, the caller's state and
    set-point, and the buffer, which live as long as the controller, so that the call's
    arguments are built once. Returns the tick's status (:func:`_packed`). For any arm; see
    :func:`tick_kernel` for the six-joint ones.
    """
    return _packed(joint_jacobians, joint_jacobians_dot, support, A, b_minus_g, g_hold,
                   position, R, q, dq, sp, m, given, buffer, q.size)


@numba.njit(cache=True, nogil=True)
def _pose_tick6(joint_jacobians, joint_jacobians_dot, support, A, b_minus_g, g_hold, position, R,
                q, dq, sp, m, given, buffer):
    """:func:`packed_tick` for six joints and a pose task (``m`` = 6), its bounds constant."""
    return _packed(joint_jacobians, joint_jacobians_dot, support, A, b_minus_g, g_hold,
                   position, R, q, dq, sp, 6, given, buffer, 6)


@numba.njit(cache=True, nogil=True)
def _position_tick6(joint_jacobians, joint_jacobians_dot, support, A, b_minus_g, g_hold,
                    position, R, q, dq, sp, m, given, buffer):
    """:func:`packed_tick` for six joints and a position task (``m`` = 3), its bounds constant."""
    return _packed(joint_jacobians, joint_jacobians_dot, support, A, b_minus_g, g_hold,
                   position, R, q, dq, sp, 3, given, buffer, 6)


def tick_kernel(n: int, m: int) -> Any:
    """The compiled tick (:func:`packed_tick`'s arguments) for ``n`` joints and ``m`` coordinates.

    For six joints (the PUMA) a kernel with the joint count and the task size as constants, so
    that the compiler knows every loop's bound (about 25 % faster): they reach the law
    (:func:`law_tick`, compiled for them) as literal types. Each is a separate kernel, compiled
    (or loaded from numba's cache) when first used.
    """
    if n == 6:
        return _pose_tick6 if m == 6 else _position_tick6
    return packed_tick
