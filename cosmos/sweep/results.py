"""A sweep's results: one row per variant, written as Parquet or CSV, read back, summed up.

The columns, in order: one per name set (a POINT's as ``NAME_x, NAME_y, NAME_z``), then
``status`` (the exit status ``cosmos run`` would give the variant: 0 it ran and every margin is
inside its threshold, 1 a statement failed at run time or a margin is outside its threshold,
2 a syntax or compile error; -1 no verdict, the check raised or killed its worker), ``line``
(the failing line of the program, empty when none), ``reason`` (why, empty when none), then
the margins that ``cosmos check --simulate`` reports (empty for a variant without them).
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TextIO

from cosmos import _checks
from cosmos.errors import CosmosError
from cosmos.sweep.runner import ERROR, SweepRun
from cosmos.sweep.variants import Sweep

__all__ = ["FORMATS", "Results", "check_output", "read_results", "summary"]

#: The output formats, by suffix.
FORMATS = (".parquet", ".csv")
#: The summary lists this many of the lines that fail most.
TOP_LINES = 5

STATUS_WORDS = {0: "passed", 1: "failed at run time or outside a threshold",
                2: "compile error", ERROR: "error (no verdict)"}


class Results:
    """The rows of a sweep, in the variants' order (whatever order they finished in).

    Args:
        columns: the names' columns, then ``status, line, reason``, then the margins.
        rows: one dict per variant, by column.
    """

    def __init__(self, columns: list[str], rows: list[dict[str, Any]]) -> None:
        self.columns = columns
        self.rows = rows

    @classmethod
    def of(cls, sweep: Sweep, run: SweepRun) -> Results:
        """The rows of the variants that finished, in their order."""
        margins: dict[str, None] = {}  # (an ordered set: the margins in their first order)
        rows = []
        for index in sorted(run.outcomes):
            status, line, reason, values = run.outcomes[index]
            row: dict[str, Any] = sweep.row_values(index)
            row.update(status=status, line=line, reason=reason)
            row.update(values)
            margins.update(dict.fromkeys(values))
            rows.append(row)
        columns = [*sweep.columns, "status", "line", "reason", *margins]
        for row in rows:
            for name in margins:
                row.setdefault(name, None)
        return cls(columns, rows)

    @property
    def names(self) -> list[str]:
        """The columns of the names set (those before ``status``)."""
        return self.columns[:self.columns.index("status")]

    @property
    def margins(self) -> list[str]:
        """The margins' columns (those after ``reason``)."""
        return self.columns[self.columns.index("reason") + 1:]

    def write(self, path: str | Path) -> None:
        """Write the rows to ``path``: Parquet or CSV after its suffix.

        Raises:
            CosmosError: the file cannot be written.
        """
        path = Path(path)
        try:
            if path.suffix.lower() == ".parquet":
                self._write_parquet(path)
            else:
                self._write_csv(path)
        except OSError as error:
            raise CosmosError(f"cannot write '{path}': {error.strerror or error}") from None

    def _write_csv(self, path: Path) -> None:
        with path.open("w", newline="", encoding="utf-8") as file:
            writer = csv.writer(file)
            writer.writerow(self.columns)
            for row in self.rows:
                writer.writerow(["" if row[name] is None else _cell(row[name])
                                 for name in self.columns])

    def _write_parquet(self, path: Path) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        arrays, fields = [], []
        for name in self.columns:
            values = [row[name] for row in self.rows]
            kind = _kind(name, values, self.names)
            arrays.append(pa.array(values, type=kind))
            fields.append(pa.field(name, kind))
        pq.write_table(pa.Table.from_arrays(arrays, schema=pa.schema(fields)), path)


def _kind(name: str, values: list[Any], names: list[str]) -> Any:
    """A column's Arrow type.

    Float for the names, int for status and line, string for reason; a margin's int when
    every value is whole, else float.
    """
    import pyarrow as pa

    if name in names:
        return pa.float64()
    if name in ("status", "line"):
        return pa.int64()
    if name == "reason":
        return pa.string()
    present = [value for value in values if value is not None]
    if present and all(isinstance(value, int) and not isinstance(value, bool)
                       for value in present):
        return pa.int64()
    if present and all(isinstance(value, str) for value in present):
        return pa.string()
    return pa.float64()


def _cell(value: Any) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def check_output(path: str) -> Path:
    """``-o``'s path, checked before the sweep starts: its suffix, its folder.

    Raises:
        CosmosError: the suffix is neither ``.parquet`` nor ``.csv``, or the folder is missing
            or not writable, or the path is a folder.
    """
    output = Path(path)
    if output.suffix.lower() not in FORMATS:
        raise CosmosError(f"cannot write '{path}': the results are written as .parquet or "
                          f".csv (the suffix chooses), not '{output.suffix or 'no suffix'}'")
    _checks.writable_file(output)
    return output


def read_results(path: str | Path) -> Results:
    """Read a results file written by ``cosmos sweep -o`` (Parquet or CSV).

    Raises:
        CosmosError: it cannot be read, or it is no sweep's results (no ``status, line,
            reason`` columns).
    """
    path = Path(path)
    if not path.is_file():
        what = "it is a folder" if path.is_dir() else "it is not a regular file" \
            if path.exists() else "there is no such file"
        raise CosmosError(f"cannot read '{path}': {what}")
    try:
        if path.suffix.lower() == ".parquet":
            columns, rows = _read_parquet(path)
        else:
            columns, rows = _read_csv(path)
    except OSError as error:
        raise CosmosError(f"cannot read '{path}': {error.strerror or error}") from None
    if not {"status", "line", "reason"} <= set(columns) or \
            columns.index("line") != columns.index("status") + 1:
        raise CosmosError(f"'{path}' is not the results of a sweep: it has no status, line "
                          "and reason columns")
    return Results(columns, rows)


