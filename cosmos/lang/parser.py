"""Source text -> syntax tree: the COSMOS parser.

The grammar is ``grammar/cosmos.lark`` (installed as the package ``cosmos.grammar``). Lark
builds an LALR(1) parser with a contextual lexer from it once per process (its analysis is
cached by Lark in the temporary directory), and the callbacks of :class:`_ToSyntax` turn its
parse tree into the nodes of :mod:`cosmos.lang.syntax`.

Every line is a statement of its own, and an LALR parser's moves depend only on the kinds of
the tokens it reads: two lines whose tokens are of the same kinds
(``MOVE BY ( NUMBER , NUMBER , NUMBER )``) parse to trees of one shape. So the parser keeps,
for each sequence of token kinds Lark has parsed, the sequence of :class:`_ToSyntax` callbacks
its tree made (a :class:`_Recipe`), and a later line of the same kinds is only cut into tokens
(one regular expression, :func:`_lex_line`) and given to those callbacks: Lark parses each
shape of line once. A line's text is cut once, and its tokens (:class:`_Token`, lighter than
Lark's) are reused wherever the text recurs, as a program repeats many of its lines. A recipe
is kept only where Lark's own tokens for the line are the ones cut here, so a line is never
read differently from how Lark reads it; every other line goes to Lark.

The grammar reads a program as independent lines. This module then pairs the REPEAT and
DEFINE lines with their END lines, and, after a syntax error, resumes at the next line, so
that one pass reports every error it can. Lark's exceptions never leave this module: they
become :class:`~cosmos.errors.CosmosSyntaxError` with a message in the words of the language.
"""

from __future__ import annotations

import difflib
import functools
import heapq
import itertools
import math
import re
import threading
from bisect import bisect_right
from collections.abc import Iterator
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple, cast

from lark import Lark, LarkError, Token, Transformer, Tree, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedToken
from lark.lark import PostLex
from lark.lexer import PatternStr
from lark.utils import TextSlice

from cosmos._collector import paused
from cosmos._values import value_class
from cosmos.errors import ArgumentError, CosmosSyntaxError, SourceLocation
from cosmos.lang import syntax as S
from cosmos.lang.units import UNITS

__all__ = ["MAX_DEPTH", "MAX_ERRORS", "parse", "parse_all"]

#: The deepest nesting accepted, of blocks and of expressions; deeper is a syntax error, so
#: that no later stage can run out of recursion on a program.
MAX_DEPTH = 100

#: :func:`parse_all` stops looking after this many syntax errors.
MAX_ERRORS = 100


def parse(source: str, file: str = "<program>") -> S.Program:
    """Parse a COSMOS program.

    Args:
        source: the program's text.
        file: the name the program is reported under in error messages.

    Returns:
        The program's syntax tree; an empty text gives a program of no statements.

    Raises:
        CosmosSyntaxError: the first syntax error in the text (by line, then column).
        ArgumentError: ``source`` is not a ``str``.
    """
    program, errors = parse_all(source, file)
    if errors:
        raise errors[0]
    assert program is not None
    return program


def parse_all(
    source: str, file: str = "<program>"
) -> tuple[S.Program | None, list[CosmosSyntaxError]]:
    """Parse a COSMOS program, finding as many of its syntax errors as one pass can.

    After an error the parser resumes at the next line; blocks are then checked over the
    lines that parsed (a REPEAT, DEFINE or END line in error still counts as one). It stops
    after :data:`MAX_ERRORS` errors.

    Args:
        source: the program's text.
        file: the name the program is reported under in error messages.

    Returns:
        ``(program, errors)``, the errors in source order. With no errors the program is the
        whole text's; with errors it holds the statements that did parse (so that a compiler
        can report its own errors in the same pass), or is None if the scan stopped at
        :data:`MAX_ERRORS`.

    Raises:
        ArgumentError: ``source`` is not a ``str``.
    """
    if not isinstance(source, str):
        raise ArgumentError("source", "the program's text as a str", type(source).__name__)
    text = _Source(source if source.endswith("\n") or not source else source + "\n", file)
    with paused():
        items, errors = _parser().scan(text)  # in source order
    if len(errors) >= MAX_ERRORS:  # the scan stopped early: the blocks cannot be judged
        return None, errors
    structure: list[CosmosSyntaxError] = []
    items = _check_depth(items, text, structure)
    statements = _pair_blocks(items, text, structure)
    program = S.Program(statements, source, file)
    if errors or structure:
        structure.sort(key=lambda error: (error.line or 0, error.column or 0))
        # On one line, the line's own error first, then what it does to the blocks.
        merged = heapq.merge(errors, structure, key=lambda error: error.line or 0)
        return program, list(merged)[:MAX_ERRORS]
    return program, []


# ---------------------------------------------------------------- building the tree


@value_class
class _Option:
    """A keyword and its value inside a statement (``IN 2 S``), before it finds its field."""

    keyword: str
    value: Any
    pos: S.Pos


@value_class
class _BlockOpen:
    """A REPEAT or DEFINE line, until its END; ``argument`` is None on a line in error."""

    keyword: str
    argument: S.Expr | str | None
    pos: S.Pos


@value_class
class _BlockEnd:
    """An END line."""

    pos: S.Pos


_Item = S.Stmt | _BlockOpen | _BlockEnd


class _NodeError(Exception):
    """A line that the grammar accepts but that no statement can be built from."""

    def __init__(self, message: str, pos: S.Pos) -> None:
        super().__init__(message)
        self.message = message
        self.pos = pos


# Lark types token positions as optional; tokens from its lexer always have them.

#: ``S.Pos`` of a tuple of its four fields, made in C (``S.Pos(...)`` runs the named tuple's
#: ``__new__`` in Python, and a long program has a Pos for each of its nodes).
_new_pos: Any = functools.partial(tuple.__new__, S.Pos)


def _pos(token: Token) -> S.Pos:
    """The span of one token."""
    return _new_pos((token.line, token.column, token.end_line, token.end_column))  # type: ignore[no-any-return]


def _span(first: Any, last: Any) -> S.Pos:
    """The span from the start of ``first`` to the end of ``last`` (tokens or nodes).

    (A token, Lark's or a :class:`_Token`, is a ``str``; a node is not.)
    """
    start: Any = first if isinstance(first, str) else first.pos
    end: Any = last if isinstance(last, str) else last.pos
    return _new_pos((start.line, start.column, end.end_line, end.end_column))  # type: ignore[no-any-return]


