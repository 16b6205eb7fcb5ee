r"""What the compiler reads of an arm without a DH table, from its Pinocchio model.

The compiler's static checks read an arm's joint limits, its postures, its torque limits,
its capsules, the flange's pose at given joint angles and a reach test
(:class:`cosmos.robot.spec.ArmKinematics` for the PUMA 560, from its DH table, without
numpy). For an arm loaded from a URDF file (:func:`cosmos.robot.load`) the same fields come
from its ``pinocchio.Model``: :class:`ModelKinematics`, whose :meth:`~ModelKinematics.
flange_transform` is Pinocchio's forward kinematics of the frame ``flange`` (the pose the
controller and the simulator use), and whose reach test is the
:class:`cosmos.robot.workspace.ChainWorkspace` bound computed by :func:`chain_workspace`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from cosmos.errors import ArgumentError
from cosmos.robot.spec import ArmKinematics, Capsule, named_posture
from cosmos.robot.workspace import ChainWorkspace

if TYPE_CHECKING:
    from cosmos.robot.model import Robot


def chain_workspace(model: pin.Model) -> ChainWorkspace:
    r"""The reach bound of a serial chain's ``flange`` frame (:class:`ChainWorkspace`).

    :math:`\ell_i` is the length of joint *i+1*'s placement in joint *i*'s frame
    (``model.jointPlacements``), :math:`\ell_n` that of the flange frame's placement in the
    last joint's frame; joint 1's axis is its motion subspace's angular part, placed by
    joint 1's placement in the base frame.
    """
    flange = model.frames[model.getFrameId("flange")]
    n = model.njoints - 1
    placement1 = model.jointPlacements[1]
    axis_base = placement1.rotation @ _axis(model, 1)
    origin1 = placement1.translation
    if n >= 2:
        o2 = placement1.act(model.jointPlacements[2].translation)
        along = float(axis_base @ (o2 - origin1))
        centre = origin1 + along * axis_base
        radius = float(np.linalg.norm(o2 - centre))
        lengths = [float(np.linalg.norm(model.jointPlacements[i].translation))
                   for i in range(3, n + 1)]
    else:
        centre, radius, lengths = origin1, 0.0, []
    # (the flange frame hangs from the last joint; its placement is in that joint's frame)
    lengths.append(float(np.linalg.norm(flange.placement.translation)))
    return ChainWorkspace(tuple(float(v) for v in centre),  # type: ignore[arg-type]
                          radius + math.fsum(lengths),
                          tuple(float(v) for v in axis_base))  # type: ignore[arg-type]


def _axis(model: pin.Model, joint: int) -> np.ndarray:
    """The rotation axis of revolute ``joint`` in its own frame (3,): its motion subspace."""
    data = model.createData()
    q = pin.neutral(model)
    pin.computeJointJacobians(model, data, q)
    # The joint's column of its own local Jacobian: the angular part is its axis.
    J = pin.getJointJacobian(model, data, joint, pin.ReferenceFrame.LOCAL)
    column = model.joints[joint].idx_v
    return np.asarray(J[3:, column], dtype=float)


class ModelKinematics:
    """The compiler's view of an arm (the fields of :class:`ArmKinematics`), from its model.

    Args:
        robot: the arm (:func:`cosmos.robot.load`); its tool offset is not used: the
            compiler adds the program's TOOL to the flange's pose itself.

    Attributes:
        name: the arm's name.
        lower, upper: joint limits (n,) [rad].
        postures: named joint configurations (``home``), each (n,) [rad].
        capsules: the links' bodies.
        torque_limit: effort limits (n,) [N m].
        workspace: the reach bound (:class:`ChainWorkspace`).
        joint1_axis: a point of joint 1's axis and its direction, base frame, (3,) each
            (PRESS's static torque estimate).
    """

    dh = None  # (no DH table: the model is the description)

    def __init__(self, robot: Robot) -> None:
        self.name: str = robot.name
        self.lower = tuple(float(v) for v in robot.lower)
        self.upper = tuple(float(v) for v in robot.upper)
        self.postures = {name: tuple(float(v) for v in q) for name, q in robot.postures.items()}
        self.capsules: tuple[Capsule, ...] = tuple(robot.spec.capsules)
        self.torque_limit = tuple(float(v) for v in robot.torque_limit)
        self._model = pin.Model(robot.model)
        self._data = self._model.createData()
        self._flange = int(self._model.getFrameId("flange"))
        self.workspace = chain_workspace(self._model)
        self.joint1_axis = (self.workspace.centre, self.workspace.axis)

    @property
    def nv(self) -> int:
        """Number of joints."""
        return int(self._model.nv)

    def posture(self, name: str) -> tuple[float, ...]:
        """A named posture (n,) [rad]; the error lists the names that exist."""
        return named_posture(self.postures, name)  # type: ignore[no-any-return]

    def flange_transform(self, q: tuple[float, ...] | list[float]
                         ) -> tuple[tuple[float, float, float, float], ...]:
        """The flange's pose (four rows of 4) in the base frame at ``q`` (n,) [rad].

        Pinocchio's forward kinematics of the model's ``flange`` frame: the pose the
        controller drives and the simulator integrates.
        """
        if len(q) != self.nv:
            raise ArgumentError("q", f"a vector of {self.nv} numbers", f"{len(q)}")
        pin.framesForwardKinematics(self._model, self._data, np.asarray(q, dtype=float))
        T = self._data.oMf[self._flange].homogeneous
        return tuple(tuple(float(v) for v in row) for row in T)  # type: ignore[return-value, misc]


def kinematics_of(robot: Robot) -> ArmKinematics | ModelKinematics:
    """What the compiler reads of ``robot``: the PUMA's table, or :class:`ModelKinematics`."""
    from cosmos.robot.spec import ArmSpec

    if isinstance(robot.spec, ArmSpec):
        return robot.spec.kinematics
    return ModelKinematics(robot)
