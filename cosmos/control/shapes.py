"""Obstacles and compliance constraints as rows of floats: their layouts and builders.

A compiled kernel reads any number of obstacles as rows of :data:`ROW` floats, and a
compliance constraint as a row of :data:`CONSTRAINT_ROW`; this module says what is where, and
builds rows from checked parameters. It loads no compiled code, so the compiler can use it;
the kernels that read the rows are in :mod:`cosmos.control.geometry`.

The compiler builds its rows as tuples (:func:`obstacle_values`, :func:`constraint_values`,
from parameters it has checked) and measures targets against them with :func:`distance_to`,
in plain Python: `cosmos check` loads no numpy. :func:`obstacle_row` and
:func:`constraint_row` check their parameters and give the same rows as arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

from cosmos.errors import ArgumentError

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

SPHERE, CYLINDER, BOX, CONE, PLANE = 1, 2, 3, 4, 5
KINDS = {"sphere": SPHERE, "cylinder": CYLINDER, "box": BOX, "cone": CONE, "plane": PLANE}

# Layout of an obstacle row.
KIND = 0
ORIGIN = slice(1, 4)  # centre, base, apex or a point of the plane [m]
AXIS = slice(4, 7)  # unit axis or normal
RADIUS = 7  # [m]
LENGTH = 8  # [m]
ANGLE = 9  # half angle of a cone [rad]
HALF = slice(10, 13)  # half sizes of a box [m]
ROTATION = slice(13, 22)  # a box's rotation matrix, row-major
MARGIN = 22  # rho_0, the limit distance of the potential's influence [m]
SHIFT_FROM = slice(23, 26)  # where a SHIFT starts [m]
SHIFT_TO = slice(26, 29)  # where it ends [m]
SHIFT_START = 29  # when it starts [s]
SHIFT_TIME = 30  # how long it takes [s] (0: not moving)
ROW = 31


def obstacle_row(kind: str, origin: npt.ArrayLike, *, axis: npt.ArrayLike = (0.0, 0.0, 1.0),
                 radius: float = 0.0, length: float = 0.0, angle: float = 0.0,
                 size: npt.ArrayLike = (0.0, 0.0, 0.0), rotation: npt.ArrayLike | None = None,
                 margin: float = 0.10) -> np.ndarray:
    """One obstacle as a row of floats, with its parameters checked.

    Args:
        kind: ``sphere``, ``cylinder``, ``box``, ``cone`` or ``plane``.
        origin: centre (sphere, box), base (cylinder), apex (cone) or a point (plane) [m].
        axis: axis (cylinder, cone: towards the base) or normal (plane); any length but 0.
        radius: sphere or cylinder radius [m].
        length: cylinder or cone length [m].
        angle: the cone's half angle [rad], in (0, pi/2).
        size: the box's full sizes (3,) [m].
        rotation: the box's rotation matrix (3, 3); default: aligned with the base frame.
        margin: the potential's limit distance rho_0 [m].
    """
    import numpy as np

    from cosmos import _checks

    if kind not in KINDS:
        raise ArgumentError("kind", "one of " + ", ".join(KINDS), repr(kind))
    at = _checks.vector("origin", origin, 3)
    unit = _checks.direction("axis", axis)
    rho_0 = _checks.positive("margin", margin)
    if kind in ("sphere", "cylinder"):
        radius = _checks.positive("radius", radius)
    if kind in ("cylinder", "cone"):
        length = _checks.positive("length", length)
    if kind == "cone":
        checked = _checks.positive("angle", angle)
        if not checked < math.pi / 2:
            raise ArgumentError("angle", "a half angle below 90 degrees", f"{angle!r}")
        angle = checked
    sizes = np.zeros(3)
    R = np.eye(3)
    if kind == "box":
        sizes = _checks.vector("size", size, 3)
        if np.any(0.5 * sizes <= 0.0):
            raise ArgumentError("size", "three sizes > 0", f"{np.asarray(size).tolist()}")
        if rotation is not None:
            R = _checks.matrix("rotation", rotation, (3, 3))
    return np.array(obstacle_values(kind, at.tolist(), axis=unit.tolist(), radius=radius,
                                    length=length, angle=angle, size=sizes.tolist(),
                                    rotation=R.tolist(), margin=rho_0))


def obstacle_values(kind: str, origin: Sequence[float], *,
                    axis: Sequence[float] = (0.0, 0.0, 1.0),
                    margin: float, radius: float = 0.0, length: float = 0.0,
                    angle: float = 0.0, size: Sequence[float] = (0.0, 0.0, 0.0),
                    rotation: Sequence[Sequence[float]] | None = None) -> tuple[float, ...]:
    """The row of :func:`obstacle_row`, as a tuple, of parameters already checked.

    ``axis`` is a unit vector; the others are as :func:`obstacle_row` takes them, valid.
    """
    row = [0.0] * ROW
    row[KIND] = float(KINDS[kind])
    row[ORIGIN] = row[SHIFT_FROM] = row[SHIFT_TO] = [float(v) for v in origin]
    row[AXIS] = [float(v) for v in axis]
    row[MARGIN] = float(margin)
    if kind in ("sphere", "cylinder"):
        row[RADIUS] = float(radius)
    if kind in ("cylinder", "cone"):
        row[LENGTH] = float(length)
    if kind == "cone":
        row[ANGLE] = float(angle)
    if kind == "box":
        row[HALF] = [0.5 * float(v) for v in size]
        matrix = rotation if rotation is not None else ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0),
                                                          (0.0, 0.0, 1.0))
        row[ROTATION] = [float(v) for line in matrix for v in line]
    return tuple(row)


def distance_to(row: Sequence[float], p: Sequence[float]) -> float:
    """Signed distance [m] from point ``p`` (3,) to an obstacle row (negative inside).

    The value :func:`cosmos.control.geometry.distance` computes in the servo's kernels (the
    same arithmetic, line by line, without the gradient), in plain Python for the compiler's
    check of a target; the tests compare the two.
    """
    kind = int(row[KIND])
    ox, oy, oz = row[1], row[2], row[3]
    dx, dy, dz = p[0] - ox, p[1] - oy, p[2] - oz
    ax, ay, az = row[4], row[5], row[6]
    if kind == SPHERE:
        return math.sqrt(dx * dx + dy * dy + dz * dz) - row[RADIUS]
    if kind == PLANE:
        return dx * ax + dy * ay + dz * az
    if kind == CYLINDER:
        h, rho = _along_and_away(dx, dy, dz, ax, ay, az)
        d_rad = rho - row[RADIUS]
        length = row[LENGTH]
        d_ax = -h if h < 0.5 * length else h - length
        if d_rad > 0.0 and d_ax > 0.0:
            return math.sqrt(d_rad * d_rad + d_ax * d_ax)
        return d_rad if d_rad > d_ax else d_ax
    if kind == BOX:
        # In the box's frame: local = R^T (p - c); excess over the half sizes per axis.
        lx = row[13] * dx + row[16] * dy + row[19] * dz
        ly = row[14] * dx + row[17] * dy + row[20] * dz
        lz = row[15] * dx + row[18] * dy + row[21] * dz
        ex, ey, ez = abs(lx) - row[10], abs(ly) - row[11], abs(lz) - row[12]
        px, py, pz = max(ex, 0.0), max(ey, 0.0), max(ez, 0.0)
        outside = math.sqrt(px * px + py * py + pz * pz)
        if outside > 0.0:
            return outside
        if ex >= ey and ex >= ez:  # inside: to the nearest face
            return ex
        return ey if ey >= ez else ez
    # CONE: in the plane of the axis, (h along the axis, r away from it), the solid is the
    # triangle (0, 0), (L, 0), (L, L tan(alpha)); its surface the slant and the base edges.
    h, r = _along_and_away(dx, dy, dz, ax, ay, az)
    length = row[LENGTH]
    top = length * math.tan(row[ANGLE])
    edge = math.sqrt(length * length + top * top)  # the slant edge (0, 0) -> (L, top)
    eh, er = length / edge, top / edge
    t = min(max(h * eh + r * er, 0.0), edge)
    sh, sr = h - t * eh, r - t * er
    d_slant = math.sqrt(sh * sh + sr * sr)
    bh, br = h - length, r - min(max(r, 0.0), top)  # the base edge (L, 0) -> (L, top)
    d_base = math.sqrt(bh * bh + br * br)
    inside = h >= 0.0 and h <= length and r <= h * top / length
    value = d_slant if d_slant <= d_base else d_base
    return -value if inside else value


def _along_and_away(dx: float, dy: float, dz: float, ax: float, ay: float, az: float
                    ) -> tuple[float, float]:
    """``(h, r)`` of an offset: its component along the unit axis ``a``, its distance from it."""
    h = dx * ax + dy * ay + dz * az
    rx, ry, rz = dx - h * ax, dy - h * ay, dz - h * az
    return h, math.sqrt(rx * rx + ry * ry + rz * rz)


# -- compliance constraints --------------------------------------------------------------

LINE, PLANE_CONSTRAINT, CIRCLE, SPHERE_CONSTRAINT = 1, 2, 3, 4
CONSTRAINTS = {"line": LINE, "plane": PLANE_CONSTRAINT, "circle": CIRCLE,
               "sphere": SPHERE_CONSTRAINT}
#: Layout of a constraint row: kind, point (3), direction (3), radius, damping.
CONSTRAINT_ROW = 9
DAMPING = 8  # the free directions' damping [1/s]

#: The free directions' damping when COMPLY gives none [1/s]. Under a push F for a time T the
#: free motion is first order, v' = F / m - k v, and the tool ends F T / (m k) further along:
#: at 20 1/s, a 10 N push for 1 s moves the PUMA's tool 3-11 cm (its inertia along the push,
#: m, is 5-17 kg over the working domain; docs/controller.md), and it stops within
#: 3 / k = 0.15 s of the push's end.
DEFAULT_DAMPING = 20.0
#: The range of a compliance's damping [1/s]: at least 1 (the free motion's time constant 1/k
#: at most 1 s, so that it comes to rest well within a move's 5 s settling allowance), and
#: below the servo rate (the sampled damping v_{k+1} = (1 - k T) v_k must not reverse the
#: motion: k T < 1, the rule the compiler applies to KV).
MIN_DAMPING = 1.0


def constraint_row(kind: str, point: npt.ArrayLike, direction: npt.ArrayLike = (0.0, 0.0, 1.0),
                   radius: float = 0.0, damping: float = DEFAULT_DAMPING) -> np.ndarray:
    """A compliance constraint as a row of floats.

    Args:
        kind: ``line`` (through ``point`` along ``direction``), ``plane`` (through ``point``,
            normal ``direction``), ``circle`` (centre ``point``, normal ``direction``,
            ``radius``) or ``sphere`` (centre ``point``, ``radius``).
        point: a point of the line or the plane, or the centre [m].
        direction: the line's direction, or the plane's or circle's normal; not zero.
        radius: circle or sphere radius [m].
        damping: the damping of the free directions [1/s], at least :data:`MIN_DAMPING`
            (the servo rate bounds it from above; the compiler checks that bound).
    """
    import numpy as np

    from cosmos import _checks

    if kind not in CONSTRAINTS:
        raise ArgumentError("kind", "one of " + ", ".join(CONSTRAINTS), repr(kind))
    at = _checks.vector("point", point, 3)
    unit = _checks.direction("direction", direction)
    if kind in ("circle", "sphere"):
        radius = _checks.positive("radius", radius)
    rate = _checks.positive("damping", damping)
    if not rate >= MIN_DAMPING:
        raise ArgumentError("damping", f"at least {MIN_DAMPING:g} 1/s", f"{damping!r}")
    return np.array(constraint_values(kind, at.tolist(), unit.tolist(), radius, rate))


def constraint_values(kind: str, point: Sequence[float], direction: Sequence[float],
                      radius: float, damping: float) -> tuple[float, ...]:
    """The row of :func:`constraint_row`, as a tuple, of parameters already checked.

    ``direction`` is a unit vector; the others are as :func:`constraint_row` takes them.
    """
    row = [0.0] * CONSTRAINT_ROW
    row[0] = float(CONSTRAINTS[kind])
    row[1:4] = [float(v) for v in point]
    row[4:7] = [float(v) for v in direction]
    if kind in ("circle", "sphere"):
        row[7] = float(radius)
    row[DAMPING] = float(damping)
    return tuple(row)