def _value(option: _Option | None) -> Any:
    """The value of an option that may be absent, or None."""
    return None if option is None else option.value


def _unit(token: Token | None) -> str | None:
    """A unit as the tree holds it: upper-case, as in :data:`cosmos.lang.units.UNITS`."""
    return None if token is None else token.upper()


_ESCAPES = {'"': '"', "\\": "\\", "n": "\n", "t": "\t"}
_ESCAPE = re.compile(r"\\(.)")


def _string(token: Token | _Token) -> str:
    """The text of a string literal, its escapes resolved."""
    body = token[1:-1]
    if "\\" not in body:
        return body

    def resolve(match: re.Match[str]) -> str:
        char = match.group(1)
        if char not in _ESCAPES:
            column = cast(int, token.column) + 1 + match.start()
            pos = S.Pos(cast(int, token.line), column, cast(int, token.line), column + 2)
            message = f"unknown escape '\\{char}' in a string (known: \\\" \\\\ \\n \\t)"
            raise _NodeError(message, pos)
        return _ESCAPES[char]

    return _ESCAPE.sub(resolve, body)


def _collect(options: tuple[_Option, ...]) -> dict[str, Any]:
    """The values of a statement's options by keyword; each may appear once, IN not with SPEED."""
    found: dict[str, Any] = {}
    for option in options:
        keyword = option.keyword
        if keyword in found:
            raise _NodeError(f"{keyword} is given twice", option.pos)
        if _EXCLUDES.get(keyword) in found:
            raise _NodeError("a move takes IN or SPEED, not both", option.pos)
        found[keyword] = option.value
    return found


#: An option and the one it excludes.
_EXCLUDES = {"IN": "SPEED", "SPEED": "IN"}


def _surface(node: Any, surface: Token, name: Token, first: S.Expr, second: S.Expr,
             options: tuple[_Option, ...]) -> Any:
    """A SURFACE PLANE or SPHERE: its two parts, then STIFFNESS and FRICTION in any order."""
    found = _collect(options)
    return node(name.value, first, second, found.get("STIFFNESS"), found.get("FRICTION"),
                _span(surface, options[-1] if options else second))


