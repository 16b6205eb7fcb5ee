"""The trace: one CSV row per servo tick, with the columns of the language contract.

Columns: ``t, line, x, y, z, xd, yd, zd, qw, qx, qy, qz, q1..qn, dq1..dqn, tau1..taun,
fx, fy, fz, clearance, cfx, cfy, cfz, pfx, pfy, pfz``. Each row is the state, set-point and
command at the same instant ``t``: the tool point and its set-point [m], the tool orientation
(w, x, y, z), the joints [rad] and rates [rad/s], the commanded torques after saturation
[N m], the external force of a PUSH [N], the smallest clearance to an obstacle [m], empty when
there is none, the force the surfaces exert on the tool [N], base frame (0 when nothing
touches), and the contact force a PRESS commands, -f d [N] (0 when not pressing).

Rows are kept in a preallocated block filled by a compiled kernel. A full block is formatted
and written by a writer thread (the formatting kernel releases the GIL, so it runs on another
core while the servo goes on), and closing the trace writes what is left and waits for the
writer, so a run that fails still leaves every row up to its failure on disk.

A write that fails (a full disk, a file size limit) is reported once, as a
:class:`TraceError` from the next tick that hands over a block (or from :meth:`Trace.close`);
from then on the trace records nothing and closing it raises nothing more.
"""

from __future__ import annotations

import io
import math
import re
import stat
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from cosmos._compiled import numba, specialised
from cosmos.control import _law
from cosmos.errors import CosmosError

if TYPE_CHECKING:
    from cosmos.servo import ServoLoop


class TraceError(CosmosError):
    """The trace could not be written (its disk is full, say); the message says which file.

    Attributes:
        path: the trace's file.
        rows_written: how many rows were written whole before the failure.
    """

    def __init__(self, path: Path, error: OSError, rows_written: int) -> None:
        self.path = path
        self.rows_written = rows_written
        super().__init__(f"cannot write the trace '{path}': {error.strerror or error}")


#: The contact-force columns [N] that LANGUAGE.md v1 adds after ``clearance``; a trace read
#: back may have them or not (one written before them).
CONTACT_COLUMNS = ("cfx", "cfy", "cfz")
#: After them, the contact force [N] a PRESS commands (-f d: what the surface should exert on
#: the tool), 0 when not pressing: what the sensed contact force is held to.
PRESS_COLUMNS = ("pfx", "pfy", "pfz")


def columns(n: int) -> list[str]:
    """The trace's column names for an arm of ``n`` joints."""
    names = ["t", "line", "x", "y", "z", "xd", "yd", "zd", "qw", "qx", "qy", "qz"]
    names += [f"q{i}" for i in range(1, n + 1)]
    names += [f"dq{i}" for i in range(1, n + 1)]
    names += [f"tau{i}" for i in range(1, n + 1)]
    return names + ["fx", "fy", "fz", "clearance", *CONTACT_COLUMNS, *PRESS_COLUMNS]


@numba.njit(cache=True, nogil=True)
def _record(rows, k, t, line, clearance, position, setpoint, rotation, q, dq, tau, limit,
            force, contact, commanded):
    """Fill row ``k`` of ``rows`` with one tick's columns (the torques as saturated)."""
    n = q.size
    row = rows[k]
    row[0] = t
    row[1] = line
    for i in range(3):
        row[2 + i] = position[i]
        row[5 + i] = setpoint[i]
    _law._quat_from_matrix(rotation, row[8:12])
    for i in range(n):
        row[12 + i] = q[i]
        row[12 + n + i] = dq[i]
        row[12 + 2 * n + i] = min(max(tau[i], -limit[i]), limit[i])
    for i in range(3):
        row[12 + 3 * n + i] = force[i]
    row[15 + 3 * n] = clearance
    for i in range(3):
        row[16 + 3 * n + i] = contact[i]
        row[19 + 3 * n + i] = commanded[i]


