"""The simulator's surfaces: named solids that the tool point touches, as rows of floats.

A surface is a plane (the half-space behind it), a box or a sphere, with a contact
STIFFNESS [N/m] and a FRICTION coefficient. Its row (:data:`cosmos.sim._contact.SURFACE_ROW`
floats) is its shape as an obstacle row of :mod:`cosmos.control.shapes`, whose signed
distance the contact kernels reuse, then its stiffness, damping and friction, and the
magnitude of its force on the tool, which the kernel writes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cosmos import _checks
from cosmos.control import shapes
from cosmos.control.obstacles import NamedRows
from cosmos.errors import ArgumentError
from cosmos.sim._contact import DAMPING, FRICTION, STIFFNESS, SURFACE_ROW

#: The contact stiffness when none is given [N/m].
DEFAULT_STIFFNESS = 50_000.0
#: The Coulomb friction coefficient when none is given.
DEFAULT_FRICTION = 0.3
KINDS = ("plane", "box", "sphere")


def surface_row(kind: str, origin: npt.ArrayLike, *, normal: npt.ArrayLike = (0.0, 0.0, 1.0),
                size: npt.ArrayLike = (0.0, 0.0, 0.0), rotation: npt.ArrayLike | None = None,
                radius: float = 0.0, stiffness: float = DEFAULT_STIFFNESS,
                friction: float = DEFAULT_FRICTION, damping: float = 0.0) -> np.ndarray:
    """One surface as a row of floats, its parameters checked.

    Args:
        kind: ``plane``, ``box`` or ``sphere``.
        origin: a point of the plane, or the centre of the box or the sphere [m].
        normal: the plane's outward normal (any length but 0).
        size: the box's full sizes (3,) [m], each > 0.
        rotation: the box's rotation matrix (3, 3), box frame to base frame (default: none).
        radius: the sphere's radius [m] (> 0).
        stiffness: the contact stiffness k [N/m] (> 0).
        friction: the Coulomb coefficient mu (>= 0).
        damping: the normal damper c [N s/m] (>= 0; the simulator sets it from k).

    Raises:
        ArgumentError: a kind other than those, a zero normal, a size, radius or stiffness
            that is not > 0, a negative friction, a rotation that is not one.
    """
    if kind not in KINDS:
        raise ArgumentError("surface kind", "one of " + ", ".join(KINDS), repr(kind))
    R = None
    if kind == "box" and rotation is not None:
        R = _checks.matrix("rotation", rotation, (3, 3))
        if not (np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0.0):
            raise ArgumentError("rotation", "a rotation matrix (orthonormal, determinant +1)",
                                f"{np.round(R, 6).tolist()}")
    if kind == "plane":
        shape = shapes.obstacle_row("plane", origin, axis=_checks.direction("normal", normal))
    elif kind == "box":
        shape = shapes.obstacle_row("box", origin, size=size, rotation=R)
    else:
        shape = shapes.obstacle_row("sphere", origin, radius=radius)
    row = np.zeros(SURFACE_ROW)
    row[:shape.size] = shape
    row[STIFFNESS] = _checks.positive("stiffness", stiffness)
    row[FRICTION] = _checks.positive("friction", friction, allow_zero=True)
    row[DAMPING] = _checks.positive("damping", damping, allow_zero=True)
    return row


class Surfaces(NamedRows):
    """A set of named surfaces, as the rows the contact kernels read (:class:`NamedRows`).

    Attributes:
        rows: (capacity, SURFACE_ROW); the first :attr:`count` are the active surfaces.
        names: their names, in the order of the rows.
    """

    what = "surface"
    label = "surface name"

    def __init__(self, capacity: int = 8) -> None:
        super().__init__(capacity, SURFACE_ROW)

    def add(self, name: str, row: npt.ArrayLike) -> None:
        """Add surface ``name`` (a row of :func:`surface_row`); the rows may be a new array."""
        if not isinstance(name, str) or not name:
            raise ArgumentError("surface name", "a non-empty name", repr(name))
        super().add(name, row)


@dataclass(frozen=True)
class LinkCollision:
    """A link of the arm inside a surface (the simulator's collision report).

    Attributes:
        link: the link's name (its capsule's, in the robot's table).
        surface: the surface's name.
        depth: how deep the link's capsule is inside it [m].
    """

    link: str
    surface: str
    depth: float


def critical_damping(stiffness: float, mass: float, ratio: float) -> float:
    r"""The damper :math:`c = 2 \zeta \sqrt{k m}` [N s/m] of damping ratio ``ratio`` for a mass."""
    return 2.0 * ratio * math.sqrt(stiffness * mass)
