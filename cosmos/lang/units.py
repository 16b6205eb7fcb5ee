"""Units of the language, converted to SI at the edge: the only place other units exist.

Every unit belongs to a kind (length, angle, time, force, speed, stiffness). A value written
without a unit takes the default unit of the kind its place expects: metres, degrees,
seconds, newtons, metres per second, newtons per metre.
"""

from __future__ import annotations

import enum
import math


class Kind(enum.Enum):
    """What a quantity measures."""

    LENGTH = "length"
    ANGLE = "angle"
    TIME = "time"
    FORCE = "force"
    SPEED = "speed"
    STIFFNESS = "stiffness"

    # Hashed by identity, in C: the members are singletons, and Enum's own hash is a Python
    # call, made each time the compiler looks a kind up in a table.
    __hash__ = object.__hash__

    @property
    def article(self) -> str:
        """``a length``, ``an angle``: for messages."""
        return ("an " if self.value[0] in "aeiou" else "a ") + self.value


#: unit word -> (kind, factor to SI)
UNITS: dict[str, tuple[Kind, float]] = {
    "M": (Kind.LENGTH, 1.0),
    "MM": (Kind.LENGTH, 1e-3),
    "CM": (Kind.LENGTH, 1e-2),
    "DEG": (Kind.ANGLE, math.pi / 180.0),
    "RAD": (Kind.ANGLE, 1.0),
    "S": (Kind.TIME, 1.0),
    "MS": (Kind.TIME, 1e-3),
    "N": (Kind.FORCE, 1.0),
    "M/S": (Kind.SPEED, 1.0),
    "MM/S": (Kind.SPEED, 1e-3),
    "N/M": (Kind.STIFFNESS, 1.0),
    "N/MM": (Kind.STIFFNESS, 1e3),
}

#: The factor to SI of each kind's default unit (for values written without a unit).
DEFAULT_FACTOR: dict[Kind, float] = {
    Kind.LENGTH: 1.0,  # m
    Kind.ANGLE: math.pi / 180.0,  # deg
    Kind.TIME: 1.0,  # s
    Kind.FORCE: 1.0,  # N
    Kind.SPEED: 1.0,  # m/s
    Kind.STIFFNESS: 1.0,  # N/m
}

#: Unit words of each kind, for messages.
WORDS: dict[Kind, str] = {
    kind: ", ".join(word for word, (k, _) in UNITS.items() if k is kind) for kind in Kind
}
