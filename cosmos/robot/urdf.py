r"""Arms from URDF files: the Franka Panda and the UR5 of ``example-robot-data``, or any serial arm.

:func:`load` returns a :class:`cosmos.robot.Robot`, the kind of object :func:`cosmos.robot.puma560`
returns: a ``pinocchio.Model`` with a frame ``flange`` and a frame ``tool``, and an
:class:`UrdfArm` in place of the PUMA's parameter table.

**Reading a file.** Pinocchio's URDF parser builds the model (masses, centres of mass and
inertia tensors; joint position, velocity and effort limits from each joint's ``<limit>``).
Then the arm is the chain of joints from the base to the *flange*: the frame named by
``tool_frame`` (for the Panda ``panda_link8``, for the UR5 ``tool0``; for another file, by
default the last frame of the file's last joint). Joints off that chain (a gripper's
fingers) are locked where the model's neutral configuration puts them
(``pinocchio.buildReducedModel``), so that their links' masses ride with the link they hang
from. Every joint of the chain must be revolute (a prismatic joint is refused; a continuous
joint, whose angle Pinocchio would store as a cosine and a sine, is taken as revolute within
+-360 deg, and the arm's ``notes`` say so), have a positive effort and velocity limit and a
range, and carry a body with mass: a file that breaks one of these is refused with a
:class:`cosmos.errors.CosmosError` naming the joint and what is missing.

**What a URDF does not give**: rotor inertias (URDF has no field for them: the armature is
zero, as Pinocchio's parser leaves it) and friction (zero). HOME is the arm's rest posture,
:data:`HOME`; for a file, all zeros, each clipped into its joint's range.

**Capsules** (the links' bodies, for obstacle avoidance, the simulator's link contact and
the PUMA-style view) are built from the model, one per link of the chain and one for the base
link (the link no joint moves, ``protected=False`` as the PUMA's column), then one named
``tool`` from the flange to the tool point, as round as the last link's, which follows the
program's TOOL as the PUMA's hand does; see :func:`_capsule` and docs/robots.md for the rule.
Their ends are OP_FRAMEs added to the model, ``<link>_capsule_start`` and
``<link>_capsule_end``, on the joint that moves the link. Meshes that cannot be loaded are
not an error (the capsules come from the inertias instead), but the arm's ``notes`` say so,
and the command line prints them as warnings.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from cosmos import _checks
from cosmos.errors import ArgumentError, CosmosError
from cosmos.robot.spec import Capsule, named_posture

if TYPE_CHECKING:
    from cosmos.robot.model import Robot

#: The arms of ``example-robot-data``: (URDF file under its ``robots`` folder, flange frame).
ARMS = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_link8"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
}
#: Their rest postures, HOME [deg] (LANGUAGE.md, "Robots (v1)").
HOME = {
    "panda": (0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0),
    "ur5": (0.0, -90.0, 90.0, -90.0, -90.0, 0.0),
}
#: The largest URDF file read [bytes]: a description of a serial arm is some tens of KB.
MAX_FILE_BYTES = 8 * 2**20
#: The most joints an arm may have.
MAX_JOINTS = 32
#: Revolute joints as Pinocchio's URDF parser makes them (an axis of the frame, or another).
_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


class RobotFileError(CosmosError):
    """A robot description that cannot be used: says which file and why."""

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        super().__init__(f"cannot use the robot description '{path}': {reason}")
        self.path, self.reason = str(path), reason


@dataclass(frozen=True)
class UrdfArm:
    """What a Robot reads of an arm loaded from a URDF file (the PUMA's is an ``ArmSpec``).

    Attributes:
        name: the arm's name (``panda``, ``ur5``, or the file's robot name).
        path: the URDF file.
        gravity: gravity in the base frame (3,) [m/s^2].
        joints: the chain's joint names, base first.
        flange: the URDF frame the flange is at.
        lower, upper: joint limits (n,) [rad].
        torque_limit: effort limits (n,) [N m].
        speed_limit: velocity limits (n,) [rad/s].
        viscous_friction, coulomb_friction: zeros (n,) and (n, 2): a URDF gives none.
        postures: named postures (``home``), each (n,) [rad].
        capsules: the links' bodies (see the module's description).
        locked: the joints of the file that are locked (off the chain), by name.
        sources: for each capsule, what its radius was taken from (``collision``, ``visual``
            or ``inertia``; ``tool`` for the tool's, the last link's radius).
        notes: what of the file could not be read, and what was done instead (a geometry
            whose meshes did not load); the command line prints each as a warning.
    """

    name: str
    path: str
    gravity: np.ndarray
    joints: tuple[str, ...]
    flange: str
    lower: np.ndarray
    upper: np.ndarray
    torque_limit: np.ndarray
    speed_limit: np.ndarray
    viscous_friction: np.ndarray
    coulomb_friction: np.ndarray
    postures: dict[str, np.ndarray]
    capsules: tuple[Capsule, ...] = field(default=())
    locked: tuple[str, ...] = ()
    sources: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    dh: None = None  # (no DH table: the model is the description)

    @property
    def nv(self) -> int:
        """Number of joints."""
        return len(self.joints)

    def posture(self, name: str) -> np.ndarray:
        """A named posture (n,) [rad]; the error lists the names that exist."""
        return named_posture(self.postures, name).copy()

    def check_configuration(self, q: npt.ArrayLike, name: str = "q") -> np.ndarray:
        """Return ``q`` as joint angles (n,) [rad], checked for shape, NaN and the limits."""
        return _checks.within(name, _checks.vector(name, q, self.nv), self.lower, self.upper)


def robots_folder() -> Path:
    """The ``robots`` folder of the installed ``example-robot-data`` package."""
    from importlib import metadata

    try:
        distribution = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise CosmosError("the package example-robot-data, which holds the Panda's and the "
                          "UR5's descriptions, is not installed") from None
    folder = Path(str(distribution.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not folder.is_dir():
        raise CosmosError(f"example-robot-data is installed but has no robots folder at "
                          f"{folder}")
    return folder


def package_dirs() -> list[str]:
    """Where ``package://example-robot-data/...`` mesh paths resolve (for the visual model)."""
    return [str(robots_folder().parent.parent)]