@v_args(inline=True)
class _ToSyntax(Transformer):
    """Lark callbacks, one per grammar rule: each gets the rule's tokens and built nodes.

    All tokens are kept (``keep_all_tokens``) because positions come from them: a statement
    spans from its first keyword to the end of its last part.
    """

    # values and names

    def point_def(self, keyword: Token, name: Token, _eq: Token, value: S.Expr) -> S.PointDef:
        return S.PointDef(name.value, value, _span(keyword, value))

    def frame_def(
        self, keyword: Token, name: Token, _eq: Token, position: S.Expr, orientation: Any = None
    ) -> S.FrameDef:
        span = _span(keyword, orientation or position)
        return S.FrameDef(name.value, position, orientation, span)

    def let_def(self, keyword: Token, name: Token, _eq: Token, value: S.Expr) -> S.LetDef:
        return S.LetDef(name.value, value, _span(keyword, value))

    def rpy(self, keyword: Token, angles: S.Expr) -> S.Rpy:
        return S.Rpy(angles, _span(keyword, angles))

    def quat(self, keyword: Token, wxyz: S.Expr) -> S.Quat:
        return S.Quat(wxyz, _span(keyword, wxyz))

    # motion

    def move_to(self, move: Token, _to: Token, target: S.Expr, *options: _Option) -> S.MoveTo:
        found = _collect(options)
        return S.MoveTo(
            target,
            found.get("ORIENT"),
            found.get("IN"),
            found.get("SPEED"),
            found.get("VIA") or (),
            _span(move, options[-1] if options else target),
            found.get("UNTIL"),
        )

    def move_by(self, move: Token, _by: Token, offset: S.Expr, *options: _Option) -> S.MoveBy:
        found = _collect(options)
        span = _span(move, options[-1] if options else offset)
        return S.MoveBy(offset, found.get("IN"), found.get("SPEED"), span, found.get("UNTIL"))

    def until_option(self, keyword: Token, condition: S.Until) -> _Option:
        until = S.Until(condition.threshold, condition.along, _span(keyword, condition))
        return _Option("UNTIL", until, until.pos)

    def until_contact(self, keyword: Token) -> S.Until:
        return S.Until(None, None, _pos(keyword))

    def until_force(self, keyword: Token, *rest: Any) -> S.Until:
        # rest: [ALONG, direction,] '>', threshold
        along = rest[1] if len(rest) == 4 else None
        return S.Until(rest[-1], along, _span(keyword, rest[-1]))

    def move_joints(
        self, move: Token, _joints: Token, joints: S.Expr, duration: _Option | None = None
    ) -> S.MoveJoints:
        return S.MoveJoints(joints, _value(duration), _span(move, duration or joints))

    def home(self, keyword: Token) -> S.Home:
        return S.Home(_pos(keyword))

    def posture(self, keyword: Token, joints: S.Expr) -> S.Posture:
        return S.Posture(joints, _span(keyword, joints))

    def wait(self, keyword: Token, duration: S.Expr) -> S.Wait:
        return S.Wait(duration, _span(keyword, duration))

    def in_option(self, keyword: Token, value: Any) -> _Option:
        return _Option(keyword.upper(), value, _span(keyword, value))

    # Every option made of one keyword and one value is built alike.
    speed_option = orient_option = shift_to = shift_by = length = margin = damping = in_option
    stiffness = friction = in_option

    def via_option(self, keyword: Token, *points_and_commas: Any) -> _Option:
        points = points_and_commas[::2]
        return _Option("VIA", points, _span(keyword, points[-1]))

    def orient_free(self, keyword: Token) -> S.OrientFree:
        return S.OrientFree(_pos(keyword))

    # settings

    def speed(self, keyword: Token, value: S.Expr) -> S.Speed:
        return S.Speed(value, _span(keyword, value))

    def gains(
        self, keyword: Token, _kp: Token, kp: S.Expr, _kv: Any = None, kv: S.Expr | None = None
    ) -> S.Gains:
        return S.Gains(kp, kv, _span(keyword, kv or kp))

    def tool(self, keyword: Token, offset: S.Expr) -> S.Tool:
        return S.Tool(offset, _span(keyword, offset))

    # compliance

    def comply_line(
        self, comply: Token, _in: Token, _line: Token,
        _through: Token, through: S.Expr, _along: Token, along: S.Expr,
        damping: _Option | None = None,
    ) -> S.ComplyLine:
        return S.ComplyLine(through, along, _span(comply, damping or along), _value(damping))

    def comply_plane(
        self, comply: Token, _in: Token, _plane: Token,
        _through: Token, through: S.Expr, _normal: Token, normal: S.Expr,
        damping: _Option | None = None,
    ) -> S.ComplyPlane:
        return S.ComplyPlane(through, normal, _span(comply, damping or normal), _value(damping))

    def comply_circle(
        self, comply: Token, _on: Token, _circle: Token, _center: Token, center: S.Expr,
        _normal: Token, normal: S.Expr, _radius: Token, radius: S.Expr,
        damping: _Option | None = None,
    ) -> S.ComplyCircle:
        return S.ComplyCircle(center, normal, radius, _span(comply, damping or radius),
                              _value(damping))

    def comply_sphere(
        self, comply: Token, _on: Token, _sphere: Token,
        _center: Token, center: S.Expr, _radius: Token, radius: S.Expr,
        damping: _Option | None = None,
    ) -> S.ComplySphere:
        return S.ComplySphere(center, radius, _span(comply, damping or radius), _value(damping))

    def stiff(self, keyword: Token) -> S.Stiff:
        return S.Stiff(_pos(keyword))

    def push(self, keyword: Token, force: S.Expr, _for: Token, duration: S.Expr) -> S.Push:
        return S.Push(force, duration, _span(keyword, duration))

    # obstacles

    def avoid_sphere(
        self, avoid: Token, _kind: Token, name: Token,
        _center: Token, center: S.Expr, _radius: Token, radius: S.Expr,
        margin: _Option | None = None,
    ) -> S.AvoidSphere:
        span = _span(avoid, margin or radius)
        return S.AvoidSphere(name.value, center, radius, _value(margin), span)

    def avoid_cylinder(
        self, avoid: Token, _kind: Token, name: Token, _base: Token, base: S.Expr,
        _axis: Token, axis: S.Expr, _radius: Token, radius: S.Expr,
        length: _Option, margin: _Option | None = None,
    ) -> S.AvoidCylinder:
        span = _span(avoid, margin or length)
        return S.AvoidCylinder(name.value, base, axis, radius, length.value, _value(margin), span)

    def avoid_box(
        self, avoid: Token, _kind: Token, name: Token,
        _center: Token, center: S.Expr, _size: Token, size: S.Expr,
        *orientation_and_margin: Any,
    ) -> S.AvoidBox:
        rest = orientation_and_margin
        margin = rest[-1] if rest and isinstance(rest[-1], _Option) else None
        orientation = rest[0] if rest and rest[0] is not margin else None
        span = _span(avoid, rest[-1] if rest else size)
        return S.AvoidBox(name.value, center, size, orientation, _value(margin), span)

    def avoid_cone(
        self, avoid: Token, _kind: Token, name: Token, _apex: Token, apex: S.Expr,
        _axis: Token, axis: S.Expr, _angle: Token, angle: S.Expr,
        length: _Option, margin: _Option | None = None,
    ) -> S.AvoidCone:
        span = _span(avoid, margin or length)
        return S.AvoidCone(name.value, apex, axis, angle, length.value, _value(margin), span)

    def avoid_plane(
        self, avoid: Token, _kind: Token, name: Token,
        _through: Token, through: S.Expr, _normal: Token, normal: S.Expr,
        margin: _Option | None = None,
    ) -> S.AvoidPlane:
        span = _span(avoid, margin or normal)
        return S.AvoidPlane(name.value, through, normal, _value(margin), span)

    def shift(
        self, keyword: Token, name: Token, motion: _Option, duration: _Option | None = None
    ) -> S.Shift:
        to = motion.value if motion.keyword == "TO" else None
        by = motion.value if motion.keyword == "BY" else None
        return S.Shift(name.value, to, by, _value(duration), _span(keyword, duration or motion))

    def forget(self, keyword: Token, name: Token) -> S.Forget:
        return S.Forget(name.value, _span(keyword, name))

    # contact

    def surface_plane(
        self, surface: Token, name: Token, _kind: Token,
        _through: Token, through: S.Expr, _normal: Token, normal: S.Expr, *options: _Option,
    ) -> S.SurfacePlane:
        return _surface(S.SurfacePlane, surface, name, through, normal, options)

    def surface_sphere(
        self, surface: Token, name: Token, _kind: Token,
        _center: Token, center: S.Expr, _radius: Token, radius: S.Expr, *options: _Option,
    ) -> S.SurfaceSphere:
        return _surface(S.SurfaceSphere, surface, name, center, radius, options)

    def surface_box(
        self, surface: Token, name: Token, _kind: Token,
        _center: Token, center: S.Expr, _size: Token, size: S.Expr, *rest: Any,
    ) -> S.SurfaceBox:
        orientation = rest[0] if rest and not isinstance(rest[0], _Option) else None
        found = _collect(rest[1:] if orientation is not None else rest)
        return S.SurfaceBox(name.value, center, size, orientation,
                            found.get("STIFFNESS"), found.get("FRICTION"),
                            _span(surface, rest[-1] if rest else size))

    def press(self, keyword: Token, force: S.Expr, _along: Token, along: S.Expr) -> S.Press:
        return S.Press(force, along, _span(keyword, along))

    # control and output

    def repeat(self, keyword: Token, count: S.Expr) -> _BlockOpen:
        return _BlockOpen("REPEAT", count, _span(keyword, count))

    def define(self, keyword: Token, name: Token) -> _BlockOpen:
        return _BlockOpen("DEFINE", name.value, _span(keyword, name))

    def end(self, keyword: Token) -> _BlockEnd:
        return _BlockEnd(_pos(keyword))

    def call(self, name: Token) -> S.Call:
        return S.Call(name.value, _pos(name))

    def print(self, keyword: Token, *items_and_commas: Any) -> S.Print:
        items = tuple(
            _string(item) if isinstance(item, (Token, _Token)) else item
            for item in items_and_commas[::2]
        )
        return S.Print(items, _span(keyword, items_and_commas[-1]))

    # expressions

    def expr(self, left: S.Expr, *operators_and_operands: Any) -> S.Expr:
        rest = operators_and_operands
        for index in range(0, len(rest), 2):
            right = rest[index + 1]
            left = S.BinOp(rest[index].value, left, right, _span(left, right))
        return left

    term = expr  # * and / fold alike, one level down

    def number(self, token: Token, unit: Token | None = None) -> S.Number:
        value = float(token)
        if not math.isfinite(value):
            raise _NodeError(f"number '{token}' is too large", _pos(token))
        end = token if unit is None else unit
        return S.Number(value, None if unit is None else unit.upper(),
                        _new_pos((token.line, token.column, end.end_line, end.end_column)))

    def vector(self, lpar: Token, *rest: Any) -> S.Vector:
        # rest: component, ',', component, ..., ')' and maybe a unit
        unit = rest[-1] if rest[-1].type == "UNIT" else None
        components = rest[: -2 if unit else -1 : 2]
        return S.Vector(components, _unit(unit), _span(lpar, rest[-1]))

    def group(self, _lpar: Token, value: S.Expr, _rpar: Token) -> S.Expr:
        return value

    def name(self, token: Token) -> S.Name:
        return S.Name(token.value, _pos(token))

    def here(self, token: Token) -> S.Here:
        return S.Here(_pos(token))

    def force(self, token: Token) -> S.Force:
        return S.Force(_pos(token))

    def neg(self, minus: Token, operand: S.Expr) -> S.Expr:
        if type(operand) is S.Number:  # a literal: -0.5 is a number
            return S.Number(-operand.value, operand.unit, _span(minus, operand))
        return S.Neg(operand, _span(minus, operand))