@numba.njit(cache=True, nogil=True)
def _write_number(value, decimals, out, at):
    """Write ``value`` in fixed point, ``decimals`` digits, at ``out[at:]``; NaN writes nothing."""
    if value != value:
        return at
    if not math.isfinite(value) or abs(value) >= 1e12:
        if value < 0:
            out[at] = 45  # '-'
            at += 1
        out[at] = 105  # 'inf'
        out[at + 1] = 110
        out[at + 2] = 102
        return at + 3
    scaled = int(round(abs(value) * 10**decimals))
    if value < 0 and scaled != 0:
        out[at] = 45  # '-'
        at += 1
    digits = 1  # how many digits the scaled integer has, at least decimals + 1
    probe = scaled // 10
    while probe:
        digits += 1
        probe //= 10
    digits = max(digits, decimals + 1)
    end = at + digits + (1 if decimals else 0)
    position = end - 1
    for k in range(digits):  # from the last digit back, with the point in its place
        if decimals and k == decimals:
            out[position] = 46  # '.'
            position -= 1
        out[position] = 48 + scaled % 10
        scaled //= 10
        position -= 1
    return end


@numba.njit(cache=True, nogil=True)
def _format_rows(rows, decimals, out):
    """CSV text of ``rows`` (fixed point, ``decimals`` per column) into ``out``; its length."""
    at = 0
    for i in range(rows.shape[0]):
        for j in range(rows.shape[1]):
            if j:
                out[at] = 44  # ','
                at += 1
            at = _write_number(rows[i, j], decimals[j], out, at)
        out[at] = 10  # newline
        at += 1
    return at