def load(name_or_path: str | os.PathLike[str], tool_frame: str | None = None,
         tool: npt.ArrayLike = (0.0, 0.0, 0.0)) -> Robot:
    """The robot ``puma560``, ``panda`` or ``ur5``, or the serial arm of a URDF file.

    Args:
        name_or_path: an arm's name, or the path of a ``.urdf`` file.
        tool_frame: the URDF frame the flange is at (for a file; default: the last frame of
            its last joint). The named arms have their own.
        tool: tool point offset from the flange, in the flange frame, (3,) [m].

    Raises:
        RobotFileError: a file that cannot be read, parsed or used (see the module's
            description).
        ArgumentError: an unknown name, or a tool frame given for a named arm.
    """
    from cosmos.robot.model import Robot, puma560

    text = os.fspath(name_or_path)
    if text == "puma560" or text in ARMS:
        if tool_frame is not None:
            raise ArgumentError("tool_frame", f"none for the named arm {text!r} (it has its "
                                "own flange)", repr(tool_frame))
        if text == "puma560":
            return puma560(tool)
        arm, model = _named(text)
        return Robot(arm, tool, pin.Model(model))  # type: ignore[arg-type]
    if not text.lower().endswith(".urdf"):
        names = ", ".join(["puma560", *ARMS])
        raise ArgumentError("robot", f"one of {names}, or the path of a .urdf file",
                            repr(text))
    arm, model = read(Path(text), tool_frame)
    return Robot(arm, tool, model)  # type: ignore[arg-type]


@functools.cache
def _named(name: str) -> tuple[UrdfArm, pin.Model]:
    """A named arm of example-robot-data, read once per process (copies are handed out)."""
    file, flange = ARMS[name]
    arm, model = read(robots_folder() / file, flange, name)
    home = np.radians(HOME[name])
    arm.postures["home"] = arm.check_configuration(home, f"{name}'s HOME")
    return arm, model


