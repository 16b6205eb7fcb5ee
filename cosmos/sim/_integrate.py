"""Compiled arithmetic of the simulator's step (numba): saturation, friction, integration, stops."""

from __future__ import annotations

import math

from cosmos._compiled import numba


@numba.njit(cache=True, nogil=True)
def saturate(tau, torques):
    """Saturate ``tau`` and add the held contact torque; False if a torque is NaN or infinite.

    ``torques`` (4, n) holds the rows: the limits, the contact torque held over the period
    (:math:`J_p^T F`), and the outputs: ``tau`` clipped to ``[-limit, limit]`` (what the
    actuators apply), and that plus the contact torque (what drives the arm). One argument
    where there would be five (a compiled call costs about 0.1 us an argument).
    """
    for i in range(tau.size):
        if not math.isfinite(tau[i]):
            return False
        limit = torques[0, i]
        applied = min(max(tau[i], -limit), limit)
        torques[2, i] = applied
        torques[3, i] = applied + torques[1, i]
    return True


@numba.njit(cache=True, nogil=True)
def friction(dq, viscous, coulomb, velocity_scale, tau_in, out):
    """``out = tau_in - B dq - Tc(dq) tanh(dq / v_s)``: viscous and smoothed Coulomb friction.

    ``coulomb`` (n, 2) holds the Coulomb torque for positive and for negative motion.
    """
    for i in range(dq.size):
        smooth = math.tanh(dq[i] / velocity_scale)
        level = coulomb[i, 0] if smooth > 0.0 else -coulomb[i, 1]
        out[i] = tau_in[i] - viscous[i] * dq[i] - level * smooth


@numba.njit(cache=True, nogil=True)
def integrate(state, ddq, dt, max_rate):
    """One semi-implicit Euler step with hard stops at the joint limits.

    ``state`` (5, n) holds the rows ``q``, ``dq`` (updated in place), the lower and upper
    joint limits, and ``q`` as it was before the step (written): one argument where there
    would be five, since a compiled call costs about 0.1 us per argument. ``dq += ddq dt;
    q += dq dt``; a joint that passes a limit is put back on it and its velocity into the
    limit removed (an inelastic stop).

    Returns:
        False, leaving ``q`` and ``dq`` untouched, if ``ddq`` is not finite or the new rate
        of some joint exceeds ``max_rate`` [rad/s] (the state has blown up); True otherwise.
    """
    n = state.shape[1]
    for i in range(n):
        rate = state[1, i] + ddq[i] * dt
        if not (math.isfinite(rate) and abs(rate) <= max_rate):
            return False
    for i in range(n):
        rate = state[1, i] + ddq[i] * dt
        state[4, i] = state[0, i]
        angle = state[0, i] + rate * dt
        if angle < state[2, i]:
            angle = state[2, i]
            rate = max(rate, 0.0)
        elif angle > state[3, i]:
            angle = state[3, i]
            rate = min(rate, 0.0)
        state[0, i] = angle
        state[1, i] = rate
    return True
