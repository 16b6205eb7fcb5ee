"""A progress line on a terminal while a program runs, and real-time pacing.

Both watch the servo loop every few ticks and look at the wall clock; neither does anything
per tick beyond a counter, so they cost the servo next to nothing. What the program prints
while the progress line is shown goes through :meth:`Progress.sharing`, which takes the line
away first and draws it again after, so that a PRINT starts at column 1.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, TextIO, cast

if TYPE_CHECKING:
    from cosmos.servo import ServoLoop


class TerminalLine:
    """One line of status on a terminal, drawn again in place; nothing off a terminal.

    Args:
        stream: where to write (standard error); nothing is written unless it is a tty.
        interval: wall seconds between updates (:meth:`due`).

    Attributes:
        enabled: whether ``stream`` is a terminal.
    """

    def __init__(self, stream: TextIO, interval: float) -> None:
        self.stream = stream
        self.enabled = bool(getattr(stream, "isatty", lambda: False)())
        self.interval = interval
        self._next = time.perf_counter() + interval
        self._shown = False  # the line is on the terminal
        self._text = ""  # what it says (drawn again after a PRINT)

    def due(self, now: float) -> bool:
        """Whether ``interval`` has passed since the last update (which ``now`` then is)."""
        if now < self._next:
            return False
        self._next = now + self.interval
        return True

    def show(self, text: str) -> None:
        """Draw ``text`` as the line."""
        self._text = text
        self._draw()

    def clear(self) -> None:
        """Take the line off the terminal, for now (the next update or a redraw brings it back)."""
        if self._shown:
            self.stream.write("\r" + " " * max(60, len(self._text)) + "\r")
            self.stream.flush()
            self._shown = False

    def redraw(self) -> None:
        """Draw the line again as it was last, if it was taken off."""
        if self._text and not self._shown:
            self._draw()

    def close(self) -> None:
        """Clear the line, for good."""
        self.clear()
        self._text = ""

    def _draw(self) -> None:
        self.stream.write("\r" + self._text)
        self.stream.flush()
        self._shown = True


class Progress(TerminalLine):
    """Shows ``line N | t = 3.42 s | 41x real time`` on ``stream``, if it is a terminal.

    Args:
        stream: where to write (standard error); nothing is written unless it is a tty.
        interval: wall seconds between updates.
    """

    def __init__(self, stream: TextIO, interval: float = 0.1) -> None:
        super().__init__(stream, interval)
        self._start_wall = time.perf_counter()
        self._start_sim: float | None = None
        self._count = 0

    def on_tick(self, loop: ServoLoop) -> None:
        """Every 64 ticks, update the line if ``interval`` has passed."""
        if not self.enabled:
            return
        if self._start_sim is None:
            self._start_sim = loop.t
        self._count += 1
        if self._count & 63:
            return
        now = time.perf_counter()
        if not self.due(now):
            return
        factor = (loop.t - self._start_sim) / max(now - self._start_wall, 1e-9)
        self.show(f"  line {loop.line:<5d} t = {loop.t:8.3f} s   {factor:6.1f}x real time ")

    def sharing(self, stream: TextIO) -> TextIO:
        """``stream`` (standard output) as the program writes to it while the line is shown.

        Each write first clears the progress line; a write that ends a line is flushed and
        the progress line drawn again under it. Off a terminal, ``stream`` itself.
        """
        return cast(TextIO, _Beside(stream, self)) if self.enabled else stream


class _Beside:
    """A stream written beside a progress line: it clears the line first, draws it after."""

    def __init__(self, stream: TextIO, progress: Progress) -> None:
        self._stream = stream
        self._progress = progress

    def write(self, text: str) -> int:
        self._progress.clear()
        written = self._stream.write(text)
        if text.endswith("\n"):
            self._stream.flush()
            self._progress.redraw()
        return written

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


class RealTimePacer:
    """Keeps simulated time from running ahead of wall time (``--realtime``, the view, the REPL).

    Args:
        every: ticks between looks at the wall clock.
        slack: how far [s] the arm may fall behind the wall clock (a slow machine, a stall)
            before the pacer gives up that lead: it then paces from where the arm is, rather
            than letting it run as fast as it can until it has caught up.
    """

    def __init__(self, every: int = 10, slack: float = 0.2) -> None:
        self.every = every
        self.slack = slack
        self._count = 0
        self._origin: tuple[float, float] | None = None  # (wall, simulated) [s]

    def on_tick(self, loop: ServoLoop) -> None:
        """Every ``every`` ticks, sleep until the wall clock catches up with the arm."""
        self._count += 1
        if self._count % self.every:
            return
        now = time.perf_counter()
        if self._origin is None:
            self._origin = (now, loop.t)
            return
        ahead = (loop.t - self._origin[1]) - (now - self._origin[0])
        if ahead > 0.0:
            time.sleep(ahead)
        elif ahead < -self.slack:
            self._origin = (now, loop.t)
