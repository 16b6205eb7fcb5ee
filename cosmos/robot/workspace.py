r"""Where the arm can reach: a closed-form test on the wrist centre of a PUMA-type arm.

For an arm whose last three axes meet at a point (a spherical wrist at the flange origin,
as in the PUMA 560's DH table, where :math:`a_4 = a_5 = a_6 = d_5 = d_6 = 0`), the tool
point :math:`p` with orientation :math:`R` and tool offset :math:`t` puts the wrist centre at
:math:`c = p - R\,t`. The shoulder offset :math:`d_3` keeps :math:`c` at least :math:`d_3`
from the axis of joint 1; in the arm's plane the wrist centre is then at

.. math:: r = \sqrt{c_x^2 + c_y^2 - d_3^2}, \quad h = c_z - d_1, \quad D = \sqrt{r^2 + h^2}

from the shoulder, and the upper arm :math:`a_2` and the forearm
:math:`L_3 = \sqrt{a_3^2 + d_4^2}` reach it if :math:`|a_2 - L_3| \le D \le a_2 + L_3`.

This is a necessary condition (the joint ranges can still forbid a pose); it is the
compiler's static reach check, and the run time catches the rest.

A straight line between two reachable points can still pass through the region around the
axis of joint 1 that the wrist centre cannot enter (:meth:`Workspace.line_problem`); the
compiler refuses such a move when it knows both ends, and the interpreter when the move
starts from where the arm is (a start only the run time knows).

The tests are scalar arithmetic on the coordinates (``math``), so that the compiler, whose
vectors are tuples, and the interpreter, whose vectors are arrays, share them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from cosmos.robot.spec import ArmKinematics, ArmSpec

if TYPE_CHECKING:
    import numpy as np

    #: A 3-vector: a tuple of floats (the compiler's) or an array (the run time's).
    Vector = Sequence[float] | np.ndarray
    #: A rotation matrix (3, 3): three rows, or an array.
    Rotation = Sequence[Sequence[float]] | np.ndarray


@dataclass(frozen=True)
class Workspace:
    """The reachable region of a PUMA-type arm's wrist centre, from its DH parameters.

    Attributes:
        shoulder_height: :math:`d_1` [m].
        shoulder_offset: :math:`d_3` [m], lateral offset of the forearm's plane.
        upper_arm: :math:`a_2` [m].
        forearm: :math:`L_3` [m].
    """

    shoulder_height: float
    shoulder_offset: float
    upper_arm: float
    forearm: float

    @classmethod
    def of(cls, robot: ArmSpec | ArmKinematics) -> Workspace:
        """The workspace of ``robot`` (its DH rows, PUMA structure)."""
        (d1, _, _), (_, a2, _), (d3, a3, _), (d4, _, _) = robot.dh[:4]
        return cls(d1, d3, a2, math.hypot(a3, d4))

    @property
    def reach(self) -> float:
        """Largest distance from the shoulder to the wrist centre [m] (elbow straight)."""
        return self.upper_arm + self.forearm

    def wrist_problem(self, centre: Vector, slack: float = 0.0) -> str | None:
        """Why the wrist centre cannot be at ``centre`` (3,) [m], or None if it can.

        Args:
            centre: wrist centre position, base frame.
            slack: how far [m] the wrist centre may move to make the position reachable
                (the tool length, when the orientation is free).
        """
        x, y, z = centre
        lateral = math.hypot(x, y)
        if lateral + slack < self.shoulder_offset - 1e-9:
            return (f"it is {lateral:.3f} m from the axis of joint 1, inside the arm's "
                    f"shoulder offset of {self.shoulder_offset:.3f} m")
        # (a product, not a power: a float's ** raises OverflowError where * gives inf)
        r = math.sqrt(max((lateral - self.shoulder_offset) * (lateral + self.shoulder_offset),
                          0.0))
        distance = math.hypot(r, z - self.shoulder_height)
        if distance - slack > self.reach + 1e-9:
            return (f"its wrist centre would be {distance:.3f} m from the shoulder, beyond "
                    f"the arm's reach of {self.reach:.3f} m")
        inner = abs(self.upper_arm - self.forearm)
        if distance + slack < inner - 1e-9:
            return f"it is {distance:.4f} m from the shoulder, closer than the arm can fold"
        return None

    def line_problem(self, start: Vector, goal: Vector, tool_offset: Vector) -> str | None:
        r"""Why the tool point cannot go straight from ``start`` to ``goal`` (3,) [m], or None.

        In the horizontal plane the line is :math:`a + t (b - a)`; its point nearest the
        axis of joint 1 (the z axis) is at :math:`t^* = -a \cdot (b - a) / |b - a|^2`. Where
        :math:`0 < t^* < 1` (otherwise an end is nearest, and the ends are checked as
        targets) that point must be at least :math:`d_3 - |t|` from the axis (:math:`t`:
        the tool offset), or the wrist centre would have to be inside the shoulder offset.
        """
        ax, ay, bx, by = float(start[0]), float(start[1]), float(goal[0]), float(goal[1])
        dx, dy = bx - ax, by - ay
        length2 = dx * dx + dy * dy
        if not length2 > 0.0 or not math.isfinite(length2):
            return None  # (a vertical line: its ends are checked; a non-finite one elsewhere)
        t = -(ax * dx + ay * dy) / length2
        if not 0.0 < t < 1.0:
            return None  # the closest point to the axis is an end point, checked as a target
        closest = math.hypot(ax + t * dx, ay + t * dy)
        limit = self.shoulder_offset - _length(tool_offset)
        if closest >= limit:
            return None
        shown = "(" + ", ".join(f"{float(v):.3f}" for v in goal) + ")"
        return (f"the straight line to {shown} passes {closest:.3f} m from the axis of joint 1, "
                f"where the arm cannot reach (its shoulder offset is "
                f"{self.shoulder_offset:.3f} m); add a VIA point around it")

    def pose_problem(self, position: Vector, rotation: Rotation | None,
                     tool_offset: Vector) -> str | None:
        """Why the tool point cannot be at ``position`` with ``rotation`` (None: any), or None.

        ``rotation`` is the tool's rotation matrix (3, 3) (its rows), base frame.
        """
        if rotation is None:
            return self.wrist_problem(position, slack=_length(tool_offset))
        t0, t1, t2 = (float(v) for v in tool_offset)
        centre = [float(p) - (float(r[0]) * t0 + float(r[1]) * t1 + float(r[2]) * t2)
                  for p, r in zip(position, rotation, strict=True)]
        return self.wrist_problem(centre)


def _length(vector: Vector) -> float:
    """The Euclidean length of a 3-vector [m]."""
    return math.hypot(*(float(v) for v in vector))


@dataclass(frozen=True)
class ChainWorkspace:
    r"""A sound bound on where a serial arm of any structure can put its flange.

    Joint *i*'s origin :math:`o_i` is fixed in link *i-1*, so the distance
    :math:`\ell_i = |o_{i+1} - o_i|` between successive joint origins (and
    :math:`\ell_n = |f - o_n|` to the flange origin :math:`f`) does not depend on the angles.
    Joint 2's origin turns about joint 1's axis on a circle of radius :math:`r_1` around the
    point :math:`c` of that axis, which is fixed in the base frame. By the triangle
    inequality, whatever the joint angles,

    .. math:: |f - c| \le r_1 + \sum_{i \ge 2} \ell_i = R

    so a flange farther than :math:`R` from :math:`c` is out of reach (a necessary
    condition only: the joint ranges and the links' lengths can forbid more). No inner
    bound and no shoulder-offset bound is claimed for an arbitrary chain: a target this
    test lets through may still be refused at run time.

    Attributes:
        centre: :math:`c`, the point of joint 1's axis nearest joint 2's origin, base frame
            (3,) [m].
        reach: :math:`R` [m].
        axis: joint 1's axis, a unit vector in the base frame (3,).
    """

    centre: tuple[float, float, float]
    reach: float
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def wrist_problem(self, centre: Vector, slack: float = 0.0) -> str | None:
        """Why the flange cannot be at ``centre`` (3,) [m], or None if it may.

        Args:
            centre: the flange's position, base frame.
            slack: how far [m] the flange may move to make the position reachable (the tool
                length, when the orientation is free).
        """
        distance = math.dist([float(v) for v in centre], self.centre)
        if distance - slack > self.reach + 1e-9:
            return (f"its flange would be {distance:.3f} m from the shoulder, beyond the "
                    f"arm's reach of {self.reach:.3f} m")
        return None

    def line_problem(self, start: Vector, goal: Vector, tool_offset: Vector) -> str | None:
        """None: the bound is a ball, which holds a straight line between its points."""
        return None

    def pose_problem(self, position: Vector, rotation: Rotation | None,
                     tool_offset: Vector) -> str | None:
        """Why the tool point cannot be at ``position`` with ``rotation`` (None: any), or None.

        With the rotation known the flange is at :math:`p - R t`; without it, within
        :math:`|t|` of :math:`p`.
        """
        if rotation is None:
            return self.wrist_problem(position, slack=_length(tool_offset))
        t0, t1, t2 = (float(v) for v in tool_offset)
        flange = [float(p) - (float(r[0]) * t0 + float(r[1]) * t1 + float(r[2]) * t2)
                  for p, r in zip(position, rotation, strict=True)]
        return self.wrist_problem(flange)


def workspace_of(robot: object) -> Workspace | ChainWorkspace:
    """The reach test of ``robot``: the PUMA formulas for a DH table, else its own bound.

    ``robot`` is an :class:`ArmSpec`, an :class:`ArmKinematics`, a
    :class:`cosmos.robot.kinematics.ModelKinematics` (whose ``workspace`` it returns) or a
    :class:`cosmos.robot.Robot` (its ``spec``'s, or for an arm without a DH table the bound
    computed from its model).
    """
    own = getattr(robot, "workspace", None)
    if isinstance(own, ChainWorkspace):
        return own
    if getattr(robot, "dh", None) is not None:
        return Workspace.of(robot)  # type: ignore[arg-type]
    from cosmos.robot.kinematics import chain_workspace

    return chain_workspace(robot.model)  # type: ignore[attr-defined]
