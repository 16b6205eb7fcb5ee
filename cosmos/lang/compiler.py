"""The compiler: syntax tree -> plan, with names resolved, units in SI and static checks.

One pass over the program, statement by statement, collects every error it can find
(:class:`cosmos.errors.CompileError`, each at its line and column) instead of stopping at the
first; a statement with an error is left out and the pass goes on. The pass

- resolves names (POINT, FRAME, LET, DEFINE) in program order, with a near match for an
  unknown one, and refuses to redefine a name as another kind;
- converts every value to SI units, checking kinds (a length is not a time) and shapes (a
  point has 3 components, a joint vector 6);
- expands procedures where they are called, and REPEAT blocks into a :class:`~cosmos.plan.
  plan.Block` of one pass when every pass compiles alike (see :meth:`Compiler._Repeat`), so
  that the compiler's work is bounded by the program's text, not by its counts;
- follows the pose the arm will hold after each motion, so that targets (and MOVE BY
  offsets from them) are checked against the arm's reach, joint moves against the joint
  limits, and orientation vectors for a non-zero length;
- defers what depends on the live arm (HERE and names bound from it) to run time.

Constants are floats and tuples of floats (:mod:`cosmos.lang.vectors` does their
arithmetic): the compiler loads no numpy, so that `cosmos check` starts fast and a long
program's thousands of small vectors cost what their few floats do. A deferred value's
function works on the run time's arrays, and makes arrays of the constants it uses.
"""

from __future__ import annotations

import difflib
import math
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple

from cosmos._collector import paused
from cosmos.control import shapes
from cosmos.errors import CompileError, ProgramErrors, SourceError, SourceLocation
from cosmos.lang import syntax as S
from cosmos.lang import vectors as V
from cosmos.lang.parser import did_you_mean, parse_all, statement_keywords
from cosmos.lang.syntax import source_lines
from cosmos.lang.units import DEFAULT_FACTOR, UNITS, WORDS, Kind
from cosmos.plan import plan as P
from cosmos.plan.plan import MAX_DURATION, MAX_LENGTH, MAX_SPEED, MIN_SPEED, PROFILE_PEAK
from cosmos.robot.spec import ArmKinematics, ArmSpec, puma560_kinematics
from cosmos.robot.workspace import workspace_of

if TYPE_CHECKING:
    from cosmos.robot.kinematics import ModelKinematics

    #: What the compiler reads of an arm: the PUMA's table, or an arm's model.
    Kinematics = ArmKinematics | ModelKinematics

#: Most steps a program may run (procedures and REPEAT included).
MAX_STEPS = 1_000_000
#: Errors reported in full; the compiler counts the others.
MAX_ERRORS = 100
#: Statements the compiler compiles beyond the program's own (procedure calls, and the
#: passes of a REPEAT compiled one by one) before it stops following the arm's pose
#: statically (the run time checks what it no longer can); twice this is an error.
MAX_EXPANSION = 50_000
#: Statements one REPEAT may compile pass by pass, while its passes differ (each pass's
#: moves checked from where the last ended), before the pose is left to the run time.
UNROLL_WORK = 5_000
#: Deepest chain of procedure calls.
MAX_CALL_DEPTH = 100
#: Deepest nesting of blocks and procedure calls together (each alone is at most 100).
MAX_NESTING = 200
#: Positions (and passes) that differ by less than this are the same [m], [-].
_SAME = 1e-9
#: How many names (the latest defined) an unknown name is compared with for a near match.
_NEAR = 1000
#: Python's recursion limit while compiling: MAX_NESTING blocks and calls, each a few
#: frames, with expressions up to the parser's MAX_DEPTH inside.
_RECURSION = 4000
#: Default peak Cartesian speed of MOVE before any SPEED statement [m/s].
DEFAULT_SPEED = 0.2
#: Operational-space stiffness before any GAINS statement [1/s^2].
DEFAULT_KP = 400.0
#: An obstacle's margin (the potential's limit distance rho_0) when MARGIN is not given [m].
DEFAULT_MARGIN = 0.10
#: The largest PUSH [N].
MAX_PUSH = 500.0

Evaluator = Callable[[P.Context], Any]
#: A constant vector: a tuple of floats.
Vec = tuple[float, ...]


class _Unsure(Exception):
    """A statement uses a name whose definition had a syntax error: leave it out quietly."""


class Val(NamedTuple):
    """A value being compiled: its shape, kind, and either a constant or a deferred evaluator.

    ``shape`` is 0 for a number, n for a vector of n components, and -1 for a pose (a
    FRAME). ``kind`` is None for numbers written without a unit, which take the default unit
    of the place they are used in. Deferred values always have a kind.
    """

    shape: int
    kind: Kind | None
    const: Any  # float, tuple of floats (Vec) or P.Pose of them; None when deferred
    deferred: Evaluator | None
    pos: S.Pos
    unit: str | None = None  # the unit as written, on literals, for messages

    @property
    def is_const(self) -> bool:
        """True if the value is known at compile time."""
        return self.deferred is None


@dataclass
class Binding:
    """What a name stands for."""

    kind: str  # "point", "frame", "number", "procedure", "obstacle", "surface"
    value: object
    pos: S.Pos

    def key(self) -> tuple[object, ...]:
        """What the binding stands for, comparable: equal keys mean equal values."""
        value = self.value
        if isinstance(value, tuple):
            return (self.kind, value)
        if isinstance(value, P.Pose):
            return (self.kind, value.position, value.orientation)
        if isinstance(value, P.Deferred) and value.slot is not None:
            return (self.kind, "slot", value.slot)
        if isinstance(value, Val) and value.is_const:
            return (self.kind, value.shape, value.kind, float(value.const))
        return (self.kind, id(value))  # a procedure or an obstacle: its statement


class _Snapshot(NamedTuple):
    """What the compiler follows between statements, at one moment (see _Repeat)."""

    position: Vec | None
    orientation: Vec | None
    tool: Vec
    speed: float
    complying: bool
    pressing: bool
    obstacles: tuple[tuple[str, Vec | None], ...]
    writes: int  # len(Compiler._writes) then
    motion_time: float


class _Expansion(NamedTuple):
    """A procedure call compiled once, for calls made again from the same state."""

    steps: tuple[P.Step, ...]
    size: int  # the steps they run, blocks unrolled
    after: _Snapshot  # the state the call leaves
    motion_time: float  # what the call adds to the plan's motion time [s]


def _finite(value: object) -> bool:
    """Whether a constant (a number, a vector or a pose) is finite everywhere."""
    if type(value) is float:
        return math.isfinite(value)
    if isinstance(value, P.Pose):
        return V.finite(value.position)
    return V.finite(value)  # type: ignore[arg-type]


def _close(a: Vec | None, b: Vec | None) -> bool:
    """Two followed vectors are the same (both unknown, or within _SAME)."""
    if a is b:
        return True
    if a is None or b is None:
        return False
    return max([abs(x - y) for x, y in zip(a, b, strict=True)]) <= _SAME


# The operators on constants (floats and tuples), and on the run time's values (floats and
# arrays, whose operators do the same component by component).

def _neg(x: Any, _: Any) -> Any:
    return -x if type(x) is float else tuple([-c for c in x])


def _plus(x: Any, y: Any) -> Any:
    return x + y if type(x) is float else V.add(x, y)


def _minus(x: Any, y: Any) -> Any:
    return x - y if type(x) is float else V.sub(x, y)


def _times(x: Any, y: Any) -> Any:
    if type(x) is float:
        return x * y if type(y) is float else tuple([x * c for c in y])
    return tuple([c * y for c in x])


def _over(x: Any, y: Any) -> Any:
    return x / y if type(x) is float else tuple([c / y for c in x])


_CONSTANT_OPS: dict[str, Callable[[Any, Any], Any]] = {
    "neg": _neg, "+": _plus, "-": _minus, "*": _times, "/": _over,
    "shift+": lambda f, v: P.Pose(V.add(f.position, v), f.orientation),
    "shift-": lambda f, v: P.Pose(V.sub(f.position, v), f.orientation),
}
_RUN_TIME_OPS: dict[str, Callable[[Any, Any], Any]] = {
    "neg": lambda x, _: -x, "+": lambda x, y: x + y, "-": lambda x, y: x - y,
    "*": lambda x, y: x * y, "/": lambda x, y: x / y,
    "shift+": lambda f, v: P.Pose(f.position + v, f.orientation),
    "shift-": lambda f, v: P.Pose(f.position - v, f.orientation),
}


def _array(value: Any) -> Any:
    """A constant as the run time computes with it: a vector as an array.

    (numpy is loaded here, as a deferred value is evaluated: when its step runs.)
    """
    import numpy as np

    if type(value) is float:
        return value
    if isinstance(value, P.Pose):
        return P.Pose(np.asarray(value.position, dtype=float),
                      np.asarray(value.orientation, dtype=float))
    return np.asarray(value, dtype=float)


def _degrees(value: Any) -> Any:
    """An angle or a vector of angles in degrees (a constant, or the run time's array)."""
    if type(value) is float:
        return math.degrees(value)
    if isinstance(value, tuple):
        return tuple([math.degrees(c) for c in value])
    import numpy as np

    return np.degrees(value)


def _describe(val: Val) -> str:
    """``a length vector of 3``, ``a number``, ``a frame``: what a value is, for messages."""
    if val.shape == -1:
        return "a frame"
    what = "a number" if val.shape == 0 else f"a vector of {val.shape} components"
    if val.kind is not None:
        what += f" ({val.kind.value}"
        what += f", unit {val.unit})" if val.unit else ")"
    return what


