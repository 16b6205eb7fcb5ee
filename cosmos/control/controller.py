r"""The operational-space controller: decoupled end-effector motion, sections 5, 7, 8 and 13.

At each servo tick the controller reads the arm's state ``(q, dq)`` and a set-point and returns
joint torques. It knows nothing of where the state comes from (a simulator or a real arm's
encoders) nor of the language that produced the set-point.

For a Cartesian task of ``m`` coordinates (6: pose; 3: position only),

.. math::
    F_m = \ddot x_d - K_p (x - x_d) - K_v (\dot x - \dot x_d)       \quad \text{(Figure 1)} \\
    F = \Lambda F_m + \mu - p                                       \quad (17) \\
    \Gamma = J^T F + (I - J^T \bar J^T)\,\Gamma_0                   \quad (16),\ \text{section 13}

with the orientation error taken from Euler parameters (:mod:`cosmos.control.orientation`)
and :math:`\Lambda, \mu, p, \bar J` from :class:`cosmos.control.eedp.ExactEEDP`.
:math:`\Gamma_0 = A u_0 + b - g` acts only where the task does not reach, through the
dynamically consistent projector: in the redundant case (position only) it holds the wrist,
:math:`u_0 = -K_{p0}(q - q_0) - k_{v0}\dot q` with :math:`K_{p0}` acting on the wrist joints
only (a posture error on the arm joints would be traded against the wrist's, and leave the
wrist turned; on the wrist alone, the equilibrium is the wrist back at :math:`q_0`); near a
singularity of a pose task it adds the
joint-space dissipation of eqs. (34)-(37), :math:`u_0 = -k_{v0} \dot q`, in the directions
whose inertia was capped. For a non-singular pose task :math:`J^T \bar J^T = I` and the term
vanishes, so it is not computed.

Joint-space tasks (set-up postures) use the computed-torque law
:math:`\Gamma = A(\ddot q_d - K_p (q - q_d) - K_v(\dot q - \dot q_d)) + b - g`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from cosmos import _checks
from cosmos.control import _law
from cosmos.control.eedp import ExactEEDP
from cosmos.control.setpoint import Gains, SetPoint, TaskMode
from cosmos.robot import Robot


class OperationalSpaceController:
    r"""Operational-space control of a robot's tool point.

    Args:
        robot: the robot; the controller keeps its own copy of the model, so its tool point
            is set with :meth:`set_tool`.
        gains: the gains of :math:`F_m` (default: :math:`K_p = 400\,s^{-2}`, critical damping).
        null_kp: posture stiffness of the wrist joints in the null space of a redundant task
            [1/s^2].
        null_kv: joint damping in the null space and at singularities [1/s].
        max_inertia: cap on the task inertia near singularities [kg] (scaled units).
        orientation_length: length [m] that scales rotations against translations.

    Attributes:
        eedp: the end-effector dynamic parameters of the last tick (:class:`ExactEEDP`).
        tau: the last commanded joint torques (n,) [N m], before any saturation.
        error: the last Cartesian error ``(x - x_d, dtheta)`` (6,) [m, rad].
        error_rate: the last error rate (6,) [m/s, rad/s].
        tool_velocity: the last tool twist ``(v, omega)`` (6,) [m/s, rad/s].
    """

    def __init__(self, robot: Robot, gains: Gains | None = None, *, null_kp: float = 100.0,
                 null_kv: float = 20.0, max_inertia: float = 200.0,
                 orientation_length: float = 0.1) -> None:
        self.robot = robot.copy()
        n = self.robot.nv
        self._ws = _law.Workspace(n)
        self.eedp = ExactEEDP(self.robot, _checks.positive("max_inertia", max_inertia),
                              _checks.positive("orientation_length", orientation_length),
                              self._ws)
        wrist = np.zeros(n)
        wrist[3:] = 1.0  # a spherical wrist: the joints after the third
        self._ws.posture_kp[:] = _checks.positive("null_kp", null_kp, allow_zero=True) * wrist
        self._ws.params[_law.NULL_KV] = _checks.positive("null_kv", null_kv, allow_zero=True)
        self._ws.posture[:] = self.robot.posture("home")
        self.tau = self._ws.tau
        self.error = self._ws.state[0:6]
        self.error_rate = self._ws.state[6:12]
        self.tool_velocity = self._ws.state[24:30]
        self.set_gains(gains if gains is not None else Gains())

    @property
    def posture(self) -> np.ndarray:
        """The posture (n,) [rad] held in the null space of a redundant task."""
        return self._ws.posture

    def set_tool(self, offset_flange: npt.ArrayLike) -> None:
        """Control the point ``offset_flange`` (3,) [m] of the flange frame from now on."""
        self.robot.set_tool(offset_flange)

    def set_posture(self, q_rest: npt.ArrayLike) -> None:
        """Posture ``q_rest`` (n,) [rad] held in the null space of a redundant task."""
        self._ws.posture[:] = self.robot.check_configuration(q_rest, "posture")

    def set_gains(self, gains: Gains) -> None:
        """Use ``gains`` from the next tick on."""
        self.gains = gains
        self._ws.gains[:] = np.hstack([gains.kp, gains.kv])

    def command(self, q: np.ndarray, dq: np.ndarray, setpoint: SetPoint,
                mode: TaskMode = TaskMode.POSE) -> np.ndarray:
        """Joint torques (n,) [N m] that servo the task ``mode`` to ``setpoint`` at ``(q, dq)``.

        ``q`` and ``dq`` are trusted (the servo loop's own arrays); validate them at the
        edge with :meth:`Robot.check_configuration` if they come from elsewhere.
        """
        eedp = self.eedp
        if mode is TaskMode.JOINT:
            eedp.kinematics(q, dq)
            _law.joint_law(eedp.A, eedp.b_minus_g, q, dq, setpoint.joints,
                           self.gains.joint_kp, self.gains.joint_kv, self.tau)
            return self.tau
        m = 6 if mode is TaskMode.POSE else 3
        eedp.kinematics(q, dq)
        ws = self._ws
        status = _law.exact_tick(eedp.A, eedp.b_minus_g, eedp.gravity_torque, eedp.J, eedp.h,
                                 eedp.position, eedp.rotation, q, dq, setpoint.cartesian, m,
                                 ws.scale, ws.params, ws.Lambda, ws.Jbar, ws.mu, ws.p, ws.gains,
                                 ws.posture, ws.posture_kp, ws.state, ws.tau)
        eedp.settle(status, m, q)
        return self.tau