# ---------------------------------------------------------------- blocks and depth


def _pair_blocks(
    items: list[_Item], text: _Source, errors: list[CosmosSyntaxError]
) -> tuple[S.Stmt, ...]:
    """Nest the statements between each REPEAT or DEFINE line and its END line.

    Unbalanced and too deeply nested blocks are added to ``errors``.
    """
    body: list[S.Stmt] = []
    open_blocks: list[tuple[_BlockOpen, list[S.Stmt]]] = []
    for item in items:  # (by exact type: a long program has many items, no subclasses)
        if type(item) is _BlockOpen:
            if len(open_blocks) >= MAX_DEPTH:  # too deep: a line in error, its body left out
                if len(open_blocks) == MAX_DEPTH:
                    errors.append(text.error(f"blocks nested more than {MAX_DEPTH} deep",
                                             item.pos))
                item = _BlockOpen(item.keyword, None, item.pos)
            open_blocks.append((item, body))
            body = []
        elif type(item) is _BlockEnd:
            if not open_blocks:
                errors.append(text.error("unbalanced END: no REPEAT or DEFINE is open", item.pos))
                continue
            opening, outer = open_blocks.pop()
            if opening.argument is not None:  # else its line is in error
                outer.append(_block(opening, tuple(body), item.pos))
            body = outer
        else:
            body.append(item)  # type: ignore[arg-type]
    for opening, _ in open_blocks:
        message = f"{opening.keyword} at line {opening.pos.line} has no END"
        errors.append(text.error(message, opening.pos))
    while open_blocks:  # each unclosed block runs to the end of the file: its statements, and
        opening, outer = open_blocks.pop()  # those before it, are still checked
        if opening.argument is not None:
            outer.append(_block(opening, tuple(body), opening.pos))
        else:
            outer.extend(body)
        body = outer
    return tuple(body)


def _block(opening: _BlockOpen, body: tuple[S.Stmt, ...], end_pos: S.Pos) -> S.Stmt:
    """The block statement of an opening line, its body and the position of its END."""
    if isinstance(opening.argument, str):
        return S.Define(opening.argument, body, opening.pos, end_pos)
    assert opening.argument is not None
    return S.Repeat(opening.argument, body, opening.pos, end_pos)


def _check_depth(items: list[_Item], text: _Source,
                 errors: list[CosmosSyntaxError]) -> list[_Item]:
    """Add an error for each line whose expressions nest more than :data:`MAX_DEPTH` deep.

    Returns the items with those lines left out (a REPEAT line kept as a line in error, so
    that the blocks stay paired). Each level of nesting takes at least one character, so
    only long lines are walked.
    """
    kept: list[_Item] = []
    for item in items:
        if item.pos.end_column - item.pos.column > MAX_DEPTH:
            too_deep = _deeper_than(item, MAX_DEPTH)
            if too_deep is not None:
                message = f"expression nested more than {MAX_DEPTH} deep"
                errors.append(text.error(message, too_deep))
                if isinstance(item, _BlockOpen):
                    kept.append(_BlockOpen(item.keyword, None, item.pos))
                continue
        kept.append(item)
    return kept


def _deeper_than(node: Any, limit: int) -> S.Pos | None:
    """The position of the first node more than ``limit`` levels below ``node``, or None.

    The left operand of an operator that is itself an operator is on the same level: a sum
    of many terms (``1 + 2 + 3 ...``) is long, not deep, and the compiler folds it in a loop.
    """
    stack = [(node, 0)]
    while stack:
        current, depth = stack.pop()
        if depth > limit:
            return cast(S.Pos, current.pos)
        for child in _children(current):
            same_level = type(current) is S.BinOp and child is current.left and \
                type(child) is S.BinOp
            stack.append((child, depth if same_level else depth + 1))
    return None


def _children(node: Any) -> Iterator[Any]:
    """The nodes directly inside a node (its fields, and the items of its tuple fields)."""
    for field in node.__match_args__:
        value = getattr(node, field)
        for part in value if isinstance(value, tuple) else (value,):
            if hasattr(part, "pos"):
                yield part


# ---------------------------------------------------------------- the source text