class Compiler:
    """Compiles one program; use :func:`compile_program`.

    Args:
        program: the syntax tree.
        robot: the arm the program is for (its reach, limits and home pose), as its table.
        rate: the servo rate [Hz] the plan will run at (for the gains' stability check).
        unsure_names: names whose definitions did not parse: a statement using one is left
            out without an error of its own (the syntax error already speaks for it).
    """

    _handlers: ClassVar[dict[type, Callable[[Compiler, Any], None]]]

    def __init__(self, program: S.Program, robot: ArmSpec | Kinematics, rate: float,
                 unsure_names: frozenset[str] = frozenset()) -> None:
        self.program = program
        self.unsure_names = unsure_names
        self.robot: Kinematics = robot.kinematics if isinstance(robot, ArmSpec) else robot
        self.rate = rate
        self.lines = S.source_lines(program.source)
        self.workspace = workspace_of(self.robot)
        self.names: dict[str, Binding] = {}
        self.steps: list[P.Step] = []
        self.errors: list[SourceError] = []
        self._seen_errors: set[tuple[int, int, str]] = set()
        self.slots = 0
        self.speed = DEFAULT_SPEED
        self.tool: Vec = (0.0, 0.0, 0.0)
        self.motion_time = 0.0
        self.complying = False
        self.pressing = False  # a PRESS is in effect (until STIFF)
        self.obstacles: dict[str, Vec | None] = {}  # rows where known statically
        self.surfaces: dict[str, Vec | None] = {}  # shapes where known statically
        self._calls: list[str] = []
        self._overflow = False
        self.executed = 0  # steps the plan runs so far, blocks unrolled
        self.work = 0  # statements compiled so far
        self.budget = _count_statements(program.statements) + MAX_EXPANSION
        self.dropped_errors = 0  # errors beyond MAX_ERRORS, counted only
        # Every definition and removal of a name, with the binding it replaced, in order:
        # its length is a version of the names, and a pass's part of it what the pass wrote.
        self._writes: list[tuple[str, Binding | None]] = []
        self._expansions: dict[tuple[object, ...], _Expansion] = {}
        self._depth = 0  # blocks and calls being compiled, one inside the other
        self._failed: dict[str, int] = {}  # names whose definitions had errors -> their line
        home_position, home_orientation = self._pose_at(self.robot.posture("home"))
        # The pose the arm will hold after the statements so far (None: known at run time).
        self.position: Vec | None = home_position
        self.orientation: Vec | None = home_orientation

    # -- entry ----------------------------------------------------------------------------
    def compile(self) -> P.Plan:
        """The plan, or :class:`ProgramErrors` with every error found."""
        self._block(self.program.statements)
        if self.errors:
            self.errors.sort(key=lambda e: (e.line or 0, e.column or 0))
            raise ProgramErrors(self.errors, self.dropped_errors)
        return P.Plan(tuple(self.steps), self.program.file, self.slots, self.motion_time)

    def compile_more(self, program: S.Program) -> P.Plan:
        """Compile more statements after those compiled so far (the REPL's way).

        Names, settings and the followed pose carry over from the earlier statements; the
        plan returned holds only the new steps. If the new statements have an error, none of
        them takes effect (their names and settings are rolled back) and
        :class:`ProgramErrors` is raised with every error found in them.

        Args:
            program: the new statements; its ``source`` is the text their positions refer to.
        """
        saved = (dict(self.names), dict(self.obstacles), dict(self.surfaces), self.slots,
                 self.speed, self.tool, self.complying, self.pressing, self.position,
                 self.orientation, self.executed, self.motion_time)
        start, errors_before, writes = len(self.steps), len(self.errors), len(self._writes)
        self.program = program
        self.lines = S.source_lines(program.source)
        self._seen_errors.clear()
        self._overflow = False
        self.work, self.dropped_errors = 0, 0
        self.budget = _count_statements(program.statements) + MAX_EXPANSION
        self._block(program.statements)
        new_errors = self.errors[errors_before:]
        if new_errors:
            del self.steps[start:]
            del self.errors[errors_before:]
            (self.names, self.obstacles, self.surfaces, self.slots, self.speed, self.tool,
             self.complying, self.pressing, self.position, self.orientation, self.executed,
             self.motion_time) = saved
            del self._writes[writes:]
            self._expansions.clear()  # some may hold names that are rolled back
            new_errors.sort(key=lambda e: (e.line or 0, e.column or 0))
            raise ProgramErrors(new_errors, self.dropped_errors)
        return P.Plan(tuple(self.steps[start:]), program.file, self.slots,
                      self.motion_time - saved[-1])

    def forget_pose(self) -> None:
        """Stop following the arm's pose: from now on, relative targets are checked at run time.

        For the REPL, after a failure or an interruption left the arm elsewhere.
        """
        self.position = None
        self.orientation = None

    def _block(self, statements: tuple[S.Stmt, ...]) -> int:
        """Compile statements in order; returns how many errors they produced."""
        before = len(self.errors) + self.dropped_errors
        for statement in statements:
            if self._overflow:
                break
            self.work += 1
            handler = self._handlers.get(type(statement))
            try:
                if handler is None:
                    raise self._error(f"{type(statement).__name__} is not supported",
                                      statement.pos)
                handler(self, statement)
            except CompileError as error:
                self._report(error)
                name = getattr(statement, "name", None)
                if isinstance(name, str) and name not in self.names and not isinstance(
                        statement, S.Call):
                    self._failed[name] = statement.pos.line
            except _Unsure:
                pass
        return len(self.errors) + self.dropped_errors - before

    # -- errors and locations -------------------------------------------------------------
    def location(self, pos: S.Pos) -> SourceLocation:
        """The source location of ``pos``, with its line's text for the caret."""
        line, lines = pos.line, self.lines
        text = lines[line - 1] if 0 < line <= len(lines) else ""
        end = pos.end_column if pos.end_line == line else len(text) + 1
        return SourceLocation(self.program.file, line, pos.column, end, text)

    def _error(self, message: str, pos: S.Pos) -> CompileError:
        if self._calls:
            message += f" (in procedure '{self._calls[-1]}')"
        return CompileError(message, self.location(pos))

    def _report(self, error: CompileError) -> None:
        key = (error.line or 0, error.column or 0, error.message)
        if key not in self._seen_errors:
            self._seen_errors.add(key)
            if len(self.errors) < MAX_ERRORS:
                self.errors.append(error)
            else:
                self.dropped_errors += 1

    @property
    def _quiet(self) -> bool:
        """Errors are only counted now: no need to look for near names to suggest."""
        return len(self.errors) >= MAX_ERRORS

    def _add(self, step: P.Step) -> None:
        if self.executed >= MAX_STEPS:  # one more is too many: _count_steps raises the error
            self._count_steps(1, step.location)
        self.executed += 1
        self.steps.append(step)

    def _count_steps(self, count: int, where: SourceLocation | S.Pos,
                     why: Callable[[], str] | None = None) -> None:
        """Count ``count`` more steps run; more than MAX_STEPS in all is an error.

        The error is at ``where`` (a location, or a position in the program) and says
        ``why()``, if given (both made only for the error).
        """
        if self.executed + count > MAX_STEPS:
            self._overflow = True
            location = where if isinstance(where, SourceLocation) else self.location(where)
            raise CompileError(why() if why else f"the program runs more than {MAX_STEPS:,} "
                               "steps (procedures and REPEAT included)", location)
        self.executed += count

    # -- following the compiler's state through blocks -------------------------------------
    def _snapshot(self) -> _Snapshot:
        return _Snapshot(self.position, self.orientation, self.tool, self.speed,
                         self.complying, self.pressing, tuple(self.obstacles.items()),
                         len(self._writes), self.motion_time)

    def _restore(self, state: _Snapshot) -> None:
        """Take the followed pose and settings of ``state`` (not its names)."""
        self.position, self.orientation, self.tool = state.position, state.orientation, \
            state.tool
        self.speed, self.complying, self.pressing = state.speed, state.complying, \
            state.pressing
        self.obstacles = dict(state.obstacles)

    def _changes_since(self, state: _Snapshot) -> list[str]:
        """What differs now from ``state``, in words (empty: nothing does)."""
        changed = []
        if not (_close(self.position, state.position)
                and _close(self.orientation, state.orientation)):
            changed.append("the pose")
        if self.tool != state.tool:
            changed.append("TOOL")
        if self.speed != state.speed:
            changed.append("SPEED")
        if self.complying != state.complying:
            changed.append("the compliance")
        if self.pressing != state.pressing:
            changed.append("the pressing")
        now = self.obstacles
        if (now or state.obstacles) and (len(now) != len(state.obstacles) or not all(
                name in now and _close(now[name], row) for name, row in state.obstacles)):
            changed.append("the obstacles")
        first: dict[str, Binding | None] = {}
        for name, old in self._writes[state.writes:]:
            first.setdefault(name, old)
        for name, old in first.items():
            new = self.names.get(name)
            if (old is None) != (new is None) or (old and new and old.key() != new.key()):
                changed.append(f"'{name}'")
        return changed

    def _state_key(self) -> tuple[object, ...]:
        """The followed pose, settings and names version, exactly, for _expansions."""
        return (self.position, self.orientation, self.tool, self.speed, self.complying,
                self.pressing, tuple(self.obstacles.items()), len(self._writes))

    def _forget_statics(self) -> None:
        """Stop following the pose and the obstacles' places: the run time checks them."""
        self.position = None
        self.orientation = None
        self.obstacles = dict.fromkeys(self.obstacles)

    def _compile_apart(self, statements: tuple[S.Stmt, ...]) -> tuple[list[P.Step], int]:
        """Compile statements into a list of their own; returns it and their error count."""
        if self._depth >= MAX_NESTING:
            raise CompileError(f"blocks and procedure calls nest more than {MAX_NESTING} deep",
                               self.location(statements[0].pos) if statements else None)
        outer, self.steps = self.steps, []
        self._depth += 1
        try:
            errors = self._block(statements)
        finally:
            inner, self.steps = self.steps, outer
            self._depth -= 1
        return inner, errors

    @property
    def _over_budget(self) -> bool:
        return self.work > self.budget

    # -- names ----------------------------------------------------------------------------
    def _define(self, name: str, kind: str, value: object, pos: S.Pos) -> None:
        old = self.names.get(name)
        if old is not None and old.kind != kind:
            raise self._error(f"'{name}' is already a {old.kind} (line {old.pos.line}); "
                              f"it cannot be redefined as a {kind}", pos)
        if old is not None and kind in ("obstacle", "procedure", "surface"):
            raise self._error(f"{kind} '{name}' is already defined at line {old.pos.line}", pos)
        self._writes.append((name, old))
        self.names[name] = Binding(kind, value, pos)

    def _lookup(self, name: str, pos: S.Pos) -> Binding:
        binding = self.names.get(name)
        if binding is None and name in self.unsure_names:
            raise _Unsure(name)
        if binding is None and name in self._failed:
            raise self._error(f"'{name}' has no value: its definition at line "
                              f"{self._failed[name]} has an error", pos)
        if binding is None and self._quiet:
            raise self._error(f"unknown name '{name}'", pos)
        if binding is None:
            near = difflib.get_close_matches(name, self._near_candidates(name), n=1, cutoff=0.5)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            if not near and self.names:
                known = sorted(self.names)
                listed = ", ".join(known[:8]) + (", ..." if len(known) > 8 else "")
                hint = f" (defined so far: {listed})"
            raise self._error(f"unknown name '{name}'{hint}", pos)
        return binding

    def _near_candidates(self, name: str) -> list[str]:
        """The names a misspelt ``name`` may be a near match of: the latest of about its length.

        (A program of 50 000 names would otherwise make each unknown name's hint compare it
        with every one of them.)
        """
        size = len(name)
        near = [known for known in self.names if abs(len(known) - size) <= 2]
        return near[-_NEAR:]

    # -- expressions ----------------------------------------------------------------------
    def value(self, expr: S.Expr) -> Val:
        """Evaluate an expression to a typed value (constant or deferred)."""
        return self._evaluators[type(expr)](self, expr)

    def _eval_Number(self, expr: S.Number) -> Val:
        if expr.unit is None:
            return Val(0, None, float(expr.value), None, expr.pos)
        kind, factor = self._unit(expr.unit, expr.pos)
        return Val(0, kind, expr.value * factor, None, expr.pos, expr.unit)

    def _unit(self, word: str, pos: S.Pos) -> tuple[Kind, float]:
        try:
            return UNITS[word.upper()]
        except KeyError:
            raise self._error(f"unknown unit '{word}'", pos) from None

    def _eval_Vector(self, expr: S.Vector) -> Val:
        components = expr.components
        numbers = []
        for c in components:
            if type(c) is not S.Number or c.unit is not None:
                break
            numbers.append(c.value)
        else:  # the common case, (0.5, 0, 0.4) MM: plain numbers, one unit or none
            if expr.unit is None:
                return Val(len(numbers), None, tuple(numbers), None, expr.pos)
            kind, factor = self._unit(expr.unit, expr.pos)
            return Val(len(numbers), kind, tuple([v * factor for v in numbers]), None,
                       expr.pos, expr.unit)
        parts = [self.value(c) for c in components]
        for part in parts:
            if part.shape != 0:
                raise self._error(f"a vector's components must be numbers, found "
                                  f"{_describe(part)}", part.pos)
        if expr.unit is not None:
            kind, factor = self._unit(expr.unit, expr.pos)
            for part in parts:
                if part.kind is not None:
                    raise self._error(f"this component has its own unit ({part.kind.value}), "
                                      f"but the vector's unit {expr.unit} applies to every "
                                      "component", part.pos)
            values = tuple([float(p.const) * factor for p in parts])  # type: ignore[arg-type]
            return Val(len(parts), kind, values, None, expr.pos, expr.unit)
        kinds = {p.kind for p in parts if p.kind is not None}
        if len(kinds) > 1:
            names = " and ".join(sorted(k.value for k in kinds))
            raise self._error(f"a vector's components must all be of one kind, found {names}",
                              expr.pos)
        common = kinds.pop() if kinds else None
        values = tuple([self._as_kind(p, common) for p in parts])
        return Val(len(parts), common, values, None, expr.pos)

    @staticmethod
    def _as_kind(val: Val, kind: Kind | None) -> float:
        """A constant scalar in the SI unit of ``kind`` (raw numbers take its default unit)."""
        number = float(val.const)  # type: ignore[arg-type]
        if val.kind is None and kind is not None:
            number *= DEFAULT_FACTOR[kind]
        return number

    def _eval_Name(self, expr: S.Name) -> Val:
        binding = self._lookup(expr.id, expr.pos)
        if binding.kind == "point":
            return self._stored(binding.value, 3, Kind.LENGTH, expr.pos)
        if binding.kind == "frame":
            return self._stored(binding.value, -1, Kind.LENGTH, expr.pos)
        if binding.kind == "number":
            val: Val = binding.value  # type: ignore[assignment]
            return Val(val.shape, val.kind, val.const, None, expr.pos)
        raise self._error(f"'{expr.id}' is a {binding.kind}, not a value", expr.pos)

    @staticmethod
    def _stored(value: object, shape: int, kind: Kind, pos: S.Pos) -> Val:
        if isinstance(value, P.Deferred):
            return Val(shape, kind, None, value.evaluate, pos)
        return Val(shape, kind, value, None, pos)

    def _eval_Here(self, expr: S.Here) -> Val:
        return Val(3, Kind.LENGTH, None, lambda ctx: ctx.here()[0], expr.pos)

    def _eval_Force(self, expr: S.Force) -> Val:
        return Val(3, Kind.FORCE, None, lambda ctx: ctx.force(), expr.pos)

    def _eval_Neg(self, expr: S.Neg) -> Val:
        val = self.value(expr.operand)
        if val.shape == -1:
            raise self._error("a frame cannot be negated", expr.pos)
        return self._combine(val, None, "neg", val.kind, val.shape, expr.pos)

    def _eval_BinOp(self, expr: S.BinOp) -> Val:
        # Left-associative chains (a + b + c ...) are folded in a loop, not by recursion:
        # a sum of many terms is long, not deep.
        chain = []
        node: S.Expr = expr
        while type(node) is S.BinOp:
            chain.append(node)
            node = node.left
        val = self.value(node)
        for link in reversed(chain):
            right = self.value(link.right)
            if link.op in "+-":
                val = self._add_sub(val, right, link.op, link.pos)
            else:
                val = self._mul_div(val, right, link.op, link.pos)
        return val

    def _add_sub(self, left: Val, right: Val, op: str, pos: S.Pos) -> Val:
        verb = "add" if op == "+" else "subtract"
        if left.shape == -1 and right.shape == 3:  # a frame shifted by an offset
            kind = self._unify(Kind.LENGTH, right, verb, pos)
            return self._combine(left, self._converted(right, kind), "shift" + op, kind, -1,
                                 pos)
        if left.shape != right.shape or left.shape == -1:
            raise self._error(f"cannot {verb} {_describe(right)} {'to' if op == '+' else 'from'} "
                              f"{_describe(left)}", pos)
        kind = self._unify(left.kind, right, verb, pos)
        a, b = self._converted(left, kind), self._converted(right, kind)
        return self._combine(a, b, op, kind, left.shape, pos)

    def _unify(self, kind: Kind | None, other: Val, verb: str, pos: S.Pos) -> Kind | None:
        if kind is None:
            return other.kind
        if other.kind is None or other.kind is kind:
            return kind
        raise self._error(f"cannot {verb} {other.kind.article} and {kind.article}", pos)

    @staticmethod
    def _converted(val: Val, kind: Kind | None) -> Val:
        """``val`` with raw numbers read in the default unit of ``kind``."""
        if val.kind is not None or kind is None or not val.is_const:
            return val
        factor = DEFAULT_FACTOR[kind]
        const = _times(val.const, factor) if factor != 1.0 else val.const
        return Val(val.shape, kind, const, None, val.pos)

    def _mul_div(self, left: Val, right: Val, op: str, pos: S.Pos) -> Val:
        if -1 in (left.shape, right.shape):
            raise self._error("a frame cannot be multiplied or divided", pos)
        if op == "*":
            if left.shape and right.shape:
                raise self._error("cannot multiply two vectors", pos)
            if left.kind is not None and right.kind is not None:
                raise self._error(f"cannot multiply {left.kind.article} by "
                                  f"{right.kind.article}", pos)
            kind = left.kind or right.kind
            return self._combine(left, right, "*", kind, max(left.shape, right.shape), pos)
        if right.shape:
            raise self._error("cannot divide by a vector", pos)
        if right.is_const and float(right.const) == 0.0:  # type: ignore[arg-type]
            raise self._error("division by zero", right.pos)
        if right.kind is None:
            kind = left.kind
        elif right.kind is left.kind:
            kind = None  # a ratio of like quantities is a plain number
        else:
            raise self._error(f"cannot divide {_describe(left)} by {right.kind.article}", pos)
        return self._combine(left, right, "/", kind, left.shape, pos)

    def _combine(self, a: Val, b: Val | None, op: str, kind: Kind | None, shape: int,
                 pos: S.Pos) -> Val:
        """Apply operator ``op`` now if both are constants, else defer it to run time.

        ``op`` is ``neg``, ``+ - * /``, or ``shift+``/``shift-`` (a frame shifted by an
        offset). A constant result must be finite: an overflow (which floats give quietly,
        as inf or nan) is an error at the expression.
        """
        if a.is_const and (b is None or b.is_const):
            value = _CONSTANT_OPS[op](a.const, b.const if b else None)
            if not _finite(value):
                raise self._error("the value of this expression is too large (it is not a "
                                  "finite number)", pos)
            return Val(shape, kind, value, None, pos)
        fn = _RUN_TIME_OPS[op]
        fa = a.deferred if a.deferred else (lambda _ctx, c=a.const: _array(c))
        fb = None
        if b is not None:
            fb = b.deferred if b.deferred else (lambda _ctx, c=b.const: _array(c))

        def deferred(ctx: P.Context) -> object:
            return fn(fa(ctx), fb(ctx) if fb else None)

        return Val(shape, kind, None, deferred, pos)

    _evaluators: dict[type, Callable[[Compiler, S.Expr], Val]] = {
        S.Number: _eval_Number, S.Vector: _eval_Vector, S.Name: _eval_Name,  # type: ignore[dict-item]
        S.Here: _eval_Here, S.Force: _eval_Force, S.Neg: _eval_Neg, S.BinOp: _eval_BinOp,  # type: ignore[dict-item]
    }

    # -- expecting a kind of value --------------------------------------------------------
    def _expect(self, val: Val, kind: Kind, shape: int, what: str) -> Val:
        """``val`` as ``shape`` components of ``kind`` in SI units, or a CompileError."""
        if val.shape != shape:
            wanted = "a number" if shape == 0 else f"a vector of {shape} components"
            if shape == 3 and val.shape == -1:
                wanted = "a position"
            raise self._error(f"{what} must be {wanted}, found {_describe(val)}", val.pos)
        if val.kind is not None and val.kind is not kind:
            unit = f" (the unit {val.unit} is for {val.kind.value})" if val.unit else ""
            raise self._error(f"{what} must be {kind.article} (units {WORDS[kind]}), found "
                              f"{val.kind.article}{unit}", val.pos)
        if val.kind is None:
            val = self._converted(val, kind)
        if kind is Kind.LENGTH and val.deferred is None and shape != -1:
            const = val.const
            largest = abs(const) if type(const) is float else V.largest(const)
            if largest > MAX_LENGTH:
                has = "is" if shape == 0 else "has a component of"
                raise self._error(f"{what} {has} {largest:g} m: lengths in a program are at "
                                  f"most {MAX_LENGTH:g} m", val.pos)
        return val

    def constant(self, expr: S.Expr, kind: Kind | None, shape: int, what: str,  # noqa: ANN201
                 direction: bool = False):
        """A compile-time constant of ``kind`` and ``shape`` in SI units (float or tuple).

        Constants are finite; lengths are at most MAX_LENGTH, but for a ``direction``, whose
        length does not matter.
        """
        if type(expr) is S.Number and shape == 0 and not direction:
            # The common case, IN 2 S, SPEED 0.1: a number of the kind asked for, in range;
            # anything else takes the general way below, and its error.
            if expr.unit is None:
                number = expr.value
                if kind is not None and DEFAULT_FACTOR[kind] != 1.0:
                    number = number * DEFAULT_FACTOR[kind]
            else:
                unit = UNITS.get(expr.unit.upper())
                number = expr.value * unit[1] if unit is not None and unit[0] is kind \
                    else math.inf
            if kind is not Kind.LENGTH and number != math.inf or abs(number) <= MAX_LENGTH:
                return number
        val = self.value(expr)
        if direction:
            val = Val(val.shape, None if val.kind is Kind.LENGTH else val.kind, val.const,
                      val.deferred, val.pos, val.unit)
            kind = None if val.kind is None else kind
        if kind is None:
            if val.kind is not None:
                raise self._error(f"{what} is a plain number, found {_describe(val)}", val.pos)
            if val.shape != shape:
                raise self._error(f"{what} must be "
                                  f"{'a number' if shape == 0 else f'a vector of {shape}'}, "
                                  f"found {_describe(val)}", val.pos)
        else:
            val = self._expect(val, kind, shape, what)
        if not val.is_const:
            raise self._error(f"{what} must be known before the program runs; it depends on "
                              "HERE", val.pos)
        return float(val.const) if shape == 0 else tuple(val.const)  # type: ignore[arg-type]

    def _positive(self, expr: S.Expr, kind: Kind | None, what: str,
                  allow_zero: bool = False) -> float:
        number = float(self.constant(expr, kind, 0, what))
        if not math.isfinite(number) or number < 0 or (number == 0 and not allow_zero):
            bound = "at least 0" if allow_zero else "more than 0"
            raise self._error(f"{what} must be {bound}, found {number:g}", expr.pos)
        if kind is Kind.TIME and number > MAX_DURATION:
            raise self._error(f"{what} {number:g} s is longer than the {MAX_DURATION:g} s "
                              f"({MAX_DURATION / 3600:g} h) a statement may last", expr.pos)
        return number

    def _point(self, expr: S.Expr, what: str, val: Val | None = None) -> Val:
        """A position: a point (or a frame's position), constant or deferred.

        ``val`` is the expression's value, if it is already known.
        """
        val = self.value(expr) if val is None else val
        if val.shape == -1:
            if val.is_const:
                return Val(3, Kind.LENGTH, val.const.position, None, val.pos)  # type: ignore[union-attr]
            fn = val.deferred
            return Val(3, Kind.LENGTH, None, lambda ctx: fn(ctx).position, val.pos)  # type: ignore[misc,union-attr]
        return self._expect(val, Kind.LENGTH, 3, what)

    def _direction(self, expr: S.Expr, what: str) -> Vec:
        vector = self.constant(expr, Kind.LENGTH, 3, what, direction=True)
        if V.norm(vector) < 1e-12:
            raise self._error(f"{what} has zero length: a direction needs a non-zero vector",
                              expr.pos)
        return V.unit(vector)

    def _orientation(self, node: S.Rpy | S.Quat) -> Vec:
        if isinstance(node, S.Rpy):
            roll, pitch, yaw = self.constant(node.angles, Kind.ANGLE, 3, "RPY")
            return V.quat_from_rpy(roll, pitch, yaw)
        wxyz = self.constant(node.wxyz, None, 4, "QUAT")
        if V.norm(wxyz) < 1e-9:
            raise self._error("QUAT (0, 0, 0, 0) has zero length: it is no orientation",
                              node.wxyz.pos)
        return V.unit(wxyz)

    # -- values and names -----------------------------------------------------------------
    def _PointDef(self, st: S.PointDef) -> None:
        val = self._point(st.value, "a POINT")
        if val.is_const:
            self._define(st.name, "point", tuple(val.const), st.pos)  # type: ignore[arg-type]
        else:
            self._define(st.name, "point", self._bind(val.deferred, st.pos), st.pos)  # type: ignore[arg-type]

    def _FrameDef(self, st: S.FrameDef) -> None:
        if isinstance(st.position, S.Here) and st.orientation is None:
            pose = self._bind(lambda ctx: P.Pose(*ctx.here()), st.pos)
            self._define(st.name, "frame", pose, st.pos)
            return
        val = self.value(st.position)
        if val.shape == -1 and st.orientation is None:
            frame: object = val.const if val.is_const else self._bind(val.deferred, st.pos)  # type: ignore[arg-type]
            self._define(st.name, "frame", frame, st.pos)
            return
        if st.orientation is None:
            raise self._error("a FRAME needs an orientation: add RPY (roll, pitch, yaw) or "
                              "QUAT (w, x, y, z), or write FRAME name = HERE", st.pos)
        position = self._point(st.position, "a FRAME's position", val)
        quat = self._orientation(st.orientation)
        self._define(st.name, "frame", self._frame(position, quat, st.pos), st.pos)

    def _LetDef(self, st: S.LetDef) -> None:
        val = self.value(st.value)
        if val.shape != 0:
            raise self._error(f"LET defines a number, found {_describe(val)}; use POINT for a "
                              "position", st.value.pos)
        self._define(st.name, "number", val, st.pos)

    def _bind(self, evaluate: Evaluator, pos: S.Pos) -> P.Deferred:
        """A run-time slot filled, when this statement runs, with ``evaluate``'s value."""
        index = self.slots
        self.slots += 1
        self._add(P.Bind(self.location(pos), index, P.Deferred(evaluate)))
        return P.Deferred(lambda ctx: ctx.slot(index), index)

    # -- motion ---------------------------------------------------------------------------
    def _timing(self, duration: S.Expr | None, speed: S.Expr | None) -> tuple[float | None, float]:
        if duration is not None and speed is not None:
            raise self._error("give the move either IN (a duration) or SPEED, not both",
                              speed.pos)
        time = self._duration(duration) if duration is not None else None
        peak = self._speed(speed) if speed is not None else self.speed
        return time, peak

    def _duration(self, expr: S.Expr) -> float:
        """A motion's duration (IN): at least one servo period."""
        time = self._positive(expr, Kind.TIME, "IN")
        if time < 1.0 / self.rate:
            raise self._error(f"IN {time:g} s is shorter than one servo period "
                              f"({1e3 / self.rate:g} ms at {self.rate:g} Hz)", expr.pos)
        return time

    def _speed(self, expr: S.Expr) -> float:
        """A Cartesian speed (SPEED), from MIN_SPEED to MAX_SPEED [m/s]."""
        speed = self._positive(expr, Kind.SPEED, "SPEED")
        if not MIN_SPEED <= speed <= MAX_SPEED:
            raise self._error(f"SPEED {speed:g} m/s is out of range: from {MIN_SPEED:g} "
                              f"({MIN_SPEED * 1e3:g} mm/s) to {MAX_SPEED:g} m/s", expr.pos)
        return speed

    def _MoveTo(self, st: S.MoveTo) -> None:
        if self.complying and st.via:
            raise self._error("VIA is not for a move along a compliance constraint: STIFF "
                              "first", st.via[0].pos)
        if self.complying and isinstance(st.orient, S.OrientFree):
            raise self._error("while complying the orientation is held: ORIENT FREE needs "
                              "STIFF first", st.orient.pos)
        duration, speed = self._timing(st.duration, st.speed)
        val = self.value(st.target)
        free = isinstance(st.orient, S.OrientFree)
        target: object
        orientation: Vec | None
        if isinstance(st.orient, (S.Rpy, S.Quat)):
            position = self._point(st.target, "the target of MOVE TO", val)
            quat = self._orientation(st.orient)
            target = self._frame(position, quat)
            orientation = quat
        elif val.shape == -1 and not free:
            target = val.const if val.is_const else P.Deferred(val.deferred)  # type: ignore[arg-type]
            orientation = val.const.orientation if val.is_const else None  # type: ignore[union-attr]
        else:
            position = self._point(st.target, "the target of MOVE TO", val)
            target = position.const if position.is_const else P.Deferred(position.deferred)  # type: ignore[arg-type]
            orientation = None if free else self.orientation
        vias = []
        for expr in st.via:
            via = self._point(expr, "a VIA point")
            vias.append(via.const if via.is_const else P.Deferred(via.deferred))  # type: ignore[arg-type]
        goal = target.position if isinstance(target, P.Pose) else target
        in_mm = (lambda: _over(goal, 1000.0)) if val.kind is None and isinstance(
            goal, tuple) else None
        until = self._until(st.until, goal)
        checked = self._check_path(goal, orientation, free, vias, st, in_mm, until is not None)
        mode = P.Orientation.FREE if free else P.Orientation.HOLD
        self._add(P.Move(self.location(st.pos), target, False, mode, tuple(vias), duration,
                         speed, checked, until))
        self._moved(goal, orientation, duration, speed, st.pos, until is not None)

    def _frame(self, position: Val, quat: Vec, bind_at: S.Pos | None = None) -> Any:
        """A pose of ``position`` and ``quat``: a constant, or deferred.

        A deferred pose that a name stands for is bound to a slot at ``bind_at``, so that
        the name keeps the value HERE had when its definition ran.
        """
        if position.is_const:
            return P.Pose(tuple(position.const), quat)  # type: ignore[arg-type]
        fn = position.deferred
        assert fn is not None

        def pose(ctx: P.Context) -> P.Pose:
            return P.Pose(_array(fn(ctx)), _array(quat))

        return self._bind(pose, bind_at) if bind_at is not None else P.Deferred(pose)

    def _MoveBy(self, st: S.MoveBy) -> None:
        duration, speed = self._timing(st.duration, st.speed)
        written = self.value(st.offset)
        offset = self._expect(written, Kind.LENGTH, 3, "the offset of MOVE BY")
        if not offset.is_const:
            raise self._error("the offset of MOVE BY must be known before the program runs; "
                              "use MOVE TO HERE + offset", st.offset.pos)
        delta: Vec = tuple(offset.const)  # type: ignore[arg-type]
        goal = None if self.position is None else V.add(self.position, delta)
        start = self.position
        in_mm = (lambda: V.add(start, _over(delta, 1000.0))) if written.kind is None and \
            start is not None else None  # type: ignore[arg-type]
        if st.until is not None and not any(delta):
            raise self._error("a guarded move must move: MOVE BY (0, 0, 0) goes nowhere to "
                              "meet its condition", st.offset.pos)
        until = self._until(st.until, goal)
        checked = self._check_path(goal, self.orientation, False, [], st, in_mm,
                                   until is not None)
        self._add(P.Move(self.location(st.pos), delta, True, P.Orientation.HOLD, (), duration,
                         speed, checked, until))
        self._moved(goal, self.orientation, duration, speed, st.pos, until is not None)

    def _until(self, until: S.Until | None, goal: object) -> P.Until | None:
        """A guarded move's condition; a move known to go nowhere cannot be guarded."""
        if until is None:
            return None
        if self.pressing:
            raise self._error("a guarded move while pressing would stop at once (the force is "
                              "held): STIFF first", until.pos)
        if isinstance(goal, tuple) and self.position is not None and not self.complying \
                and math.dist(goal, self.position) < 1e-9:
            raise self._error("a guarded move must move: its target is where the arm already "
                              "is", until.pos)
        if until.threshold is None:
            return P.Until(P.CONTACT_FORCE, None, contact=True)
        threshold = self._positive(until.threshold, Kind.FORCE, "the force of UNTIL")
        if threshold > P.MAX_FORCE:
            raise self._error(f"a guarded move may wait for at most {P.MAX_FORCE:g} N, found "
                              f"{threshold:g} N", until.threshold.pos)
        along = None if until.along is None else self._direction(until.along, "ALONG")
        return P.Until(threshold, along)

    def _moved(self, goal: object, orientation: Vec | None, duration: float | None,
               speed: float, pos: S.Pos, guarded: bool = False) -> None:
        """Follow the held pose after a move, and the motion time.

        A guarded move stops where its condition holds: where that is, only the run knows.
        """
        start = self.position
        self.position = goal if isinstance(goal, tuple) and not self.complying else None
        if guarded:
            self.position = None
        self.orientation = orientation
        if duration is not None:
            self.motion_time += duration
        elif start is not None and self.position is not None:
            duration = PROFILE_PEAK * math.dist(self.position, start) / speed
            if duration > MAX_DURATION:
                raise self._error(f"at SPEED {speed:g} m/s this move would take "
                                  f"{duration:,.0f} s, more than the {MAX_DURATION:,.0f} s a "
                                  "statement may last", pos)
            self.motion_time += duration

    def _check_path(self, goal: object, orientation: Vec | None, free: bool,
                    vias: list[object], st: S.Stmt,
                    in_mm: Callable[[], Vec] | None = None,
                    guarded: bool = False) -> bool:
        """Check a move's target (and via points) against the reach, where known statically.

        ``in_mm`` gives where the move would go were its lengths, written without a unit, in
        millimetres: if the target is out of reach and that is not, the message says so.
        A plain move's target must not be inside a surface; a ``guarded`` one's may be (it
        stops where it meets it).
        Returns True if the whole move was checked, False if the run time must check it.
        """
        if self.complying or self.pressing:
            return False  # the target is projected on the constraint (or across the force's
            # direction) when the move starts
        tooled = any(self.tool)
        rotation = None
        if tooled and not free and orientation is not None:
            rotation = self._rotation(orientation)
        complete = rotation is not None or free or not tooled
        points: list[Vec] = [v for v in vias if isinstance(v, tuple)] if vias else []
        complete &= len(points) == len(vias)
        if isinstance(goal, tuple):
            points.append(goal)
        else:
            complete = False
        workspace, obstacles, surfaces = self.workspace, self.obstacles, self.surfaces
        for point in points:
            problem = workspace.wrist_problem(point) if not tooled else \
                workspace.pose_problem(point, rotation, self.tool)
            if problem:
                hint = ""
                if in_mm is not None and point is goal and not self._reach_problem(
                        in_mm(), rotation):
                    hint = " (lengths without a unit are metres; did you mean MM?)"
                raise self._error(f"target {self._show(point)} is out of reach: {problem}"
                                  f"{hint}", st.pos)
            if obstacles:
                self._check_obstacles(point, st)
            if surfaces and not guarded:
                self._check_surfaces(point, st)
        if self.position is not None and isinstance(goal, tuple) and not vias:
            self._check_line(self.position, goal, st)
        return complete

    def _reach_problem(self, point: Vec, rotation: V.Matrix | None) -> str | None:
        """Why the tool cannot reach ``point`` (with ``rotation`` if known), or None.

        (:meth:`_check_path` asks the workspace the same, without the call.)
        """
        if not any(self.tool):
            return self.workspace.wrist_problem(point)
        return self.workspace.pose_problem(point, rotation, self.tool)

    def _rotation(self, quat: Vec) -> V.Matrix:
        """The rotation matrix of ``quat`` (cached: one orientation is held for many moves)."""
        if self._rotation_cache[0] is not quat:
            self._rotation_cache = (quat, V.matrix_from_quat(quat))
        return self._rotation_cache[1]

    _rotation_cache: tuple[object, V.Matrix] = (None, V.matrix_from_quat((1.0, 0.0, 0.0, 0.0)))

    def _check_line(self, start: Vec, goal: Vec, st: S.Stmt) -> None:
        """A straight line between two reachable points can still cross the shoulder's axis."""
        problem = self.workspace.line_problem(start, goal, self.tool)
        if problem:
            raise self._error(problem, st.pos)

    @staticmethod
    def _show(point: Vec) -> str:
        return "(" + ", ".join(f"{v:.3f}" for v in point) + ")"

    def _MoveJoints(self, st: S.MoveJoints) -> None:
        q = self._joint_vector(st.joints, "MOVE JOINTS")
        duration = self._duration(st.duration) if st.duration else 0.0
        self._joint_move(q, duration, st.pos)

    def _Posture(self, st: S.Posture) -> None:
        self._add(P.SetPosture(self.location(st.pos), self._joint_vector(st.joints, "POSTURE")))

    def _joint_vector(self, joints: S.Expr, what: str) -> Vec:
        """Joint angles (n,) [rad]: one per joint of the arm, each within its range."""
        n = self.robot.nv
        q = self.constant(joints, Kind.ANGLE, n, what)
        lower, upper = self.robot.lower, self.robot.upper
        for i in range(n):
            if not lower[i] - 1e-9 <= q[i] <= upper[i] + 1e-9:
                component = joints.components[i].pos if isinstance(joints, S.Vector) \
                    else joints.pos
                raise self._error(
                    f"joint {i + 1} = {math.degrees(q[i]):.1f} deg is outside its range "
                    f"{math.degrees(lower[i]):.0f} .. {math.degrees(upper[i]):.0f} deg",
                    component)
        return q

    def _joint_move(self, q: Vec, duration: float, pos: S.Pos) -> None:
        self._add(P.JointMove(self.location(pos), q, duration))
        self.position, self.orientation = self._pose_at(q)
        self.motion_time += duration if duration > 0 else PROFILE_PEAK * V.largest(q)

    def _Home(self, st: S.Home) -> None:
        self._joint_move(self.robot.posture("home"), 0.0, st.pos)

    def _Wait(self, st: S.Wait) -> None:
        duration = self._positive(st.duration, Kind.TIME, "WAIT", allow_zero=True)
        self._add(P.Hold(self.location(st.pos), duration))
        self.motion_time += duration

    # -- settings -------------------------------------------------------------------------
    def _Speed(self, st: S.Speed) -> None:
        self.speed = self._speed(st.value)

    def _Gains(self, st: S.Gains) -> None:
        kp = float(self.constant(st.kp, None, 0, "KP"))
        kv = 2.0 * math.sqrt(max(kp, 0.0)) if st.kv is None else \
            float(self.constant(st.kv, None, 0, "KV"))
        if not kp > 0:
            raise self._error(f"KP must be more than 0, found {kp:g}", st.kp.pos)
        if kv < 0:
            raise self._error(f"KV must be at least 0, found {kv:g}", st.kv.pos)  # type: ignore[union-attr]
        # A sampled loop with period T stays well behaved for sqrt(KP) T < 0.5, KV T < 1.
        period = 1.0 / self.rate
        if math.sqrt(kp) * period >= 0.5:
            raise self._error(f"KP {kp:g} is too stiff for a {self.rate:g} Hz servo: keep it "
                              f"below {(0.5 / period) ** 2:g}", st.kp.pos)
        if kv * period >= 1.0:
            raise self._error(f"KV {kv:g} is too high for a {self.rate:g} Hz servo: keep it "
                              f"below {1.0 / period:g}", (st.kv or st.kp).pos)
        self._add(P.SetGains(self.location(st.pos), kp, kv))

    def _Tool(self, st: S.Tool) -> None:
        offset = self.constant(st.offset, Kind.LENGTH, 3, "TOOL")
        if self.position is not None and self.orientation is not None:
            rotation = V.matrix_from_quat(self.orientation)
            self.position = V.add(self.position,
                                  V.matrix_vector(rotation, V.sub(offset, self.tool)))
        else:
            self.position = None
        self.tool = offset
        self._add(P.SetTool(self.location(st.pos), offset))

    # -- control and output ---------------------------------------------------------------
    def _Repeat(self, st: S.Repeat) -> None:
        """A REPEAT: its passes compiled until one leaves the state it found, then a block.

        A pass is compiled from the pose, settings and names the one before it left. When a
        pass leaves them as it found them, every later pass compiles to the same steps, so
        the rest of the count is one :class:`~cosmos.plan.plan.Block` of that pass: an empty
        loop, or one that returns to where it started, costs one pass whatever its count.
        Passes that differ (a MOVE BY going further each time) are compiled one by one, so
        their moves are checked from where each starts, up to UNROLL_WORK statements; then
        the pose is left to the run time and the passes become alike. A pass changes the
        slots its definitions bind at run time no more than the first: each pass rebinds
        the same ones.
        """
        count = self._count(st.count)
        if count == 0:
            return
        location = self.location(st.pos)
        first_slot = top_slot = self.slots
        work_start = self.work
        remaining = count
        forgotten = False  # the pose is left to the run time
        while remaining:
            before = self._snapshot()
            executed = self.executed
            self.slots = first_slot
            body, errors = self._compile_apart(st.body)
            top_slot = max(top_slot, self.slots)
            remaining -= 1
            self.steps.extend(body)
            if errors or self._overflow or not remaining:
                break  # (the errors of one pass through the body are enough)
            size = self.executed - executed  # the steps one pass runs
            changed = self._changes_since(before)
            if not changed:
                self._restore(before)  # (undo a drift below _SAME)
                if size:
                    self._count_steps(remaining * size, st.count.pos,
                                      lambda: self._too_many(count, size))  # noqa: B023 (called here)
                    self.steps.append(P.Block(location, tuple(body), remaining,
                                              remaining * size))
                self.motion_time += remaining * (self.motion_time - before.motion_time)
                break
            if self.executed + remaining * size > MAX_STEPS:
                raise self._error(self._too_many(count, size), st.count.pos)
            pose_only = set(changed) <= {"the pose", "the obstacles"}
            if pose_only and not forgotten and (self.work - work_start > UNROLL_WORK
                                                or self._over_budget):
                self._forget_statics()  # the next passes start from a pose left unknown
                forgotten = True
            elif self._over_budget:
                self._overflow = True
                raise self._error(
                    f"REPEAT {count:,} changes {', '.join(changed)} on every pass, so each "
                    f"pass is compiled on its own, and {count:,} passes are more than the "
                    f"compiler will expand ({self.budget:,} statements in all)", st.count.pos)
        self.slots = max(top_slot, self.slots)

    def _count(self, expr: S.Expr) -> int:
        """A REPEAT's count: a whole number, 0 or more."""
        count = float(self.constant(expr, None, 0, "REPEAT"))
        if count < 0 or count != math.floor(count):
            raise self._error(f"REPEAT needs a whole number of times (0 or more), found "
                              f"{count:g}", expr.pos)
        return int(count)

    @staticmethod
    def _too_many(count: int, size: int) -> str:
        return (f"REPEAT {count:,} of a body of {size:,} step{'s' if size > 1 else ''} runs "
                f"{count * size:,} steps: a program may run at most {MAX_STEPS:,}")

    def _Define(self, st: S.Define) -> None:
        self._define(st.name, "procedure", st, st.pos)

    def _Call(self, st: S.Call) -> None:
        if st.name not in self.names and (self._quiet or st.name in self._failed):
            self._lookup(st.name, st.pos)
        if st.name not in self.names and st.name not in self.unsure_names:
            # A lone unknown word: a misspelt statement as likely as a misspelt procedure.
            procedures = [n for n, b in self.names.items() if b.kind == "procedure"]
            near = difflib.get_close_matches(st.name, procedures[-_NEAR:], n=1, cutoff=0.5)
            if near:
                raise self._error(f"unknown name '{st.name}' (did you mean '{near[0]}'?)",
                                  st.pos)
            hint = did_you_mean(st.name, statement_keywords())
            raise self._error(f"unknown statement or procedure '{st.name}'{hint}", st.pos)
        binding = self._lookup(st.name, st.pos)
        if binding.kind != "procedure":
            raise self._error(f"'{st.name}' is a {binding.kind}, not a procedure to call",
                              st.pos)
        if st.name in self._calls:
            chain = " -> ".join([*self._calls[self._calls.index(st.name):], st.name])
            raise self._error(f"procedure '{st.name}' calls itself ({chain})", st.pos)
        if len(self._calls) >= MAX_CALL_DEPTH:
            raise self._error(f"procedures call each other more than {MAX_CALL_DEPTH} deep",
                              st.pos)
        if self._over_budget:
            self._forget_statics()  # so that calls from one state are alike, and shared
            if self.work > self.budget + MAX_EXPANSION:
                self._overflow = True
                raise self._error(f"the program expands to more than {self.budget:,} "
                                  "statements (procedures calling procedures): the compiler "
                                  "stops here", st.pos)
        key = (id(binding.value), self._state_key())
        known = self._expansions.get(key)
        if known is not None:  # called from this state before: the same steps again
            self._count_steps(known.size, st.pos)
            self.steps.extend(known.steps)
            self.motion_time += known.motion_time
            self._restore(known.after)
            return
        before, executed = self._snapshot(), self.executed
        self._calls.append(st.name)
        try:
            body, errors = self._compile_apart(binding.value.body)  # type: ignore[attr-defined]
        finally:
            self._calls.pop()
        self.steps.extend(body)
        if not errors and not self._overflow and len(self._writes) == before.writes:
            # (a call that defines names is compiled anew each time: they may differ)
            self._expansions[key] = _Expansion(tuple(body), self.executed - executed,
                                               self._snapshot(),
                                               self.motion_time - before.motion_time)

    def _Print(self, st: S.Print) -> None:
        items: list[object] = []
        for item in st.items:
            if isinstance(item, str):
                items.append(item)
                continue
            val = self.value(item)
            if val.shape == -1 or val.shape == 3 or val.kind is not Kind.ANGLE:
                items.append(val.const if val.is_const else P.Deferred(val.deferred))  # type: ignore[arg-type]
            else:  # show angles in degrees, as they are written
                items.append(_degrees(val.const) if val.is_const
                             else P.Deferred(lambda ctx, f=val.deferred: _degrees(f(ctx))))  # type: ignore[misc]
        self._add(P.Print(self.location(st.pos), tuple(items)))

    # -- compliance ------------------------------------------------------------------------
    def _comply(self, st: S.ComplyLine | S.ComplyPlane | S.ComplyCircle | S.ComplySphere,
                kind: str, point: S.Expr, direction: S.Expr | None, radius: S.Expr | None,
                words: tuple[str, str]) -> None:
        at = self._point(point, words[0])
        axis = self._direction(direction, words[1]) if direction is not None else \
            (0.0, 0.0, 1.0)
        size = self._positive(radius, Kind.LENGTH, "RADIUS") if radius is not None else 0.0
        damping = self._damping(st.damping)
        if at.is_const:
            row: Any = shapes.constraint_values(kind, at.const, axis, size, damping)
        else:
            fn = at.deferred
            assert fn is not None
            row = P.Deferred(lambda ctx: shapes.constraint_row(kind, fn(ctx), axis, size,
                                                               damping))
        self._add(P.Comply(self.location(st.pos), row, self.speed))
        self.complying = True
        self.position = None  # the arm goes to the constraint and may be pushed along it

    def _damping(self, expr: S.Expr | None) -> float:
        """COMPLY's DAMPING [1/s]: a plain number, from shapes.MIN_DAMPING to below the rate.

        At least 1 1/s: the free motion's time constant 1/k is at most 1 s, so that after a
        push the tool comes to rest well within a move's settling allowance. Below the servo
        rate: the sampled damping v <- (1 - k T) v must not reverse the motion (k T < 1, the
        bound on KV).
        """
        if expr is None:
            return shapes.DEFAULT_DAMPING
        value = float(self.constant(expr, None, 0, "DAMPING"))
        if not math.isfinite(value):
            raise self._error(f"DAMPING must be a finite number [1/s], found {value:g}",
                              expr.pos)
        if not shapes.MIN_DAMPING <= value < self.rate:
            raise self._error(
                f"DAMPING must be at least {shapes.MIN_DAMPING:g} and below {self.rate:g} "
                f"(the servo rate) [1/s], found {value:g}: the free directions' motion dies "
                f"away as exp(-DAMPING t)", expr.pos)
        return value

    def _ComplyLine(self, st: S.ComplyLine) -> None:
        self._comply(st, "line", st.through, st.along, None, ("THROUGH", "ALONG"))

    def _ComplyPlane(self, st: S.ComplyPlane) -> None:
        self._comply(st, "plane", st.through, st.normal, None, ("THROUGH", "NORMAL"))

    def _ComplyCircle(self, st: S.ComplyCircle) -> None:
        self._comply(st, "circle", st.center, st.normal, st.radius, ("CENTER", "NORMAL"))

    def _ComplySphere(self, st: S.ComplySphere) -> None:
        self._comply(st, "sphere", st.center, None, st.radius, ("CENTER", ""))

    def _Stiff(self, st: S.Stiff) -> None:
        self._add(P.Stiff(self.location(st.pos)))
        self.complying = False
        self.pressing = False
        self.position = None  # it holds where the arm is

    def _Press(self, st: S.Press) -> None:
        force = self._positive(st.force, Kind.FORCE, "PRESS")
        if force > P.MAX_FORCE:
            raise self._error(f"PRESS may press with at most {P.MAX_FORCE:g} N, found "
                              f"{force:g} N", st.force.pos)
        direction = self._direction(st.along, "ALONG")
        if self.position is not None:
            problem = self._press_problem(self.position, direction, force)
            if problem:
                raise self._error(problem, st.force.pos)
        self._add(P.Press(self.location(st.pos), force, direction))
        self.pressing = True
        self.position = None  # it goes along the direction until it touches

    def _press_problem(self, position: Vec, direction: Vec, force: float) -> str | None:
        """Why the arm cannot press with ``force`` along ``direction`` at ``position``, or None.

        An estimate that needs no posture: joint 1 turns about a fixed axis (the base's z
        axis for the PUMA; a point c and a direction a of the model's for another arm), so
        the torque the force needs there is exactly ((p - c) x f d) . a whatever the other
        joints are.
        """
        (cx, cy, cz), (ax, ay, az) = getattr(self.robot, "joint1_axis",
                                             ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)))
        rx, ry, rz = position[0] - cx, position[1] - cy, position[2] - cz
        dx, dy, dz = direction
        torque = abs(force * (ax * (ry * dz - rz * dy) + ay * (rz * dx - rx * dz)
                              + az * (rx * dy - ry * dx)))
        limit = self.robot.torque_limit[0]
        if torque > limit:
            return (f"a force of {force:g} N along this direction needs {torque:.1f} N m at "
                    f"joint 1 here, more than its limit of {limit:g} N m")
        return None

    def _Push(self, st: S.Push) -> None:
        force = self.constant(st.force, Kind.FORCE, 3, "PUSH")
        size = V.norm(force)
        if size > MAX_PUSH:
            raise self._error(f"a push of {size:g} N is more than the {MAX_PUSH:g} N a "
                              "simulated hand may push with", st.force.pos)
        duration = self._positive(st.duration, Kind.TIME, "FOR")
        self._add(P.Hold(self.location(st.pos), duration, force))
        self.motion_time += duration
        if self.complying:
            self.position = None  # pushed along the constraint

    # -- obstacles -------------------------------------------------------------------------
    def _avoid(self, st: S.Stmt, name: str, kind: str, origin: S.Expr, margin: S.Expr | None,
               **fields: Any) -> None:
        if name in self.names:  # (kind and redefinition as for any name)
            self._define(name, "obstacle", None, st.pos)
        at = self._point(origin, "the obstacle's position")
        rho_0 = self._positive(margin, Kind.LENGTH, "MARGIN") if margin is not None else \
            DEFAULT_MARGIN
        row, static = self._shape(kind, at, rho_0, fields)
        self._define(name, "obstacle", st, st.pos)
        self.obstacles[name] = static
        self._add(P.Avoid(self.location(st.pos), name, row))

    @staticmethod
    def _shape(kind: str, at: Val, margin: float, fields: dict[str, Any]) -> tuple[Any, Vec | None]:
        """An obstacle row (a surface's shape too) at ``at``: constant, or deferred to the run.

        Returns the row for the plan (a tuple, or a :class:`P.Deferred` one) and the row the
        static checks read (None when only the run time knows it).
        """
        if at.is_const:
            row = shapes.obstacle_values(kind, at.const, margin=margin, **fields)
            return row, row
        fn = at.deferred
        assert fn is not None
        return P.Deferred(lambda ctx: shapes.obstacle_row(kind, fn(ctx), margin=margin,
                                                          **fields)), None

    def _AvoidSphere(self, st: S.AvoidSphere) -> None:
        self._avoid(st, st.name, "sphere", st.center, st.margin,
                    radius=self._positive(st.radius, Kind.LENGTH, "RADIUS"))

    def _AvoidCylinder(self, st: S.AvoidCylinder) -> None:
        self._avoid(st, st.name, "cylinder", st.base, st.margin,
                    axis=self._direction(st.axis, "AXIS"),
                    radius=self._positive(st.radius, Kind.LENGTH, "RADIUS"),
                    length=self._positive(st.length, Kind.LENGTH, "LENGTH"))

    def _box(self, st: S.AvoidBox | S.SurfaceBox) -> dict[str, Any]:
        """A box's SIZE (three sizes > 0) and rotation (RPY or QUAT, or none), as fields."""
        size = self.constant(st.size, Kind.LENGTH, 3, "SIZE")
        if any(s <= 0 for s in size):
            raise self._error(f"a box needs three sizes more than 0, found {self._show(size)}",
                              st.size.pos)
        rotation = None if st.orientation is None else \
            V.matrix_from_quat(self._orientation(st.orientation))
        return {"size": size, "rotation": rotation}

    def _AvoidBox(self, st: S.AvoidBox) -> None:
        self._avoid(st, st.name, "box", st.center, st.margin, **self._box(st))

    def _AvoidCone(self, st: S.AvoidCone) -> None:
        angle = self._positive(st.angle, Kind.ANGLE, "ANGLE")
        if angle >= math.pi / 2:
            raise self._error(f"a cone's half angle must be below 90 deg, found "
                              f"{math.degrees(angle):g} deg", st.angle.pos)
        self._avoid(st, st.name, "cone", st.apex, st.margin,
                    axis=self._direction(st.axis, "AXIS"), angle=angle,
                    length=self._positive(st.length, Kind.LENGTH, "LENGTH"))

    def _AvoidPlane(self, st: S.AvoidPlane) -> None:
        self._avoid(st, st.name, "plane", st.through, st.margin,
                    axis=self._direction(st.normal, "NORMAL"))

    def _obstacle(self, name: str, pos: S.Pos) -> None:
        binding = self._lookup(name, pos)
        if binding.kind != "obstacle":
            raise self._error(f"'{name}' is a {binding.kind}, not an obstacle", pos)

    def _Shift(self, st: S.Shift) -> None:
        self._obstacle(st.name, st.pos)
        duration = self._positive(st.duration, Kind.TIME, "IN", allow_zero=True) \
            if st.duration is not None else 0.0
        static = self.obstacles.get(st.name)
        target: Any = None
        offset = None
        if st.to is not None:
            where = self._point(st.to, "the obstacle's new position")
            target = tuple(where.const) if where.is_const else \
                P.Deferred(where.deferred)  # type: ignore[arg-type]
            moved = target if isinstance(target, tuple) else None
        else:
            offset = self.constant(st.by, Kind.LENGTH, 3, "BY")  # type: ignore[arg-type]
            moved = None if static is None else V.add(static[shapes.ORIGIN], offset)
        if static is not None and moved is not None:
            row = list(static)
            row[shapes.ORIGIN] = moved  # where it will be: the later targets are checked there
            static = tuple(row)
        self.obstacles[st.name] = static if moved is not None else None
        self._add(P.Shift(self.location(st.pos), st.name, target, offset, duration))

    def _Forget(self, st: S.Forget) -> None:
        binding = self._lookup(st.name, st.pos)
        if binding.kind not in ("obstacle", "surface"):
            raise self._error(f"'{st.name}' is a {binding.kind}, not an obstacle or a surface",
                              st.pos)
        self._writes.append((st.name, self.names.pop(st.name)))
        self.obstacles.pop(st.name, None)
        self.surfaces.pop(st.name, None)
        self._add(P.Forget(self.location(st.pos), st.name, binding.kind == "surface"))

    # -- surfaces --------------------------------------------------------------------------
    def _surface(self, st: S.SurfacePlane | S.SurfaceBox | S.SurfaceSphere, kind: str,
                 origin: S.Expr, **fields: Any) -> None:
        if st.name in self.names:  # (kind and redefinition as for any name)
            self._define(st.name, "surface", None, st.pos)
        at = self._point(origin, "the surface's position")
        stiffness = P.DEFAULT_STIFFNESS if st.stiffness is None else \
            self._positive(st.stiffness, Kind.STIFFNESS, "STIFFNESS")
        if not P.MIN_STIFFNESS <= stiffness <= P.MAX_STIFFNESS:
            raise self._error(f"STIFFNESS must be from {P.MIN_STIFFNESS:g} to "
                              f"{P.MAX_STIFFNESS:g} N/m (the stiffest the simulator integrates "
                              f"stably at its step), found {stiffness:g} N/m",
                              st.stiffness.pos)  # type: ignore[union-attr]
        friction = P.DEFAULT_FRICTION if st.friction is None else \
            self._positive(st.friction, None, "FRICTION", allow_zero=True)
        if friction > P.MAX_FRICTION:
            raise self._error(f"FRICTION must be at most {P.MAX_FRICTION:g}, found {friction:g}",
                              st.friction.pos)  # type: ignore[union-attr]
        shape, static = self._shape(kind, at, DEFAULT_MARGIN, fields)
        self._define(st.name, "surface", st, st.pos)
        self.surfaces[st.name] = static
        if static is not None and self.position is not None and not self.complying:
            depth = self._depth_in(static, self.position)
            if depth > 0.0:
                raise self._error(f"the tool point {self._show(self.position)} would be "
                                  f"{depth * 1e3:.1f} mm inside surface '{st.name}' when it "
                                  "appears", st.pos)
        self._add(P.Surface(self.location(st.pos), st.name, shape, stiffness, friction))

    def _SurfacePlane(self, st: S.SurfacePlane) -> None:
        self._surface(st, "plane", st.through, axis=self._direction(st.normal, "NORMAL"))

    def _SurfaceBox(self, st: S.SurfaceBox) -> None:
        self._surface(st, "box", st.center, **self._box(st))

    def _SurfaceSphere(self, st: S.SurfaceSphere) -> None:
        self._surface(st, "sphere", st.center,
                      radius=self._positive(st.radius, Kind.LENGTH, "RADIUS"))

    @staticmethod
    def _depth_in(row: Vec, point: Vec) -> float:
        """How deep ``point`` is inside the solid of ``row`` [m] (0 or less: outside)."""
        return -shapes.distance_to(row, point)

    def _check_surfaces(self, point: Vec, st: S.Stmt) -> None:
        """A plain move's target inside a surface (known statically) is an error.

        The move would press into it; a guarded move (UNTIL) stops where it meets it.
        """
        for name, row in self.surfaces.items():
            if row is None:
                continue
            depth = self._depth_in(row, point)
            if depth > 0.0:
                raise self._error(
                    f"target {self._show(point)} is {depth * 1e3:.1f} mm inside surface "
                    f"'{name}': a plain move would drive the tool into it (a guarded move, "
                    "MOVE ... UNTIL CONTACT, stops where it meets it)", st.pos)

    def _check_obstacles(self, point: Vec, st: S.Stmt) -> None:
        """A target inside an obstacle or its margin is an error (obstacles known statically).

        The tool point is the end of the hand's capsule: at the target the hand reaches its
        radius further, and within the margin the field would hold it off the target.
        """
        if not self.obstacles:
            return
        capsules = self.robot.capsules
        hand = max((c.radius for c in capsules if c.end == "tool"), default=None)
        if hand is None:  # (a loaded arm's last capsule is the flange's link, its hand)
            hand = capsules[-1].radius if capsules else 0.0
        for name, row in self.obstacles.items():
            if row is None:
                continue
            distance = shapes.distance_to(row, point)
            margin = row[shapes.MARGIN]
            if distance - hand < margin:
                where = "inside obstacle" if distance < 0 else \
                    f"{distance * 1e3:.0f} mm from obstacle"
                raise self._error(
                    f"target {self._show(point)} is {where} '{name}': the hand (radius "
                    f"{hand * 1e3:.0f} mm) would be within its margin of {margin * 1e3:.0f} mm",
                    st.pos)

    # -- kinematics -----------------------------------------------------------------------
    def _pose_at(self, q: Vec) -> tuple[Vec, Vec]:
        """Tool position and orientation at joint angles ``q`` (with the current tool).

        Kept for the last joint angles and tool asked for: a program goes HOME many times.
        """
        key = (q, self.tool)
        if self._pose_cache[0] != key:
            flange = self.robot.flange_transform(q)
            rotation: V.Matrix = tuple(row[:3] for row in flange[:3])  # type: ignore[assignment]
            origin = tuple(row[3] for row in flange[:3])
            pose = (V.add(origin, V.matrix_vector(rotation, self.tool)),
                    V.quat_from_matrix(rotation))
            self._pose_cache = (key, pose)
        return self._pose_cache[1]

    _pose_cache: tuple[object, tuple[Vec, Vec]] = (None, ((), ()))