class Trace:
    """Writes a CSV trace of a run, one row per tick; use as a context manager or close() it.

    Args:
        path: the CSV file to write.
        n: number of joints.
        torque_limit: the arm's torque limits (n,) [N m], to report torques as applied.
        block: rows kept in memory between writes.

    Raises:
        OSError: the file cannot be opened, or its header cannot be written (a full disk).
    """

    def __init__(self, path: str | Path, n: int, torque_limit: np.ndarray,
                 block: int = 4096) -> None:
        self.path = Path(path)
        self.names = columns(n)
        self._limit = np.asarray(torque_limit, dtype=float)
        self._blocks = [np.zeros((block, len(self.names))) for _ in range(2)]
        self._rows = self._blocks[0]
        self._count = 0
        self.rows_written = 0
        file = self.path.open("wb")
        try:  # the header, written through: a full disk is found here, before anything moves
            file.write((",".join(self.names) + "\n").encode("ascii"))
            file.flush()
        except OSError:
            try:
                file.close()
            except OSError:
                pass
            raise
        self._file: IO[bytes] | None = file
        # Decimals per column: t and positions to the micrometre, the line as an integer,
        # rates to 1e-5, torques to 1e-4 N m, forces to 1e-3 N, the clearance to 1e-6 m.
        self._decimals = np.array([6, 0] + [6] * 10 + [6] * n + [5] * n + [4] * n + [3] * 3 + [6]
                                  + [3] * 6, dtype=np.int64)
        self._text = np.zeros(block * len(self.names) * 24, dtype=np.uint8)
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="trace")
        self._pending: Future[None] | None = None
        self._arrays: tuple[Any, ...] | None = None  # what on_tick records from
        self._record: Any = None  # the row kernel compiled for their types
        self.error: TraceError | None = None  # the failure that ended the writing, if any
        # Numba loads a compiled kernel from its cache at its first call, milliseconds each:
        # done here, on a scratch row, rather than during the run (the text is overwritten).
        scratch = np.zeros((1, len(self.names)))
        _format_rows(scratch, self._decimals, self._text)

    def on_tick(self, loop: ServoLoop) -> None:
        """Record the tick's state, set-point and command.

        Raises:
            TraceError: the writer could not write a block (once; after it, nothing is
                recorded).
        """
        if self._file is None:
            return  # (closed, or failed)
        controller, arm = loop.controller, loop.arm
        arrays = self._arrays
        if arrays is None or arrays[3] is not arm.q or arrays[5] is not controller.tau:
            # The arrays a tick reads live as long as the loop: gathered once.
            eedp = controller.eedp
            arrays = self._arrays = (eedp.position, controller.target, eedp.rotation, arm.q,
                                     arm.dq, controller.tau, self._limit, arm.force,
                                     arm.contact_force, controller.press_force)
            self._record = specialised(_record, self._rows, 0, 0.0, 0, 0.0, *arrays)
        self._record(self._rows, self._count, arm.t, loop.line, controller.clearance, *arrays)
        self._count += 1
        if self._count == len(self._rows):
            self.flush()

    def flush(self) -> None:
        """Hand the rows recorded so far to the writer, and record into the other block.

        Raises:
            TraceError: the writer failed on the block before (see :meth:`on_tick`).
        """
        if self._file is None or self._count == 0:
            return
        self._wait()  # the other block's text must be written before it is reused
        rows, count = self._rows, self._count
        self._pending = self._writer.submit(self._write, self._file, rows, count)
        self._rows = self._blocks[1] if rows is self._blocks[0] else self._blocks[0]
        self._count = 0

    def _write(self, file: IO[bytes], rows: np.ndarray, count: int) -> None:
        size = _format_rows(rows[:count], self._decimals, self._text)
        file.write(self._text[:size].tobytes())
        self.rows_written += count

    def _wait(self) -> None:
        """Wait for the block being written; a failed write ends the trace with a TraceError."""
        pending, self._pending = self._pending, None
        if pending is None:
            return
        try:
            pending.result()
        except OSError as error:
            self._fail(error)

    def _fail(self, error: OSError) -> None:
        """Stop writing for good after ``error``: close the file quietly, raise it once."""
        self.error = TraceError(self.path, error, self.rows_written)
        file, self._file = self._file, None
        self._writer.shutdown(wait=True)
        if file is not None:
            try:
                file.close()  # (flushes its buffer: which fails too, on a full disk)
            except OSError:
                pass
        raise self.error from None

    def close(self) -> None:
        """Write what is left, wait for the writer and close the file.

        Raises:
            TraceError: what is left could not be written (a trace that failed before
                raises nothing more).
        """
        if self._file is None:
            return
        try:
            self.flush()
            self._wait()
            self._writer.shutdown(wait=True)
            self._file.close()  # (writes its buffer: the last rows may meet a full disk here)
            self._file = None
        except OSError as error:
            self._fail(error)
        finally:
            if self._file is not None:  # (interrupted on the way: the file is closed still)
                file, self._file = self._file, None
                self._writer.shutdown(wait=True)
                try:
                    file.close()
                except OSError:
                    pass

    def __enter__(self) -> Trace:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- reading a trace back --------------------------------------------------------------------