class _Source:
    """A program's text, ending with a newline, by lines; and errors located in it."""

    def __init__(self, text: str, file: str) -> None:
        self.text = text
        self.file = file
        self._lines: list[str] | None = None
        self._offsets: list[int] | None = None

    @property
    def lines(self) -> list[str]:
        """The lines of the text without their newlines (``lines[0]`` is line 1).

        Only a newline character ends a line, as in Lark's count of lines
        (``str.splitlines`` would also cut at form feeds and other separators).
        """
        if self._lines is None:
            self._lines = S.source_lines(self.text)
        return self._lines

    def line_text(self, line: int) -> str:
        """The text of a line (from 1), or "" past the end."""
        return self.lines[line - 1] if 1 <= line <= len(self.lines) else ""

    def offset(self, line: int) -> int:
        """The index in the text where a line (from 1) starts; the text's length past the end."""
        return self._line_offsets()[line - 1] if line <= len(self.lines) else len(self.text)

    def line_at(self, offset: int) -> int:
        """The line (from 1) that holds the character at an index of the text."""
        return bisect_right(self._line_offsets(), offset)

    def _line_offsets(self) -> list[int]:
        if self._offsets is None:
            lengths = (len(text) + 1 for text in self.lines)
            self._offsets = list(itertools.accumulate(lengths, initial=0))
        return self._offsets

    def error(self, message: str, pos: S.Pos) -> CosmosSyntaxError:
        """A syntax error at a span of one line."""
        return self.error_at(message, pos.line, pos.column, pos.end_column)

    def error_at(self, message: str, line: int, column: int, end_column: int) -> CosmosSyntaxError:
        """A syntax error at a line and columns (from 1; ``end_column`` is exclusive)."""
        location = SourceLocation(self.file, line, column, end_column, self.line_text(line))
        return CosmosSyntaxError(message, location)


# ---------------------------------------------------------------- Lark


def _grammar_text() -> str:
    """The grammar, from the installed package ``cosmos.grammar`` or else the source tree."""
    try:
        return resources.files("cosmos.grammar").joinpath("cosmos.lark").read_text("utf-8")
    except (ModuleNotFoundError, FileNotFoundError):
        path = Path(__file__).resolve().parents[2] / "grammar" / "cosmos.lark"
        return path.read_text("utf-8")


class _Keywords(PostLex):
    """Every word is lexed whole, as NAME, and a NAME that spells a keyword becomes it.

    Lark's contextual lexer only tries the terminals that the parser could take next; with
    NAME always among them a word is never split (``TOp1`` is not ``TO p1``), and a keyword
    where a name is expected stays a keyword, so the parser rejects it.
    """

    always_accept = ("NAME",)

    def __init__(self) -> None:
        self.types: dict[str, str] = {}  # keyword (upper-case) -> its terminal's name

    def process(self, stream: Iterator[Token]) -> Iterator[Token]:
        """Give each NAME token that spells a keyword the keyword's type."""
        types = self.types
        for token in stream:
            if token.type == "NAME":
                keyword = types.get(token.upper())
                if keyword is not None:
                    token.type = keyword
            yield token


class _Word(NamedTuple):
    """A word of a line as error messages quote it, with its columns (from 1, end exclusive)."""

    text: str
    column: int
    end_column: int


# How named terminals read in messages; keywords read as themselves, punctuation quoted.
_TERMINAL_WORDS = {
    "NAME": "a name",
    "NUMBER": "a number",
    "STRING": "a string",
    "UNIT": "a unit",
    "_NL": "end of line",
    "$END": "end of file",
}

# Keywords followed by a vector, or by a number: the words of "expected ... after KEYWORD".
_VECTOR_AFTER = frozenset(
    "POINT FRAME TO BY JOINTS VIA TOOL THROUGH ALONG NORMAL CENTER PUSH BASE AXIS SIZE APEX"
    " RPY QUAT".split()
)
_NUMBER_AFTER = frozenset(
    "LET IN SPEED WAIT KP KV RADIUS FOR LENGTH MARGIN ANGLE REPEAT DAMPING".split()
)

_OPERATORS = frozenset("+-*/")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
# The words of a line, as messages quote them: a coarse cut, enough to name the context.
_WORD = re.compile(r'"(?:[^"\\]|\\.)*"?|[A-Za-z_][A-Za-z0-9_]*|[0-9.]+(?:[eE][+-]?[0-9]+)?|\S')


def _words_before(line_text: str, column: int) -> list[_Word]:
    """The words of a line before a column (from 1), up to a comment."""
    words = []
    for match in _WORD.finditer(line_text, 0, column - 1):
        if match.group() == "#":
            break
        words.append(_Word(match.group(), match.start() + 1, match.end() + 1))
    return words


