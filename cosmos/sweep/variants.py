"""The variants of a sweep: ``--set NAME=...`` parsed, bound to the program's definitions.

A setting replaces the value of one LET or POINT definition of the program. Its text is a
value per component, each fixed (``0.45``) or a range ``LO:HI:COUNT`` (inclusive, COUNT
values evenly spaced; COUNT 1 takes LO); with ``--samples`` a range is ``LO:HI`` and its
values are drawn uniformly in it. A LET has one component; a POINT three, separated by commas
(``p=0.4:0.6:3,0.1,0.3:0.5:2``).

The values replace the definition's value text as plain numbers without a unit: a POINT's
components are metres in the base frame, and a LET is a plain number, which takes the default
unit of the place it is used in (metres, degrees, seconds, newtons) as ``LET n = 3`` does.
The definition is located from the parsed syntax tree (its value expression's span), and only
that span of its line changes: every other line, and the line numbers, stay the program's, so
a variant's failing line is the original's. When a name is defined more than once, the first
definition (in the text) is replaced and the later ones are kept.
"""

from __future__ import annotations

import difflib
import itertools
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosmos.errors import CosmosError, ProgramErrors

__all__ = ["MAX_VARIANTS", "Component", "Setting", "Sweep", "SweepError", "parse_setting"]

#: The most variants one sweep may have (a grid's product of counts, or ``--samples``).
MAX_VARIANTS = 100_000
#: Significant digits of a value: the text written into the program and the results' column.
DIGITS = 12
#: Names of the results' own columns, which a setting's column may not take.
RESERVED = ("status", "line", "reason")

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class SweepError(CosmosError):
    """A sweep's command line is wrong: a setting, a name, a range, too many variants."""


@dataclass(frozen=True)
class Component:
    """One number of a setting: fixed (``low == high``, ``count`` 1) or a range.

    Attributes:
        low: the range's first value (a fixed value's value).
        high: its last value.
        count: values of a grid's range, or None for a range sampled by ``--samples``.
    """

    low: float
    high: float
    count: int | None

    @property
    def fixed(self) -> bool:
        """Whether the component takes one value whatever the variant."""
        return self.count == 1 and self.low == self.high

    def grid(self) -> np.ndarray:
        """The component's values in a grid, ``count`` evenly spaced from low to high."""
        assert self.count is not None
        return _rounded(np.linspace(self.low, self.high, self.count))


@dataclass(frozen=True)
class Setting:
    """``--set NAME=...``: a name of the program and its components' values.

    Attributes:
        name: the LET or POINT name.
        components: one for a LET, three for a POINT.
        text: the option's text, for messages.
    """

    name: str
    components: tuple[Component, ...]
    text: str

    @property
    def columns(self) -> tuple[str, ...]:
        """Its columns in the results: ``NAME``, or ``NAME_x, NAME_y, NAME_z``."""
        if len(self.components) == 1:
            return (self.name,)
        return tuple(f"{self.name}_{axis}" for axis in "xyz")


def parse_setting(text: str, *, sampled: bool = False) -> Setting:
    """Read the text of one ``--set`` (``NAME=LO:HI:COUNT``, ``NAME=X,Y,Z``, a mix).

    Args:
        text: the option's value.
        sampled: the sweep draws ``--samples``: a range is ``LO:HI``, without a COUNT.

    Raises:
        SweepError: what is wrong with it, quoting it.
    """
    name, equals, spec = text.partition("=")
    name = name.strip()
    if not equals or not _NAME.fullmatch(name):
        raise SweepError(f"--set '{text}': expected NAME=VALUE, a LET or POINT name of the "
                         "program and its value or range (x=0.4:0.6:3, p=0.5,0.1,0.4)")
    parts = spec.split(",")
    if len(parts) not in (1, 3):
        raise SweepError(f"--set '{text}': expected one value (a LET) or three, X,Y,Z (a "
                         f"POINT), found {len(parts)}")
    components = tuple(_component(part.strip(), text, sampled) for part in parts)
    return Setting(name, components, text)


