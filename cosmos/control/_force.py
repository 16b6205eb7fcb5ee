r"""Force control along one direction, motion control across it: the kernel of PRESS.

Khatib's unified approach to motion and force control (the sequel of the paper, 1987) splits
the operational coordinates with a selection matrix: :math:`\Omega` selects the directions
whose motion is servoed, :math:`\tilde\Omega = I - \Omega` those whose force is, and one law
drives both,

.. math:: F = \Lambda(x)\,\Omega F^*_m + \tilde\Omega F^*_f + \mu(x, \dot x) - p(x).

Here the force is regulated along one unit direction :math:`d` of the position (the force the
tool applies to what it touches is :math:`f d`), so :math:`\tilde\Omega = d d^T` on the
linear rows and :math:`\Omega = I - d d^T` there, the orientation all motion. The motion part
is the decoupled servo of eq. (17) with :math:`d`'s part taken out of :math:`F^*_m` (and of
the error it is made from, so that a move's completion is judged across :math:`d` only);
:math:`\Lambda` still couples it, which is what keeps the accelerations across :math:`d`
from pushing along it. The force part, a force along :math:`d` [N], is

.. math:: F^*_f = f + k_i \int (f - f_s)\,dt - \Lambda_{dd}\, k_{vf}\, d^T \dot x,

with :math:`f_s = -d^T F_s` the force the tool applies as the wrist sensor measures it
(:math:`F_s`, the force on the tool, base frame) and :math:`\Lambda_{dd} = d^T \Lambda d` the
end effector's inertia along :math:`d`. With the force fed forward, :math:`\mu - p`
compensating the arm, and a surface of stiffness :math:`k` (penetration :math:`\delta`,
:math:`f_s = k \delta`), the motion along :math:`d` is

.. math:: \Lambda_{dd}\,\ddot\delta + \Lambda_{dd} k_{vf}\,\dot\delta + k\,\delta
          = f + k_i \int (f - f_s)\,dt,

a spring of the surface's own stiffness on the end effector's inertia, damped actively: its
natural frequency is :math:`\omega = \sqrt{k / \Lambda_{dd}}`, 31 rad/s on a 5 000 N/m
surface and 200 rad/s on a 200 000 N/m one (with :math:`\Lambda_{dd}` of 5 kg). No force
gain on :math:`f - f_s` multiplies :math:`k` (a proportional gain :math:`k_f` would make
the stiffness :math:`(1 + k_f) k`, and the stiffest surface's frequency past what a 1 kHz
servo samples well), and the damping is scheduled on the surface's stiffness and the inertia
of the tick, :math:`k_{vf} = 2 \zeta \omega` with :math:`\zeta` = :data:`ZETA`, so that the
response has the same shape on every surface: an overshoot of :math:`e^{-\pi\zeta /
\sqrt{1 - \zeta^2}}` (1.5 % at 0.8) and a settling time of about :math:`4 / (\zeta \omega)`,
0.16 s on the softest surface. :math:`k_{vf}` is bounded by half the servo rate (the sampled
damping must not reverse the motion within a period). The integral (:data:`KI`, bounded)
takes out what the model leaves: the joints' friction, the sensor's view of a push.

Before the tool touches anything (the sensed force along :math:`d` under
:data:`CONTACT_FORCE`), :math:`F^*_f = \Lambda_{dd} k_a (v_a - d^T \dot x)` servoes the
speed along :math:`d` to the approach speed :math:`v_a`, so the tool comes onto the surface
slowly and the force loop starts from a touch at that speed.

The state of a PRESS is a row of :data:`ROW` floats (its layout below), which the controller
fills and the tick reads and updates (the integral, the touch).
"""

from __future__ import annotations

import math

from cosmos._compiled import numba

#: Layout of a press row.
ON = 0  # 1 while pressing
DIRECTION = slice(1, 4)  # d, unit, base frame
FORCE = 4  # f [N], > 0: the force the tool applies along d
STIFFNESS = 5  # k [N/m], the surface's, for the damping
INTEGRAL = 6  # k_i times the integral of the force error [N]
TOUCHED = 7  # 1 once the tool has touched (the force loop runs)
SENSED = slice(8, 11)  # the wrist sensor's force on the tool [N], base frame, this tick
APPLIED = 11  # output: f_s, the force the tool applies along d [N]
COMMAND = 12  # output: F*_f [N]
APPROACH = 13  # v_a [m/s]
ROW = 14

#: The damping ratio of the force loop.
ZETA = 0.8
#: The force loop's least natural frequency [rad/s]: on a surface too soft for it the force
#: error is fed back with the gain that brings the loop up to it.
OMEGA_MIN = 40.0
#: The integral gain [1/s] of the force error.
KI = 5.0
#: The approach's speed gain [1/s].
KA = 30.0
#: The approach speed [m/s]: a touch at it meets a 200 000 N/m surface with a transient of
#: v sqrt(k Lambda_dd), 10 N for 5 kg.
APPROACH_SPEED = 0.01
#: The sensed force along d [N] at which the tool counts as touching.
CONTACT_FORCE = 2.0


@numba.njit(cache=True, nogil=True, inline="always")
def select(press, Lam, e, de, F_m, xdot, period):
    r"""Take :math:`d`'s part out of the motion (:math:`\Omega`) and return :math:`F^*_f` [N].

    Args:
        press: the press row (:data:`ROW`); its integral, touch and outputs are updated.
        Lam: :math:`\Lambda` (6, 6) of this tick (its linear block is used).
        e: the Cartesian error (6,), its linear part projected in place.
        de: the error rate (6,), the same.
        F_m: the motion command (6,), the same.
        xdot: the tool's twist (6,) [m/s, rad/s].
        period: the servo period [s].
    """
    d0, d1, d2 = press[1], press[2], press[3]
    for vector in (e, de, F_m):
        s = vector[0] * d0 + vector[1] * d1 + vector[2] * d2
        vector[0] -= s * d0
        vector[1] -= s * d1
        vector[2] -= s * d2
    lam = 0.0
    for i in range(3):
        row = Lam[i, 0] * d0 + Lam[i, 1] * d1 + Lam[i, 2] * d2
        lam += press[1 + i] * row
    speed = xdot[0] * d0 + xdot[1] * d1 + xdot[2] * d2
    applied = -(press[8] * d0 + press[9] * d1 + press[10] * d2)
    press[APPLIED] = applied
    force = press[FORCE]
    if press[TOUCHED] == 0.0 and applied > CONTACT_FORCE:
        press[TOUCHED] = 1.0
    if press[TOUCHED] == 0.0:
        command = lam * KA * (press[APPROACH] - speed)
    else:
        omega = math.sqrt(press[STIFFNESS] / lam)
        gain = 0.0  # k_f: on a soft surface, enough to bring the loop up to OMEGA_MIN
        if omega < OMEGA_MIN:
            gain = (OMEGA_MIN / omega) ** 2 - 1.0
            omega = OMEGA_MIN
        kv = min(2.0 * ZETA * omega, 0.5 / period)
        bound = 0.5 * force + 5.0
        error = force - applied
        integral = press[INTEGRAL] + KI * (1.0 + gain) * error * period
        integral = min(max(integral, -bound), bound)
        press[INTEGRAL] = integral
        command = force + gain * error + integral - lam * kv * speed
    press[COMMAND] = command
    return command
