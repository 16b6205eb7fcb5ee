"""The syntax tree of a COSMOS program: what the parser produces and the compiler reads.

Every node is an immutable value class (:func:`cosmos._values.value_class`, a frozen
dataclass cheaper to define and to make) carrying a :class:`Pos`. Values stay as the program wrote
them: a number keeps its unit as an upper-case word, a key of :data:`cosmos.lang.units.UNITS`
(``"MM"``, ``"M/S"``), or ``None``; converting to SI units and checking kinds and vector
lengths is the compiler's job.

A statement's ``pos`` covers the statement's text on its line, from its first keyword to the
end of its last part (a block's ``pos`` covers its opening line, and ``end_pos`` its END);
an expression's ``pos`` covers the expression itself. Every ``pos`` lies on one line.
"""

from __future__ import annotations

from typing import NamedTuple

from cosmos._values import value_class


class Pos(NamedTuple):
    """A span of source text; lines and columns count from 1.

    A value, not a node (a named tuple: a program of many lines makes many of them).

    Attributes:
        line: line of the first character.
        column: column of the first character.
        end_line: line of the last character.
        end_column: column just after the last character.
    """

    line: int
    column: int
    end_line: int
    end_column: int


# ---------------------------------------------------------------- expressions


@value_class
class Number:
    """A number, ``12``, ``-0.5``, ``1e-3``, with its unit as written (``"MM"``) or ``None``."""

    value: float
    unit: str | None
    pos: Pos


@value_class
class Vector:
    """A vector ``(x, y, z)`` of any length; its unit, if any, applies to every component."""

    components: tuple[Expr, ...]
    unit: str | None
    pos: Pos


@value_class
class Name:
    """A name defined by POINT, FRAME or LET (case-sensitive)."""

    id: str
    pos: Pos


@value_class
class Here:
    """``HERE``: the tool point's current position (a pose in ``FRAME ... = HERE``)."""

    pos: Pos


@value_class
class Force:
    """``FORCE``: the force the wrist sensor reads at run time [N], base frame."""

    pos: Pos


@value_class
class BinOp:
    """``left op right`` with ``op`` one of ``+ - * /``."""

    op: str
    left: Expr
    right: Expr
    pos: Pos


@value_class
class Neg:
    """Unary minus of anything but a number literal (``-0.5`` is a :class:`Number`)."""

    operand: Expr
    pos: Pos


# ---------------------------------------------------------------- orientations


@value_class
class Rpy:
    """``RPY (roll, pitch, yaw)``: about the fixed base axes, R = Rz(yaw) Ry(pitch) Rx(roll)."""

    angles: Expr
    pos: Pos


@value_class
class Quat:
    """``QUAT (w, x, y, z)``: a unit quaternion, normalised by the compiler."""

    wxyz: Expr
    pos: Pos


@value_class
class OrientFree:
    """``ORIENT FREE``: a position-only task, leaving the orientation to the arm."""

    pos: Pos


# ---------------------------------------------------------------- values and names


@value_class
class PointDef:
    """``POINT name = value``: a position in the base frame."""

    name: str
    value: Expr
    pos: Pos


@value_class
class FrameDef:
    """``FRAME name = position [RPY ... | QUAT ...]``; ``FRAME name = HERE`` takes the pose."""

    name: str
    position: Expr
    orientation: Orientation | None
    pos: Pos


@value_class
class LetDef:
    """``LET name = value``: a number."""

    name: str
    value: Expr
    pos: Pos


# ---------------------------------------------------------------- motion


@value_class
class MoveTo:
    """``MOVE TO target [ORIENT ...] [VIA p, ...] [IN duration | SPEED speed]``.

    Attributes:
        target: a point or a frame.
        orient: an explicit orientation for a point target, :class:`OrientFree`, or None.
        duration: the time the move takes, or None.
        speed: the Cartesian speed of the move, or None (at most one of duration and speed).
        via: the points passed through without stopping, in order.
        until: a guarded move's condition (UNTIL ...), or None.
    """

    target: Expr
    orient: Orientation | OrientFree | None
    duration: Expr | None
    speed: Expr | None
    via: tuple[Expr, ...]
    pos: Pos
    until: Until | None = None  # a guarded move's condition