#: The writer writes a value of this magnitude or more as ``inf``; the reader reads it so.
LARGEST = 1e12
#: A first line longer than this [bytes] is not a trace's header, nor a longer line a row.
MAX_LINE = 64 * 1024
#: The text parsed at a time [bytes].
BLOCK = 1024 * 1024
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def read_trace(path: str | Path, names: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """Read a trace CSV back as columns: all of them, or only those ``names``.

    The text is parsed a block (:data:`BLOCK`) at a time by numpy's CSV reader, keeping only
    the columns asked for, so the memory is that of those columns (twice while the blocks are
    joined) and a block; a row is never longer than :data:`MAX_LINE`. An empty cell reads as
    NaN (the writer leaves ``clearance`` empty when there is no obstacle), and a value of
    magnitude :data:`LARGEST` or more as an infinity, as the writer would have written it.

    The header holds the columns of :func:`columns` (with or without the contact forces
    ``cfx, cfy, cfz`` after ``clearance``: a trace written before them has none), and may
    go on with further named columns (the contract's "these columns at least"). Blank lines
    are skipped.

    Returns:
        The columns by name, each (rows,) [the units of the trace]; views of one array.

    Raises:
        CosmosError: the file cannot be read (missing, a folder, not a regular file), or is
            not a trace that ``cosmos run --trace`` wrote: its header, a line that is too long
            or not ASCII text, a row of another width than the header, a cell that is not a
            number, or a time that is not finite; the message says which, and at which line.
    """
    trace = Path(path)
    with _opened(trace) as (f, size):
        header = _read_header(f, trace)
        wanted = list(header) if names is None else list(names)
        missing = [name for name in wanted if name not in header]
        if missing:
            raise CosmosError(f"'{trace}' has no column '{missing[0]}' (its columns: "
                              f"{','.join(header[:6])},...)")
        keep = [header.index(name) for name in wanted]
        parts = [rows[:, keep] for rows in _blocks(f, trace, header, size)]
    data = np.concatenate(parts) if parts else np.zeros((0, len(wanted)))
    del parts
    return {name: data[:, k] for k, name in enumerate(wanted)}


def read_header(path: str | Path) -> list[str]:
    """The column names of a trace, its header checked as :func:`read_trace` does."""
    trace = Path(path)
    with _opened(trace) as (f, _):
        return _read_header(f, trace)


@contextmanager
def _opened(trace: Path) -> Iterator[tuple[IO[bytes], int]]:
    """The trace open for reading, and its size [bytes]; a regular file only.

    A pipe or a device could block or never end. Errors of reading it (in the ``with`` body
    too) become a CosmosError naming the file.
    """
    try:
        status = trace.stat()
    except OSError as error:
        raise CosmosError(f"cannot read '{trace}': {error.strerror or error}") from None
    if not stat.S_ISREG(status.st_mode):
        kind = "a folder" if stat.S_ISDIR(status.st_mode) else "not a regular file"
        raise CosmosError(f"cannot read '{trace}': it is {kind}")
    try:
        with trace.open("rb") as f:
            yield f, status.st_size
    except OSError as error:
        raise CosmosError(f"cannot read '{trace}': {error.strerror or error}") from None


def _read_header(f: IO[bytes], trace: Path) -> list[str]:
    """The header's names, checked: the contract's columns, then further named ones."""
    line = f.readline(MAX_LINE + 1)
    text = line.decode("ascii", errors="replace").rstrip("\r\n")
    names = text.split(",")
    n = sum(name.startswith("tau") for name in names)
    contract = [name for name in columns(n)
                if name not in CONTACT_COLUMNS and name not in PRESS_COLUMNS]
    extra = names[len(contract):]
    if (names[:len(contract)] != contract or len(line) > MAX_LINE
            or not all(_NAME.match(name) for name in extra)
            or len(set(names)) != len(names)):
        if len(line) > MAX_LINE:
            found = f"its first line is longer than {MAX_LINE // 1024} KiB"
        elif not text:
            found = "its first line is empty"
        elif not text.isprintable():
            found = "its first line is not text"
        else:
            found = f"its header is '{text if len(text) <= 60 else text[:57] + '...'}'"
        raise CosmosError(f"'{trace}' is not a COSMOS trace: {found}, expected "
                          f"'{','.join(columns(6)[:5])},...' as written by cosmos run --trace")
    return names


def _blocks(f: IO[bytes], trace: Path, header: list[str], size: int) -> Iterator[np.ndarray]:
    """The rows (k, width) of each block of whole lines of ``f``, after the header.

    At most ``size`` bytes (the file's size when it was opened) are read, so a trace that is
    still being written ends where it ended then.
    """
    line, carry, left = 2, b"", size - f.tell()
    while True:
        read = f.read(min(BLOCK, max(left, 0)))
        left -= len(read)
        text = carry + read
        if not text:
            return
        end = text.rfind(b"\n") + 1 if read else len(text)
        text, carry = text[:end], text[end:]
        if len(carry) > MAX_LINE:
            line += text.count(b"\n")
            raise CosmosError(f"'{trace}' is not a COSMOS trace: line {line} is longer than "
                              f"{MAX_LINE // 1024} KiB, which no row of its header's "
                              f"{len(header)} columns is")
        if text:
            yield _parse(text, line, header, trace)
            line += text.count(b"\n")


def _parse(text: bytes, line: int, header: list[str], trace: Path) -> np.ndarray:
    """The rows (k, width) of ``text``, whole lines of which the first is ``line``.

    numpy's reader parses them, with a converter for the empty cells of ``clearance`` and the
    columns after it if there are some; where it cannot, or the rows are not right, the lines
    are read one by one (:func:`_parse_lines`), which says where and why, or reads what
    numpy's reader does not (empty cells in the other columns).
    """
    width = len(header)
    optional: dict[int | str, Callable[[str], float]] = {
        k: _cell for k in range(header.index("clearance"), width)}
    rows = None
    for converters in (None, optional):  # (the converters cost: only where cells are empty)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # numpy warns of a block with no rows
                rows = np.loadtxt(io.BytesIO(text), delimiter=",", comments=None, ndmin=2,
                                  converters=converters, dtype=float)
            break
        except ValueError:
            continue
    if rows is None or (rows.size and rows.shape[1] != width):
        rows = _parse_lines(text, line, header, trace)
    rows = rows.reshape(-1, width)
    if not np.all(np.abs(rows[:, 0]) < LARGEST):
        _parse_lines(text, line, header, trace)  # (says at which line)
        raise CosmosError(f"'{trace}' is not a COSMOS trace: its t column has cells that are "
                          f"not finite times, from line {line}")
    large = np.abs(rows) >= LARGEST
    if large.any():
        rows[large] = np.copysign(np.inf, rows[large])
    return rows


def _cell(text: str) -> float:
    """An optional column's cell: empty is NaN (and, as numpy's reader, no ``_`` in numbers)."""
    if "_" in text:
        raise ValueError(text)
    return float(text) if text.strip() else math.nan


def _parse_lines(text: bytes, line: int, header: list[str], trace: Path) -> np.ndarray:
    """The rows of ``text`` read line by line, or the error of the first line that is wrong."""
    rows: list[list[float]] = []
    for number, raw in enumerate(text.split(b"\n"), start=line):
        try:
            row = raw.decode("ascii").rstrip("\r")
        except UnicodeDecodeError:
            raise CosmosError(f"'{trace}' is not a COSMOS trace: line {number} holds bytes "
                              "that are not ASCII text") from None
        if not row.strip():
            continue
        if not row.isprintable():
            raise CosmosError(f"'{trace}' is not a COSMOS trace: line {number} holds "
                              "characters that are not printable")
        cells = row.split(",")
        if len(cells) != len(header):
            if not rows and number == 2:  # the first row already (most likely, all rows)
                raise CosmosError(f"'{trace}' is not a COSMOS trace: its rows do not have the "
                                  f"{len(header)} columns of its header (line 2 has "
                                  f"{len(cells)})")
            raise CosmosError(f"'{trace}' is not a COSMOS trace: line {number} has "
                              f"{len(cells)} columns where the header has {len(header)}")
        values = []
        for name, cell in zip(header, cells, strict=True):
            try:
                value = _cell(cell)
            except ValueError:
                value = None
            if value is None or (name == "t" and not abs(value) < LARGEST):
                what = "numbers" if value is None else "finite times"
                shown = cell if len(cell) <= 24 else cell[:21] + "..."
                raise CosmosError(f"'{trace}' is not a COSMOS trace: its {name} column has "
                                  f"cells that are not {what}: '{shown}' at line {number}")
            values.append(value)
        rows.append(values)
    return np.array(rows, dtype=float)