class _Parser:
    """The Lark parser of the grammar, and what error messages need to know of its terminals."""

    def __init__(self) -> None:
        keywords = _Keywords()
        self.lark = Lark(
            _grammar_text(),
            parser="lalr",
            lexer="contextual",
            keep_all_tokens=True,
            maybe_placeholders=False,
            postlex=keywords,
            cache=True,
            # Case-insensitive keywords match ASCII letters only: no KELVIN SIGN for K, no
            # long s for S, no dotted I for I.
            g_regex_flags=re.ASCII,
        )
        self.words = dict(_TERMINAL_WORDS)  # terminal name -> how a message says it
        self.order: dict[str, int] = {}  # terminal name -> rank in the grammar
        for rank, terminal in enumerate(self.lark.terminals):
            self.order[terminal.name] = rank
            if isinstance(terminal.pattern, PatternStr):
                literal = terminal.pattern.value
                if literal.isalpha():
                    keywords.types[literal.upper()] = terminal.name
                    self.words[terminal.name] = literal.upper()
                else:
                    self.words[terminal.name] = f"'{literal}'"
        self.keywords = keywords.types
        self.keyword_types = frozenset(keywords.types.values())
        # What _lex_lines calls each word and mark: keywords and punctuation by their
        # terminal's name, as Lark does.
        self.kinds = dict(keywords.types)
        for terminal in self.lark.terminals:
            if isinstance(terminal.pattern, PatternStr) and not terminal.pattern.value.isalpha():
                self.kinds[terminal.pattern.value] = terminal.name
        self.builder = _ToSyntax()
        self.recipes: dict[tuple[str, ...], _Recipe] = {}  # token kinds -> how to build them
        self.unkept: set[tuple[str, ...]] = set()  # kinds whose line was not cut as Lark cuts it
        self.lexed: dict[str, _Line] = {}  # a line's text -> its tokens, once cut
        # The lines' tokens are reused, their line numbers set as each is built: one scan
        # at a time.
        self.lock = threading.Lock()
        self.statement_keywords = sorted(
            self.words[name]
            for name in self.lark.parse_interactive("").accepts()
            if name in self.keyword_types
        )

    def scan(self, text: _Source) -> tuple[list[_Item], list[CosmosSyntaxError]]:
        """Parse every line of the text that parses, and make the errors of the others.

        A line of a shape Lark has parsed before is built from its recipe; runs of the other
        lines go to Lark, a range at a time: at an error, the lines of the range before it
        are parsed again on their own and the scan goes on after it.
        """
        with self.lock:
            return self._scan(text)

    def _scan(self, text: _Source) -> tuple[list[_Item], list[CosmosSyntaxError]]:
        items: list[_Item] = []
        errors: list[CosmosSyntaxError] = []
        lexed, kinds, recipes = self.lexed, self.kinds, self.recipes
        lines = [lexed.get(line_text) or _Line.cut(line_text, kinds, lexed)
                 for line_text in text.lines]
        count, index = len(lines), 0
        while index < count and len(errors) < MAX_ERRORS:
            line = lines[index]
            tokens = line.tokens
            if tokens is not None and not tokens:  # blank, or a comment
                index += 1
                continue
            recipe = line.recipe
            if recipe is None and tokens is not None:
                recipe = line.recipe = recipes.get(line.shape)  # type: ignore[arg-type]
            if recipe is not None:
                index += 1
                for token in tokens:  # type: ignore[union-attr]
                    token.line = token.end_line = index
                try:
                    items.append(recipe.build(tokens))
                except _NodeError as exc:
                    errors.append(text.error(exc.message, exc.pos))
                    items.extend(_placeholder(text, index))
                continue
            # A run of lines no recipe builds: up to a line of a shape in the run already,
            # which the run's parse will have made a recipe for.
            shapes: set[tuple[str, ...]] = set()
            end = index
            while end < count:
                shape = lines[end].shape
                if shape:
                    if shape in recipes or shape in shapes:
                        break
                    if shape not in self.unkept:
                        shapes.add(shape)
                end += 1
            self._parse_run(text, index + 1, end, lines, items, errors)
            index = end
        return items, errors[:MAX_ERRORS]

    def _parse_run(self, text: _Source, first: int, end: int, lines: list[_Line],
                   items: list[_Item], errors: list[CosmosSyntaxError]) -> None:
        """Parse lines ``first`` to ``end`` (exclusive, from 1) with Lark; keep their recipes."""
        work: list[tuple[int, int] | CosmosSyntaxError] = [
            (text.offset(first), text.offset(end + 1))]  # a stack
        while work and len(errors) < MAX_ERRORS:
            task = work.pop()
            if isinstance(task, CosmosSyntaxError):
                errors.append(task)
                items.extend(_placeholder(text, task.line or 0))
                continue
            start, stop = task
            if start >= stop:
                continue
            try:
                tree = self.lark.parse(TextSlice(text.text, start, stop))
            except LarkError as exc:
                error = self.explain(exc, text)
                line = max(error.line or 0, text.line_at(start))
                work += [(text.offset(line + 1), stop), error, (start, text.offset(line))]
                continue
            for statement in tree.children:
                if isinstance(statement, Tree):
                    recipe, tokens = _Recipe.of(statement, self.builder)
                    line = cast(int, tokens[0].line)
                    mine = lines[line - 1].tokens
                    shape = tuple(t.type for t in tokens)
                    if mine is not None and [(t.type, t.value, t.column) for t in mine] == [
                            (t.type, t.value, t.column) for t in tokens]:
                        self.recipes[shape] = recipe
                    else:
                        self.unkept.add(shape)
                    self._build(recipe, tokens, line, text, items, errors)

    @staticmethod
    def _build(recipe: _Recipe, tokens: list[Token], line: int, text: _Source,
               items: list[_Item], errors: list[CosmosSyntaxError]) -> None:
        """Build one line's statement from its recipe, or make its error."""
        try:
            items.append(recipe.build(tokens))
        except _NodeError as exc:
            errors.append(text.error(exc.message, exc.pos))
            items.extend(_placeholder(text, line))

    def explain(self, exc: LarkError, text: _Source) -> CosmosSyntaxError:
        """A Lark exception as a syntax error in the words of the language."""
        if isinstance(exc, UnexpectedCharacters):
            message = _character_message(exc.char)
            return text.error_at(message, exc.line, exc.column, exc.column + 1)
        if isinstance(exc, UnexpectedToken):
            return self._token_error(exc, text)
        # The text ends with a newline, so Lark has no other error to raise; just in case:
        line = max(len(text.lines) - 1, 1)
        return text.error_at("unexpected end of the program", line, 1, 2)

    def _token_error(self, exc: UnexpectedToken, text: _Source) -> CosmosSyntaxError:
        """The error of a token the parser cannot take.

        It is placed at the token; at the end of a line, just after the line's last word;
        for an unknown statement, at its first word.
        """
        token = exc.token
        line = cast(int, token.line)
        words = _words_before(text.line_text(line), cast(int, token.column))
        if len(words) == 1 and self._is_plain_name(words[0].text):
            message = self._unknown_statement(words[0].text, token)
            return text.error_at(message, line, words[0].column, words[0].end_column)
        message = self._token_message(token, self._expected(exc), words)
        if token.type in ("_NL", "$END"):
            column = words[-1].end_column if words else cast(int, token.column)
            return text.error_at(message, line, column, column + 1)
        return text.error_at(message, line, cast(int, token.column), cast(int, token.end_column))

    @staticmethod
    def _expected(exc: UnexpectedToken) -> set[str]:
        """The terminals the parser could have taken instead of the token.

        Lark's own ``expected`` is the LALR state's lookahead set, which merges contexts;
        ``accepts()`` tries each terminal on a copy of the parser, and is exact.
        """
        if exc.interactive_parser is not None:
            return set(exc.interactive_parser.accepts())
        return set(exc.expected)

    def _unknown_statement(self, word: str, token: Token) -> str:
        message = f"unknown statement '{word}'"
        if token.type == "EQUAL":
            return message + ": a definition starts with POINT, FRAME or LET"
        return message + did_you_mean(word, self.statement_keywords)

    def _token_message(self, token: Token, expected: set[str], words: list[_Word]) -> str:
        """What is wrong with a token, given what could stand there and the words before it."""
        found = _found(token)
        if not words:
            return f"expected a statement, found {found}"
        after = self._show(words[-1].text)
        at_line_end = token.type in ("_NL", "$END")
        value = str(token.value)
        if token.type in self.keyword_types and "NAME" in expected and "NUMBER" not in expected:
            return f"'{value}' is a keyword and cannot be used as a name"
        if "NUMBER" in expected:  # a value was due
            if at_line_end:
                return f"missing value after {after}"
            return f"expected {self._value_words(words, expected)} after {after}, found {found}"
        if at_line_end and "RPAR" in expected:
            return f"missing ')' after {after}"
        keywords = [self.words[name] for name in expected if name in self.keyword_types]
        hint = did_you_mean(value, keywords) if _NAME.fullmatch(value) else ""
        if token.type == "NAME" and not hint:
            if "UNIT" in expected and _may_take_unit(words[-1].text):
                return f"unit '{value}' is not a unit COSMOS knows ({', '.join(UNITS)})"
            if value.upper() in UNITS:
                return f"unit '{value}' must follow a number or a vector"
        return f"expected {_join(self._listed(expected))} after {after}, found {found}{hint}"

    def _value_words(self, words: list[_Word], expected: set[str]) -> str:
        """What kind of value the context asks for, in words."""
        previous = words[-1].text.upper()
        if previous == "=":
            previous = words[0].text.upper()
        if previous in _VECTOR_AFTER:
            kind = "a vector or a name"
        elif previous in _NUMBER_AFTER:
            kind = "a number or a name"
        else:
            kind = "a value"
        return f"a string or {kind}" if "STRING" in expected else kind

    def _listed(self, expected: set[str]) -> list[str]:
        """The expected terminals in words, in grammar order, end of line last.

        Operators are left out when there is anything else: they may always follow a value,
        and listing them hides what is missing.
        """
        names = sorted(expected, key=lambda name: (name == "_NL", self.order.get(name, 0)))
        words = [self.words.get(name, name) for name in names]
        shown = [word for word in words if word.strip("'") not in _OPERATORS]
        return shown or words

    def _show(self, word: str) -> str:
        """A word of the program as a message quotes it: keywords bare, others quoted."""
        return word.upper() if word.upper() in self.keywords else f"'{word}'"

    def _is_plain_name(self, word: str) -> bool:
        """Whether a word is a name and not a keyword."""
        return _NAME.fullmatch(word) is not None and word.upper() not in self.keywords