Compiler._handlers = {  # type: ignore[attr-defined]
    cls: getattr(Compiler, "_" + cls.__name__) for cls in S.Stmt.__args__  # type: ignore[attr-defined]
    if hasattr(Compiler, "_" + cls.__name__)
}


def _count_statements(statements: tuple[S.Stmt, ...]) -> int:
    """How many statements a program holds, in blocks and procedures too."""
    count, stack = 0, [statements]
    while stack:
        body = stack.pop()
        count += len(body)
        stack.extend(st.body for st in body if isinstance(st, (S.Repeat, S.Define)))
    return count


def compile_program(program: S.Program, robot: ArmSpec | Kinematics | None = None,
                    rate: float = 1000.0, unsure_names: frozenset[str] = frozenset()) -> P.Plan:
    """Compile a syntax tree to a plan for ``robot`` (default: the PUMA 560) at ``rate`` [Hz].

    Args:
        program: the syntax tree (possibly the part of a program that parsed).
        robot: the arm's parameter table.
        rate: the servo rate [Hz].
        unsure_names: names whose definitions had syntax errors (see :class:`Compiler`).

    Raises:
        ProgramErrors: every error found, in source order.
    """
    robot = robot if robot is not None else puma560_kinematics()
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, _RECURSION))  # blocks, calls and expressions nest
    try:
        with paused():
            return Compiler(program, robot, rate, unsure_names).compile()
    finally:
        sys.setrecursionlimit(limit)


