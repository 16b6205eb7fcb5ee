r"""The simulated arm: forward dynamics of eq. (4) integrated at a fixed step.

.. math:: A(q)\ddot q + b(q,\dot q) - g(q) = \Gamma_{sat} + J_{tool}^T F_{ext} - \Gamma_{friction}

Each call of :meth:`Simulator.step` holds the commanded torque for one servo period (a
zero-order hold, as a real torque interface does) and integrates the arm over that period in
``substeps`` fixed steps of semi-implicit Euler, with Pinocchio's articulated-body algorithm
for :math:`\ddot q` (rotor inertia included as the model's armature). The torque is saturated
at the actuators' limits; the joints meet hard stops at their limits (an inelastic contact:
the position is held at the stop and the velocity into it removed). Friction (viscous and
Coulomb, reflected through the gears) is modelled when ``friction=True``; it is off by
default because the controller's model, like the paper's, has none.

Simulated time advances only with :meth:`step`; it has no relation to wall time.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from cosmos import _checks
from cosmos._compiled import specialised
from cosmos.errors import ArgumentError, SimulationError
from cosmos.robot import Robot
from cosmos.sim import _integrate

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_WORLD = pin.Convention.WORLD  # (the same accelerations as the default, about 6 % faster here)


class Simulator:
    """A simulated manipulator with a torque interface.

    Args:
        robot: the robot to simulate (the simulator keeps its own copy of its model).
        dt: integration step [s].
        period: servo period [s] that one :meth:`step` advances; a whole number of ``dt``.
        q0: initial joint angles (n,) [rad]; default: the ``home`` posture.
        friction: model the joints' viscous and Coulomb friction.
        friction_velocity: velocity scale [rad/s] over which Coulomb friction is smoothed.
        max_rate: a joint rate [rad/s] above which the state counts as blown up.

    Attributes:
        t: simulated time [s].
        q: joint angles (n,) [rad] (read only: use :meth:`reset` to set them).
        dq: joint rates (n,) [rad/s].
        tau: the torque applied in the last step, after saturation (n,) [N m].
        force: the external force on the tool point (3,) [N], base frame.
    """

    def __init__(self, robot: Robot, dt: float = 5e-4, period: float = 1e-3,
                 q0: npt.ArrayLike | None = None, *, friction: bool = False,
                 friction_velocity: float = 0.01, max_rate: float = 100.0) -> None:
        self.robot = robot.copy()
        self.model = self.robot.model
        self.data = self.model.createData()
        self.friction = bool(friction)
        self.friction_velocity = _checks.positive("friction_velocity", friction_velocity)
        n = self.robot.nv
        # q, dq and the joint limits as the rows of one array, the integrator's one argument.
        self._state = np.zeros((4, n))
        self.q = self._state[0]
        self.dq = self._state[1]
        self._state[2], self._state[3] = self.robot.lower, self.robot.upper
        self._arrays = (self.model, self.data, self.q, self.dq, self._state)
        self._commanded: np.ndarray | None = None  # the torque array last checked
        self._saturate: Any = None  # the saturation compiled for it
        self.tau = np.zeros(n)
        self.force = np.zeros(3)
        self._tau_total = np.zeros(n)
        self._limit = self.robot.torque_limit
        self._viscous = self.robot.viscous_friction
        self._coulomb = np.ascontiguousarray(self.robot.coulomb_friction)
        self.max_rate = _checks.positive("max_rate", max_rate)
        self.t = 0.0
        self.set_timing(dt, period)
        self.reset(self.robot.posture("home") if q0 is None else q0)
        # Numba loads a compiled kernel from its cache at its first use, milliseconds each:
        # done here rather than during the first servo period (saturate and friction on
        # scratch outputs; the integrator's compiled function taken for the step's own types).
        _integrate.saturate(self.tau, self._limit, self._tau_total)
        ddq = pin.aba(self.model, self.data, self.q, self.dq, self.tau, _WORLD)
        self._integrate = specialised(_integrate.integrate, self._state, ddq, self.dt,
                                      self.max_rate)  # (always given these types)
        if self.friction:
            _integrate.friction(self.dq, self._viscous, self._coulomb, self.friction_velocity,
                                self.tau, self._tau_total.copy())

    def set_timing(self, dt: float, period: float) -> None:
        """Integrate at ``dt`` [s] with ``period`` [s] per :meth:`step` (a multiple of ``dt``)."""
        dt = _checks.positive("dt", dt)
        period = _checks.positive("period", period)
        substeps = round(period / dt)
        if substeps < 1 or abs(substeps * dt - period) > 1e-9 * period:
            raise ArgumentError(
                "period", f"a whole number of integration steps dt = {dt:g} s", f"{period:g} s")
        self.dt, self.period = dt, period
        self._substeps = range(substeps)

    @property
    def substeps(self) -> int:
        """Integration steps per :meth:`step` (set with :meth:`set_timing`)."""
        return len(self._substeps)

    def reset(self, q: npt.ArrayLike, dq: npt.ArrayLike | None = None, t: float = 0.0) -> None:
        """Put the arm at ``q`` (n,) [rad] with rates ``dq`` (default: at rest) at time ``t``."""
        self.q[:] = self.robot.check_configuration(q, "q")
        self.dq[:] = 0.0 if dq is None else _checks.vector("dq", dq, self.robot.nv)
        self.tau[:] = 0.0
        self.force[:] = 0.0
        self._pushing = False
        self.t = float(t)

    def set_tool(self, offset_flange: npt.ArrayLike) -> None:
        """Apply external forces at ``offset_flange`` (3,) [m] in the flange frame from now on."""
        self.robot.set_tool(offset_flange)

    def apply_force(self, force_world: npt.ArrayLike) -> None:
        """Push the tool point with ``force_world`` (3,) [N], base frame, until changed."""
        self.force[:] = _checks.vector("force", force_world, 3)
        self._pushing = bool(self.force.any())

    def step(self, tau: np.ndarray) -> None:
        """Apply ``tau`` (n,) [N m] for one servo period, saturated at the torque limits.

        Raises:
            SimulationError: if the state blows up (a non-finite acceleration, or a joint rate
                above ``max_rate``); the message gives the time and the state, and the arm is
                left in the last finite state.
        """
        applied = self.tau
        if tau is not self._commanded:  # (the servo loop gives the same array every tick)
            self._take_command(tau)
        if not self._saturate(tau, self._limit, applied):
            raise SimulationError(f"the torque command is not finite at t = {self.t:.4f} s: "
                                  f"{np.asarray(tau).tolist()} N m")
        if self._pushing or self.friction:
            self._step_with_forces()
        else:  # (the servo loop's usual case, kept to the two calls per integration step)
            model, data, q, dq, state = self._arrays
            dt, max_rate, integrate, aba = self.dt, self.max_rate, self._integrate, pin.aba
            for _ in self._substeps:
                if not integrate(state, aba(model, data, q, dq, applied, _WORLD), dt, max_rate):
                    self._blown_up(applied)
        self.t += self.period

    def _take_command(self, tau: np.ndarray) -> None:
        """Check a torque array given for the first time, and compile the saturation for it."""
        if not isinstance(tau, np.ndarray) or tau.shape != self.tau.shape:
            shape = tau.shape if isinstance(tau, np.ndarray) else type(tau).__name__
            raise ArgumentError("tau", f"a vector of {self.tau.size} torques", f"shape {shape}")
        self._saturate = specialised(_integrate.saturate, tau, self._limit, self.tau)
        self._commanded = tau

    def _step_with_forces(self) -> None:
        """One servo period with an external force or friction added to the saturated torque."""
        model, data, q, dq, state = self._arrays
        applied = self._tau_total
        for _ in self._substeps:
            applied[:] = self.tau
            if self._pushing:
                J = pin.computeFrameJacobian(model, data, q, self.robot.tool_frame, _LWA)
                applied += J[:3].T @ self.force  # + J^T F_ext, eq. (4)
            if self.friction:
                _integrate.friction(dq, self._viscous, self._coulomb, self.friction_velocity,
                                    applied, applied)
            if not self._integrate(state, pin.aba(model, data, q, dq, applied, _WORLD), self.dt,
                                   self.max_rate):
                self._blown_up(applied)

    def _blown_up(self, applied: np.ndarray) -> None:
        """Raise the error of a step that would blow the state up (q, dq are the last finite)."""
        ddq = pin.aba(self.model, self.data, self.q, self.dq, applied, _WORLD)
        raise SimulationError(
            f"the simulated arm blew up at t = {self.t:.4f} s: joint accelerations "
            f"{np.round(ddq, 3).tolist()} rad/s^2 at q = {np.round(self.q, 4).tolist()} rad, "
            f"dq = {np.round(self.dq, 4).tolist()} rad/s, under the torque "
            f"{np.round(self.tau, 3).tolist()} N m")

    def tool_pose(self) -> pin.SE3:
        """The tool point's pose in the base frame."""
        return self.robot.tool_placement(self.q, self.data)

    def tool_velocity(self) -> np.ndarray:
        """The tool point's twist ``(v, omega)`` (6,) [m/s, rad/s], base frame."""
        pin.forwardKinematics(self.model, self.data, self.q, self.dq)
        return pin.getFrameVelocity(self.model, self.data, self.robot.tool_frame, _LWA).vector
