"""The plan: what a compiled program asks of the arm, step by step, in SI units.

The compiler turns a syntax tree into a :class:`Plan`, a sequence of steps with every unit
converted. A step is either a motion (:class:`Move`, :class:`JointMove`), a hold
(:class:`Hold`: WAIT, PUSH), an instantaneous action (:class:`SetTool`, :class:`SetGains`,
:class:`Print`, :class:`Bind`, and the compliance and obstacle steps), or a :class:`Block`:
steps to run a number of times over, which is how a REPEAT whose passes are all alike stays
one copy however large its count (:meth:`Plan.leaves` runs through the plan with the blocks
unrolled, lazily). Each step carries the source line it came from, so that the interpreter
can report a failure where the user wrote it and the trace can say which line is running.

Values that depend on the arm's live state (HERE, or names bound from it) are
:class:`Deferred`: a function of the run's :class:`Context`, evaluated when the step starts.
Everything else is a constant, already checked by the compiler: a float, or a vector as a
tuple of floats (a :class:`Pose`'s position and orientation too). The interpreter makes
arrays of them as it runs a step; the compiler, and so `cosmos check`, never loads numpy.
"""

from __future__ import annotations

import enum
import itertools
import math
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any, Generic, Protocol, TypeVar

from cosmos._values import value_class
from cosmos.errors import SourceLocation

if TYPE_CHECKING:
    import numpy as np

T = TypeVar("T")

#: The largest length a plan holds (a coordinate, a size, an offset) [m]: the compiler
#: refuses larger constants, and the interpreter values computed at run time (from HERE).
MAX_LENGTH = 1000.0
#: The longest a step may last [s]: a day.
MAX_DURATION = 86_400.0
#: The range of a move's SPEED [m/s]: at MIN_SPEED a move of a metre takes about 5 hours.
MIN_SPEED, MAX_SPEED = 1e-4, 10.0
#: Peak speed of a move's quintic time profile over its average: s'(1/2) = 15/8
#: (:mod:`cosmos.plan.trajectory`).
PROFILE_PEAK = 1.875

#: A vector as the plan holds it: a tuple of floats (an array where the run time made it).
Vector = Any

#: A surface's stiffness [N/m]: from soft foam to what the simulator integrates stably at its
#: step (docs/controller.md, "Contact").
MIN_STIFFNESS, MAX_STIFFNESS = 100.0, 200_000.0
DEFAULT_STIFFNESS = 50_000.0
#: A surface's Coulomb friction coefficient: the default, and the largest.
DEFAULT_FRICTION, MAX_FRICTION = 0.3, 5.0
#: The sensed force [N] above which CONTACT holds.
CONTACT_FORCE = 2.0
#: The largest force [N] a guarded move may wait for, and PRESS may press with.
MAX_FORCE = 1000.0
#: How far [m] PRESS may go along its direction to find the contact.
PRESS_REACH = 0.2


class Context(Protocol):
    """What deferred values may read at run time."""

    def here(self) -> tuple[np.ndarray, np.ndarray]:
        """The tool point's live position (3,) [m] and orientation (w, x, y, z)."""

    def slot(self, index: int) -> object:
        """A value bound at run time by a :class:`Bind` step."""

    def force(self) -> np.ndarray:
        """The wrist sensor's force on the tool (3,) [N], base frame, as the world exerts it."""


@value_class
class Deferred(Generic[T]):
    """A value known only at run time: ``evaluate(context)`` computes it.

    ``slot`` is the run-time slot it reads, when it is one (what a name bound at run time
    stands for); two such values read the same thing when their slots are equal.
    """

    evaluate: Callable[[Context], T]
    slot: int | None = None


#: A constant, or a :class:`Deferred` that gives it at run time.
Value = Any


def resolve(value: Value, context: Context) -> Any:
    """The value itself, or a deferred value evaluated in ``context``."""
    return value.evaluate(context) if isinstance(value, Deferred) else value