def read(path: Path, tool_frame: str | None = None, name: str | None = None
         ) -> tuple[UrdfArm, pin.Model]:
    """The arm of the URDF file at ``path`` and its reduced Pinocchio model (see :func:`load`)."""
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise RobotFileError(path, exc.strerror or str(exc)) from None
    if not path.is_file():
        raise RobotFileError(path, "it is not a file")
    if size > MAX_FILE_BYTES:
        raise RobotFileError(path, f"it is {size / 2**20:.0f} MB, more than a URDF of an arm "
                             f"needs ({MAX_FILE_BYTES / 2**20:.0f} MB at most)")
    full, read_notes = _parse(path)
    if full.njoints <= 1:
        raise RobotFileError(path, "it has no joints (a robot of one fixed link)")
    flange = _flange_frame(full, tool_frame, path)
    chain = _chain(full, full.frames[flange].parentJoint)
    if not chain:
        raise RobotFileError(path, f"no joint moves the frame '{full.frames[flange].name}'")
    if len(chain) < 2:
        raise RobotFileError(path, f"its chain has one joint, '{full.names[chain[0]]}': COSMOS "
                             "drives arms of two joints or more")
    if len(chain) > MAX_JOINTS:
        raise RobotFileError(path, f"its chain has {len(chain)} joints, more than "
                             f"{MAX_JOINTS}")
    for joint in chain:
        _check_joint(full, joint, path)
    locked = [j for j in range(1, full.njoints) if j not in chain]
    model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
    model.name = name or full.name or path.stem
    flange_name = full.frames[flange].name
    _check_inertias(model, path, np.clip(pin.neutral(model), model.lowerPositionLimit,
                                         model.upperPositionLimit))
    frame = model.getFrameId(flange_name)
    parent = model.frames[frame]
    placement = parent.placement
    model.addFrame(pin.Frame("flange", parent.parentJoint, frame, placement,
                             pin.FrameType.OP_FRAME))
    model.addFrame(pin.Frame("tool", parent.parentJoint, model.getFrameId("flange"), placement,
                             pin.FrameType.OP_FRAME))
    locked_names = tuple(full.names[j] for j in locked)
    capsules, sources, notes = _capsules(full, model, path, locked)
    n = model.nv
    lower = model.lowerPositionLimit.copy()
    upper = model.upperPositionLimit.copy()
    home = np.clip(np.zeros(n), lower, upper)
    arm = UrdfArm(
        name=model.name, path=str(path), gravity=model.gravity.linear.copy(),
        joints=tuple(model.names[1:]), flange=flange_name, lower=lower, upper=upper,
        torque_limit=model.effortLimit.copy(), speed_limit=model.velocityLimit.copy(),
        viscous_friction=np.zeros(n), coulomb_friction=np.zeros((n, 2)),
        postures={"home": home}, capsules=capsules, locked=locked_names, sources=sources,
        notes=read_notes + notes)
    return arm, model


def _parse(path: Path) -> tuple[pin.Model, tuple[str, ...]]:
    """Pinocchio's model of the file (:func:`_bounded`) and its notes, or its parser's reason.

    The URDF parser (urdfdom) writes why it refuses a file to the process's standard error,
    not into the exception: that stream is caught while it parses, and its first error is
    the reason given.
    """
    import sys
    import tempfile

    text, notes = _bounded(path)
    sys.stderr.flush()
    with tempfile.TemporaryFile() as caught:
        saved = os.dup(2)
        os.dup2(caught.fileno(), 2)
        try:
            model = pin.buildModelFromUrdf(str(path)) if text is None else \
                pin.buildModelFromXML(text)
            failure = None
        except (ValueError, RuntimeError) as exc:
            model, failure = None, exc
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        caught.seek(0)
        said = caught.read(64 * 1024).decode("utf-8", "replace")
    if model is None:
        reasons = [line.split("Error:", 1)[1].strip() for line in said.splitlines()
                   if "Error:" in line]
        reason = reasons[0] if reasons else str(failure).strip().splitlines()[-1]
        raise RobotFileError(path, f"it is not a valid URDF description: {reason}")
    return model, notes