def _character_message(char: str) -> str:
    """The message of a character that no token can start with."""
    if char == '"':
        return "unterminated string: it needs a closing '\"' on the same line"
    if char.isascii() and char.isprintable():
        return f"unexpected character '{char}'"
    shown = f"U+{ord(char):04X}" + (f" '{char}'" if char.isprintable() else "")
    return f"unexpected character {shown}: outside strings and comments a program is plain ASCII"


def _found(token: Token) -> str:
    """A token as the "found ..." of a message."""
    if token.type == "_NL":
        return "end of line"
    if token.type == "$END":
        return "end of file"
    text = str(token.value)
    return f"'{text if len(text) <= 40 else text[:37] + '...'}'"


def did_you_mean(word: str, candidates: list[str]) -> str:
    """`` (did you mean X?)`` for the candidate nearest to a misspelt word, or ""."""
    guess = difflib.get_close_matches(word.upper(), candidates, n=1)
    return f" (did you mean {guess[0]}?)" if guess else ""


def _join(words: list[str]) -> str:
    """``a``, ``a or b``, ``a, b or c``."""
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]


def _may_take_unit(word: str) -> bool:
    """Whether a unit may follow a word: a number or a vector's closing parenthesis."""
    return word == ")" or word[:1].isdigit() or word[:1] == "."


def _placeholder(text: _Source, line: int) -> list[_Item]:
    """Stand-ins for a line in error that opens or closes a block, so blocks stay balanced."""
    line_text = text.line_text(line)
    words = _words_before(line_text, len(line_text) + 1)
    if not words:
        return []
    pos = S.Pos(line, words[0].column, line, words[0].end_column)
    keyword = words[0].text.upper()
    if keyword in ("REPEAT", "DEFINE"):
        return [_BlockOpen(keyword, None, pos)]
    if keyword == "END":
        return [_BlockEnd(pos)]
    return []


class _Recipe:
    """How one shape of line is built: the :class:`_ToSyntax` callbacks of its parse tree.

    ``steps`` are in the order Lark's tree would call them (children first); each takes its
    arguments from the line's tokens (an index from 0) or from the results of the steps
    before it (an index from -1 back, ``~j`` for step ``j``). :meth:`build` runs them as one
    Python function written for the shape (or, for a very long line, in a loop).
    """

    __slots__ = ("build", "steps")

    #: Steps above which a recipe runs in a loop rather than as a function of its own.
    LONGEST = 256

    def __init__(self, steps: list[tuple[Any, tuple[int, ...]]]) -> None:
        self.steps = steps
        self.build: Any = self._function() if len(steps) <= self.LONGEST else self._loop

    @classmethod
    def of(cls, tree: Tree, builder: _ToSyntax) -> tuple[_Recipe, list[Token]]:
        """The recipe of a statement's parse tree, and the tree's tokens in order."""
        tokens: list[Token] = []
        index_of: dict[int, int] = {}
        for token in sorted(_leaves(tree), key=lambda t: cast(int, t.start_pos)):
            index_of[id(token)] = len(tokens)
            tokens.append(token)
        steps: list[tuple[Any, tuple[int, ...]]] = []
        result_of: dict[int, int] = {}  # id(subtree) -> its step
        stack: list[tuple[Tree, bool]] = [(tree, False)]  # children first, without recursion
        while stack:
            node, visited = stack.pop()
            if not visited:
                stack.append((node, True))
                stack.extend((child, False) for child in reversed(node.children)
                             if isinstance(child, Tree))
                continue
            refs = tuple(index_of[id(child)] if isinstance(child, Token)
                         else ~result_of[id(child)] for child in node.children)
            result_of[id(node)] = len(steps)
            method = getattr(builder, cast(str, node.data))
            # (the function itself, bound to the builder, without Lark's wrapper around it)
            base = getattr(type(builder).__dict__.get(node.data), "base_func", None)
            steps.append((base.__get__(builder) if base is not None else method, refs))
        return cls(steps), tokens

    def _function(self) -> Any:
        """``build(tokens)`` written out for this shape: one call per step, no loop."""
        code = ["def build(t):"]
        for j, (_, refs) in enumerate(self.steps):
            arguments = ", ".join(f"t[{r}]" if r >= 0 else f"v{~r}" for r in refs)
            code.append(f"    v{j} = f{j}({arguments})")
        code.append(f"    return v{len(self.steps) - 1}")
        namespace = {f"f{j}": callback for j, (callback, _) in enumerate(self.steps)}
        exec("\n".join(code), namespace)  # noqa: S102 (our own code, from the grammar's rules)
        return namespace["build"]

    def _loop(self, tokens: list[Token]) -> Any:
        results: list[Any] = []
        for callback, refs in self.steps:
            results.append(callback(*[tokens[r] if r >= 0 else results[~r] for r in refs]))
        return results[-1]


