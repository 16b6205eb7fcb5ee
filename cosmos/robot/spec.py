"""An arm's published description, as data: DH kinematics, inertias, actuators, limits.

:class:`ArmSpec` is the parameter table (``puma560.toml``) read into arrays, with no
dynamics library behind it; :class:`cosmos.robot.Robot` builds the Pinocchio model from it
for everything that moves. :class:`ArmKinematics` is the part of the table the compiler's
static checks read (reach, joint limits, the pose after a joint move, the hand's radius), as
tuples of floats: `cosmos check` loads neither Pinocchio nor numpy (this module imports numpy
only when an :class:`ArmSpec` is made).
"""

from __future__ import annotations

import functools
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from typing import TYPE_CHECKING, Any

from cosmos.errors import ArgumentError

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt


@dataclass(frozen=True)
class Capsule:
    """A segment with a radius that stands for a link's body.

    Attributes:
        name: the link's name.
        start, end: the model frames whose origins are the segment's ends.
        radius: [m].
        protected: kept away from obstacles (False for a part that cannot move away).
    """

    name: str
    start: str
    end: str
    radius: float
    protected: bool = True


@dataclass(frozen=True)
class ArmSpec:
    """A serial arm's parameter table, in SI units and radians.

    Attributes:
        name: the arm's name.
        gravity: gravity in the base frame (3,) [m/s^2].
        dh: standard DH rows ``(d [m], a [m], alpha [rad])``, one per joint.
        lower, upper: joint limits (n,) [rad].
        torque_limit: actuator torque limits at the joints (n,) [N m].
        speed_limit: joint speed limits (n,) [rad/s], where the servo loop's protective
            stop acts (inf where the table gives none).
        mass, com, inertia: link i's mass [kg], centre of mass (n, 3) [m] and principal
            moments (n, 3) [kg m^2], in DH frame i.
        rotor_inertia: motor-side rotor inertia ``Jm`` (n,) [kg m^2].
        gear: gear ratios ``G`` (n,).
        viscous_friction: viscous friction reflected to the joints, ``B G^2`` (n,) [N m s/rad].
        coulomb_friction: Coulomb friction reflected to the joints, ``Tc |G|`` (n, 2) [N m],
            for the positive and the negative direction of motion.
        postures: named joint configurations, each (n,) [rad].
        capsules: the links' bodies, for obstacle avoidance and the view.
    """

    name: str
    gravity: np.ndarray
    dh: tuple[tuple[float, float, float], ...]
    lower: np.ndarray
    upper: np.ndarray
    torque_limit: np.ndarray
    speed_limit: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    rotor_inertia: np.ndarray
    gear: np.ndarray
    viscous_friction: np.ndarray
    coulomb_friction: np.ndarray
    postures: dict[str, np.ndarray]
    capsules: tuple[Capsule, ...] = ()

    @property
    def nv(self) -> int:
        """Number of joints."""
        return len(self.dh)

    @property
    def armature(self) -> np.ndarray:
        """Rotor inertia reflected to the joints, ``Jm G^2`` (n,) [kg m^2]."""
        return self.rotor_inertia * self.gear**2

    def posture(self, name: str) -> np.ndarray:
        """A named posture (n,) [rad]; the error lists the names that exist."""
        return named_posture(self.postures, name).copy()

    def check_configuration(self, q: npt.ArrayLike, name: str = "q") -> np.ndarray:
        """Return ``q`` as joint angles (n,) [rad], checked for shape, NaN and the limits."""
        from cosmos import _checks

        return _checks.within(name, _checks.vector(name, q, self.nv), self.lower, self.upper)

    def flange_transform(self, q: npt.ArrayLike) -> np.ndarray:
        r"""The flange's pose (4, 4) in the base frame: :meth:`ArmKinematics.flange_transform`."""
        import numpy as np

        angles: list[float] = np.asarray(q, dtype=float).tolist()
        return np.array(self.kinematics.flange_transform(angles))

    @functools.cached_property
    def kinematics(self) -> ArmKinematics:
        """The part of the table the compiler reads, as tuples of floats."""
        return ArmKinematics(self.name, self.dh, _floats(self.lower), _floats(self.upper),
                             {name: _floats(q) for name, q in self.postures.items()},
                             self.capsules, _floats(self.torque_limit))


def named_posture(postures: dict[str, Any], name: str) -> Any:
    """The posture ``name`` of ``postures``; the error lists the names that exist."""
    try:
        return postures[name]
    except KeyError:
        known = ", ".join(sorted(postures))
        raise ArgumentError("posture", f"one of {known}", repr(name)) from None


def _floats(values: Any) -> tuple[float, ...]:
    return tuple([float(v) for v in values])