def _read_parquet(path: Path) -> tuple[list[str], list[dict[str, Any]]]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except pa.ArrowInvalid as error:  # (a missing file is an OSError, reported as one)
        raise CosmosError(f"cannot read '{path}': it is not a Parquet file ({error})") from None
    return list(table.column_names), table.to_pylist()


def _read_csv(path: Path) -> tuple[list[str], list[dict[str, Any]]]:
    with path.open(newline="", encoding="utf-8", errors="replace") as file:
        reader = csv.reader(file)
        columns = next(reader, [])
        rows = []
        for cells in reader:
            row: dict[str, Any] = {}
            for name, cell in zip(columns, cells, strict=False):
                row[name] = _value(name, cell)
            rows.append(row)
    return columns, rows


def _value(name: str, cell: str) -> Any:
    if cell == "":
        return None
    if name == "reason":
        return cell
    try:
        return int(cell) if name in ("status", "line") else float(cell)
    except ValueError:
        return cell


def _worse_is_lower(margin: str) -> bool:
    """Whether a margin's lower values are the worse, or its higher.

    Lower: a clearance, a least margin. Higher: a peak torque share, a tracking error, a count
    of capped ticks.
    """
    words = margin.lower()
    return any(word in words for word in ("min", "least", "clearance", "margin", "sigma"))


def summary(results: Results, sweep: Sweep, run: SweepRun, workers: str,
            output: Path | None, stream: TextIO) -> None:
    """Write the terminal's summary.

    How many passed, failed and erred, the worst margins and their variants, the lines that
    fail most (with their commonest reason).
    """
    rows = results.rows
    counts = Counter(row["status"] for row in rows)
    done, total = len(rows), len(sweep)
    rate = done / max(run.wall, 1e-9)
    noun = "variant" if total == 1 else "variants"
    head = f"{sweep.file}: {done} of {total} {noun}" if run.interrupted else \
        f"{sweep.file}: {total} {noun}"
    failed = done - counts[0] - counts[ERROR]
    stream.write(f"{head} in {run.wall:.1f} s on {workers} ({rate:.2f} variants/s): "
                 f"{counts[0]} passed, {failed} failed, {counts[ERROR]} errors\n")
    if run.interrupted:
        stream.write(f"  interrupted: the {total - done} variants not finished are not in the "
                     "results\n")
    for status in (1, 2, ERROR):
        if counts[status]:
            stream.write(f"  status {status:2d}: {counts[status]} ({STATUS_WORDS[status]})\n")
    if sweep.samples is not None:
        stream.write(f"  {sweep.samples} samples drawn with --seed {sweep.seed}\n")
    worst = list(_worst(results))
    if worst:
        stream.write("  worst margins:\n")
        width = max(len(name) for name, _, _ in worst)
        for name, value, row in worst:
            where = row.get(f"{name}_line")
            at = f"line {where}" if where else ""
            same = all(other.get(name) == value for other in rows if _finite(other.get(name)))
            variant = "(every variant that ran)" if same and done > 1 else _variant(results, row)
            stream.write(f"    {name:<{width}}  {_shown(value):>10}  {at:<9}  {variant}\n")
    failing = Counter(row["line"] for row in rows if row["status"] != 0 and row["line"])
    if failing:
        lines = sweep.source.split("\n")
        stream.write("  lines that fail most:\n")
        for line, count in failing.most_common(TOP_LINES):
            text = lines[line - 1].strip() if 0 < line <= len(lines) else ""
            reasons = Counter(row["reason"] for row in rows
                              if row["line"] == line and row["status"] != 0 and row["reason"])
            stream.write(f"    line {line}: {count} variant{'s' if count > 1 else ''}   "
                         f"{text}\n")
            if reasons:
                reason = reasons.most_common(1)[0][0].splitlines()[0]
                stream.write(f"      {reason}\n")
    errors = [row for row in rows if row["status"] == ERROR]
    if errors:
        stream.write(f"  errors: {errors[0]['reason']} ({_variant(results, errors[0])})\n")
    if output is not None:
        stream.write(f"  results: {output} ({done} rows)\n")


def _worst(results: Results) -> Iterable[tuple[str, float, dict[str, Any]]]:
    """Each margin's worst value over the variants, and the variant's row.

    The margins are the columns after ``reason`` but those that say where a margin was
    (``_line``, ``_joint``) and the run's ``ticks`` and ``duration``.
    """
    for name in results.margins:
        if name.endswith(("_line", "_joint")) or name in ("ticks", "duration"):
            continue
        present = [row for row in results.rows if _finite(row.get(name))]
        if not present:
            continue
        pick = min if _worse_is_lower(name) else max
        row = pick(present, key=lambda row, name=name: float(row[name]))  # type: ignore[misc]
        yield name, float(row[name]), row


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and \
        math.isfinite(value)


def _shown(value: float) -> str:
    return f"{value:.0f}" if value == int(value) and abs(value) < 1e9 else f"{value:.4g}"


def _variant(results: Results, row: dict[str, Any]) -> str:
    return ", ".join(f"{name}={row[name]:g}" for name in results.names)
