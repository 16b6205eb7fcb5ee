r"""The servo loop: one controller, one arm, a fixed rate, observers watching, a protective stop.

Each :meth:`ServoLoop.tick` reads the arm's state, asks the controller for torques for the
current set-point, lets the observers see the tick (state, set-point and command at the same
instant), and then applies the torques to the arm for one servo period. The loop knows the
arm only through the small :class:`Arm` protocol, so a real arm's torque interface can stand
where the simulator stands.

The controller gets the arm's wrist force sensor (:attr:`Arm.force_sensed`) as a measurement
beside ``(q, dq)``, as a real arm's sensor would hand it over.

The loop also watches the state it hands the controller, as a real arm's controller does:
a joint faster than its speed limit (the robot's ``speed_limit``, Pinocchio's
``model.velocityLimit``), an obstacle inside a link (a clearance below zero) or a link inside
a surface (the arm's collision report, :attr:`Arm.collision`) is a *protective stop*. The
tick raises :class:`ProtectiveStop` before its command is applied; :meth:`ServoLoop.brake`
then stops the arm in joint space within its torque limits and holds
it where it came to rest. The watch costs a compiled call over the joints and one comparison
a tick, and a look at the arm's collision report; what the stop reports (which joint, which
obstacle or surface and link) is worked out only when it trips.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numba
import numpy as np
import numpy.typing as npt

from cosmos import _checks
from cosmos._compiled import specialised
from cosmos.control import OperationalSpaceController, SetPoint, TaskMode
from cosmos.errors import CosmosError


class Arm(Protocol):
    """What the servo loop needs of an arm: state, sensors, a torque input, a tool and a push."""

    t: float  # [s]
    q: np.ndarray  # (n,) [rad]
    dq: np.ndarray  # (n,) [rad/s]
    tau: np.ndarray  # (n,) [N m], as applied (after saturation)
    force: np.ndarray  # (3,) [N], the PUSH force on the tool point, base frame
    force_sensed: np.ndarray  # (3,) [N], the wrist sensor: the external force on the tool
    #                           (contact and PUSH), base frame, as the environment exerts it
    contact_force: np.ndarray  # (3,) [N], the surfaces' part of it
    collision: Any  # a link inside a surface (with .link, .surface, .depth [m]), or None

    def step(self, tau: np.ndarray) -> None:
        """Apply ``tau`` for one servo period."""

    def set_tool(self, offset_flange: npt.ArrayLike) -> None:
        """Move the tool point (where external forces act)."""

    def apply_force(self, force_world: npt.ArrayLike) -> None:
        """Push the tool point with a force in the base frame."""


class Observer(Protocol):
    """Something that watches every tick (a trace) or some of them (a view, a progress line)."""

    def on_tick(self, loop: ServoLoop) -> None:
        """Called once per tick, after the command is computed and before it is applied."""


class ProtectiveStop(CosmosError):
    """The servo loop's watch tripped: a joint too fast, an obstacle in a link, a link in a surface.

    The tick that found it did not apply its command; :meth:`ServoLoop.brake` stops the arm.

    Attributes:
        t: when [s].
        joint: the joint over its speed limit (from 1), or None.
        speed: its speed [rad/s] (signed), or NaN.
        limit: its speed limit [rad/s], or NaN.
        obstacle: the obstacle inside a link, or None.
        link: that link's name, or None.
        surface: the surface a link is inside, or None.
        depth: how deep the obstacle is inside the link, or the link inside the surface [m],
            or NaN.
        braking: how long the brake took [s], once whoever caught the stop has braked.
    """

    def __init__(self, t: float, *, joint: int | None = None, speed: float = math.nan,
                 limit: float = math.nan, obstacle: str | None = None, link: str | None = None,
                 depth: float = math.nan, surface: str | None = None) -> None:
        self.t, self.joint, self.speed, self.limit = t, joint, speed, limit
        self.obstacle, self.link, self.depth, self.surface = obstacle, link, depth, surface
        self.braking = math.nan
        if joint is not None:
            reason = (f"joint {joint} reached {abs(speed):.3f} rad/s "
                      f"({math.degrees(abs(speed)):.1f} deg/s), over its speed limit of "
                      f"{limit:.3f} rad/s ({math.degrees(limit):.4g} deg/s)")
        elif surface is not None:
            reason = f"the {link} is {depth * 1e3:.3g} mm inside surface '{surface}' (a collision)"
        else:
            reason = f"obstacle '{obstacle}' is {depth * 1e3:.3g} mm inside the {link}"
        super().__init__(f"{reason}, at t = {t:.3f} s")


@numba.njit(cache=True, nogil=True)
def first_over(dq, limit):
    """The first joint (from 0) with ``|dq[i]| > limit[i]``, or -1 (the watch's test)."""
    for i in range(dq.size):
        if abs(dq[i]) > limit[i]:
            return i
    return -1


def braking_rate(hold: np.ndarray, slowing: np.ndarray, limit: np.ndarray,
                 fastest: float) -> float:
    r"""The rate :math:`s` [1/s] of a brake :math:`\ddot q = -s \dot q` that the torques allow.

    The brake's torque is :math:`\Gamma = \Gamma_0 - s A \dot q` with
    :math:`\Gamma_0 = b - g`, which keeps the motion as it is (eq. (4) with
    :math:`\ddot q = 0`): :math:`s A \dot q` slows every joint by the same factor, so the
    arm stops along the path it was on in joint space. :math:`s` is the largest in
    :math:`[0, s_{max}]` with :math:`|\Gamma_i| \le M_i = \max(\Gamma_{max,i},
    |\Gamma_{0,i}|)` for every joint (no torque over its limit, or, where the hold alone is
    over it, no worse): each joint with :math:`a_i = (A \dot q)_i \neq 0` bounds it by
    :math:`(\Gamma_{0,i} + \operatorname{sign}(a_i) M_i) / a_i \ge 0`.

    Args:
        hold: :math:`\Gamma_0` (n,) [N m].
        slowing: :math:`A \dot q` (n,) [N m s].
        limit: the torque limits (n,) [N m].
        fastest: :math:`s_{max}` [1/s].
    """
    reach = np.maximum(limit, np.abs(hold))
    rate = fastest
    for g0, a, m in zip(hold, slowing, reach, strict=True):
        if a > 0.0:
            rate = min(rate, (g0 + m) / a)
        elif a < 0.0:
            rate = min(rate, (g0 - m) / a)
    return max(rate, 0.0)


class ServoLoop:
    """Runs a controller against an arm at a fixed servo rate, and stops it when it must.

    Args:
        controller: the operational-space controller.
        arm: the arm (the simulator, or anything with the :class:`Arm` interface).
        rate: servo rate [Hz]; the arm must step by ``1 / rate`` per :meth:`Arm.step`.

    Attributes:
        setpoint: the set-point the next tick servoes to (filled in place by the caller).
        mode: the task of the next tick (:class:`TaskMode`).
        ticks: ticks run so far.
        line: the program line being executed, for observers (0 when none).
        speed_limit: the joints' speed limits (n,) [rad/s] that the watch enforces (the
            robot's; a copy, which a test may change).
        watch: whether :meth:`tick` makes protective stops (True).
    """

    def __init__(self, controller: OperationalSpaceController, arm: Arm,
                 rate: float = 1000.0) -> None:
        self.controller = controller
        self.arm = arm
        self.rate = _checks.positive("rate", rate)
        self.period = 1.0 / self.rate
        self.setpoint = SetPoint(len(arm.q))
        self.mode = TaskMode.POSE
        self.ticks = 0
        self.line = 0
        self.observers: list[Observer] = []
        self.speed_limit = np.array(controller.robot.speed_limit, dtype=float)
        self.watch = True
        self._watched: Any = None  # the rates array the watch's kernel was taken for
        self._over: Any = None  # first_over, compiled for it

    @property
    def t(self) -> float:
        """The arm's time [s]."""
        return self.arm.t

    def tick(self) -> np.ndarray:
        """Run one servo period; returns the commanded torques (n,) [N m] (before saturation).

        Raises:
            ProtectiveStop: a joint is over its speed limit, an obstacle is inside a link, or
                a link inside a surface, in the state this tick read; its command was not
                applied (call :meth:`brake`).
        """
        arm = self.arm
        tau = self.controller.command(arm.q, arm.dq, self.setpoint, self.mode, arm.t,
                                      arm.force_sensed)
        if self.watch:
            dq = arm.dq
            if dq is not self._watched:
                self._over = specialised(first_over, dq, self.speed_limit)
                self._watched = dq
            if (self._over(dq, self.speed_limit) >= 0 or self.controller.clearance < 0.0
                    or arm.collision is not None):
                raise self._stop()
        for observer in self.observers:
            observer.on_tick(self)
        arm.step(tau)
        self.ticks += 1
        return tau

    def _stop(self) -> ProtectiveStop:
        """What tripped the watch, as a :class:`ProtectiveStop` (worked out only then)."""
        arm, controller = self.arm, self.controller
        joint = int(first_over(arm.dq, self.speed_limit))
        if joint >= 0:
            return ProtectiveStop(arm.t, joint=joint + 1, speed=float(arm.dq[joint]),
                                  limit=float(self.speed_limit[joint]))
        if not controller.clearance < 0.0:  # (not an obstacle: a link in a surface)
            hit = arm.collision
            return ProtectiveStop(arm.t, surface=hit.surface, link=hit.link,
                                  depth=float(hit.depth))
        field = controller.obstacles
        clearances = controller.clearances[:, :field.count]
        link, index = np.unravel_index(int(np.argmin(clearances)), clearances.shape)
        return ProtectiveStop(arm.t, obstacle=field.names[index],
                              link=controller.capsule_names[link],
                              depth=-float(clearances[link, index]))

    def brake(self, timeout: float = 2.0, rest: float = 1e-3) -> float:
        r"""Stop the arm in joint space within its torque limits, then hold it where it stopped.

        The brake takes the motion controller out of the loop, as a real arm's safety
        controller does: every tick the controller is run on a joint set-point at the state
        itself (which refreshes what observers read: :math:`A`, :math:`b - g`, the tool pose,
        the clearances), and its command is then replaced by the brake's torque
        :math:`\Gamma = b - g - s A \dot q`, :math:`\ddot q = -s \dot q`, with :math:`s` as
        large as the torque limits allow (:func:`braking_rate`) and at most a quarter of the
        servo rate, until every joint is slower than ``rest``. No potential field acts while it
        brakes (inside an obstacle the repulsion would saturate every joint). The set-point
        then holds the joints where they stopped. The observers see every tick.

        Args:
            timeout: the longest the brake goes on [s] before it holds wherever the arm is.
            rest: the joint speed [rad/s] below which the arm counts as stopped.

        Returns:
            How long the brake took [s].
        """
        arm, controller, setpoint = self.arm, self.controller, self.setpoint
        eedp, limit = controller.eedp, controller.robot.torque_limit
        start = arm.t
        self.mode = TaskMode.JOINT
        try:
            for _ in range(max(1, round(timeout * self.rate))):
                q, dq = arm.q, arm.dq
                if max(dq.max(), -dq.min()) <= rest:
                    break
                setpoint.joints[0], setpoint.joints[1], setpoint.joints[2] = q, dq, 0.0
                tau = controller.command(q, dq, setpoint, TaskMode.JOINT, arm.t,
                                         arm.force_sensed)
                slowing = eedp.A @ dq
                rate = braking_rate(eedp.b_minus_g, slowing, limit, self.rate / 4.0)
                tau[:] = eedp.b_minus_g - rate * slowing  # the brake overrides the command
                for observer in self.observers:
                    observer.on_tick(self)
                arm.step(tau)
                self.ticks += 1
        finally:
            setpoint.hold_joints(arm.q)
        return arm.t - start

    def settle_observation(self) -> None:
        """Refresh the controller's view of the arm without stepping (for a final trace row)."""
        arm = self.arm
        self.controller.command(arm.q, arm.dq, self.setpoint, self.mode, arm.t,
                                arm.force_sensed)