def _component(part: str, text: str, sampled: bool) -> Component:
    pieces = part.split(":")
    form = "LO:HI" if sampled else "LO:HI:COUNT"
    if len(pieces) == 1:
        value = _number(pieces[0], text)
        return Component(value, value, 1)
    if sampled and len(pieces) == 3:
        raise SweepError(f"--set '{text}': '{part}' has a COUNT, but --samples draws the "
                         "values: give the range as LO:HI")
    if not sampled and len(pieces) == 2:
        raise SweepError(f"--set '{text}': '{part}' has no COUNT: give the range as "
                         "LO:HI:COUNT (or draw values with --samples N)")
    if len(pieces) not in (2, 3):
        raise SweepError(f"--set '{text}': '{part}' is not a value or a range {form}")
    low, high = _number(pieces[0], text), _number(pieces[1], text)
    if high < low:
        raise SweepError(f"--set '{text}': the range '{part}' runs backwards ({pieces[1]} is "
                         f"below {pieces[0]}): write it LO:HI with LO <= HI")
    if sampled:
        return Component(low, high, None)
    try:
        count = int(pieces[2])
    except ValueError:
        raise SweepError(f"--set '{text}': the COUNT of '{part}' must be a whole number, "
                         f"found '{pieces[2]}'") from None
    if count < 1:
        raise SweepError(f"--set '{text}': the COUNT of '{part}' must be at least 1, found "
                         f"{count}")
    if count > MAX_VARIANTS:
        raise SweepError(f"--set '{text}': the COUNT of '{part}' is {count}; a sweep has at "
                         f"most {MAX_VARIANTS:,} variants")
    return Component(low, high, count)


