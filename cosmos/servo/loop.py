"""The servo loop: one controller, one arm, a fixed rate, and observers watching.

Each :meth:`ServoLoop.tick` reads the arm's state, asks the controller for torques for the
current set-point, lets the observers see the tick (state, set-point and command at the same
instant), and then applies the torques to the arm for one servo period. The loop knows the
arm only through the small :class:`Arm` protocol, so a real arm's torque interface can stand
where the simulator stands.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import numpy.typing as npt

from cosmos import _checks
from cosmos.control import OperationalSpaceController, SetPoint, TaskMode


class Arm(Protocol):
    """What the servo loop needs of an arm: state, a torque input, a tool and a push."""

    t: float  # [s]
    q: np.ndarray  # (n,) [rad]
    dq: np.ndarray  # (n,) [rad/s]
    tau: np.ndarray  # (n,) [N m], as applied (after saturation)
    force: np.ndarray  # (3,) [N], external force on the tool point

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


class ServoLoop:
    """Runs a controller against an arm at a fixed servo rate.

    Args:
        controller: the operational-space controller.
        arm: the arm (the simulator, or anything with the :class:`Arm` interface).
        rate: servo rate [Hz]; the arm must step by ``1 / rate`` per :meth:`Arm.step`.

    Attributes:
        setpoint: the set-point the next tick servoes to (filled in place by the caller).
        mode: the task of the next tick (:class:`TaskMode`).
        ticks: ticks run so far.
        line: the program line being executed, for observers (0 when none).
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

    @property
    def t(self) -> float:
        """The arm's time [s]."""
        return self.arm.t

    def tick(self) -> np.ndarray:
        """Run one servo period; returns the commanded torques (n,) [N m] (before saturation)."""
        arm = self.arm
        tau = self.controller.command(arm.q, arm.dq, self.setpoint, self.mode, arm.t)
        for observer in self.observers:
            observer.on_tick(self)
        arm.step(tau)
        self.ticks += 1
        return tau

    def settle_observation(self) -> None:
        """Refresh the controller's view of the arm without stepping (for a final trace row)."""
        arm = self.arm
        self.controller.command(arm.q, arm.dq, self.setpoint, self.mode, arm.t)
