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

Surfaces (:meth:`Simulator.add_surface`: planes, boxes, spheres) push back on the tool point
that reaches into them, with the compliant contact of :mod:`cosmos.sim._contact`: the force
is evaluated at the state at the end of each :meth:`step` (what a wrist sensor reads then,
:attr:`Simulator.force_sensed`) and held, with PUSH's, over the next servo period, as
:math:`J_p^T F` added to the torque. A link other than the tool's that reaches into a surface
is a collision, reported in :attr:`Simulator.collision` for the servo loop's watch.

Simulated time advances only with :meth:`step`; it has no relation to wall time.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from cosmos import _checks
from cosmos._compiled import specialised
from cosmos.control import shapes
from cosmos.errors import ArgumentError, SimulationError
from cosmos.robot import Robot
from cosmos.sim import _contact, _integrate
from cosmos.sim.surfaces import (
    DEFAULT_FRICTION,
    DEFAULT_STIFFNESS,
    LinkCollision,
    Surfaces,
    critical_damping,
    surface_row,
)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_COLLIDING = _contact.COLLIDING
_WORLD = pin.Convention.WORLD  # (the same accelerations as the default, about 6 % faster here)

#: The damping ratio of a surface's normal damper for the tool point's lightest effective mass
#: (:attr:`Simulator.contact_mass`): its damper is :math:`c = 2 \zeta \sqrt{k\, m_{ref}}`.
CONTACT_DAMPING = 0.5
#: The friction's regularising velocity :math:`v_{s0}` [m/s] (docs/controller.md).
CONTACT_SLIP = 1e-3
#: The fastest the tool point or a link is taken to move [m/s]: the contact's watch looks for
#: surfaces within this speed times a step and a servo period of the tool (plus
#: :data:`SKIN_FLOOR`), and watches the links again no sooner than they could cross their
#: least clearance at it.
SKIN_SPEED = 10.0
SKIN_FLOOR = 5e-3  # [m]
#: A sensed force above this [N] counts as a contact (the language's CONTACT).
CONTACT_THRESHOLD = 2.0


def joint_placements(data: pin.Data, joints: int) -> np.ndarray:
    """Pinocchio's joint placements ``data.oMi`` as one (joints, 12) array, a view of them.

    Pinocchio keeps them in one vector of SE3s, each its rotation (column-major) and then its
    translation: 12 doubles at a fixed stride. One array of them is one argument of a
    compiled call, where a tuple of views would be 2 ``joints`` arguments (2 us a call, more
    than the kernel's work). The view is checked against every placement as they are.

    Raises:
        SimulationError: Pinocchio lays them out otherwise (another version of it).
    """
    first = data.oMi[0].rotation
    stride = data.oMi[1].rotation.ctypes.data - first.ctypes.data if joints > 1 else 96
    view = np.lib.stride_tricks.as_strided(first, shape=(joints, 12), strides=(stride, 8))
    expected = np.array([np.concatenate([data.oMi[i].rotation.reshape(9, order="F"),
                                         data.oMi[i].translation]) for i in range(joints)])
    if np.array_equal(view, expected):
        return view
    raise SimulationError("Pinocchio's joint placements are not laid out as the contact "
                          "kernels read them (12 doubles each at a fixed stride)")


