"""The obstacles the controller keeps every link away from: named rows, some of them moving.

Each obstacle is a row of :mod:`cosmos.control.geometry`. A SHIFT gives a row a motion (from
where it is, to a target, over a time, with the quintic profile); the servo kernel places
every moving obstacle at every tick, so the field follows it while other statements run.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from cosmos import _checks
from cosmos.control import geometry as G
from cosmos.errors import ArgumentError


class NamedRows:
    """Named rows of floats that a compiled kernel reads: the first :attr:`count` are in use.

    The table of the obstacles here and of the simulator's surfaces. Rows are kept in the
    order they were added; the array doubles when it is full (so it may be a new array).

    Attributes:
        rows: (capacity, width).
        names: the names of the rows in use, in their order.
    """

    #: What a row is, for messages ("obstacle"); and the name's own word in them.
    what = "row"
    label = "name"

    def __init__(self, capacity: int, width: int) -> None:
        self.rows = np.zeros((capacity, width))
        self.names: list[str] = []

    @property
    def count(self) -> int:
        """How many rows are in use."""
        return len(self.names)

    def add(self, name: str, row: npt.ArrayLike) -> None:
        """Add ``row`` (checked by the caller) as ``name``, which no row in use has."""
        if name in self.names:
            raise ArgumentError(self.label, f"a name no other {self.what} has", repr(name))
        if self.count == len(self.rows):
            self.rows = np.vstack([self.rows, np.zeros_like(self.rows)])
        self.rows[self.count] = row
        self.names.append(name)

    def index(self, name: str) -> int:
        """The row of ``name``; the error lists the names there are."""
        try:
            return self.names.index(name)
        except ValueError:
            known = ", ".join(self.names) or "none"
            raise ArgumentError(self.what, f"one of the {self.what}s ({known})",
                                repr(name)) from None

    def remove(self, name: str) -> None:
        """Remove row ``name``; the rows after it move up."""
        i = self.index(name)
        self.rows[i:self.count - 1] = self.rows[i + 1:self.count].copy()
        self.rows[self.count - 1] = 0.0
        del self.names[i]


class ObstacleField(NamedRows):
    """A set of named obstacles, as the rows a compiled kernel reads (:class:`NamedRows`).

    Attributes:
        rows: (capacity, ROW); the first :attr:`count` are the active obstacles.
        names: their names, in the order of the rows.
    """

    what = "obstacle"

    def __init__(self, capacity: int = 16) -> None:
        super().__init__(capacity, G.ROW)

    def add(self, name: str, row: npt.ArrayLike) -> None:
        """Avoid obstacle ``name`` (a row of :func:`cosmos.control.geometry.obstacle_row`)."""
        super().add(name, _checks.vector("row", row, G.ROW))

    def shift(self, name: str, target: npt.ArrayLike, start: float, duration: float) -> None:
        """Move obstacle ``name`` to ``target`` (3,) [m], from time ``start`` for ``duration`` [s].

        The motion starts where the obstacle is at ``start``; a zero duration moves it at once.
        """
        row = self.rows[self.index(name)]
        G.place(row, start)
        destination = _checks.vector("target", target, 3)
        row[G.SHIFT_FROM] = row[G.ORIGIN]
        row[G.SHIFT_TO] = destination
        row[G.SHIFT_START] = float(start)
        row[G.SHIFT_TIME] = _checks.positive("duration", duration, allow_zero=True)
        if row[G.SHIFT_TIME] == 0.0:
            row[G.ORIGIN] = destination
            row[G.SHIFT_FROM] = destination

    def origin(self, name: str, t: float) -> np.ndarray:
        """Where obstacle ``name``'s origin is at time ``t`` [s]."""
        row = self.rows[self.index(name)].copy()
        G.place(row, t)
        return row[G.ORIGIN].copy()