@dataclass(frozen=True)
class ArmKinematics:
    """What the compiler's static checks read of an arm's table, as tuples of floats.

    Attributes:
        name: the arm's name.
        dh: standard DH rows ``(d [m], a [m], alpha [rad])``, one per joint.
        lower, upper: joint limits (n,) [rad].
        postures: named joint configurations, each (n,) [rad].
        capsules: the links' bodies.
        torque_limit: the actuators' torque limits (n,) [N m] (PRESS's static check).
    """

    name: str
    dh: tuple[tuple[float, float, float], ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    postures: dict[str, tuple[float, ...]]
    capsules: tuple[Capsule, ...] = ()
    torque_limit: tuple[float, ...] = ()

    @property
    def nv(self) -> int:
        """Number of joints."""
        return len(self.dh)

    def posture(self, name: str) -> tuple[float, ...]:
        """A named posture (n,) [rad]; the error lists the names that exist."""
        return named_posture(self.postures, name)

    def flange_transform(self, q: tuple[float, ...] | list[float]
                         ) -> tuple[tuple[float, float, float, float], ...]:
        r"""The flange's pose (four rows of 4) in the base frame: the product of the DH matrices.

        .. math:: T = \prod_i R_z(\theta_i) T_z(d_i) T_x(a_i) R_x(\alpha_i)

        The closed form the table defines, for the compiler; the moving parts use
        Pinocchio's kinematics of the same table (the tests check that they agree).
        """
        if len(q) != len(self.dh):
            raise ArgumentError("q", f"a vector of {len(self.dh)} numbers", f"{len(q)}")
        t = ((1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0))
        for (d, a, alpha), theta in zip(self.dh, q, strict=True):
            ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
            # T <- T @ [[ct, b, c, e], [st, f, g, h], [0, sa, ca, d], [0, 0, 0, 1]]
            b, c, e, f, g, h = -st * ca, st * sa, a * ct, ct * ca, -ct * sa, a * st
            t = tuple((r0 * ct + r1 * st, r0 * b + r1 * f + r2 * sa, r0 * c + r1 * g + r2 * ca,
                       r0 * e + r1 * h + r2 * d + r3)
                      for r0, r1, r2, r3 in t)  # type: ignore[assignment]
        return (*t, (0.0, 0.0, 0.0, 1.0))


def load_spec(table: dict) -> ArmSpec:
    """Read a parameter table (the structure of ``puma560.toml``) into an :class:`ArmSpec`."""
    import numpy as np

    rows = table["joint"]

    def column(key: str) -> np.ndarray:
        return np.array([row[key] for row in rows], dtype=float)

    gear = column("G")
    limits = np.radians(np.array([row["limits_deg"] for row in rows], dtype=float))
    return ArmSpec(
        name=table["name"],
        gravity=np.array(table["gravity"], dtype=float),
        dh=tuple((float(r["d"]), float(r["a"]), float(np.radians(r["alpha_deg"]))) for r in rows),
        lower=limits[:, 0],
        upper=limits[:, 1],
        torque_limit=column("torque_limit"),
        speed_limit=np.radians([float(row.get("speed_limit_deg", np.inf)) for row in rows]),
        mass=column("mass"),
        com=np.array([row["com"] for row in rows], dtype=float),
        inertia=np.array([row["inertia"] for row in rows], dtype=float),
        rotor_inertia=column("Jm"),
        gear=gear,
        viscous_friction=column("B") * gear**2,
        coulomb_friction=np.array([row["Tc"] for row in rows], dtype=float) * np.abs(gear)[:, None],
        postures={k: np.radians(np.array(v, dtype=float)) for k, v in table["postures"].items()},
        capsules=_capsules(table),
    )


def load_kinematics(table: dict) -> ArmKinematics:
    """Read the compiler's part of a parameter table (as :func:`load_spec`), without numpy."""
    rows = table["joint"]
    limits = [[math.radians(float(v)) for v in row["limits_deg"]] for row in rows]
    return ArmKinematics(
        name=table["name"],
        dh=tuple((float(r["d"]), float(r["a"]), math.radians(float(r["alpha_deg"])))
                 for r in rows),
        lower=tuple(low for low, _ in limits),
        upper=tuple(high for _, high in limits),
        postures={k: tuple(math.radians(float(a)) for a in v)
                  for k, v in table["postures"].items()},
        capsules=_capsules(table),
        torque_limit=tuple(float(row["torque_limit"]) for row in rows),
    )


def _capsules(table: dict) -> tuple[Capsule, ...]:
    return tuple(Capsule(c["name"], c["from"], c["to"], float(c["radius"]),
                         bool(c.get("protected", True)))
                 for c in table.get("capsule", ()))


@functools.cache
def _puma560_table() -> dict:
    text = resources.files("cosmos.robot").joinpath("puma560.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


@functools.cache
def puma560_spec() -> ArmSpec:
    """The Unimation PUMA 560's published parameters (``puma560.toml``)."""
    return load_spec(_puma560_table())


@functools.cache
def puma560_kinematics() -> ArmKinematics:
    """The compiler's part of the PUMA 560's table (``puma560.toml``), without numpy."""
    return load_kinematics(_puma560_table())
