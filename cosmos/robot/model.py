"""A manipulator built from a parameter table: its Pinocchio model and its published limits.

The table (a TOML file beside this module) holds standard Denavit-Hartenberg parameters,
link inertias, actuator data and named postures. :func:`load_robot` turns it into a
:class:`Robot` whose ``model`` is a ``pinocchio.Model`` with

- one revolute joint per DH row, joint *i* placed in DH frame *i-1* and rotating about its z;
- a JOINT frame ``joint<i>`` per joint, and link *i*'s inertia expressed in DH frame *i*
  (a BODY frame ``link<i>`` marks that frame);
- the rotor inertia reflected to the joint, ``Jm G^2``, as the model's armature;
- the joint range as the model's position limits and the torque limits as its effort limits;
- an OP_FRAME ``flange`` (the last DH frame) and an OP_FRAME ``tool`` offset from it.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from cosmos import _checks
from cosmos.errors import ArgumentError


def _dh_transform(d: float, a: float, alpha: float) -> pin.SE3:
    r"""The constant part of a standard DH link transform, :math:`T_z(d) T_x(a) R_x(\alpha)`."""
    rotation = pin.utils.rotate("x", alpha)
    return pin.SE3(rotation, np.array([a, 0.0, 0.0]) + np.array([0.0, 0.0, d]))


@dataclass
class Robot:
    """A serial manipulator: a Pinocchio model plus the data the model does not hold.

    Attributes:
        name: the robot's name.
        model: the ``pinocchio.Model`` (joint limits, effort limits and armature set).
        lower: lower joint limits, (n,) [rad].
        upper: upper joint limits, (n,) [rad].
        torque_limit: actuator torque limits at the joints, (n,) [N m].
        viscous_friction: viscous friction reflected to the joints, ``B G^2``, (n,) [N m s/rad].
        coulomb_friction: Coulomb friction reflected to the joints, ``Tc |G|``, (n, 2)
            [N m], columns for the positive and the negative direction of motion.
        postures: named joint configurations, each (n,) [rad].
        dh: the DH rows ``(d [m], a [m], alpha [rad])`` the model was built from.
    """

    name: str
    model: pin.Model
    lower: np.ndarray
    upper: np.ndarray
    torque_limit: np.ndarray
    viscous_friction: np.ndarray
    coulomb_friction: np.ndarray
    postures: dict[str, np.ndarray]
    dh: list[tuple[float, float, float]] = field(default_factory=list)

    @property
    def nv(self) -> int:
        """Number of joints (degrees of freedom)."""
        return int(self.model.nv)

    @property
    def flange_frame(self) -> int:
        """Frame index of the flange (last DH frame)."""
        return int(self.model.getFrameId("flange"))

    @property
    def tool_frame(self) -> int:
        """Frame index of the tool point."""
        return int(self.model.getFrameId("tool"))

    @property
    def tool_offset(self) -> np.ndarray:
        """Position of the tool point in the flange frame, (3,) [m]."""
        return np.array(self.model.frames[self.tool_frame].placement.translation)

    def set_tool(self, offset_flange: npt.ArrayLike) -> None:
        """Move the tool point to ``offset_flange`` (3,) [m], expressed in the flange frame."""
        offset = _checks.vector("tool offset", offset_flange, 3)
        flange = self.model.frames[self.flange_frame].placement
        frame = self.model.frames[self.tool_frame]
        frame.placement = flange * pin.SE3(np.eye(3), offset)
        self.model.frames[self.tool_frame] = frame

    def posture(self, name: str) -> np.ndarray:
        """A named posture, (n,) [rad]; the error lists the names that exist."""
        try:
            return self.postures[name].copy()
        except KeyError:
            known = ", ".join(sorted(self.postures))
            raise ArgumentError("posture", f"one of {known}", repr(name)) from None

    def check_configuration(self, q: npt.ArrayLike, name: str = "q") -> np.ndarray:
        """Return ``q`` as a vector of joint angles [rad], checked for shape, NaN and limits."""
        q_checked = _checks.vector(name, q, self.nv)
        return _checks.within(name, q_checked, self.lower, self.upper)

    def copy(self) -> Robot:
        """An independent copy: its own ``pinocchio.Model`` (so its tool can differ)."""
        return Robot(
            name=self.name,
            model=pin.Model(self.model),
            lower=self.lower.copy(),
            upper=self.upper.copy(),
            torque_limit=self.torque_limit.copy(),
            viscous_friction=self.viscous_friction.copy(),
            coulomb_friction=self.coulomb_friction.copy(),
            postures={k: v.copy() for k, v in self.postures.items()},
            dh=list(self.dh),
        )


def load_robot(table: dict, tool_offset: npt.ArrayLike = (0.0, 0.0, 0.0)) -> Robot:
    """Build a :class:`Robot` from a parameter table (the structure of ``puma560.toml``).

    Args:
        table: the parsed table: ``name``, ``gravity``, ``joint`` rows and ``postures``.
        tool_offset: tool point in the flange frame, (3,) [m].
    """
    model = pin.Model()
    model.name = table["name"]
    model.gravity = pin.Motion(np.array(table["gravity"], dtype=float), np.zeros(3))
    rows = table["joint"]
    parent, parent_frame = 0, 0
    placement = pin.SE3.Identity()  # joint 1 sits in the base frame (DH frame 0)
    armature, lower, upper, torque, viscous, coulomb, dh = [], [], [], [], [], [], []
    for i, row in enumerate(rows, start=1):
        lo, hi = np.radians(row["limits_deg"])
        joint = model.addJoint(
            parent, pin.JointModelRZ(), placement, f"joint{i}",
            np.array([row["torque_limit"]]), np.array([np.inf]), np.array([lo]), np.array([hi]),
        )
        joint_frame = model.addJointFrame(joint, parent_frame)
        alpha = float(np.radians(row["alpha_deg"]))
        link = _dh_transform(row["d"], row["a"], alpha)  # joint frame -> DH frame i
        inertia_dh = pin.Inertia(row["mass"], np.array(row["com"], dtype=float),
                                 np.diag(np.array(row["inertia"], dtype=float)))
        model.appendBodyToJoint(joint, link.act(inertia_dh), pin.SE3.Identity())
        parent_frame = model.addBodyFrame(f"link{i}", joint, link, joint_frame)
        gear = float(row["G"])
        armature.append(row["Jm"] * gear**2)
        viscous.append(row["B"] * gear**2)
        coulomb.append([c * abs(gear) for c in row["Tc"]])
        lower.append(lo)
        upper.append(hi)
        torque.append(row["torque_limit"])
        dh.append((float(row["d"]), float(row["a"]), alpha))
        parent, placement = joint, link
    model.armature = np.array(armature)
    flange = model.addFrame(
        pin.Frame("flange", parent, parent_frame, placement, pin.FrameType.OP_FRAME))
    model.addFrame(pin.Frame("tool", parent, flange, placement, pin.FrameType.OP_FRAME))
    robot = Robot(
        name=table["name"],
        model=model,
        lower=np.array(lower),
        upper=np.array(upper),
        torque_limit=np.array(torque, dtype=float),
        viscous_friction=np.array(viscous),
        coulomb_friction=np.array(coulomb),
        postures={k: np.radians(np.array(v, dtype=float)) for k, v in table["postures"].items()},
        dh=dh,
    )
    robot.set_tool(tool_offset)
    return robot


def puma560(tool: npt.ArrayLike = (0.0, 0.0, 0.0)) -> Robot:
    """The Unimation PUMA 560 from its published parameters (``puma560.toml``).

    Args:
        tool: tool point offset from the flange, in the flange frame, (3,) [m].
    """
    text = resources.files("cosmos.robot").joinpath("puma560.toml").read_text(encoding="utf-8")
    return load_robot(tomllib.loads(text), tool)