@value_class
class Pose:
    """A position (3,) [m] and an orientation (w, x, y, z), base frame.

    Tuples of floats in a plan; arrays where the run time makes a pose (HERE).
    """

    position: Vector
    orientation: Vector


class Orientation(enum.Enum):
    """How a MOVE treats the tool's orientation when the target gives none."""

    HOLD = "hold"  # keep the orientation of the start of the move
    FREE = "free"  # position-only task (ORIENT FREE)


@value_class
class Step:
    """Something the interpreter does, with the place in the source it came from."""

    location: SourceLocation

    @property
    def line(self) -> int:
        """The source line of the statement."""
        return self.location.line


@value_class
class Move(Step):
    """A straight-line (or VIA) move of the tool point to ``target``.

    Attributes:
        target: the goal position (3,) [m], or a :class:`Pose` (position and orientation).
        relative: the target is an offset (3,) [m] from the move's start position (MOVE BY).
        orientation: for a position target, whether orientation is held or free; an explicit
            orientation is given by a :class:`Pose` target instead.
        via: intermediate positions (3,) [m] the path passes through without stopping.
        duration: the move's time [s], or None to derive it from ``speed``.
        speed: the peak tool speed [m/s] used when ``duration`` is None.
        checked: the compiler has checked the target (reach, obstacles); otherwise the
            interpreter checks it when the move starts.
    """

    target: Value
    relative: bool = False
    orientation: Orientation = Orientation.HOLD
    via: tuple[Value, ...] = ()
    duration: float | None = None
    speed: float = 0.2
    checked: bool = True
    until: Until | None = None


@value_class
class Until:
    """A guarded move's condition on the sensed force.

    It holds when the force's size, or its component along ``along`` (a unit vector), is over
    ``threshold`` [N].

    Attributes:
        threshold: [N].
        along: a unit direction (3,), or None for the force's size.
        contact: the condition is CONTACT (the size over :data:`CONTACT_FORCE`).
    """

    threshold: float
    along: Vector | None = None
    contact: bool = False

    def holds(self, force: np.ndarray) -> bool:
        """Whether the condition holds for the sensed ``force`` (3,) [N]."""
        if self.along is None:
            value = math.sqrt(force[0] * force[0] + force[1] * force[1] + force[2] * force[2])
        else:
            along = self.along
            value = force[0] * along[0] + force[1] * along[1] + force[2] * along[2]
        return bool(value > self.threshold)

    def words(self) -> str:
        """The condition as the program writes it."""
        if self.contact:
            return "CONTACT"
        if self.along is None:
            return f"FORCE > {self.threshold:g} N"
        return "FORCE ALONG (" + ", ".join(f"{v:.3g}" for v in self.along) + \
            f") > {self.threshold:g} N"


@value_class
class JointMove(Step):
    """A joint-space move to ``q`` (n,) [rad] (MOVE JOINTS, HOME), in ``duration`` [s]."""

    q: tuple[float, ...]
    duration: float


@value_class
class SetPosture(Step):
    """Hold ``q`` (n,) [rad] in the null space of a redundant task (POSTURE)."""

    q: tuple[float, ...]


@value_class
class Hold(Step):
    """Hold the current set-point for ``duration`` [s] (WAIT), with an optional push [N]."""

    duration: float
    force: tuple[float, ...] | None = None


@value_class
class SetTool(Step):
    """Move the tool point to ``offset`` (3,) [m] in the flange frame (TOOL)."""

    offset: tuple[float, ...]


@value_class
class SetGains(Step):
    """Use the operational-space gains ``kp`` [1/s^2] and ``kv`` [1/s] from now on (GAINS)."""

    kp: float
    kv: float


@value_class
class Print(Step):
    """Write ``items`` (text, or values rendered at run time) to standard output."""

    items: tuple[Value, ...]


@value_class
class Bind(Step):
    """Store ``value`` (evaluated now, e.g. HERE) in run-time slot ``slot``."""

    slot: int
    value: Deferred


