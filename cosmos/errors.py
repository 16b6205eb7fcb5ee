"""The package's exceptions: one root, with the context a user needs to act on them.

Every error that COSMOS raises on purpose derives from :class:`CosmosError`. Errors tied to a
place in a program (:class:`SourceError` and its subclasses) carry the file, line, column and
source line, and render themselves in the ``file:line:col: error: message`` form with a caret
under the offending text.
"""

from __future__ import annotations

from cosmos._values import value_class


class CosmosError(Exception):
    """Root of every error raised by COSMOS."""


class ArgumentError(CosmosError, ValueError):
    """A public function or constructor got a value it cannot use.

    Attributes:
        argument: the name of the offending argument.
        expected: what would have been valid.
        got: a short description of what was passed.
    """

    def __init__(self, argument: str, expected: str, got: str) -> None:
        self.argument = argument
        self.expected = expected
        self.got = got
        super().__init__(f"{argument}: expected {expected}, got {got}")


class Interrupted(CosmosError):
    """The running statement was asked to stop (Ctrl-C in the REPL)."""


class SimulationError(CosmosError):
    """The simulated arm reached a state it cannot continue from (NaN, infinite, blown up)."""


@value_class
class SourceLocation:
    """A place in a program's source text; ``line`` and ``column`` count from 1."""

    file: str
    line: int
    column: int
    end_column: int | None = None
    source_line: str = ""

    def caret(self) -> str:
        """The source line and a caret line under the offending text (no trailing newline)."""
        text = self.source_line.rstrip("\r\n").expandtabs(1)
        if not text.strip():
            return ""
        width = 1
        if self.end_column is not None and self.end_column > self.column:
            width = self.end_column - self.column
        width = max(1, min(width, len(text) - self.column + 1))
        return f"    {text}\n    {' ' * (self.column - 1)}{'^' * width}"


class SourceError(CosmosError):
    """An error at a place in a program: renders as ``file:line:col: error: message``."""

    kind = "error"

    def __init__(self, message: str, location: SourceLocation | None) -> None:
        self.message = message
        self.location = location
        super().__init__(message)

    def __str__(self) -> str:
        return self.render()  # (rendered when shown: a compiler may make many it only counts)

    @property
    def line(self) -> int | None:
        """Line of the error, from 1 (None if the error has no place)."""
        return self.location.line if self.location else None

    @property
    def column(self) -> int | None:
        """Column of the error, from 1 (None if the error has no place)."""
        return self.location.column if self.location else None

    def render(self) -> str:
        """The error as the user sees it: position, message, source line and caret."""
        if self.location is None:
            return f"{self.kind}: {self.message}"
        loc = self.location
        head = f"{loc.file}:{loc.line}:{loc.column}: {self.kind}: {self.message}"
        caret = loc.caret()
        return f"{head}\n{caret}" if caret else head


class CosmosSyntaxError(SourceError):
    """The program text does not follow the grammar."""


class CompileError(SourceError):
    """The program parses but means something impossible (unknown name, wrong unit, unreachable)."""


class ProgramErrors(CosmosError):
    """Every error found in one pass over a program, in source order.

    Attributes:
        errors: the errors, in full (at most the compiler's cap).
        more: how many more were found and only counted.
        stopped: the parser stopped looking at its cap: there may be more still.
    """

    def __init__(self, errors: list[SourceError], more: int = 0, stopped: bool = False) -> None:
        self.errors = list(errors)
        self.more = more
        self.stopped = stopped
        super().__init__()

    def summary(self) -> str:
        """``3 errors``, ``250 errors (the first 100 shown)``, or "" for a single one."""
        total = len(self.errors) + self.more
        if self.stopped:
            return f"{total} errors (the parser stops looking after {total}: there may be more)"
        if self.more:
            return f"{total:,} errors (the first {len(self.errors)} shown)"
        return f"{total} errors" if total > 1 else ""

    def __str__(self) -> str:
        return "\n".join(e.render() for e in self.errors)


class ExecutionError(SourceError):
    """A statement failed while the program ran; the arm was left holding its pose."""

    kind = "runtime error"