#: The range a continuous joint is given [rad]: a full turn either way from its zero.
CONTINUOUS_RANGE = 2.0 * math.pi


def _bounded(path: Path) -> tuple[str | None, tuple[str, ...]]:
    """The file's text with each continuous joint made revolute over +-:data:`CONTINUOUS_RANGE`.

    None (the file is read as it is) when it has no continuous joint, or is not XML (its
    parser then says why). Pinocchio stores a continuous joint's angle as a cosine and a sine
    (two coordinates for one speed), which the rest of COSMOS, one angle a joint, does not
    take; a real joint turns so far at most between its cable's stops, and the range keeps the
    joint-limit potential and the checks working. The notes say which joints were so taken.
    """
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(path.read_bytes())
    except (ET.ParseError, ValueError):
        return None, ()
    joints = [j for j in root.iter("joint") if j.get("type") == "continuous"]
    if not joints:
        return None, ()
    for joint in joints:
        joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit")
        limit.set("lower", repr(-CONTINUOUS_RANGE))
        limit.set("upper", repr(CONTINUOUS_RANGE))
    names = ", ".join(f"'{j.get('name')}'" for j in joints)
    which = "joint" if len(joints) == 1 else "joints"
    note = (f"its continuous {which} {names} taken as revolute within +-360 deg (a full turn "
            "either way from the zero)")
    return ET.tostring(root, encoding="unicode"), (note,)


def _flange_frame(model: pin.Model, name: str | None, path: Path) -> int:
    """The index of the flange's frame: ``name``, or the last frame of the last joint."""
    if name is not None:
        if not model.existFrame(name):
            known = [f.name for f in model.frames if f.type in (pin.FrameType.BODY,
                                                               pin.FrameType.FIXED_JOINT)]
            shown = ", ".join(known[-8:])
            raise RobotFileError(path, f"it has no frame '{name}' for the tool (its last "
                                 f"frames: {shown})")
        return int(model.getFrameId(name))
    last = model.njoints - 1
    frames = [i for i, f in enumerate(model.frames) if f.parentJoint == last]
    return frames[-1]


def _chain(model: pin.Model, joint: int) -> list[int]:
    """The joints from the base to ``joint``, base first."""
    chain = []
    while joint > 0:
        chain.append(joint)
        joint = model.parents[joint]
    return chain[::-1]


def _check_joint(model: pin.Model, joint: int, path: Path) -> None:
    """A joint of the chain: revolute, with a range, an effort and a velocity limit."""
    name = model.names[joint]
    kind = model.joints[joint].shortname()
    if kind not in _REVOLUTE:
        what = ("continuous (its angle has no range)" if "RUB" in kind else
                "prismatic" if "P" in kind.replace("JointModel", "") else kind)
        raise RobotFileError(path, f"joint '{name}' is {what}: COSMOS drives serial arms of "
                             "revolute joints with limits")
    i = model.joints[joint].idx_v
    low, high = model.lowerPositionLimit[i], model.upperPositionLimit[i]
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise RobotFileError(path, f"joint '{name}' has no range (<limit lower upper>)")
    if not (model.effortLimit[i] > 0 and math.isfinite(model.effortLimit[i])):
        raise RobotFileError(path, f"joint '{name}' has no effort limit (<limit effort>)")
    if not (model.velocityLimit[i] > 0 and math.isfinite(model.velocityLimit[i])):
        raise RobotFileError(path, f"joint '{name}' has no velocity limit (<limit velocity>)")


def _check_inertias(model: pin.Model, path: Path, q: np.ndarray) -> None:
    """Every moving body has a mass, and the joint-space inertia at ``q`` is positive definite.

    (A link may be a point mass; what the control needs is that A(q) can be inverted.)
    """
    for joint in range(1, model.njoints):
        inertia = model.inertias[joint]
        if not (inertia.mass > 0 and math.isfinite(inertia.mass)
                and np.all(np.isfinite(inertia.inertia))):
            raise RobotFileError(path, f"the link moved by joint '{model.names[joint]}' has "
                                 "no mass (<inertial><mass>): its dynamics are unknown")
    A = pin.crba(model, model.createData(), q)
    A = np.triu(A) + np.triu(A, 1).T
    smallest = np.linalg.eigvalsh(A).min()
    if not smallest > 1e-9:
        raise RobotFileError(path, f"its joint-space inertia is singular (smallest eigenvalue "
                             f"{smallest:.3g}): a link lacks <inertial> inertia about its "
                             "joint's axis")