@value_class
class Comply(Step):
    """Comply with ``constraint`` from now on (COMPLY ...).

    The constraint is a row of :func:`cosmos.control.shapes.constraint_row`, or a
    :class:`Deferred` one (a constraint through HERE); the row holds the free directions'
    damping (DAMPING, [1/s], at :data:`cosmos.control.shapes.DAMPING`), which the controller's
    selection applies. The tool first goes to the constraint's nearest point at ``speed``
    [m/s].
    """

    constraint: Value
    speed: float = 0.2


@value_class
class Stiff(Step):
    """End compliance and pressing, and hold the pose the arm is in (STIFF)."""


@value_class
class Press(Step):
    """Regulate the force the tool applies along ``direction`` to ``force`` (PRESS).

    Attributes:
        force: [N], more than 0: the tool applies ``force * direction`` to what it touches.
        direction: a unit vector (3,), base frame; the motion is servoed across it.
    """

    force: float
    direction: Vector


@value_class
class Avoid(Step):
    """Avoid obstacle ``name`` from now on (AVOID ...).

    The obstacle is a row of :func:`cosmos.control.shapes.obstacle_row`, or a
    :class:`Deferred` one.
    """

    name: str
    obstacle: Value


@value_class
class Shift(Step):
    """Move obstacle ``name`` to ``target`` (3,) [m], or by ``offset``, over ``duration`` [s].

    The obstacle moves while the next statements run (SHIFT ... IN).
    """

    name: str
    target: Value | None
    offset: tuple[float, ...] | None
    duration: float


@value_class
class Forget(Step):
    """Stop avoiding obstacle ``name``, or remove surface ``name`` (FORGET)."""

    name: str
    surface: bool = False


@value_class
class Surface(Step):
    """Add surface ``name``, a solid the tool point touches (SURFACE ...).

    Attributes:
        shape: its geometry, a row of :func:`cosmos.control.shapes.obstacle_row` (a plane,
            a box or a sphere), or a :class:`Deferred` one.
        stiffness: the contact's spring [N/m].
        friction: its Coulomb friction coefficient.
    """

    name: str
    shape: Value
    stiffness: float
    friction: float


@value_class
class Block(Step):
    """``body`` run ``count`` times over (a REPEAT whose passes are all alike).

    Attributes:
        body: the steps of one pass (never empty; it may hold blocks itself).
        count: how many passes (1 or more).
        size: how many steps the block runs in all, blocks inside it unrolled.
    """

    body: tuple[Step, ...]
    count: int
    size: int


def size_of(steps: tuple[Step, ...] | list[Step]) -> int:
    """How many steps ``steps`` run, their blocks unrolled."""
    return sum(step.size if type(step) is Block else 1 for step in steps)


def leaves(steps: tuple[Step, ...]) -> Iterator[Step]:
    """The steps in the order they run, every :class:`Block` unrolled as it is reached."""
    stack: list[Iterator[Step]] = [iter(steps)]
    while stack:
        for step in stack[-1]:
            if type(step) is Block:
                passes = itertools.repeat(step.body, step.count)
                stack.append(itertools.chain.from_iterable(passes))
                break
            yield step
        else:
            stack.pop()


@value_class
class Plan:
    """A compiled program: its steps, and facts the compiler established about it.

    Attributes:
        steps: the steps in execution order (procedures expanded; a REPEAT either unrolled
            or kept as a :class:`Block`).
        file: the program's file name, for messages.
        slots: how many run-time slots :class:`Bind` steps use.
        motion_time: the sum of the known move and hold durations [s] (speed-derived and
            deferred moves counted by their nominal duration where the compiler knows it).
    """

    steps: tuple[Step, ...]
    file: str
    slots: int = 0
    motion_time: float = 0.0

    @property
    def size(self) -> int:
        """How many steps the plan runs, its blocks unrolled."""
        return size_of(self.steps)

    def leaves(self) -> Iterator[Step]:
        """The steps in the order they run, blocks unrolled lazily (see :func:`leaves`)."""
        return leaves(self.steps)