@value_class
class MoveBy:
    """``MOVE BY offset [IN duration | SPEED speed] [UNTIL ...]``: relative to where it is."""

    offset: Expr
    duration: Expr | None
    speed: Expr | None
    pos: Pos
    until: Until | None = None  # a guarded move's condition


@value_class
class Until:
    """``UNTIL CONTACT``, ``UNTIL FORCE > threshold``, ``UNTIL FORCE ALONG d > threshold``.

    Attributes:
        threshold: the force [N] the sensed force must exceed, or None for CONTACT.
        along: the direction the force is measured along, or None for its magnitude.
    """

    threshold: Expr | None
    along: Expr | None
    pos: Pos


@value_class
class MoveJoints:
    """``MOVE JOINTS (q1, ..., qn) [IN duration]``: a joint-space move (n: the arm's joints)."""

    joints: Expr
    duration: Expr | None
    pos: Pos


@value_class
class Home:
    """``HOME``: MOVE JOINTS to the home posture."""

    pos: Pos


@value_class
class Posture:
    """``POSTURE (q1, ..., qn)``: the joint angles the null space of a redundant task holds."""

    joints: Expr
    pos: Pos


@value_class
class Wait:
    """``WAIT duration``: hold, with the servo running."""

    duration: Expr
    pos: Pos


# ---------------------------------------------------------------- settings


@value_class
class Speed:
    """``SPEED value``: the default Cartesian speed of MOVE."""

    value: Expr
    pos: Pos


@value_class
class Gains:
    """``GAINS KP kp [KV kv]``: operational-space gains; KV None means 2 sqrt(KP)."""

    kp: Expr
    kv: Expr | None
    pos: Pos


@value_class
class Tool:
    """``TOOL offset``: the tool point's offset from the flange, in the flange frame."""

    offset: Expr
    pos: Pos


# ---------------------------------------------------------------- compliance


@value_class
class ComplyLine:
    """``COMPLY IN LINE THROUGH through ALONG along [DAMPING damping]``: free along the line."""

    through: Expr
    along: Expr
    pos: Pos
    damping: Expr | None = None  # the free directions' damping [1/s]; None: the default


@value_class
class ComplyPlane:
    """``COMPLY IN PLANE THROUGH through NORMAL normal [DAMPING damping]``: free in the plane."""

    through: Expr
    normal: Expr
    pos: Pos
    damping: Expr | None = None  # the free directions' damping [1/s]; None: the default


@value_class
class ComplyCircle:
    """``COMPLY ON CIRCLE CENTER center NORMAL normal RADIUS radius [DAMPING damping]``.

    Free along the circle.
    """

    center: Expr
    normal: Expr
    radius: Expr
    pos: Pos
    damping: Expr | None = None  # the free directions' damping [1/s]; None: the default


@value_class
class ComplySphere:
    """``COMPLY ON SPHERE CENTER center RADIUS radius [DAMPING damping]``: free on the sphere."""

    center: Expr
    radius: Expr
    pos: Pos
    damping: Expr | None = None  # the free directions' damping [1/s]; None: the default


@value_class
class Stiff:
    """``STIFF``: end compliance and hold the current pose."""

    pos: Pos


@value_class
class Push:
    """``PUSH force FOR duration``: an external force on the tool point."""

    force: Expr
    duration: Expr
    pos: Pos


# ---------------------------------------------------------------- obstacles


@value_class
class AvoidSphere:
    """``AVOID SPHERE name CENTER center RADIUS radius [MARGIN margin]``."""

    name: str
    center: Expr
    radius: Expr
    margin: Expr | None
    pos: Pos


@value_class
class AvoidCylinder:
    """``AVOID CYLINDER name BASE base AXIS axis RADIUS radius LENGTH length [MARGIN m]``."""

    name: str
    base: Expr
    axis: Expr
    radius: Expr
    length: Expr
    margin: Expr | None
    pos: Pos


