"""The interpreter: executes a plan on the servo loop, statement by statement.

The arm is always being servoed: between motions the loop holds the last set-point (the
target of the last move), and every step runs a whole number of servo ticks. A move
follows its trajectory, then holds the goal until it completes (the contract's tolerances)
or its time runs out; a failure raises :class:`cosmos.errors.ExecutionError` naming the
statement's line, with the arm left holding its pose.

A guarded move (``MOVE ... UNTIL``) watches the wrist sensor's force at every tick: where its
condition first holds the move stops, the tool held where it was then, and the program goes
on; a guarded move that completes without it fails. A plain move that meets a surface with
more than :data:`COLLISION_FORCE` is a collision: it fails naming the surface, the tool held
on the surface.

A protective stop of the servo loop (a joint over its speed limit, an obstacle inside a link:
:class:`cosmos.servo.ProtectiveStop`) ends the statement the same way, after the arm has
braked: a PUSH in progress ends, a compliance ends, the loop brakes the joints to rest within
their torque limits, and the arm holds its joints where it stopped.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from cosmos.control import TaskMode, geometry, shapes
from cosmos.control import orientation as ori
from cosmos.control.shapes import MARGIN
from cosmos.errors import CosmosError, ExecutionError, Interrupted, SourceLocation
from cosmos.plan import plan as P
from cosmos.plan.trajectory import (
    PROFILE_PEAK,
    ArcPath,
    CartesianLine,
    JointMove,
    Sampled,
    ViaPath,
    chunks,
)
from cosmos.robot.workspace import workspace_of
from cosmos.servo import ProtectiveStop, ServoLoop

#: A plain move that meets a surface with more than this force [N] has collided with it.
COLLISION_FORCE = 50.0
#: How long [s] a collision's hold may take to bring the arm to rest, before the error.
COLLISION_SETTLE = 1.0
#: How long [s] the force must stay within 5 % of PRESS's for the statement to complete.
PRESS_SETTLED = 0.05


class _GuardMet(Exception):  # noqa: N818 (not an error: the condition a move waited for)
    """A guarded move's condition held at the last tick."""


@dataclass(frozen=True)
class Tolerances:
    """When a motion counts as complete, and how long it may take to get there."""

    position: float = 1e-3  # [m]
    angle: float = math.radians(0.5)  # [rad]
    speed: float = 1e-3  # [m/s]
    joint_angle: float = math.radians(0.05)  # [rad], joint moves
    joint_speed: float = math.radians(0.1)  # [rad/s], joint moves
    rest_speed: float = math.radians(1.0)  # [rad/s], every joint, to end a position-only move
    settle: float = 5.0  # [s] allowed beyond the planned duration
    angular_speed: float = 1.0  # [rad/s] peak rate that bounds a speed-derived duration
    joint_rate: float = 1.0  # [rad/s] peak joint rate for a MOVE JOINTS without IN
    min_duration: float = 0.05  # [s]



def format_value(value: object) -> str:
    """How PRINT shows a value: numbers with %g, positions in metres, poses with RPY [deg].

    A vector's components have 4 decimals (5 significant digits from 1e9 on); a value that
    rounds to zero shows as 0 (never -0.0000). A pose's RPY is :func:`rpy_degrees`, canonical
    at gimbal lock.
    """
    if isinstance(value, str):
        return value
    if isinstance(value, P.Pose):
        return f"{format_value(value.position)} RPY {format_value(rpy_degrees(value.orientation))}"
    if isinstance(value, tuple) or isinstance(value, np.ndarray) and value.ndim:
        return "(" + ", ".join(_fixed(float(v)) for v in value) + ")"
    text = f"{float(value):g}"  # type: ignore[arg-type]
    return "0" if text == "-0" else text


def _fixed(number: float) -> str:
    """4 decimals, or 5 significant digits beyond a billion (not a line of 200 digits)."""
    text = f"{number:.4f}" if abs(number) < 1e9 else f"{number:.4e}"
    return "0.0000" if text == "-0.0000" else text


def rpy_degrees(orientation: np.ndarray) -> np.ndarray:
    """``(roll, pitch, yaw)`` [deg] of a quaternion as PRINT shows it.

    Roll and yaw in (-180, 180] (an angle that would show as -180.0000 is 180), pitch in
    [-90, 90]; at gimbal lock (pitch within about 0.0006 deg of +-90 deg) the roll is 0 and
    the yaw carries the whole turn about the vertical (:func:`~cosmos.control.orientation.
    rpy_from_quat`).
    """
    rpy = np.degrees(ori.rpy_from_quat(orientation))
    rpy[np.round(rpy, 4) == -180.0] = 180.0
    return rpy