#: A line that defines a name, even if it is misspelt: ``POINT p = ...``, ``DEFINE name``.
_DEFINES = re.compile(r"^\s*(?:[A-Za-z_]\w*\s+([A-Za-z_]\w*)\s*=|(?i:DEFINE)\s+([A-Za-z_]\w*))")


def compile_source(source: str, file: str, rate: float = 1000.0,
                   robot: ArmSpec | Kinematics | None = None) -> P.Plan:
    """Parse and compile a program's text for ``robot`` (default: the PUMA 560) at ``rate`` [Hz].

    Syntax errors do not stop the compiler: the statements that parsed are compiled too, so
    one pass reports both kinds. A name whose definition has a syntax error is not reported
    again as unknown where it is used.

    Args:
        source: the program's text.
        file: the name the program is reported under in error messages.
        rate: the servo rate [Hz].
        robot: what the compiler reads of the arm (:func:`cosmos.robot.kinematics.
            kinematics_of`; default: the PUMA 560's table).

    Raises:
        ProgramErrors: every error found (syntax and compile), in source order.
    """
    program, syntax_errors = parse_all(source, file)
    if program is None:
        raise ProgramErrors(list(syntax_errors), stopped=True)
    if not program.statements and not syntax_errors:
        first = source_lines(source)[0] if source.strip() else ""
        raise ProgramErrors([CompileError(
            "the program has no statements: nothing to run (is it the right file?)",
            SourceLocation(file, 1, 1, None, first))])
    lines = source_lines(source) if syntax_errors else []
    unsure = set()
    for error in syntax_errors:
        found = _DEFINES.match(lines[error.line - 1]) if error.line and error.line <= len(
            lines) else None
        if found:
            unsure.add(found[1] or found[2])
    try:
        plan = compile_program(program, robot, rate=rate, unsure_names=frozenset(unsure))
    except ProgramErrors as compiled:
        errors = sorted([*syntax_errors, *compiled.errors],
                        key=lambda e: (e.line or 0, e.column or 0))
        more = compiled.more + max(0, len(errors) - MAX_ERRORS)
        raise ProgramErrors(errors[:MAX_ERRORS], more) from None
    if syntax_errors:
        raise ProgramErrors(list(syntax_errors))
    return plan