def _leaves(tree: Tree) -> Iterator[Token]:
    """The tokens of a parse tree, in no particular order."""
    stack = [tree]
    while stack:
        for child in stack.pop().children:
            if isinstance(child, Tree):
                stack.append(child)
            else:
                yield child


class _Token(str):
    """A token cut by :func:`_lex_line`: what the callbacks read of a Lark token, and no more.

    Made once for each distinct text of a line (a program repeats many of its lines) and
    reused wherever that text recurs: ``line`` and ``end_line`` are set as each line is
    built. The callbacks keep no token, only its text and positions, so a node built from
    an earlier line does not change when its tokens are reused.
    """

    __slots__ = ("type", "value", "line", "column", "end_line", "end_column")

    type: str
    value: str
    line: int
    column: int
    end_line: int
    end_column: int


class _Line:
    """One distinct text of a line: its tokens, their kinds, and the recipe of that shape.

    ``tokens`` is None for a line that only Lark can read (a character no token starts
    with), and empty for a blank line; ``recipe`` is filled when a recipe for ``shape`` is
    first found.
    """

    __slots__ = ("tokens", "shape", "recipe")

    def __init__(self, tokens: tuple[_Token, ...] | None) -> None:
        self.tokens = tokens
        self.shape = None if tokens is None else tuple([token.type for token in tokens])
        self.recipe: _Recipe | None = None

    @classmethod
    def cut(cls, text: str, kinds: dict[str, str], lexed: dict[str, _Line]) -> _Line:
        """The line of a text met for the first time, kept in ``lexed``."""
        line = lexed[text] = cls(_lex_line(text, kinds))
        return line


# Each match is the blanks before a token, and the token: a number or ')' (``value``, with
# the blanks and the unit after it, if one follows), a word, a string or a mark (``other``),
# a comment, or a character no token starts with. Only blanks at the end of a line are in
# no match. A unit (as the grammar's UNIT terminal) is cut with what it follows, the longest
# spelling first, and not where it starts a longer word.
_LEX = re.compile(r"""
    ([ \t\f\r]*) (?:
      ((?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|\))
        (?:([ \t\f\r]*)((?i:mm/s|m/s|n/mm|n/m|mm|cm|deg|rad|ms|m|s|n)(?![A-Za-z0-9_])))?
    | ([A-Za-z_][A-Za-z0-9_]*|"(?:[^"\\]|\\.)*"|[(,=+\-*/>])
    | (\#.*) | ([^ \t\f\r]) )
""", re.VERBOSE | re.ASCII | re.DOTALL)


def _lex_line(text: str, kinds: dict[str, str]) -> tuple[_Token, ...] | None:
    """The tokens of one line (without its newline), kinds named as Lark's.

    None for a line holding a character no token starts with: Lark will say what is wrong.
    The regular expression finds every token of the line in one call
    (:meth:`re.Pattern.findall`, the blanks before each with it, so that the columns
    follow from the lengths); the loop only names their kinds and makes the tokens.
    """
    tokens = []
    new = str.__new__
    column = 1
    for blanks, value, unit_blanks, unit, other, _comment, bad in _LEX.findall(text):
        column += len(blanks)
        if other:  # a keyword (as written, or else in capitals) or a mark by its terminal's
            value = other  # name; else a string or a name
            kind = kinds.get(other) or kinds.get(other.upper()) or (
                "STRING" if other[0] == '"' else "NAME")
        elif value:
            kind = "NUMBER" if value != ")" else kinds[value]
            if unit:
                token = new(_Token, value)
                end = column + len(value)
                token.type, token.value, token.column, token.end_column = kind, value, column, end
                tokens.append(token)
                column = end + len(unit_blanks)
                value, kind = unit, "UNIT"
        elif bad:
            return None
        else:  # a comment: the rest of the line
            break
        token = new(_Token, value)
        end = column + len(value)
        token.type, token.value, token.column, token.end_column = kind, value, column, end
        tokens.append(token)
        column = end
    return tuple(tokens)


@functools.cache
def _parser() -> _Parser:
    """The parser, built on first use and kept for the process."""
    return _Parser()


def statement_keywords() -> list[str]:
    """The keywords that begin a statement, upper-case, as the grammar has them."""
    return list(_parser().statement_keywords)


class Expected(NamedTuple):
    """What may come next on a line: for completion.

    Attributes:
        keywords: the keywords that may come next, upper-case.
        name: True if a name may come next.
        unit: True if a unit may come next.
    """

    keywords: tuple[str, ...]
    name: bool
    unit: bool


def expected_after(line: str) -> Expected | None:
    """What the grammar accepts after the text ``line`` (one statement's beginning).

    Lark's interactive parser is fed the line's tokens and asked which terminals it accepts
    next. None if the text is already not a valid beginning.

    Args:
        line: the beginning of a statement, up to where something is to be completed.
    """
    parser = _parser()
    try:
        interactive = parser.lark.parse_interactive(line)
        interactive.exhaust_lexer()
        accepted = interactive.accepts()
    except LarkError:
        return None
    except _NodeError:
        return None
    keywords = tuple(sorted(parser.words[name] for name in accepted
                            if name in parser.keyword_types))
    return Expected(keywords, "NAME" in accepted, "UNIT" in accepted)


def open_blocks(text: str) -> int:
    """How many REPEAT or DEFINE blocks the text opens and does not close (for the REPL)."""
    depth = 0
    for line in S.source_lines(text):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        first = words[0].upper()
        if first in ("REPEAT", "DEFINE"):
            depth += 1
        elif first == "END":
            depth -= 1
    return depth