class Interpreter:
    """Runs plans on a servo loop (a controller and an arm).

    Args:
        loop: the servo loop, at rest at the start of the run.
        stdout: where PRINT writes.
        tolerances: completion criteria and allowances.
        on_tick: called after every tick (the REPL stops a statement from it on Ctrl-C);
            None for none. (Pacing and progress are the loop's observers.)

    Attributes:
        hold: the set-point the arm holds between motions (a :class:`Pose`).
        mode: the task of the hold.
    """

    def __init__(self, loop: ServoLoop, *, stdout: TextIO | None = None,
                 tolerances: Tolerances | None = None,
                 on_tick: Callable[[], None] | None = None) -> None:
        self.loop = loop
        self.controller = loop.controller
        self.robot = loop.controller.robot
        self.workspace = workspace_of(self.robot)
        self.stdout = stdout if stdout is not None else sys.stdout
        self.tol = tolerances if tolerances is not None else Tolerances()
        self.on_tick = on_tick
        self.slots: list[object] = []
        self.rate = loop.rate
        self.interrupted = False
        position, orientation = self.here()
        self.hold = P.Pose(position, orientation)
        self.mode = TaskMode.POSE
        self._joint_hold: np.ndarray | None = None
        self.constraint: np.ndarray | None = None
        self._guard: P.Until | None = None  # the condition of the guarded move running
        self.pressing: P.Press | None = None  # the PRESS in effect
        self._collisions = False  # a plain move runs: watch for collisions with surfaces
        self.stiffness: dict[str, float] = {}  # the surfaces' contact stiffness [N/m]
        self._running: SourceLocation | None = None  # the location of the step running
        self.posture_given = False  # a POSTURE ran: ORIENT FREE moves keep its posture
        self._hold_setpoint()

    # -- the Context of deferred values ---------------------------------------------------
    def here(self) -> tuple[np.ndarray, np.ndarray]:
        """The tool point's live position (3,) [m] and orientation (w, x, y, z)."""
        self.loop.settle_observation()
        eedp = self.controller.eedp
        return eedp.position.copy(), ori.quat_from_matrix(eedp.rotation)

    def slot(self, index: int) -> object:
        """A value bound at run time."""
        return self.slots[index]

    def force(self) -> np.ndarray:
        """The wrist sensor's force on the tool (3,) [N], base frame (FORCE)."""
        return np.array(self._sensed(), dtype=float)

    def _sensed(self) -> np.ndarray:
        """The sensor's reading at the last tick, as the loop handed it to the controller."""
        return self.loop.arm.force_sensed

    # -- running --------------------------------------------------------------------------
    def run(self, plan: P.Plan) -> None:
        """Execute every step of ``plan`` in order.

        Raises:
            ExecutionError: a step failed; the arm holds its pose.
        """
        if len(self.slots) < plan.slots:
            self.slots.extend([None] * (plan.slots - len(self.slots)))
        for step in plan.leaves():
            self.execute(step)

    def execute(self, step: P.Step) -> None:
        """Execute one step (the loop's ``line`` says which, for observers)."""
        self.loop.line = step.line
        self._running = step.location
        try:
            handler = self._handlers[type(step)]
        except KeyError:
            raise ExecutionError(f"the interpreter cannot run {type(step).__name__} steps",
                                 step.location) from None
        try:
            handler(self, step)
        except ExecutionError:
            self._drop_lost_compliance()
            raise
        except ProtectiveStop as stop:  # (the arm has braked: _tick did it)
            hint = ""
            if stop.joint is not None and isinstance(step, (P.Move, P.JointMove)):
                hint = " (a longer IN or a lower SPEED keeps the joints within their limits)"
            raise ExecutionError(
                f"protective stop: {stop}; the arm braked to rest in {stop.braking:.3f} s and "
                f"holds its joints where it stopped{hint}", step.location) from None
        except Interrupted:
            self.hold_where_it_is()
            raise ExecutionError(f"interrupted at t = {self.loop.t:.3f} s; the arm holds where "
                                 "it is", step.location) from None
        except CosmosError as error:
            self.hold_where_it_is()
            raise ExecutionError(str(error), step.location) from None

    def hold_for(self, duration: float) -> None:
        """Keep servoing the current hold for ``duration`` [s]."""
        for _ in range(self._ticks(duration)):
            self._tick()

    # -- steps ----------------------------------------------------------------------------
    def _move(self, step: P.Move) -> None:
        start = self._cartesian_start()
        target = P.resolve(step.target, self)
        if isinstance(target, P.Pose):
            goal = P.Pose(self._in_range(target.position, step),
                          ori.normalize_quat(target.orientation))
        else:
            position = np.asarray(target, dtype=float)
            if step.relative:
                position = start.position + position
            goal = P.Pose(self._in_range(position, step), start.orientation)
        if self.pressing is not None:  # across the force's direction only
            d = np.asarray(self.pressing.direction, dtype=float)
            goal = P.Pose(goal.position - d * float(d @ (goal.position - start.position)),
                          goal.orientation)
        if self.constraint is not None:
            self._move_on_constraint(start, goal, step)
            return
        mode = TaskMode.POSITION if (step.orientation is P.Orientation.FREE
                                     and not isinstance(target, P.Pose)) else TaskMode.POSE
        vias = [self._in_range(P.resolve(v, self), step) for v in step.via]
        if not step.checked:
            self._check_reach(goal, mode, vias, step)
        if not vias:
            self._check_line(start.position, goal.position, step)
        curved = ViaPath([start.position, *vias, goal.position], start.orientation,
                         goal.orientation, 1.0) if vias else None
        if mode is TaskMode.POSITION and not self.posture_given:
            self.controller.set_posture(self.loop.arm.q)  # the wrist holds where it is
        self._move_along(start, goal, step, mode, curved)

    def _move_on_constraint(self, start: P.Pose, goal: P.Pose, step: P.Move) -> None:
        """A MOVE while complying: along the constraint, to the target's projection on it."""
        row = self.constraint
        assert row is not None
        goal = P.Pose(geometry.nearest_point(row, goal.position), goal.orientation)
        self._check_reach(goal, TaskMode.POSE, [], step)
        kind = int(row[0])
        curved = None  # on a line or a plane, the straight line between two of its points
        if kind not in (shapes.CIRCLE, shapes.SPHERE_CONSTRAINT):
            self._check_line(start.position, goal.position, step)
        else:
            normal = row[4:7] if kind == shapes.CIRCLE else None
            curved = ArcPath(row[1:4], row[7], start.position, goal.position, start.orientation,
                             goal.orientation, 1.0, normal)
        self.controller.set_compliance(None)  # the path is servoed stiffly, then complied on
        self._move_along(start, goal, step, TaskMode.POSE, curved)
        self.controller.set_compliance(row)

    def _move_along(self, start: P.Pose, goal: P.Pose, step: P.Move, mode: TaskMode,
                    curved: ViaPath | ArcPath | None) -> None:
        """Follow ``curved`` (made for 1 s, timed here) or else the straight line; settle."""
        if curved is not None:
            duration = self._duration(step, curved.length, start, goal, mode)
            path: ViaPath | ArcPath | CartesianLine = curved.timed(duration)
        else:
            length = float(np.linalg.norm(goal.position - start.position))
            duration = self._duration(step, length, start, goal, mode)
            path = CartesianLine(start.position, start.orientation, goal.position,
                                 goal.orientation, duration)
        guard = self._guard = step.until
        # A plain move watches for collisions with surfaces (not while pressing on one).
        self._collisions = guard is None and bool(self.stiffness) and self.pressing is None
        try:
            self._follow(path, mode)
            self.hold = goal
            self._settle_cartesian(goal, mode, step, duration)
        except _GuardMet:
            self._guard = None
            self._stop_guarded(mode, step)
            return
        finally:
            self._guard, self._collisions = None, False
        if guard is None:
            return
        sensed = self._sensed()
        raise ExecutionError(
            f"the guarded move reached its target without {guard.words()}: the sensed force "
            f"is {format_value(sensed)} N ({float(np.linalg.norm(sensed)):.2f} N)",
            step.location)

    def _stop_guarded(self, mode: TaskMode, step: P.Move) -> None:
        """The guarded move's condition held: hold the tool where it was then.

        The servo brings the arm to rest there, within the torque limits.
        """
        position, orientation = self.here()
        if mode is TaskMode.POSE:
            orientation = ori.normalize_quat(self.loop.setpoint.orientation.copy())
        self.hold = P.Pose(position, orientation)
        self.mode = mode
        self._joint_hold = None
        self._hold_setpoint()
        if self._come_to_rest(self.tol.settle):
            return
        raise ExecutionError(f"the guarded move met {step.until.words()} "  # type: ignore[union-attr]
                             f"but the arm did not come to rest within {self.tol.settle:g} s",
                             step.location)

    def _duration(self, step: P.Move, length: float, start: P.Pose, goal: P.Pose,
                  mode: TaskMode) -> float:
        """The move's duration: as given, or from its speed and its turn."""
        if step.duration is not None:
            return step.duration
        turn = float(np.linalg.norm(ori.orientation_error(goal.orientation, start.orientation)))
        turning = PROFILE_PEAK * turn / self.tol.angular_speed if mode is TaskMode.POSE else 0.0
        duration = max(PROFILE_PEAK * length / step.speed, turning, self.tol.min_duration)
        if duration > P.MAX_DURATION:
            raise ExecutionError(f"at SPEED {step.speed:g} m/s this move would take "
                                 f"{duration:,.0f} s, more than the {P.MAX_DURATION:,.0f} s a "
                                 "statement may last", step.location)
        return duration

    def _follow(self, path: Sampled, mode: TaskMode) -> None:
        """Servo the Cartesian set-point along ``path``, one sample per tick."""
        self.mode = mode
        self.loop.mode = mode
        self._joint_hold = None
        cartesian = self.loop.setpoint.cartesian
        for rows in chunks(path, self.rate):
            for row in rows:
                cartesian[:] = row
                self._tick()

    # -- compliance and obstacles ----------------------------------------------------------
    def _comply(self, step: P.Comply) -> None:
        row = self._in_range(P.resolve(step.constraint, self), step)
        self.controller.set_compliance(None)
        self.constraint = None
        start = self._cartesian_start()
        goal = P.Pose(geometry.nearest_point(row, start.position), start.orientation)
        self._check_reach(goal, TaskMode.POSE, [], step)
        self._check_line(start.position, goal.position, step)
        distance = float(np.linalg.norm(goal.position - start.position))
        if distance > 0.1 * self.tol.position:  # first to the constraint's nearest point
            duration = max(PROFILE_PEAK * distance / step.speed, self.tol.min_duration)
            self._follow(CartesianLine(start.position, start.orientation, goal.position,
                                       goal.orientation, duration), TaskMode.POSE)
            self.hold = goal
            self._settle_cartesian(goal, TaskMode.POSE, step, duration)
        self.hold = goal
        self.mode = TaskMode.POSE
        self._hold_setpoint()
        self.constraint = row
        self.controller.set_compliance(row)

    def _stiff(self, step: P.Stiff) -> None:
        self.controller.set_compliance(None)
        self.constraint = None
        self._stop_pressing()
        position, orientation = self.here()
        if self.mode is TaskMode.POSE and self._joint_hold is None:
            orientation = self.hold.orientation  # the orientation was servoed: keep its set-point
        self.hold = P.Pose(position, orientation)
        self._joint_hold = None
        self.mode = TaskMode.POSE
        self._hold_setpoint()

    # -- force ----------------------------------------------------------------------------
    def _press(self, step: P.Press) -> None:
        """Press: along the direction until the tool touches, then until the force settles.

        Fails (the arm holding where it is) when the force would take a joint's torque over
        its limit at this posture, when nothing is touched within :data:`P.PRESS_REACH`, or
        when the force does not settle within 5 % of its value in the settling allowance.
        """
        d, force = np.asarray(step.direction, dtype=float), step.force
        self._check_press_torques(step)
        self._stop_pressing()
        start, _ = self.here()
        if self._joint_hold is not None:
            self.hold = P.Pose(start, self.hold.orientation)
            self._joint_hold = None
            self.mode = TaskMode.POSE
        self._hold_setpoint()
        self.controller.set_press(d, force, P.DEFAULT_STIFFNESS)
        self.pressing = step
        eedp, tol = self.controller.eedp, self.tol
        sensed = self._sensed()
        band, settled, need = 0.05 * force, 0, self._ticks(PRESS_SETTLED)
        touched = False
        travel = self._ticks(P.PRESS_REACH / self.controller.approach_speed)
        for _ in range(travel + self._ticks(tol.settle)):
            self._tick()
            applied = -(d[0] * sensed[0] + d[1] * sensed[1] + d[2] * sensed[2])
            if not touched:
                if applied > P.CONTACT_FORCE:
                    touched = True
                    name = self._touching() or ""
                    self.controller.set_press(d, force, self.stiffness.get(
                        name, P.DEFAULT_STIFFNESS), touched=True)
                elif float(d @ (eedp.position - start)) > P.PRESS_REACH:
                    self._stop_pressing()
                    self.hold_where_it_is()
                    raise ExecutionError(
                        f"PRESS found no contact within {P.PRESS_REACH * 1e3:.0f} mm along "
                        f"{format_value(d)}; the arm holds where it is", step.location)
                continue
            settled = settled + 1 if abs(applied - force) <= band else 0
            if settled >= need:
                position, _ = self.here()
                self.hold = P.Pose(position, self.hold.orientation)
                self._hold_setpoint()
                return
        applied = -float(d @ sensed)
        self._stop_pressing()
        self.hold_where_it_is()
        what = (f"the force is {applied:.2f} N, not within 5 % of {force:g} N" if touched
                else "no contact was made")
        raise ExecutionError(f"PRESS did not settle in {tol.settle:g} s: {what}; the arm "
                             "holds where it is", step.location)

    def _check_press_torques(self, step: P.Press) -> None:
        """The torques the force needs at this posture, J^T f + g, within the limits."""
        eedp = self.controller.eedp
        need = eedp.J[0:3].T @ (step.force * np.asarray(step.direction, dtype=float)) \
            + eedp.gravity_torque
        limit = self.controller.torque_limit
        over = np.nonzero(np.abs(need) > limit)[0]
        if over.size:
            i = int(over[0])
            raise ExecutionError(
                f"PRESS {step.force:g} N is over the arm's capacity here: joint {i + 1} would "
                f"need {abs(need[i]):.1f} N m with gravity, over its limit of {limit[i]:g} N m",
                step.location)

    def _stop_pressing(self) -> None:
        """End the PRESS in effect, if any (the motion servo takes every direction again)."""
        if self.pressing is not None:
            self.controller.set_press(None)
            self.pressing = None

    def _avoid_step(self, step: P.Avoid) -> None:
        self.controller.obstacles.add(step.name, self._in_range(P.resolve(step.obstacle, self),
                                                                step))

    def _shift(self, step: P.Shift) -> None:
        field = self.controller.obstacles
        if step.target is not None:
            target = self._in_range(P.resolve(step.target, self), step)
        else:
            target = field.origin(step.name, self.loop.t) + np.array(step.offset, dtype=float)
        field.shift(step.name, target, self.loop.t, step.duration)

    def _forget(self, step: P.Forget) -> None:
        if step.surface:
            self.loop.arm.remove_surface(step.name)  # type: ignore[attr-defined]  # (a simulator's)
            self.stiffness.pop(step.name, None)
            return
        self.controller.obstacles.remove(step.name)

    def _surface(self, step: P.Surface) -> None:
        row = self._in_range(P.resolve(step.shape, self), step)
        depth = -geometry.signed_distance(row, self.here()[0])[0]
        if depth > 0.0:
            raise ExecutionError(f"the tool point is {depth * 1e3:.1f} mm inside surface "
                                 f"'{step.name}' where it would appear", step.location)
        add = getattr(self.loop.arm, "add_surface", None)
        if add is None:
            raise ExecutionError("this arm does not simulate surfaces (SURFACE needs the "
                                 "simulator)", step.location)
        kind = {shapes.PLANE: "plane", shapes.BOX: "box", shapes.SPHERE: "sphere"}[
            int(row[shapes.KIND])]
        add(step.name, kind, row[shapes.ORIGIN], normal=row[shapes.AXIS],
            size=2.0 * row[shapes.HALF], rotation=row[shapes.ROTATION].reshape(3, 3),
            radius=row[shapes.RADIUS], stiffness=step.stiffness, friction=step.friction)
        self.stiffness[step.name] = step.stiffness

    def touching(self) -> list[str]:
        """The surfaces touching the tool, the one pressing hardest first (none: no simulator)."""
        touching = getattr(self.loop.arm, "touching", None)
        return [] if touching is None else list(touching())

    def _touching(self) -> str | None:
        """The surface pressing on the tool hardest, or None."""
        touching = self.touching()
        return touching[0] if touching else None

    def _joint_move(self, step: P.JointMove) -> None:
        q_start = self._joint_hold if self._joint_hold is not None else self.loop.arm.q.copy()
        q_goal = np.array(step.q, dtype=float)  # (the plan's tuple)
        duration = step.duration
        if duration <= 0.0:
            spread = float(np.abs(q_goal - q_start).max())
            duration = max(PROFILE_PEAK * spread / self.tol.joint_rate, self.tol.min_duration)
        self._check_joint_speeds(q_start, q_goal, duration, step)
        self.loop.mode = TaskMode.JOINT
        joints, position = self.loop.setpoint.joints, self.loop.setpoint.position
        for samples in chunks(JointMove(q_start, q_goal, duration), self.rate):
            positions = self._tool_positions(samples[:, 0])  # the set-point, for observers
            for sample, point in zip(samples, positions, strict=True):
                joints[:] = sample
                position[:] = point
                self._tick()
        self._joint_hold = q_goal.copy()
        deadline = self._ticks(self.tol.settle)
        arm = self.loop.arm
        for _ in range(deadline):
            if (np.abs(arm.q - q_goal).max() <= self.tol.joint_angle
                    and np.abs(arm.dq).max() <= self.tol.joint_speed):
                break
            self._tick()
        else:
            worst = int(np.argmax(np.abs(arm.q - q_goal)))
            raise ExecutionError(
                f"the joint move did not complete: joint {worst + 1} is "
                f"{math.degrees(abs(arm.q[worst] - q_goal[worst])):.2f} deg from its target "
                f"{self.tol.settle:g} s after the move's {duration:.2f} s", step.location)
        position, orientation = self._pose_of_joint_hold()
        self.hold = P.Pose(position, orientation)
        self.mode = TaskMode.POSE

    def _hold_step(self, step: P.Hold) -> None:
        arm = self.loop.arm
        if step.force is not None:
            arm.apply_force(np.array(step.force, dtype=float))
        try:
            self.hold_for(step.duration)
        finally:
            if step.force is not None:
                arm.apply_force(np.zeros(3))

    def _set_tool(self, step: P.SetTool) -> None:
        old = self.controller.robot.tool_offset
        offset = np.array(step.offset, dtype=float)
        self.controller.set_tool(offset)
        self.loop.arm.set_tool(offset)
        if self._joint_hold is None:
            # The arm stays where it is: the hold moves with the tool point.
            orientation = (self.here()[1] if self.mode is TaskMode.POSITION
                           else self.hold.orientation)
            shift = ori.matrix_from_quat(orientation) @ (offset - old)
            self.hold = P.Pose(self.hold.position + shift, orientation)
        self._hold_setpoint()

    def _set_posture(self, step: P.SetPosture) -> None:
        """POSTURE: the null space holds ``q`` from now on (an ORIENT FREE move keeps it).

        The posture goes from the one held to ``q`` on the quintic profile of a MOVE JOINTS
        without IN (peak joint rate :attr:`Tolerances.joint_rate`), the task holding its
        set-point: a step would kick the null space as hard as its gains allow, and the
        arm's nonlinear terms at that speed disturb the task more than a smooth swing does.
        """
        q_start = self.controller.posture.copy()
        q_goal = np.array(step.q, dtype=float)  # (the plan's tuple, checked by the compiler)
        spread = float(np.abs(q_goal - q_start).max())
        duration = max(PROFILE_PEAK * spread / self.tol.joint_rate, self.tol.min_duration)
        self.posture_given = True
        for samples in chunks(JointMove(q_start, q_goal, duration), self.rate):
            for sample in samples:
                self.controller.set_posture(sample[0])
                self._tick()

    def _set_gains(self, step: P.SetGains) -> None:
        from cosmos.control.setpoint import Gains

        self.controller.set_gains(Gains(step.kp, step.kv, joint_kp=step.kp, joint_kv=step.kv))

    def _print(self, step: P.Print) -> None:
        text = " ".join(format_value(P.resolve(item, self)) for item in step.items)
        try:
            self.stdout.write(text + "\n")
            self.stdout.flush()
        except OSError as error:  # (a full disk, a closed pipe)
            raise ExecutionError(f"PRINT cannot write to standard output: "
                                 f"{error.strerror or error}", step.location) from None

    def _bind(self, step: P.Bind) -> None:
        self.slots[step.slot] = step.value.evaluate(self)

    _handlers: dict[type, Callable[[Interpreter, P.Step], None]] = {
        P.Move: _move,  # type: ignore[dict-item]
        P.JointMove: _joint_move,  # type: ignore[dict-item]
        P.Hold: _hold_step,  # type: ignore[dict-item]
        P.SetTool: _set_tool,  # type: ignore[dict-item]
        P.SetGains: _set_gains,  # type: ignore[dict-item]
        P.SetPosture: _set_posture,  # type: ignore[dict-item]
        P.Print: _print,  # type: ignore[dict-item]
        P.Bind: _bind,  # type: ignore[dict-item]
        P.Comply: _comply,  # type: ignore[dict-item]
        P.Stiff: _stiff,  # type: ignore[dict-item]
        P.Avoid: _avoid_step,  # type: ignore[dict-item]
        P.Shift: _shift,  # type: ignore[dict-item]
        P.Forget: _forget,  # type: ignore[dict-item]
        P.Surface: _surface,  # type: ignore[dict-item]
        P.Press: _press,  # type: ignore[dict-item]
    }

    # -- helpers --------------------------------------------------------------------------
    def _in_range(self, value: object, step: P.Step) -> np.ndarray:
        """A position (or a shape's row) computed at run time, checked in range.

        As the compiler checks constants: finite, no coordinate beyond
        :data:`~cosmos.plan.plan.MAX_LENGTH`.
        """
        array = np.asarray(value, dtype=float)
        if not np.isfinite(array).all() or np.abs(array).max(initial=0.0) > P.MAX_LENGTH:
            raise ExecutionError(f"a position computed from HERE is out of range: "
                                 f"{format_value(array)} (lengths are at most "
                                 f"{P.MAX_LENGTH:g} m)", step.location)
        return array

    def _tick(self) -> None:
        try:
            self.loop.tick()
        except ProtectiveStop as stop:
            stop.braking = self._brake()
            raise
        if self.on_tick is not None:
            self.on_tick()
        if self._guard is not None and self._guard.holds(self._sensed()):
            raise _GuardMet
        if self._collisions:
            self._watch_collisions()

    def _watch_collisions(self) -> None:
        """A plain move pressing on a surface harder than COLLISION_FORCE has collided."""
        contact = self.loop.arm.contact_force
        size = math.hypot(contact[0], contact[1], contact[2])
        if size <= COLLISION_FORCE:
            return
        name = self._touching() or "?"
        self._collisions = False
        position, orientation = self.here()
        # Held on the surface, not in it: out of it by the depth the force stands for.
        back = contact / self.stiffness.get(name, P.DEFAULT_STIFFNESS)
        self.hold = P.Pose(position + back, orientation if self.mode is TaskMode.POSE
                           else self.hold.orientation)
        self.mode, self._joint_hold = TaskMode.POSE, None
        self._hold_setpoint()
        self._come_to_rest(COLLISION_SETTLE)  # the servo brings it to rest there
        raise ExecutionError(
            f"collision: the tool met surface '{name}' with {size:.1f} N (more than the "
            f"{COLLISION_FORCE:g} N of a plain move; a guarded move, MOVE ... UNTIL CONTACT, "
            f"stops at the touch), at t = {self.loop.t:.3f} s; the arm holds on the surface",
            self._running)

    def _brake(self) -> float:
        """After a protective stop: end the push and the compliance, brake, hold the joints.

        Returns how long the brake took [s].
        """
        arm = self.loop.arm
        if arm.force.any():
            arm.apply_force(np.zeros(3))  # (the PUSH's statement is over)
        self.controller.set_compliance(None)
        self.constraint = None
        self._stop_pressing()
        braking = self.loop.brake()
        self._joint_hold = arm.q.copy()
        self.mode = TaskMode.POSE
        self.hold = P.Pose(*self._pose_of_joint_hold())
        self._hold_setpoint()
        return braking

    def _come_to_rest(self, seconds: float) -> bool:
        """Servo the hold until the tool is at rest (slower than the tolerance); whether it was.

        At most ``seconds`` [s].
        """
        velocity = self.controller.tool_velocity
        for _ in range(self._ticks(seconds) + 1):
            self._tick()
            if math.hypot(velocity[0], velocity[1], velocity[2]) <= self.tol.speed:
                return True
        return False

    def _ticks(self, duration: float) -> int:
        return max(0, int(round(duration * self.rate)))

    def _hold_setpoint(self) -> None:
        """Make the loop servo to the current hold."""
        if self._joint_hold is not None:
            self.loop.mode = TaskMode.JOINT
            self.loop.setpoint.hold_joints(self._joint_hold)
        else:
            self.loop.mode = self.mode
            self.loop.setpoint.hold(self.hold.position, self.hold.orientation)

    def _drop_lost_compliance(self) -> None:
        """A compliance the controller let go of (it could not hold it) is over here too."""
        if self.constraint is not None and not self.controller.complying:
            self.constraint = None

    def hold_where_it_is(self) -> None:
        """After a failure: hold the pose the arm is in now, at rest."""
        self._drop_lost_compliance()
        try:
            position, orientation = self.here()
        except CosmosError:
            return
        self._joint_hold = None
        self.mode = TaskMode.POSE
        self.hold = P.Pose(position, orientation)
        self._hold_setpoint()

    def _cartesian_start(self) -> P.Pose:
        """The set-point a Cartesian motion starts from (continuous with the hold)."""
        if self.constraint is not None:  # where the compliance has let the arm go
            return P.Pose(geometry.nearest_point(self.constraint, self.here()[0]),
                          self.hold.orientation)
        if self._joint_hold is not None:
            position, orientation = self._pose_of_joint_hold()
            return P.Pose(position, orientation)
        if self.mode is TaskMode.POSITION:
            _, orientation = self.here()  # the orientation was free: take it as it is
            return P.Pose(self.hold.position, orientation)
        return self.hold

    def _pose_of_joint_hold(self) -> tuple[np.ndarray, np.ndarray]:
        placement = self.robot.tool_placement(self._joint_hold)
        return placement.translation.copy(), ori.quat_from_matrix(placement.rotation)

    def _tool_positions(self, qs: np.ndarray) -> np.ndarray:
        """The tool point's position (N, 3) at each joint configuration of ``qs`` (N, n)."""
        data = self.robot.model.createData()
        return np.array([self.robot.tool_placement(q, data).translation for q in qs])

    def _check_joint_speeds(self, q_start: np.ndarray, q_goal: np.ndarray, duration: float,
                            step: P.Step) -> None:
        """Refuse a joint move whose profile would turn a joint faster than its speed limit.

        The quintic profile peaks at ``PROFILE_PEAK |q_goal - q_start| / duration``.
        """
        limit = self.loop.speed_limit
        peak = PROFILE_PEAK * np.abs(q_goal - q_start) / duration
        over = np.flatnonzero(peak > limit)
        if over.size:
            i = int(over[0])
            shortest = float(np.max(PROFILE_PEAK * np.abs(q_goal - q_start) / limit))
            raise ExecutionError(
                f"the joint move would turn joint {i + 1} at {peak[i]:.2f} rad/s, over its speed "
                f"limit of {limit[i]:.2f} rad/s: give it IN {math.ceil(shortest * 100) / 100:g} S "
                "or more", step.location)

    def _check_reach(self, goal: P.Pose, mode: TaskMode, vias: list[np.ndarray],
                     step: P.Step) -> None:
        rotation = None if mode is TaskMode.POSITION else ori.matrix_from_quat(goal.orientation)
        tool = self.robot.tool_offset
        for point in [*vias, goal.position]:
            problem = self.workspace.pose_problem(point, rotation, tool)
            if problem:
                raise ExecutionError(
                    f"target {format_value(point)} is out of reach: {problem}", step.location)

    def _check_line(self, start: np.ndarray, goal: np.ndarray, step: P.Step) -> None:
        """Refuse a straight line that passes where the arm cannot reach (as the compiler does).

        The compiler checks a line whose ends it knows; one that starts where the arm is (a
        move after a PUSH, a compliance, a target or a start computed from HERE) is known only
        now. The test is :meth:`Workspace.line_problem`, the compiler's.
        """
        problem = self.workspace.line_problem(start, goal, self.robot.tool_offset)
        if problem:
            raise ExecutionError(problem, step.location)

    def _settle_cartesian(self, goal: P.Pose, mode: TaskMode, step: P.Step,
                          duration: float) -> None:
        """Hold the goal until the move completes, or fail when its allowance runs out.

        The controller's last tick measured the error to the set-point, which is now the
        goal, and the tool's velocity; those are what completion is judged on.
        """
        controller, tol = self.controller, self.tol
        e, velocity, dq = controller.error, controller.tool_velocity, self.loop.arm.dq
        check_angle = mode is TaskMode.POSE
        error = angle = speed = math.inf
        for _ in range(self._ticks(tol.settle) + 1):
            self._tick()
            error = math.hypot(e[0], e[1], e[2])
            angle = math.hypot(e[3], e[4], e[5])  # zero for a position-only task
            speed = math.hypot(velocity[0], velocity[1], velocity[2])
            if error <= tol.position and angle <= tol.angle and speed <= tol.speed and (
                    check_angle or max(abs(dq.max()), abs(dq.min())) <= tol.rest_speed):
                return  # (without an orientation task the null space must be at rest too)
        reason = self._why_not_complete(error, angle, speed)
        raise ExecutionError(
            f"the move did not complete in its {duration:.2f} s and {tol.settle:g} s more: "
            f"{reason}", step.location)

    def _why_not_complete(self, error: float, angle: float, speed: float) -> str:
        arm = self.loop.arm
        lower, upper = self.robot.lower, self.robot.upper
        near = self.controller.limit_range + 1e-6  # where the limits' potential holds a joint
        pressed = []
        for i in range(len(arm.q)):
            if arm.q[i] - lower[i] <= near or upper[i] - arm.q[i] <= near:
                limit = lower[i] if arm.q[i] - lower[i] < upper[i] - arm.q[i] else upper[i]
                pressed.append(f"joint {i + 1} ({math.degrees(arm.q[i]):.1f} deg) against "
                               f"its limit of {math.degrees(limit):.0f} deg")
        parts = [f"the tool point is still {error * 1e3:.1f} mm"]
        if angle > self.tol.angle:
            parts.append(f"{math.degrees(angle):.2f} deg")
        text = " and ".join(parts) + " from the target"
        if speed > self.tol.speed:
            text += f" and moving at {speed * 1e3:.1f} mm/s"
        if pressed:
            text += ", with " + " and ".join(pressed)
        blocking = self._blocking_obstacle()
        if blocking:
            text += f", held back by obstacle {blocking}"
        return text

    def _blocking_obstacle(self) -> str | None:
        """The obstacle nearest to the arm, if the arm is within its margin, for messages."""
        field = self.controller.obstacles
        if not field.count:
            return None
        clearances = self.controller.clearances[:, :field.count]
        link, index = np.unravel_index(int(np.argmin(clearances)), clearances.shape)
        clearance = float(clearances[link, index])
        if clearance >= field.rows[index][MARGIN]:
            return None
        name = self.controller.capsule_names[link]
        return (f"'{field.names[index]}' (its clearance to the {name} is "
                f"{clearance * 1e3:.1f} mm)")