# -- the links' capsules ----------------------------------------------------------------------

#: A capsule's radius from a link's inertia is kept within these bounds [m].
INERTIA_RADIUS = (0.02, 0.15)
_SHORT = 0.01  # a link whose joint origins are closer than this [m] lies along its joint axis


def mesh_dirs(path: str | os.PathLike[str]) -> list[str]:
    """Where a file's ``package://`` meshes are looked for.

    Example-robot-data's share folder, then the file's own folder (a relative path such as
    ``meshes/link1.stl``, which Pinocchio looks for in these folders only), then the folders
    two and three levels above the file (``PKG/urdf/arm.urdf`` gives the folder that holds
    ``PKG``).
    """
    here = Path(path).resolve().parent
    try:
        dirs = package_dirs()
    except CosmosError:
        dirs = []
    return dirs + [str(here), str(here.parent), str(here.parent.parent)]


def geometry(full: pin.Model, path: str | os.PathLike[str], kind: pin.GeometryType,
             locked: list[int], reasons: list[str] | None = None) -> pin.GeometryModel | None:
    """The file's COLLISION or VISUAL geometry, reduced as the model is.

    None if its meshes cannot be loaded (a file with no geometry gives an empty one); then
    why, with Pinocchio's reason, is added to ``reasons`` if given.
    """
    try:
        geom = pin.buildGeomFromUrdf(full, str(path), kind, package_dirs=mesh_dirs(path))
    except (ValueError, RuntimeError, OSError) as error:
        if reasons is not None:
            what = str(error).strip().splitlines()[0] if str(error).strip() else "no reason given"
            reasons.append(f"its {kind.name.lower()} geometry could not be loaded ({what})")
        return None
    if locked:
        _, (geom,) = pin.buildReducedModel(full, [geom], locked, pin.neutral(full))
    return geom


def _points(geom: pin.GeometryModel, placements: list[pin.SE3], joint: int
            ) -> tuple[np.ndarray, np.ndarray]:
    """The points (k, 3) [m, base frame] bounding the geometry on ``joint``, each with a pad.

    Every point of the geometry is within its pad [m] of one of them.

    A mesh gives its vertices (pad 0), a box its corners (0), a sphere its centre (its
    radius), a cylinder or a capsule its two axis ends (its radius).
    """
    import coal

    points, pads = [np.zeros((0, 3))], [np.zeros(0)]
    for obj, oMg in zip(geom.geometryObjects, placements, strict=True):
        if obj.parentJoint != joint:
            continue
        shape = obj.geometry
        if isinstance(shape, coal.BVHModelBase):
            local, pad = np.asarray(shape.vertices()) * obj.meshScale, 0.0
        elif isinstance(shape, coal.ConvexBase):
            local, pad = np.asarray(shape.points()) * obj.meshScale, 0.0
        elif isinstance(shape, coal.Box):
            local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1)
                              for z in (-1, 1)]) * shape.halfSide
            pad = 0.0
        elif isinstance(shape, coal.Sphere):
            local, pad = np.zeros((1, 3)), shape.radius
        elif isinstance(shape, coal.Cylinder | coal.Capsule):
            local = np.array([[0.0, 0.0, -shape.halfLength], [0.0, 0.0, shape.halfLength]])
            pad = shape.radius
        else:  # a plane, a height field...: no body
            continue
        points.append(local @ oMg.rotation.T + oMg.translation)
        pads.append(np.full(len(local), float(pad)))
    return np.vstack(points), np.concatenate(pads)