@value_class
class AvoidBox:
    """``AVOID BOX name CENTER center SIZE size [RPY ... | QUAT ...] [MARGIN margin]``."""

    name: str
    center: Expr
    size: Expr
    orientation: Orientation | None
    margin: Expr | None
    pos: Pos


@value_class
class AvoidCone:
    """``AVOID CONE name APEX apex AXIS axis ANGLE angle LENGTH length [MARGIN margin]``."""

    name: str
    apex: Expr
    axis: Expr
    angle: Expr
    length: Expr
    margin: Expr | None
    pos: Pos


@value_class
class AvoidPlane:
    """``AVOID PLANE name THROUGH through NORMAL normal [MARGIN margin]``."""

    name: str
    through: Expr
    normal: Expr
    margin: Expr | None
    pos: Pos


@value_class
class Shift:
    """``SHIFT name TO position [IN duration]`` or ``SHIFT name BY offset [IN duration]``.

    Exactly one of ``to`` and ``by`` is set.
    """

    name: str
    to: Expr | None
    by: Expr | None
    duration: Expr | None
    pos: Pos


@value_class
class Forget:
    """``FORGET name``: stop avoiding the obstacle, or remove the surface."""

    name: str
    pos: Pos


# ---------------------------------------------------------------- contact


@value_class
class SurfacePlane:
    """``SURFACE name PLANE THROUGH p NORMAL n [STIFFNESS k] [FRICTION mu]``: solid below."""

    name: str
    through: Expr
    normal: Expr
    stiffness: Expr | None
    friction: Expr | None
    pos: Pos


@value_class
class SurfaceBox:
    """``SURFACE name BOX CENTER c SIZE s [RPY (r, p, y)] [STIFFNESS k] [FRICTION mu]``."""

    name: str
    center: Expr
    size: Expr
    orientation: Orientation | None
    stiffness: Expr | None
    friction: Expr | None
    pos: Pos


@value_class
class SurfaceSphere:
    """``SURFACE name SPHERE CENTER c RADIUS r [STIFFNESS k] [FRICTION mu]``."""

    name: str
    center: Expr
    radius: Expr
    stiffness: Expr | None
    friction: Expr | None
    pos: Pos


@value_class
class Press:
    """``PRESS force ALONG direction``: force control along the direction, motion across it."""

    force: Expr
    along: Expr
    pos: Pos


# ---------------------------------------------------------------- control and output


@value_class
class Repeat:
    """``REPEAT count`` ... ``END``; ``pos`` is the REPEAT line, ``end_pos`` the END."""

    count: Expr
    body: tuple[Stmt, ...]
    pos: Pos
    end_pos: Pos


@value_class
class Define:
    """``DEFINE name`` ... ``END``: a procedure; ``pos`` is the DEFINE line, ``end_pos`` the END."""

    name: str
    body: tuple[Stmt, ...]
    pos: Pos
    end_pos: Pos


@value_class
class Call:
    """A procedure's name alone on a line."""

    name: str
    pos: Pos


@value_class
class Print:
    """``PRINT item, ...``: each item is a string (escapes resolved) or an expression."""

    items: tuple[str | Expr, ...]
    pos: Pos


@value_class
class Program:
    """A whole program: its statements in order, and the text and file name they came from."""

    statements: tuple[Stmt, ...]
    source: str
    file: str


Expr = Number | Vector | Name | Here | Force | BinOp | Neg
Orientation = Rpy | Quat
Stmt = (
    PointDef | FrameDef | LetDef
    | MoveTo | MoveBy | MoveJoints | Home | Posture | Wait
    | Speed | Gains | Tool
    | ComplyLine | ComplyPlane | ComplyCircle | ComplySphere | Stiff | Push
    | AvoidSphere | AvoidCylinder | AvoidBox | AvoidCone | AvoidPlane | Shift | Forget
    | SurfacePlane | SurfaceBox | SurfaceSphere | Press
    | Repeat | Define | Call | Print
)


def source_lines(text: str) -> list[str]:
    """The lines of a program's text (``[0]`` is line 1), cut where Lark counts lines.

    Only a newline ends a line: ``str.splitlines`` would also cut at form feeds, lone
    carriage returns and other separators, and every line after one would be misnumbered.
    """
    return text.split("\n")