class Simulator:
    r"""A simulated manipulator with a torque interface.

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
        force: the PUSH force on the tool point (3,) [N], base frame.
        contact_force: the surfaces' force on the tool point (3,) [N], base frame, at the
            current state (0 when nothing touches).
        force_sensed: the wrist sensor: the external force on the tool, contact and PUSH
            (3,) [N], base frame, as the environment exerts it (a table pressed on reads +z).
        surface_force: the magnitude of each surface's force on the tool (k,) [N], in the
            order of :attr:`surfaces` (views of the first ``len(surfaces)``).
        collision: the link deepest inside a surface (:class:`LinkCollision`), or None.
        contact_mass: :math:`m_{ref}` [kg], the tool point's lightest effective mass at the
            ``home`` posture, for which the surfaces' dampers are set.
        contact_damping: their damping ratio :math:`\zeta` for that mass.
        contact_slip: the friction's regularising velocity :math:`v_{s0}` [m/s].
    """

    def __init__(self, robot: Robot, dt: float = 5e-4, period: float = 1e-3,
                 q0: npt.ArrayLike | None = None, *, friction: bool = False,
                 friction_velocity: float = 0.01, max_rate: float = 100.0,
                 contact_damping: float = CONTACT_DAMPING,
                 contact_slip: float = CONTACT_SLIP) -> None:
        self.robot = robot.copy()
        self.model = self.robot.model
        self.data = self.model.createData()
        self.friction = bool(friction)
        self.friction_velocity = _checks.positive("friction_velocity", friction_velocity)
        n = self.robot.nv
        self._commanded: np.ndarray | None = None  # the torque array last checked
        self._saturate: Any = None  # the saturation compiled for it
        self._watched = [c for c in self.robot.spec.capsules if c.protected]  # (at most)
        frames = {name for c in self._watched for name in (c.start, c.end)}
        self._buffer = _contact.Buffer(n, len(frames), len(self._watched))
        # q, dq, the joint limits and q before the last integration step as the rows of one
        # array, the integrator's one argument (and in the contact kernel's buffer).
        self._state = self._buffer.state
        self.q = self._state[0]
        self.dq = self._state[1]
        self._state[2], self._state[3] = self.robot.lower, self.robot.upper
        self._arrays = (self.model, self.data, self.q, self.dq, self._state)
        self._settings = self._buffer.settings
        self.force = self._settings[_contact.PUSH]
        # The limits, the contact torque held, the command saturated, and that plus the
        # contact torque: the saturation's one argument beside the command.
        self._torques = self._buffer.torques
        self._torques[_contact.LIMIT] = self.robot.torque_limit
        self.tau = self._torques[_contact.APPLIED]
        self._drive = self._torques[_contact.TOTAL]
        self._tau_total = np.zeros(n)
        self._viscous = self.robot.viscous_friction
        self._coulomb = np.ascontiguousarray(self.robot.coulomb_friction)
        self.max_rate = _checks.positive("max_rate", max_rate)
        self._settings[_contact.MAX_RATE] = self.max_rate
        self.t = 0.0
        self.contact_damping = _checks.positive("contact_damping", contact_damping,
                                                allow_zero=True)
        self.contact_slip = _checks.positive("contact_slip", contact_slip)
        self._surfaces = Surfaces()
        self._surface_names = self._surfaces.names  # (the step's test: a list, kept)
        self._settings[_contact.SLIP] = self.contact_slip
        self._sensed = self._buffer.out  # the contact kernel's output, as two views
        self.contact_force = self._sensed[0:3]
        self.force_sensed = self._sensed[3:6]
        self.collision: LinkCollision | None = None
        self._sense_kernel: Any = None  # the contact kernels, compiled for their arguments
        self._advance: Any = None
        self._kernel_args: tuple[Any, ...] | None = None
        self._placements: np.ndarray | None = None  # a view of Pinocchio's data.oMi
        self.set_timing(dt, period)
        self._tool_setup()
        self.reset(self.robot.posture("home") if q0 is None else q0)
        # Numba loads a compiled kernel from its cache at its first use, milliseconds each:
        # done here rather than during the first servo period (saturate and friction on
        # scratch outputs; the integrator's compiled function taken for the step's own types).
        _integrate.saturate(self.tau, self._torques)
        ddq = self._ddq = pin.aba(self.model, self.data, self.q, self.dq, self.tau, _WORLD)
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
        self._substeps_before_last = range(substeps - 1)
        self._settings[_contact.SKIN] = SKIN_FLOOR + SKIN_SPEED * (dt + period)
        self._settings[_contact.PERIOD] = period
        self._settings[_contact.REACH] = SKIN_SPEED * period
        self._settings[_contact.DT] = dt
        self._settings[_contact.WATCH] = 0.0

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
        self._resense()

    @property
    def kernel_buffer(self) -> np.ndarray:
        """The one buffer the step's kernels work in (read only, for compiled observers).

        :attr:`q`, :attr:`dq`, :attr:`tau`, :attr:`contact_force` and :attr:`force_sensed`
        are views of it, at fixed places for the simulator's life.
        """
        return self._buffer.buffer

    @property
    def surface_table(self) -> Any:
        """The surfaces as the kernels read them: ``rows`` (k, row) and ``names`` (read only)."""
        return self._surfaces

    def snapshot(self) -> Any:
        """What a program can change in the simulator, for :meth:`restore` to put back."""
        return self._buffer.buffer.copy(), self.robot.tool_offset.copy()

    def restore(self, snapshot: Any, q: npt.ArrayLike) -> None:
        """Put the simulator back as it was at :meth:`snapshot`, at rest at ``q`` at t = 0.

        No surface and no PUSH; the tool and the kernels' settings as they were.
        """
        buffer, tool = snapshot
        for name in self.surfaces:
            self.remove_surface(name)
        self.set_tool(tool)
        self.apply_force(np.zeros(3))
        self._buffer.buffer[:] = buffer
        self.reset(q)

    def set_tool(self, offset_flange: npt.ArrayLike) -> None:
        """Apply external forces at ``offset_flange`` (3,) [m] in the flange frame from now on."""
        self.robot.set_tool(offset_flange)
        self._tool_setup()
        self._resense()

    def apply_force(self, force_world: npt.ArrayLike) -> None:
        """Push the tool point with ``force_world`` (3,) [N], base frame, until changed."""
        self.force[:] = _checks.vector("force", force_world, 3)
        self._pushing = bool(self.force.any())
        np.add(self.contact_force, self.force, out=self.force_sensed)

    # -- surfaces ------------------------------------------------------------------------

    def add_surface(self, name: str, kind: str, origin: npt.ArrayLike, *,
                    normal: npt.ArrayLike = (0.0, 0.0, 1.0),
                    size: npt.ArrayLike = (0.0, 0.0, 0.0),
                    rotation: npt.ArrayLike | None = None, radius: float = 0.0,
                    stiffness: float = DEFAULT_STIFFNESS,
                    friction: float = DEFAULT_FRICTION) -> None:
        r"""Add a surface that the tool point touches (:func:`cosmos.sim.surfaces.surface_row`).

        Args:
            name: the surface's name (not one of :attr:`surfaces`).
            kind: ``plane`` (the half-space behind the plane through ``origin`` with the
                outward ``normal``), ``box`` (centre ``origin``, full ``size`` (3,) [m],
                ``rotation`` box to base frame) or ``sphere`` (centre ``origin``, ``radius``).
            origin: [m], base frame.
            normal: the plane's outward normal (any length but 0).
            size: the box's full sizes (3,) [m], each > 0.
            rotation: the box's rotation matrix (3, 3) (default: aligned with the base).
            radius: the sphere's radius [m], > 0.
            stiffness: k [N/m], > 0.
            friction: mu, >= 0.

        Its normal damper is :math:`c = 2 \zeta \sqrt{k\, m_{ref}}` (:attr:`contact_damping`,
        :attr:`contact_mass`). The tool's contact force is evaluated at once.

        Raises:
            ArgumentError: a bad value (the message names it), or a name taken.
        """
        row = surface_row(kind, origin, normal=normal, size=size, rotation=rotation,
                          radius=radius, stiffness=stiffness, friction=friction)
        row[_contact.DAMPING] = critical_damping(row[_contact.STIFFNESS], self.contact_mass,
                                                 self.contact_damping)
        self._surfaces.add(name, row)
        self._resense()

    def remove_surface(self, name: str) -> None:
        """Remove surface ``name``; the error lists the surfaces there are."""
        self._surfaces.remove(name)
        self._resense()

    @property
    def surfaces(self) -> list[str]:
        """The surfaces' names, in the order they were added."""
        return list(self._surface_names)

    @property
    def surface_shapes(self) -> dict[str, np.ndarray]:
        """Each surface's shape (an obstacle row of :mod:`cosmos.control.shapes`), by name.

        In the order they were added; views of the rows, for a view to draw, not to change.
        """
        rows = self._surfaces.rows
        return {name: rows[i, :shapes.ROW] for i, name in enumerate(self._surface_names)}

    def surface(self, name: str) -> np.ndarray:
        """A copy of surface ``name``'s row (:mod:`cosmos.sim.surfaces`, for a view to draw)."""
        return self._surfaces.rows[self._surfaces.index(name)].copy()

    @property
    def surface_force(self) -> np.ndarray:
        """Each surface's force on the tool [N] (magnitudes), in the order of :attr:`surfaces`."""
        return self._surfaces.rows[:self._surfaces.count, _contact.FORCE]

    def touching(self, threshold: float = 0.0) -> list[str]:
        """The surfaces whose force on the tool is above ``threshold`` [N], largest first."""
        forces = self.surface_force
        order = np.argsort(-forces, kind="stable")
        return [self._surface_names[i] for i in order if forces[i] > threshold]

    def _tool_setup(self) -> None:
        """What the contact kernels need of the tool and the links (again after a new tool).

        The tool point's place on the joint that carries it; the capsules of the protected
        links that do not carry the tool, which the watch checks against the surfaces; the
        tool point's lightest effective mass at ``home``, for the surfaces' dampers.
        """
        model = self.model
        frame = model.frames[self.robot.tool_frame]
        tool_joint = int(frame.parentJoint)
        self._settings[_contact.TOOL_JOINT] = tool_joint
        self._settings[_contact.TOOL] = frame.placement.translation
        frames: list[int] = []
        rows, names = [], []
        for capsule in self._watched:  # (the protected ones)
            ends = [int(model.getFrameId(capsule.start)), int(model.getFrameId(capsule.end))]
            if model.frames[ends[1]].parentJoint == tool_joint:
                continue  # (the link that carries the tool)
            for f in ends:
                if f not in frames:
                    frames.append(f)
            rows.append([frames.index(f) for f in ends] + [capsule.radius])
            names.append(capsule.name)
        self._link_names = names
        links = np.array(
            [[model.frames[f].parentJoint, *model.frames[f].placement.translation]
             for f in frames] + [[*ends, 0.0] for ends in rows], dtype=float).reshape(-1, 4)
        self._buffer.links[:] = 0.0
        self._buffer.links[:len(links)] = links
        self._settings[_contact.FRAMES] = len(frames)
        self._settings[_contact.CAPSULES] = len(rows)
        self._scratch = self._buffer.scratch
        self.contact_mass = self._lightest_mass()
        self._settings[_contact.MASS] = self.contact_mass
        rows_all = self._surfaces.rows
        for i in range(self._surfaces.count):
            rows_all[i, _contact.DAMPING] = critical_damping(
                rows_all[i, _contact.STIFFNESS], self.contact_mass, self.contact_damping)

    def _lightest_mass(self) -> float:
        r""":math:`m_{ref}` [kg]: the tool point's lightest effective mass at ``home``.

        The smallest eigenvalue of :math:`\Lambda_p = (J_p A^{-1} J_p^T)^{-1}` there; the arm's
        whole mass if the tool point cannot move at ``home`` (a small arm whose tool lies on
        every joint's axis there: it has no effective mass to take, and the dampers are
        sized for the heaviest it could be).
        """
        model = self.model
        data = model.createData()
        q = self.robot.posture("home")
        J = pin.computeFrameJacobian(model, data, q, self.robot.tool_frame, _LWA)[:3]
        A = pin.crba(model, data, q)
        A = np.triu(A) + np.triu(A, 1).T
        inverse = J @ np.linalg.solve(A, J.T)
        largest = float(np.linalg.eigvalsh(inverse)[-1])
        if not largest > 1e-12:
            return float(sum(inertia.mass for inertia in model.inertias))
        return 1.0 / largest

    def _arguments(self) -> tuple[Any, ...]:
        """The contact kernel's arguments (built again for a new surface)."""
        if self._placements is None:
            self._placements = joint_placements(self.data, self.model.njoints)
        self._settings[_contact.COUNT] = self._surfaces.count
        args = (self._surfaces.rows, self._placements, self.data.J, self._buffer.buffer)
        if self._sense_kernel is None:
            self._sense_kernel = specialised(_contact.sense, *args)
            self._advance = specialised(_contact.advance, self._ddq, *args)
        return args

    def _resense(self) -> None:
        """The contact at the state as it is now (after a reset, a new tool or surface).

        The kinematics at the state (as a step's last integration step leaves them, at the
        angles it started from: here the state's own).
        """
        self._sensed[:] = 0.0
        self._torques[_contact.CONTACT] = 0.0
        self._surfaces.rows[:, _contact.FORCE] = 0.0
        self._settings[_contact.WATCH] = 0.0
        self.force_sensed[:] = self.force
        self.collision = None
        self._kernel_args = None
        if self._surface_names:
            pin.computeJointJacobians(self.model, self.data, self.q)
            self._state[4] = self.q
            self._sense()

    def _sense(self, found: int | None = None) -> None:
        """The contact at the end of a step: the watch, and the tool's force when near.

        :func:`_contact.sense` reads the kinematics the articulated-body algorithm left in
        ``data`` (the last integration step's, at the angles it started from) and carries the
        tool point to the state: no kinematics are computed for it. ``found``: what
        :func:`_contact.advance` returned, which sensed already.
        """
        if found is None:
            args = self._kernel_args
            if args is None:
                args = self._kernel_args = self._arguments()
            found = self._sense_kernel(*args)
        if found & _contact.COLLIDING:
            depth, link, surface = self._scratch[int(self._settings[_contact.FRAMES]) + 2, 0:3]
            self.collision = LinkCollision(self._link_names[int(link)],
                                           self._surface_names[int(surface)], float(depth))
        elif self.collision is not None:
            self.collision = None

    def step(self, tau: np.ndarray) -> None:
        """Apply ``tau`` (n,) [N m] for one servo period, saturated at the torque limits.

        Raises:
            SimulationError: if the state blows up (a non-finite acceleration, or a joint rate
                above ``max_rate``); the message gives the time and the state, and the arm is
                left in the last finite state.
        """
        if tau is not self._commanded:  # (the servo loop gives the same array every tick)
            self._take_command(tau)
        if not self._saturate(tau, self._torques):  # (self.tau; the drive: + J_p^T F contact)
            raise SimulationError(f"the torque command is not finite at t = {self.t:.4f} s: "
                                  f"{np.asarray(tau).tolist()} N m")
        if self._pushing or self.friction:
            self._step_with_forces()
            self.t += self.period
            if self._surface_names:
                self._sense()
            return
        # The servo loop's usual case, kept to the two calls per integration step; with
        # surfaces, the last step's second is the step and the contact's sensing in one.
        model, data, q, dq, state = self._arrays
        dt, max_rate, integrate, aba = self.dt, self.max_rate, self._integrate, pin.aba
        drive = self._drive
        surfaces = bool(self._surface_names)
        for _ in self._substeps_before_last if surfaces else self._substeps:
            if not integrate(state, aba(model, data, q, dq, drive, _WORLD), dt, max_rate):
                self._blown_up(drive)
        if surfaces:  # (the arguments are built by the surface's _resense)
            found = self._advance(aba(model, data, q, dq, drive, _WORLD), *self._kernel_args)  # type: ignore[misc]
            if found == _contact.BLOWN_UP:
                self._blown_up(drive)
            if found & _COLLIDING or self.collision is not None:
                self._sense(found)
        self.t += self.period

    def _take_command(self, tau: np.ndarray) -> None:
        """Check a torque array given for the first time, and compile the saturation for it."""
        if not isinstance(tau, np.ndarray) or tau.shape != self.tau.shape:
            shape = tau.shape if isinstance(tau, np.ndarray) else type(tau).__name__
            raise ArgumentError("tau", f"a vector of {self.tau.size} torques", f"shape {shape}")
        self._saturate = specialised(_integrate.saturate, tau, self._torques)
        self._commanded = tau

    def _step_with_forces(self) -> None:
        """One servo period with a PUSH or friction added to the saturated torque.

        The contact's torque (in the drive) is held over the period; a PUSH's goes through the
        Jacobian of each integration step's state.
        """
        model, data, q, dq, state = self._arrays
        applied = self._tau_total
        for _ in self._substeps:
            applied[:] = self._drive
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
