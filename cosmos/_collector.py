"""Python's cycle collector, paused while a program is parsed or compiled.

A syntax tree and a plan are made of tuples and value classes (cosmos._values) that refer to one
another only downwards: they hold no reference cycles, and reference counting frees them.
But a long program makes hundreds of thousands of them, and the collector, run every few
hundred allocations, goes again and again through all that are alive: for a program of
50 000 lines it took two thirds of the parse. Pausing it while the tree and the plan are made
leaves nothing for it to collect that it would have found.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator


@contextlib.contextmanager
def paused() -> Iterator[None]:
    """The collector off for the block, then as it was (also when the block raises)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
