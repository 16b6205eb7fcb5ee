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

Singularities are not handled as the paper does (it decouples the singular direction *at* the
singular configuration): the task inertia is capped at :data:`MAX_INERTIA` (10^5 kg, scaled),
so that for the PUMA the decoupling is exact until 2 deg from the straight elbow or from
q5 = 0, and where the exact command would take a joint past its rate limit or its torque limit
it is brought within them (:func:`cosmos.control._law.limit_command`; :attr:`limited` says
when). docs/controller.md says why.

Joint-space tasks (set-up postures) use the computed-torque law
:math:`\Gamma = A(\ddot q_d - K_p (q - q_d) - K_v(\dot q - \dot q_d)) + b - g`.

Compliance (section 15): with a constraint set (a line, a plane, a circle or a sphere), the
position set-point is the constraint's point nearest to the tool at every tick, and a
selection acts on :math:`F_m` inside :math:`\Lambda F_m + \mu - p`: the directions normal to
the constraint are servoed (with the acceleration that keeps the tool on a curved constraint
as feed-forward), the tangent ones only damped, at the constraint row's damping (COMPLY's
DAMPING). The orientation stays servoed. Where the command would take a joint past its rate or
torque limit, the free directions give way first (:func:`cosmos.control._law.slow_free_directions`:
the least change of their acceleration that keeps every joint within its limits; :attr:`slowed`
says when), so that the stiff ones keep their decoupled command. Where the arm cannot keep the
tool on the constraint (at a singularity, at limits the free directions cannot meet alone, near
a joint's limit) :meth:`OperationalSpaceController.command` lets it go
and raises :class:`ComplianceLost`.

Obstacles (section 14) and joint limits add the repulsion of their potential fields
(:mod:`cosmos.control._avoid`); while obstacles are about, the linear part of :math:`F_m` (the
goal's attraction) is bounded, so that near an obstacle the repulsion wins.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from cosmos import _checks
from cosmos._compiled import specialised
from cosmos.control import _avoid, _force, _law, approximation
from cosmos.control import geometry as G
from cosmos.control.eedp import ExactEEDP
from cosmos.control.obstacles import ObstacleField
from cosmos.control.setpoint import Gains, SetPoint, TaskMode
from cosmos.errors import ArgumentError, CosmosError
from cosmos.robot import Robot

_NAN = float("nan")
# (an Enum member read from its class costs 0.2 us here, a module name 0.01 us)
_POSE, _POSITION, _JOINT = TaskMode.POSE, TaskMode.POSITION, TaskMode.JOINT
_OUTSIDE, _CAPPED, _LIMITED, _SLOWED, _STRAYED = (
    _law.OUTSIDE, _law.CAPPED, _law.LIMITED, _law.SLOWED, _law.STRAYED)

#: The cap on the task's effective inertias near a singularity [kg], scaled units. Below it the
#: decoupling is exact: for the PUMA 560, wherever the elbow is at least 2 deg from straight
#: and |q5| at least 2 deg (the other one beyond 15 deg), or both at least 4 deg
#: (docs/controller.md; tests/test_controller.py measures it).
MAX_INERTIA = 1e5
#: The cap on the inertia of a link's point that an obstacle repels [kg]: the repulsion is a
#: potential's, with no decoupling to keep, and a point that two joints move (the upper arm's)
#: is always near singular.
POINT_MAX_INERTIA = 200.0
#: Why an operational-space tick on an approximation fell back to the exact EEDPs (the keys of
#: :attr:`OperationalSpaceController.fallback_reasons`): the configuration outside the
#: approximation's domain, or the joint-space inertia its EEDPs imply not positive definite.
OUTSIDE, INDEFINITE = "outside its domain", "its inertia not positive definite"
FALLBACK_REASONS = (OUTSIDE, INDEFINITE)
#: A joint's rate limit for the controller when the model gives none [rad/s].
JOINT_RATE = 2.5
#: The share of the model's joint speed limits (``model.velocityLimit``) that the controller
#: keeps the joints under, so that a protective stop at the limits themselves does not trip.
RATE_SHARE = 0.95


def _doubles(force: Any) -> memoryview | None:
    """A memoryview of a sensor's reading, if it is three contiguous doubles; else None."""
    if (isinstance(force, np.ndarray) and force.dtype == np.float64 and force.shape == (3,)
            and force.flags.c_contiguous):
        return memoryview(force)  # type: ignore[arg-type]  # (numpy has the buffer protocol)
    return None

class ComplianceLost(CosmosError):
    """The arm cannot hold the tool on its compliance constraint (it has let the constraint go).

    Attributes:
        off: how far the tool is off the constraint [m].
        reason: what holds the arm back, in words.
    """

    def __init__(self, off: float, reason: str) -> None:
        self.off, self.reason = off, reason
        super().__init__(f"the arm cannot hold the tool on the compliance constraint: it is "
                         f"{off * 1e3:.1f} mm off it, {reason}; the arm holds where it is")


class OperationalSpaceController:
    r"""Operational-space control of a robot's tool point.

    Args:
        robot: the robot; the controller keeps its own copy of the model, so its tool point
            is set with :meth:`set_tool`.
        gains: the gains of :math:`F_m` (default: :math:`K_p = 400\,s^{-2}`, critical damping).
        null_kp: posture stiffness in the null space of a redundant task [1/s^2]: of every
            joint on an arm of more than six, of the wrist joints (after the third) on a
            six-joint arm (whose null space is the wrist's in a position-only task).
        null_kv: joint damping in the null space and at singularities [1/s].
        max_inertia: cap on the task inertia near singularities [kg] (scaled units).
        orientation_length: length [m] that scales rotations against translations.
        eta: gain of the obstacles' potential [m^4/s^2]: the repulsion
            :math:`\eta (1/\rho - 1/\rho_0) / \rho^2` is an acceleration [m/s^2].
        attraction: bound on the goal's linear acceleration command while obstacles are
            about [m/s^2].
        limit_eta: gain of the joint limits' potential [rad^4/s^2] (its repulsion is a
            joint acceleration [rad/s^2]).
        limit_range: distance from a joint limit at which its potential starts [rad].
        point_max_inertia: cap on the inertia of the points that obstacles repel [kg].
        joint_rate: the joints' rate limits [rad/s] (a number or (n,)); None: a share
            (:data:`RATE_SHARE`) of the model's speed limits, or :data:`JOINT_RATE` where it
            has none.
        hold: how far off a compliance constraint [m] the tool may be, where the arm may not
            bring it back (at a singularity, near a joint's limit), for longer than
            ``hold_time`` [s] (or five times as far at once) before :meth:`command` raises
            :class:`ComplianceLost`.
        hold_time: that time [s]: longer than the stiff directions take to settle after a push
            (2 % in 5.8 / sqrt(K_p): 0.29 s at K_p = 400, 0.58 s at 100).

    Attributes:
        eedp: the end-effector dynamic parameters of the last tick (:class:`ExactEEDP`).
        tau: the last commanded joint torques (n,) [N m], before any saturation.
        error: the last Cartesian error ``(x - x_d, dtheta)`` (6,) [m, rad].
        error_rate: the last error rate (6,) [m/s, rad/s].
        tool_velocity: the last tool twist ``(v, omega)`` (6,) [m/s, rad/s].
        target: the position set-point in effect at the last tick (3,) [m] (on a compliance
            constraint, its point nearest to the tool).
        obstacles: the obstacles avoided (:class:`ObstacleField`).
        clearance: the smallest distance [m] between a link and an obstacle at the last tick
            (NaN when there is no obstacle).
        clearances: each link's clearance to each obstacle (links, obstacles) [m].
        limited: whether the last tick's command was brought within the joints' rate or
            torque limits (then the decoupling did not hold at that tick).
        slowed: whether, complying, the last tick's free directions were slowed (or sped up)
            to keep the joints within those limits, the stiff directions' command kept.
        joint_rate: the joints' rate limits (n,) [rad/s].
        torque_limit: the torque limits (n,) [N m] the command is kept within.
        force_sensed: the wrist force sensor's reading handed to the last tick (3,) [N]:
            the external force on the tool, base frame (zeros until one is handed).
    """

    def __init__(self, robot: Robot, gains: Gains | None = None, *, null_kp: float = 100.0,
                 null_kv: float = 20.0, max_inertia: float = MAX_INERTIA,
                 orientation_length: float = 0.1, eta: float = 2e-4,
                 attraction: float = 10.0, limit_eta: float = 0.008,
                 limit_range: float = 0.0873, point_max_inertia: float = POINT_MAX_INERTIA,
                 joint_rate: float | npt.ArrayLike | None = None,
                 hold: float = 1e-3, hold_time: float = 0.6) -> None:
        self.robot = robot.copy()
        n = self.robot.nv
        self._ws = _law.Workspace(n)
        self.eedp = ExactEEDP(self.robot, _checks.positive("max_inertia", max_inertia),
                              _checks.positive("orientation_length", orientation_length),
                              self._ws)
        self.point_max_inertia = _checks.positive("point_max_inertia", point_max_inertia)
        held = np.ones(n)  # (every joint of an arm with more joints than the pose's six)
        if n <= 6:
            held[:3] = 0.0  # a spherical wrist: position-only, the joints after the third
        self._ws.posture_kp[:] = _checks.positive("null_kp", null_kp, allow_zero=True) * held
        self._ws.params[_law.NULL_KV] = _checks.positive("null_kv", null_kv, allow_zero=True)
        self._ws.posture[:] = self.robot.posture("home")
        params = self._ws.params
        params[_law.HOLD] = _checks.positive("hold", hold)
        params[_law.HOLD_TIME] = _checks.positive("hold_time", hold_time)
        params[_law.LIMIT_ETA] = _checks.positive("limit_eta", limit_eta, allow_zero=True)
        params[_law.LIMIT_RANGE] = _checks.positive("limit_range", limit_range, allow_zero=True)
        self._ws.limits[0], self._ws.limits[1] = self.robot.lower, self.robot.upper
        self.limit_range = float(params[_law.LIMIT_RANGE])
        self.joint_rate = self._ws.drives[0]
        self.joint_rate[:] = self._rates(joint_rate)
        self.torque_limit = self._ws.drives[1]
        limit = np.asarray(self.robot.torque_limit, dtype=float)
        self.torque_limit[:] = np.where(np.isfinite(limit) & (limit > 0.0), limit, np.inf)
        self.limited = False
        self.slowed = False
        self._t_last = -np.inf  # the clock at the last tick, for the servo period
        self.eta = _checks.positive("eta", eta, allow_zero=True)
        self._attraction = _checks.positive("attraction", attraction)
        self.tau = self._ws.tau
        self.error = self._ws.state[0:6]
        self.error_rate = self._ws.state[6:12]
        self.tool_velocity = self._ws.state[24:30]
        self.target = self._ws.state[30:33]
        self.set_gains(gains if gains is not None else Gains())
        self.obstacles = ObstacleField()
        self._press = self._ws.press  # the PRESS in effect (ON 0: none)
        self._press_sensed = self._press[_force.SENSED]  # (where the tick reads the sensor)
        # The sensor's array last given, and memoryviews of it and of the press row's copy:
        # a memoryview's copy of three doubles is a quarter of numpy's (0.09 us, not 0.34).
        self._sensor: Any = None
        self._sensor_view: memoryview | None = None
        self._sensed_view = memoryview(self._press_sensed)  # type: ignore[arg-type]
        self.press_force = np.zeros(3)  # the contact force it commands, -f d [N] (the trace's)
        self.approach_speed = _force.APPROACH_SPEED  # [m/s] of a PRESS before the touch
        self.clearance = float("nan")
        self.force_sensed = np.zeros(3)
        self._capsule_setup()
        self.source: Any = None  # an EEDP approximation, or None for the exact EEDPs
        self.approximated = 0  # ticks on the approximation
        self.fallbacks = 0  # operational-space ticks where it did not apply
        self.fallback_reasons = dict.fromkeys(FALLBACK_REASONS, 0)
        self._tool_joint = self.eedp.model.frames[self.eedp.frame].parentJoint
        self._spherical = self._place_wrist()
        self._place_tool()
        self._approximate: Any = None  # the approximated tick's kernel, compiled for its args
        self._approximate_args: tuple[Any, ...] | None = None
        self._approximate_m = 0  # the task size they are for
        self._kinematics: Any = None  # (Pinocchio's function, its model and data) for them
        self._approximate_kept: Any = None  # the arrays at the addresses in those arguments
        self._approximate_bound = False
        self._args: tuple[Any, ...] | None = None  # the arguments of the tick's kernel
        self._kernel: Any = None  # its dispatcher, or its compiled function for their types
        self._bound = False  # whether _kernel is the compiled function
        self._repulsion: Any = None  # the obstacles' kernel, compiled for its arguments
        self._repulsion_for: tuple[Any, Any] = (None, None)  # (rows, clearances) it was for
        self._attracting = False  # whether the goal's pull is bounded (obstacles about)
        self._limit: Any = None  # the limits' kernel for after the obstacles, compiled
        self._limit_for: Any = None  # the joint rates' array it was compiled for

    def _rates(self, joint_rate: float | npt.ArrayLike | None) -> np.ndarray:
        """The joints' rate limits (n,) [rad/s] from ``joint_rate`` or the model."""
        n = self.robot.nv
        if joint_rate is None:
            model = np.asarray(self.robot.model.velocityLimit, dtype=float)
            usable = np.isfinite(model) & (model > 0.0)
            return np.where(usable, RATE_SHARE * np.where(usable, model, 0.0), JOINT_RATE)
        if np.ndim(joint_rate) == 0:
            return np.full(n, _checks.positive("joint_rate", joint_rate))  # type: ignore[arg-type]
        rates = _checks.vector("joint_rate", joint_rate, n)
        if not np.all(rates > 0.0):
            raise ArgumentError("joint_rate", "rates > 0", f"{rates.tolist()}")
        return rates

    def _capsule_setup(self) -> None:
        """The links' capsules as the obstacle kernel reads them: frame indices and radii."""
        model, data = self.eedp.model, self.eedp.data
        frames: list[int] = []
        rows = []
        self._protected = [c for c in self.robot.spec.capsules if c.protected]
        for capsule in self._protected:
            ends = []
            for name in (capsule.start, capsule.end):
                frame = model.getFrameId(name)
                if frame not in frames:
                    frames.append(frame)
                ends.append(frames.index(frame))
            joint = model.frames[model.getFrameId(capsule.end)].parentJoint
            rows.append((ends[0], ends[1], joint - 1))  # joints count from 1 in the model
        self._frame_views = tuple(data.oMf[f].translation for f in frames)
        self._capsules = np.array(rows, dtype=np.int64).reshape(-1, 3)
        self._radii = np.array([c.radius for c in self._protected])
        self.clearances = np.full((len(rows), self.obstacles.rows.shape[0]), np.inf)
        self._joint_jacobians = data.J  # a view, refreshed by computeAllTerms

    @property
    def capsule_names(self) -> list[str]:
        """The protected links' names, in the order of :attr:`clearances`' rows."""
        return [c.name for c in self._protected]

    @property
    def tick_buffer(self) -> np.ndarray:
        """The one buffer the compiled tick works in (flat; read only, for compiled observers).

        :attr:`tau`, :attr:`target`, :attr:`torque_limit`, :attr:`joint_limits`,
        :attr:`jacobian` and the EEDPs' scale are views of it, at fixed places for the
        controller's life: an observer's kernel may find them there once.
        """
        return self._ws.buffer.reshape(-1)

    @property
    def joint_limits(self) -> np.ndarray:
        """The joints' lower and upper limits (2, n) [rad] the tick keeps the arm within."""
        return self._ws.limits

    @property
    def jacobian(self) -> np.ndarray:
        """The tool's Jacobian (6, n) the last tick used (base-frame axes; read only)."""
        return self._ws.J

    def snapshot(self) -> Any:
        """What a program can change in the controller, for :meth:`restore` to put back."""
        return (self._ws.buffer.copy(), self.gains, self.approach_speed,
                self.robot.tool_offset.copy())

    def restore(self, snapshot: Any) -> None:
        """Put the controller back as it was at :meth:`snapshot`, with nothing about it.

        No obstacle, compliance, PRESS or approximation; the tool, gains, posture and the
        compiled tick's own state (its workspace) as they were; the servo period measured
        afresh from the next tick.
        """
        workspace, gains, approach_speed, tool = snapshot
        for name in list(self.obstacles.names):
            self.obstacles.remove(name)
        self.set_compliance(None)
        self.set_press(None)
        self.set_source(None)
        self.set_tool(tool)
        self._ws.buffer[:] = workspace
        self.set_gains(gains)
        self.approach_speed = approach_speed
        self._t_last = -np.inf
        self._attracting = False
        self._args = None  # (the tick's arguments are taken again at the next tick)
        self.limited = self.slowed = False
        self.clearance = float("nan")
        self.eedp.capped = False
        self.eedp.m = 6

    def set_source(self, source: Any) -> None:
        """Take the EEDPs from ``source`` (:mod:`cosmos.control.approximation`), or exactly (None).

        An approximation is of the flange's EEDPs inside its domain; from them the tick makes
        the tool point's (a tool offset: :func:`approximation.tool_point`) and a position
        task's (from the joint-space model they imply), with Pinocchio's kinematics alone
        (:func:`approximation.approximated_pose`; docs/eedp.md, "The approximated tick"). At
        an operational-space tick where it does not apply, the exact EEDPs are used, and the
        tick is counted in :attr:`fallbacks` and under its reason in
        :attr:`fallback_reasons`; the ticks on the approximation are counted in
        :attr:`approximated`. Joint-space ticks (set-up postures) use no EEDPs and are not
        counted.

        Raises:
            ArgumentError: an approximation for an arm of other than six joints.
        """
        if source is not None and not self._spherical:
            raise ArgumentError("source", "an arm of six joints with a spherical wrist (the "
                                "EEDP approximations' arm)", f"{self.robot.name}")
        self.source = source
        self.approximated = self.fallbacks = 0
        self.fallback_reasons = dict.fromkeys(FALLBACK_REASONS, 0)
        self._approximate_args = None

    def _place_wrist(self) -> bool:
        """The shoulder and the wrist centre for the approximated tick; False if it cannot run.

        The wrist centre (the approximations' (r0, z0) are its coordinates) is fixed in each
        link of a spherical wrist, so it is kept in the frame of the tool's joint and found
        from that joint's placement at every tick. False where it is not fixed there (a wrist
        that is not spherical) or the arm has not six joints.
        """
        model, frames = self.eedp.model, self._ws.frames
        if model.nv != 6 or not (model.existFrame(approximation.WRIST_FRAME)
                                 and model.existFrame(approximation.SHOULDER_FRAME)):
            return False  # (the approximations are the PUMA's: its frames)
        wrist = model.getFrameId(approximation.WRIST_FRAME)
        shoulder = model.getFrameId(approximation.SHOULDER_FRAME)
        data = model.createData()
        centres = []
        for q in (self.robot.posture("home"), self.robot.posture("home") + 0.3):
            pin.framesForwardKinematics(model, data, q)
            joint = data.oMi[self._tool_joint]
            centres.append(joint.rotation.T @ (data.oMf[wrist].translation - joint.translation))
        frames[12:15] = centres[0]
        frames[15:18] = data.oMf[shoulder].translation  # (the shoulder does not move)
        return bool(np.allclose(centres[0], centres[1], atol=1e-9))

    def _place_tool(self) -> None:
        """The tool point's placement in its joint's frame, for the approximated tick."""
        frames, placement = self._ws.frames, self.eedp.model.frames[self.eedp.frame].placement
        frames[0:3] = placement.translation
        frames[3:12] = placement.rotation.reshape(-1)  # (row by row)
        frames[18:21] = self.robot.tool_offset
        frames[21] = self.eedp.support

    def _approximated(self, q: np.ndarray, dq: np.ndarray, setpoint: SetPoint, m: int) -> bool:
        """One tick on the approximated EEDPs for ``m`` coordinates; False if they do not apply.

        Pinocchio's kinematics (``computeJointJacobians``: the joints' placements and
        Jacobians), then one compiled call (:func:`approximation.approximated_pose`, or
        :func:`approximation.approximated_position`), whose arguments are built and its compiled
        function taken as :meth:`_tick` does. Where it does not apply (outside the domain, an
        implied inertia that is not positive definite) nothing of the tick is kept, and the
        caller runs the exact one.
        """
        args = self._approximate_args
        if (args is None or args[0] is not q or args[1] is not dq
                or args[2] is not setpoint.cartesian or self._approximate_m != m):
            eedp = self.eedp
            data = eedp.data
            joint = data.oMi[self._tool_joint]
            source = self.source.runtime()
            kept = (data.J, joint.translation, joint.rotation, eedp.position, eedp.rotation,
                    eedp.A, eedp.b_minus_g, eedp.gravity_torque, self._ws.buffer, source)
            orders = "FCFCFFCCCC"
            addresses = [_law.address(a, o) for a, o in zip(kept, orders, strict=True)]
            addresses[9:9] = self._ws.buffer.shape  # (rows, width) after the buffer's
            addresses.append(source.size)
            args = self._approximate_args = (q, dq, setpoint.cartesian,
                                             np.array(addresses, dtype=np.int64))
            self._approximate_kept = (kept, args)  # (what the addresses point into, kept)
            self._approximate_m = m
            self._approximate = (approximation.approximated_pose if m == 6
                                 else approximation.approximated_position)
            self._approximate_bound = False
            self._kinematics = (pin.computeJointJacobians, eedp.model, data)
        elif not self._approximate_bound:
            self._approximate = specialised(self._approximate, *args)
            self._approximate_bound = True
        kinematics, model, data = self._kinematics
        kinematics(model, data, q)
        status = self._approximate(*args)
        if status < 0 or status == _OUTSIDE:  # (NOT_POSITIVE or OUTSIDE: nothing kept)
            self.fallbacks += 1
            self.fallback_reasons[OUTSIDE if status == _OUTSIDE else INDEFINITE] += 1
            return False
        self.approximated += 1
        eedp = self.eedp  # (what eedp.settle does, for a status that is not NOT_POSITIVE)
        eedp.m = m
        eedp.capped = bool(status & _CAPPED)
        self.limited = bool(status & _LIMITED)
        self.slowed = bool(status & _SLOWED)
        if status & _STRAYED:
            self._let_go(q)
        return True

    def set_compliance(self, constraint: npt.ArrayLike | None) -> None:
        """Comply with ``constraint`` (a row of :func:`shapes.constraint_row`), or stop (None).

        The row's damping (:data:`shapes.DAMPING`) damps the free directions [1/s].
        """
        self._ws.params[_law.OFF_FOR] = 0.0
        if constraint is None:
            self._ws.constraint[:] = 0.0
            return
        row = _checks.vector("constraint", constraint, G.CONSTRAINT_ROW)
        if not row[G.DAMPING] > 0.0:
            raise ArgumentError("constraint", "a damping > 0 at index "
                                f"{G.DAMPING}", f"{row[G.DAMPING]!r}")
        self._ws.constraint[:] = row

    @property
    def complying(self) -> bool:
        """True while a compliance constraint is set."""
        return bool(self._ws.constraint[0])

    @property
    def constraint(self) -> np.ndarray:
        """The compliance constraint row in effect (kind 0: none); set it with set_compliance."""
        return self._ws.constraint

    @property
    def attraction(self) -> float:
        """The bound [m/s^2] on the goal's linear acceleration command while obstacles are about."""
        return self._attraction

    @property
    def posture(self) -> np.ndarray:
        """The posture (n,) [rad] held in the null space of a redundant task."""
        return self._ws.posture

    def set_press(self, direction: npt.ArrayLike | None, force: float = 0.0,
                  stiffness: float = 50_000.0, *, touched: bool = False) -> None:
        r"""Regulate the force the tool applies along ``direction`` to ``force`` [N] (PRESS).

        The motion is servoed across ``direction`` only (:mod:`cosmos.control._force` derives
        the law). ``stiffness`` [N/m] is the surface's, which sets the force loop's damping;
        until the tool touches (or if ``touched``), it approaches along ``direction`` at
        :attr:`approach_speed`. None stops pressing.
        """
        press = self._press
        if direction is None:
            press[:] = 0.0
            self.press_force[:] = 0.0
            return
        d = _checks.direction("direction", direction)
        press[_force.ON] = 1.0
        press[_force.DIRECTION] = d
        press[_force.FORCE] = _checks.positive("force", force)
        press[_force.STIFFNESS] = _checks.positive("stiffness", stiffness)
        press[_force.APPROACH] = self.approach_speed
        press[_force.TOUCHED] = 1.0 if touched else 0.0
        if not touched:
            press[_force.INTEGRAL] = 0.0
        self.press_force[:] = -press[_force.FORCE] * d

    @property
    def pressing(self) -> bool:
        """True while a PRESS is in effect."""
        return bool(self._press[_force.ON])

    @property
    def press(self) -> np.ndarray:
        """The press row in effect (:mod:`cosmos.control._force`; ON 0: none)."""
        return self._press

    def set_tool(self, offset_flange: npt.ArrayLike) -> None:
        """Control the point ``offset_flange`` (3,) [m] of the flange frame from now on."""
        self.robot.set_tool(offset_flange)
        self._place_tool()

    def set_posture(self, q_rest: npt.ArrayLike) -> None:
        """Posture ``q_rest`` (n,) [rad] held in the null space of a redundant task."""
        self._ws.posture[:] = self.robot.check_configuration(q_rest, "posture")

    def set_gains(self, gains: Gains) -> None:
        """Use ``gains`` from the next tick on."""
        self.gains = gains
        self._ws.gains[:] = np.hstack([gains.kp, gains.kv])

    def command(self, q: np.ndarray, dq: np.ndarray, setpoint: SetPoint,
                mode: TaskMode = TaskMode.POSE, t: float = 0.0,
                force_sensed: np.ndarray | None = None) -> np.ndarray:
        """Joint torques (n,) [N m] that servo the task ``mode`` to ``setpoint`` at ``(q, dq)``.

        ``t`` [s] is the controller's clock, which places moving obstacles. ``q`` and ``dq``
        are trusted (the servo loop's own arrays); validate them at the edge with
        :meth:`Robot.check_configuration` if they come from elsewhere. ``force_sensed``
        (3,) [N], the wrist sensor's reading at ``(q, dq)`` (the external force on the tool,
        base frame), is kept as :attr:`force_sensed` (a measurement, like the state).
        """
        if force_sensed is not None:
            self.force_sensed = force_sensed
        if self._press[0] or self._ws.constraint[0]:  # (the tick reads the sensor)
            sensed = self.force_sensed
            if sensed is not self._sensor:
                self._sensor, self._sensor_view = sensed, _doubles(sensed)
            if self._sensor_view is None:
                self._press_sensed[:] = sensed
            else:
                self._sensed_view[:] = self._sensor_view
        avoiding = bool(self.obstacles.names)
        if avoiding is not self._attracting:  # the goal's pull bounded while obstacles are about
            self._ws.params[_law.A_MAX] = self._attraction if avoiding else 0.0
            self._attracting = avoiding
        if t > self._t_last:  # the servo period, from the clock (the rate limits look ahead)
            if self._t_last > -np.inf:
                self._ws.params[_law.PERIOD] = t - self._t_last
            self._t_last = t
        if mode is _JOINT:
            eedp = self.eedp
            eedp.rigid_body(q, dq)  # (the law needs A and b - g only)
            _law.joint_law(eedp.A, eedp.b_minus_g, q, dq, setpoint.joints,
                           self.gains.joint_kp, self.gains.joint_kv, self.tau,
                           self._ws.joint_work)
            self.target[:] = setpoint.position
            self.limited = self.slowed = False
        elif mode is _POSITION:
            if self.source is None or not self._approximated(q, dq, setpoint, 3):
                self._tick(q, dq, setpoint, 3, False)
        elif self.source is None or not self._approximated(q, dq, setpoint, 6):
            self._tick(q, dq, setpoint, 6, False)
        if avoiding:
            self._avoid(t)
            if mode is not _JOINT:  # the limits bound the command with the repulsion in it
                self._limit_after(dq)
        else:
            self.clearance = _NAN
        return self.tau

    def _tick(self, q: np.ndarray, dq: np.ndarray, setpoint: SetPoint, m: int,
              given: bool) -> None:
        """The tick's compiled call (:func:`_law.packed_tick`) for ``m`` task coordinates.

        The rigid-body terms come first (:meth:`ExactEEDP.rigid_body`), unless ``given``: then
        the caller has computed them and set the EEDPs (an approximation's). The call's
        arguments (every array the controller, Pinocchio's data and the caller keep) are built
        once, and again only when ``q``, ``dq``, the set-point, ``m`` or ``given`` differ from
        the last tick's. A call with new arguments goes through numba's dispatcher, which
        checks their types; when the same arguments come a second time (a servo loop's own
        arrays), the kernel's compiled function for their types is taken
        (:func:`cosmos._compiled.specialised`) and called directly from then on.
        """
        eedp = self.eedp
        if not given:
            eedp.rigid_body(q, dq)
        args = self._args
        if (args is None or args[8] is not q or args[9] is not dq
                or args[10] is not setpoint.cartesian or args[11] != m or args[12] != given):
            args = self._args = (
                eedp.data.J, eedp.data.dJ, eedp.support, eedp.A, eedp.b_minus_g,
                eedp.gravity_torque, eedp.position, eedp.rotation, q, dq, setpoint.cartesian,
                m, given, self._ws.buffer)
            self._kernel = _law.tick_kernel(q.size, m)
            self._bound = False
        elif not self._bound:
            self._kernel = specialised(self._kernel, *args)
            self._bound = True
        status = self._kernel(*args)
        eedp.settle(status, m, q)
        self.limited = bool(status & _law.LIMITED)
        self.slowed = bool(status & _law.SLOWED)
        if status & _law.STRAYED:
            self._let_go(q)

    def _let_go(self, q: np.ndarray) -> None:
        """Stop complying (the arm holds stiffly) and say why the constraint was lost."""
        off = float(np.linalg.norm(self.error[0:3]))
        reasons = []
        if self.eedp.capped:
            reasons.append("at a singular configuration of the arm (its inertia along one "
                           "direction over the controller's cap)")
        if self.limited:
            reasons.append("its joints at their speed or torque limits, which slowing the free "
                           "directions could not keep them within")
        ws = self._ws
        for i in range(q.size):
            below, above = q[i] - ws.limits[0, i], ws.limits[1, i] - q[i]
            if min(below, above) < self.limit_range:
                which = "lower" if below < above else "upper"
                reasons.append(f"joint {i + 1} {np.degrees(max(min(below, above), 0.0)):.1f} "
                               f"deg from its {which} limit")
        self.set_compliance(None)
        raise ComplianceLost(off, ", ".join(reasons) or "at its limits")

    def _limit_after(self, dq: np.ndarray) -> None:
        """The joints' limits on the whole command (:func:`_law.limit_packed`), obstacles about."""
        eedp = self.eedp
        args = (eedp.A, eedp.b_minus_g, dq, eedp.m, self._ws.buffer)
        if dq is not self._limit_for:  # new rates: the dispatcher checks their type
            self._limit_for, self._limit = dq, None
            status = _law.limit_packed(*args)
        else:
            if self._limit is None:  # the same array again: its compiled function from now on
                self._limit = specialised(_law.limit_packed, *args)
            status = self._limit(*args)
        self.limited = bool(status & _law.LIMITED)
        self.slowed = bool(status & _law.SLOWED)

    def _avoid(self, t: float) -> None:
        """Add the obstacles' repulsion of every link (section 14)."""
        eedp = self.eedp
        pin.updateFramePlacements(eedp.model, eedp.data)  # refreshes the frame views
        if self.clearances.shape[1] < self.obstacles.rows.shape[0]:
            self.clearances = np.full((len(self._radii), self.obstacles.rows.shape[0]), np.inf)
        args = (float(t), self.obstacles.rows, len(self.obstacles.names), self._frame_views,
                self._capsules, self._radii, self._joint_jacobians, eedp.A, self.eta,
                self.point_max_inertia, self.tau, self.clearances)
        if args[1] is not self._repulsion_for[0] or args[11] is not self._repulsion_for[1]:
            # The compiled function for these arrays' types (the others are the controller's):
            # taken again when the rows or the clearances are new arrays.
            kernel = _avoid.obstacles6 if eedp.A.shape[0] == 6 else _avoid.obstacles
            self._repulsion = specialised(kernel, *args)
            self._repulsion_for = (args[1], args[11])
        self.clearance = self._repulsion(*args)