def _number(text: str, option: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise SweepError(f"--set '{option}': '{text}' is not a number") from None
    if not math.isfinite(value):
        raise SweepError(f"--set '{option}': '{text}' is not a finite number")
    return float(_rounded(np.array([value]))[0])


def _rounded(values: np.ndarray) -> np.ndarray:
    """``values`` to :data:`DIGITS` significant digits (0.30000000000000004 is 0.3)."""
    return np.array([float(f"{value:.{DIGITS}g}") for value in values])


def _text(value: float) -> str:
    """A value as the program's text: the shortest that reads back as it (no unit)."""
    text = repr(float(value))
    return "0.0" if text == "-0.0" else text


@dataclass(frozen=True)
class _Slot:
    """Where a setting's values go in the program: its definition's value span."""

    start: int  # offset of the value's first character in the source
    end: int  # offset just after its last
    line: int


class Sweep:
    """A program's variants: the settings bound to its definitions, and their values.

    Args:
        source: the program's text.
        file: its name in messages.
        settings: the ``--set`` options, in their order (the columns' order).
        samples: draw this many variants uniformly in the ranges, or None for the grid (the
            cartesian product of every setting's values, the last component varying fastest).
        seed: the random generator's seed for ``samples`` (numpy's default generator).

    Raises:
        ProgramErrors: the program has syntax errors (its definitions cannot be located).
        SweepError: a name the program does not define as a LET or POINT, a setting of the
            wrong number of components, a name set twice, more than :data:`MAX_VARIANTS`
            variants.
    """

    def __init__(self, source: str, file: str, settings: list[Setting], *,
                 samples: int | None = None, seed: int | None = None) -> None:
        if not settings:
            raise SweepError("a sweep needs at least one --set NAME=LO:HI:COUNT")
        self.source = source
        self.file = file
        self.settings = tuple(settings)
        self.samples = samples
        self.seed = seed
        self.columns = tuple(column for setting in settings for column in setting.columns)
        self._slots = _locate(source, file, self.settings)
        self._cuts = _cut(source, self._slots)
        self.values = self._values()  # (variants, columns)

    def __len__(self) -> int:
        return len(self.values)

    def lines(self) -> dict[str, int]:
        """The line of each name's replaced definition."""
        return {setting.name: slot.line for setting, slot in zip(self.settings, self._slots,
                                                                strict=True)}

    def variant(self, index: int) -> str:
        """The text of variant ``index``: the program with each setting's value in place."""
        row = self.values[index]
        parts: list[str] = []
        column = 0
        texts: list[tuple[int, str]] = []
        for setting, slot in zip(self.settings, self._slots, strict=True):
            width = len(setting.components)
            numbers = [_text(value) for value in row[column:column + width]]
            column += width
            text = numbers[0] if width == 1 else f"({', '.join(numbers)})"
            texts.append((slot.start, text))
        texts.sort()
        for (_, text), piece in zip(texts, self._cuts[:-1], strict=True):
            parts.append(piece)
            parts.append(text)
        parts.append(self._cuts[-1])
        return "".join(parts)

    def row_values(self, index: int) -> dict[str, float]:
        """Variant ``index``'s values by column name."""
        return dict(zip(self.columns, (float(v) for v in self.values[index]), strict=True))

    def _values(self) -> np.ndarray:
        components = [c for setting in self.settings for c in setting.components]
        if self.samples is not None:
            if not 1 <= self.samples <= MAX_VARIANTS:
                raise SweepError(f"--samples must be 1 to {MAX_VARIANTS:,}, found "
                                 f"{self.samples}")
            rng = np.random.default_rng(self.seed)
            values = np.empty((self.samples, len(components)))
            for k, component in enumerate(components):  # column by column, in their order
                if component.fixed:
                    values[:, k] = component.low
                else:
                    values[:, k] = _rounded(rng.uniform(component.low, component.high,
                                                        self.samples))
            return values
        total = math.prod(c.count or 1 for c in components)
        if total > MAX_VARIANTS:
            counts = " x ".join(str(c.count) for c in components if not c.fixed)
            raise SweepError(f"the sweep would have {total:,} variants ({counts}); at most "
                             f"{MAX_VARIANTS:,}: fewer values, or --samples N")
        grids = [component.grid() for component in components]
        return np.array(list(itertools.product(*grids)), dtype=float).reshape(total,
                                                                              len(components))


def _locate(source: str, file: str, settings: tuple[Setting, ...]) -> list[_Slot]:
    """Each setting's definition in the program, checked against the setting."""
    from cosmos.lang import syntax as S
    from cosmos.lang.parser import parse_all

    program, errors = parse_all(source, file)
    if errors:
        raise ProgramErrors(list(errors))
    assert program is not None
    first: dict[str, Any] = {}  # a name's first definition
    for node in _statements(program.statements):
        name = getattr(node, "name", None)
        if isinstance(name, str) and name not in first:
            first[name] = node
    values = [name for name, node in first.items()
              if isinstance(node, S.LetDef | S.PointDef)]
    starts = _line_starts(source)
    slots: list[_Slot] = []
    seen: set[str] = set()
    for setting in settings:
        name = setting.name
        if name in seen:
            raise SweepError(f"--set '{setting.text}': '{name}' is set twice")
        seen.add(name)
        for column in setting.columns:
            if column in RESERVED:
                raise SweepError(f"--set '{setting.text}': the column '{column}' would be "
                                 f"one of the results' own ({', '.join(RESERVED)})")
        node = first.get(name)
        if node is None:
            names = ", ".join(values) if values else "none"
            raise SweepError(f"--set '{setting.text}': {file} defines no LET or POINT named "
                             f"'{name}'{_guess(name, values)} (its LET and POINT "
                             f"names: {names})")
        if not isinstance(node, S.LetDef | S.PointDef):
            what = type(node).__name__
            kind = ("an obstacle" if what.startswith("Avoid") else "a surface"
                    if what.startswith("Surface") else {"FrameDef": "a FRAME",
                                                        "Define": "a procedure"}.get(what,
                                                                                     "no value"))
            raise SweepError(f"--set '{setting.text}': '{name}' is {kind} (line "
                             f"{node.pos.line}); --set replaces LET and POINT values")
        width = len(setting.components)
        if isinstance(node, S.LetDef) and width != 1:
            raise SweepError(f"--set '{setting.text}': '{name}' is a LET (line "
                             f"{node.pos.line}), a number: give one value or range")
        if isinstance(node, S.PointDef) and width != 3:
            raise SweepError(f"--set '{setting.text}': '{name}' is a POINT (line "
                             f"{node.pos.line}): give three components, X,Y,Z [m]")
        pos = node.value.pos
        slots.append(_Slot(starts[pos.line - 1] + pos.column - 1,
                           starts[pos.end_line - 1] + pos.end_column - 1, pos.line))
    return slots


def _guess(name: str, names: list[str]) -> str:
    """`` (did you mean x?)`` for the defined name nearest to ``name``, or ""."""
    guess = difflib.get_close_matches(name, names, n=1)
    return f" (did you mean {guess[0]}?)" if guess else ""


def _statements(statements: tuple[Any, ...]) -> Any:
    """Every statement, those in blocks (REPEAT, DEFINE) included, in the text's order."""
    for statement in statements:
        yield statement
        body = getattr(statement, "body", None)
        if isinstance(body, tuple):
            yield from _statements(body)


def _line_starts(source: str) -> list[int]:
    """The offset of each line's first character (lines end at a newline, as the parser's)."""
    return [0, *(match.end() for match in re.finditer("\n", source))]


def _cut(source: str, slots: list[_Slot]) -> list[str]:
    """The source's text around the slots, in order: one more piece than slots."""
    pieces: list[str] = []
    position = 0
    for slot in sorted(slots, key=lambda s: s.start):
        pieces.append(source[position:slot.start])
        position = slot.end
    pieces.append(source[position:])
    return pieces