def _distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The distance of each point (k, 3) from the segment a-b [m]."""
    ab = b - a
    squared = float(ab @ ab)
    t = np.clip((points - a) @ ab / squared, 0.0, 1.0) if squared > 0 else np.zeros(len(points))
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _capsule(points: np.ndarray, pads: np.ndarray, a: np.ndarray, b: np.ndarray,
             axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    r"""The segment (its two ends, base frame [m]) and radius [m] of a link's capsule.

    The segment is parallel to the link: to the line from its joint's origin ``a`` to the
    next joint's origin ``b`` (the flange's for the last link), or to its joint's ``axis``
    where the two are closer than 1 cm. Across, it passes through the centre of the smallest
    circle enclosing the points' projections on the plane normal to it (Badoiu and
    Clarkson's iteration), rather than through ``a``, where the joint housings make a link
    lopsided (the UR5's upper arm). Along, it spans the joint origins' projections, and the
    points' projections less the radius ``r_perp`` of that circle (the ends' hemispheres
    cover the rest). The radius is then the largest of the points' distances from the
    segment plus their pads, and of the joint origins' (so the chain's capsules meet).
    """
    length = float(np.linalg.norm(b - a))
    u = (b - a) / length if length >= _SHORT else axis
    w = points - a
    s = w @ u
    across = w - s[:, None] * u
    centre = across.mean(axis=0)
    for k in range(200):
        far = across[np.argmax(np.linalg.norm(across - centre, axis=1) + pads)]
        centre = centre + (far - centre) / (k + 2)
    reach = float(np.max(np.linalg.norm(across - centre, axis=1) + pads))
    ends = [0.0, float((b - a) @ u)]
    low = min(*ends, float(np.min(s - pads)) + reach)
    high = max(*ends, float(np.max(s + pads)) - reach)
    start, end = a + centre + low * u, a + centre + high * u
    radius = max(float(np.max(_distances(points, start, end) + pads)),
                 float(np.max(_distances(np.array([a, b]), start, end))))
    return start, end, radius


def _inertia_capsule(inertia: pin.Inertia, oMi: pin.SE3, a: np.ndarray, b: np.ndarray,
                     axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    r"""A capsule from the joint origins and the link's inertia, for a link with no geometry.

    The segment is from ``a`` to ``b`` (along ``axis`` from ``a`` by the centre of mass's
    projection where they are closer than 1 cm); the radius that of a solid cylinder of the
    link's mass with its moment about that line through the centre of mass,
    :math:`r = \sqrt{2 I_u / m}`, within :data:`INERTIA_RADIUS`.
    """
    length = float(np.linalg.norm(b - a))
    u = (b - a) / length if length >= _SHORT else axis
    moment = float(u @ (oMi.rotation @ inertia.inertia @ oMi.rotation.T) @ u)
    radius = float(np.clip(math.sqrt(max(2.0 * moment / inertia.mass, 0.0)), *INERTIA_RADIUS))
    if length < _SHORT:
        com = oMi.act(inertia.lever)
        b = a + u * float((com - a) @ u)
    return a, b, radius


def _capsules(full: pin.Model, model: pin.Model, path: str | os.PathLike[str],
              locked: list[int]
              ) -> tuple[tuple[Capsule, ...], tuple[str, ...], tuple[str, ...]]:
    """The links' capsules of the reduced ``model`` (its frames for their ends are added).

    Each link's radius comes from its collision geometry, or its visual geometry where it has
    no collision geometry, or its inertia where it has neither (see :func:`_capsule`); then
    the tool's, from the flange to the tool point, as round as the last link's (it follows
    :meth:`Robot.set_tool`, as the PUMA's hand does). Returns the capsules, what each
    radius was taken from, and the notes of what could not be read (a geometry whose meshes
    did not load, and the capsules that came from inertias instead).
    """
    reasons: list[str] = []
    data = model.createData()
    q = np.clip(pin.neutral(model), model.lowerPositionLimit, model.upperPositionLimit)
    pin.framesForwardKinematics(model, data, q)
    kinds = [("collision", pin.GeometryType.COLLISION), ("visual", pin.GeometryType.VISUAL)]

    @functools.cache
    def loaded(which: int) -> tuple[pin.GeometryModel | None, list[pin.SE3]]:
        """The collision (0) or the visual (1) geometry, and its objects' placements.

        Each is loaded when a link needs it (the visual meshes take a second).
        """
        geom = geometry(full, path, kinds[which][1], locked, reasons)
        if geom is None:
            return None, []
        return geom, [data.oMi[o.parentJoint] * o.placement for o in geom.geometryObjects]
    flange = data.oMf[model.getFrameId("flange")].translation
    capsules, sources = [], []
    for joint in range(model.njoints):
        oMi = data.oMi[joint]
        a = oMi.translation.copy()
        b = (data.oMi[joint + 1].translation if joint + 1 < model.njoints else flange).copy()
        axis = _axis(model, joint, oMi) if joint > 0 else np.array([0.0, 0.0, 1.0])
        link = _link_name(model, joint)
        for which in range(len(kinds)):
            geom, placements = loaded(which)
            if geom is None:
                continue
            points, pads = _points(geom, placements, joint)
            if len(points):
                start, end, radius = _capsule(points, pads, a, b, axis)
                source = kinds[which][0]
                link = next(model.frames[o.parentFrame].name for o in geom.geometryObjects
                            if o.parentJoint == joint)
                break
        else:
            if joint == 0:  # a base link with no geometry: none (it does not move, and
                continue    # obstacles may touch it anyway)
            source = "inertia"
            start, end, radius = _inertia_capsule(model.inertias[joint], oMi, a, b, axis)
        names = []
        for side, point in (("start", start), ("end", end)):
            name = f"{link}_capsule_{side}"
            placement = pin.SE3(np.eye(3), oMi.actInv(point))
            model.addFrame(pin.Frame(name, joint, model.getFrameId(model.names[joint])
                                     if joint > 0 else 0, placement, pin.FrameType.OP_FRAME))
            names.append(name)
        radius = math.ceil(radius * 1e4) / 1e4  # [m], to 0.1 mm, up
        capsules.append(Capsule(link, names[0], names[1], radius, joint > 0))
        sources.append(source)
    if capsules and capsules[-1].protected:
        capsules.append(Capsule("tool", "flange", "tool", capsules[-1].radius, True))
        sources.append("tool")
    guessed = [c.name for c, s in zip(capsules, sources, strict=True) if s == "inertia"]
    if reasons and guessed:
        reasons.append(f"the capsules of {', '.join(guessed)} (what obstacles are kept from) "
                       "are made from their inertias, and may not cover their bodies")
    return tuple(capsules), tuple(sources), tuple(reasons)


def _axis(model: pin.Model, joint: int, oMi: pin.SE3) -> np.ndarray:
    """The axis of a revolute ``joint`` in the base frame, at the placement ``oMi``."""
    kind = model.joints[joint].shortname()
    local = {"JointModelRX": np.array([1.0, 0.0, 0.0]), "JointModelRY": np.array([0.0, 1.0, 0.0]),
             "JointModelRZ": np.array([0.0, 0.0, 1.0])}.get(kind)
    if local is None:
        local = np.asarray(model.joints[joint].extract().axis, dtype=float)
    return oMi.rotation @ local


def _link_name(model: pin.Model, joint: int) -> str:
    """The URDF link that ``joint`` moves (the first body frame on it)."""
    for frame in model.frames:
        if frame.parentJoint == joint and frame.type == pin.FrameType.BODY:
            return str(frame.name)
    return f"link_{model.names[joint]}"


def visual_geometry(arm: UrdfArm) -> pin.GeometryModel | None:
    """The visual geometry of a loaded arm, reduced as its model is.

    Its joints' indices are the model's; None if its meshes cannot be loaded. Read once per
    file and set of locked joints.
    """
    return _visual(arm.path, arm.locked)


@functools.cache
def _visual(path: str, locked: tuple[str, ...]) -> pin.GeometryModel | None:
    full, _ = _parse(Path(path))
    return geometry(full, path, pin.GeometryType.VISUAL, [full.getJointId(n) for n in locked])
