"""What the controller is asked to do at one servo tick: the task and its set-point.

The controller reads these and nothing else from the layers above it (the plan, the
interpreter, the language), so any source of set-points can drive it.
"""

from __future__ import annotations

import enum

import numpy as np
import numpy.typing as npt

from cosmos import _checks
from cosmos.errors import ArgumentError

#: Layout of a Cartesian set-point row, shared by trajectories and the controller.
POSITION = slice(0, 3)  # p_d [m], base frame
ORIENTATION = slice(3, 7)  # q_d (w, x, y, z)
VELOCITY = slice(7, 10)  # v_d [m/s]
ANGULAR_VELOCITY = slice(10, 13)  # omega_d [rad/s], base frame
ACCELERATION = slice(13, 16)  # a_d [m/s^2]
ANGULAR_ACCELERATION = slice(16, 19)  # alpha_d [rad/s^2], base frame
CARTESIAN_SIZE = 19


class TaskMode(enum.Enum):
    """Which coordinates the controller servoes."""

    POSE = "pose"  # position and orientation of the tool point (m = 6)
    POSITION = "position"  # position only; the arm is redundant for it (m = 3)
    JOINT = "joint"  # joint space, for set-up postures (MOVE JOINTS, HOME)


class SetPoint:
    """A desired motion at one instant, in a flat preallocated buffer.

    Attributes:
        cartesian: the Cartesian row (19,), see the module's slices; its views
            ``position``, ``velocity``, ``acceleration``, ``orientation``,
            ``angular_velocity`` and ``angular_acceleration`` share its memory.
        joints: (3, n) desired joint angles [rad], rates [rad/s] and accelerations [rad/s^2].
    """

    __slots__ = ("cartesian", "position", "velocity", "acceleration", "orientation",
                 "angular_velocity", "angular_acceleration", "joints")

    def __init__(self, nv: int) -> None:
        self.cartesian = np.zeros(CARTESIAN_SIZE)
        self.cartesian[ORIENTATION] = (1.0, 0.0, 0.0, 0.0)
        self.position = self.cartesian[POSITION]
        self.velocity = self.cartesian[VELOCITY]
        self.acceleration = self.cartesian[ACCELERATION]
        self.orientation = self.cartesian[ORIENTATION]
        self.angular_velocity = self.cartesian[ANGULAR_VELOCITY]
        self.angular_acceleration = self.cartesian[ANGULAR_ACCELERATION]
        self.joints = np.zeros((3, nv))

    def hold(self, position: npt.ArrayLike, orientation: npt.ArrayLike) -> None:
        """Hold still at ``position`` (3,) [m] with ``orientation`` (w, x, y, z)."""
        self.cartesian[:] = 0.0
        self.position[:] = _checks.vector("position", position, 3)
        self.orientation[:] = _checks.vector("orientation", orientation, 4)

    def hold_joints(self, q: npt.ArrayLike) -> None:
        """Set a motionless joint set-point at ``q`` (n,) [rad]."""
        self.joints[:] = 0.0
        self.joints[0] = _checks.vector("q", q, self.joints.shape[1])


class Gains:
    r"""Gains of the decoupled system's input :math:`F_m` (Figure 1), one set per task.

    ``kp`` and ``kv`` are (6, 6) matrices acting on the Cartesian error (linear rows first)
    in the base frame; a scalar gives the same gain on every axis. ``kv`` defaults to
    critical damping, ``2 sqrt(kp)``.

    Args:
        kp: stiffness [1/s^2] (scalar or (6, 6)).
        kv: damping [1/s] (scalar or (6, 6)); None for ``2 sqrt(kp)`` (scalar ``kp`` only).
        joint_kp: stiffness of joint-space tasks [1/s^2].
        joint_kv: damping of joint-space tasks [1/s]; None for ``2 sqrt(joint_kp)``.
    """

    def __init__(self, kp: float | npt.ArrayLike = 400.0, kv: float | npt.ArrayLike | None = None,
                 joint_kp: float = 400.0, joint_kv: float | None = None) -> None:
        self.kp = self._matrix("kp", kp)
        if kv is None:
            if np.ndim(kp) != 0:
                raise ArgumentError("kv", "a value when kp is a matrix", "None")
            kv = 2.0 * np.sqrt(float(kp))  # type: ignore[arg-type]
        self.kv = self._matrix("kv", kv)
        self.joint_kp = _checks.positive("joint_kp", joint_kp)
        self.joint_kv = (2.0 * np.sqrt(self.joint_kp) if joint_kv is None
                         else _checks.positive("joint_kv", joint_kv, allow_zero=True))

    @staticmethod
    def _matrix(name: str, value: float | npt.ArrayLike) -> np.ndarray:
        if np.ndim(value) == 0:
            return np.eye(6) * _checks.positive(name, value, allow_zero=True)  # type: ignore[arg-type]
        return _checks.matrix(name, value, (6, 6))
