"""``cosmos plot RESULTS.parquet``: a sweep's pass/fail map over its first two varied names.

Each point of the map is one value of the first two columns that vary over the variants (a
POINT's components count one by one: ``p_x``, ``p_y``); the variants that share it (those of
the other names' values) are drawn as one marker, green when every one passed, red when none
did, orange when some did, grey when none has a verdict (errors). With one varied column the
map is a strip. Matplotlib is used through its Agg canvas, as :mod:`cosmos.plot` does.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

from cosmos.errors import CosmosError
from cosmos.sweep.results import Results, read_results
from cosmos.sweep.runner import ERROR

__all__ = ["COLOURS", "is_results", "plot_results"]

#: The markers' colours: every variant at the point passed, none, some, none has a verdict.
COLOURS = {"passed": "#2ca02c", "failed": "#d62728", "some passed": "#ff7f0e",
           "error": "#7f7f7f"}
FIGURE_SIZE = (8.0, 6.5)  # [in]
DPI = 120


def is_results(path: str | Path) -> bool:
    """Whether ``path`` is a sweep's results rather than a trace.

    A Parquet file is; a CSV is when its header has ``status,line,reason``.
    """
    path = Path(path)
    if path.suffix.lower() == ".parquet":
        return True
    if not path.is_file():  # (a FIFO would block the open; a device, a folder: the trace's
        return False        # reader says what they are)
    try:
        with path.open(encoding="utf-8", errors="replace") as file:
            header = file.readline(65536)
    except OSError:
        return False
    return ",status,line,reason" in header


def plot_results(path: str | Path, output: str | Path) -> Path:
    """Draw the pass/fail map of a results file and return the image's path.

    Args:
        path: the results (``cosmos sweep -o``), Parquet or CSV.
        output: the image, exactly this path, its format from its suffix.

    Raises:
        CosmosError: the image cannot be written there, the results cannot be read or are
            not a sweep's, or they have no rows.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from cosmos.plot import _check_output, _write

    path, output = Path(path), Path(output)
    image_format = _check_output(path, output)
    results = read_results(path)
    if not results.rows:
        raise CosmosError(f"'{path}' has no rows: the sweep finished no variant")
    axes_names = _varied(results)
    cells = _cells(results, axes_names)

    figure = Figure(figsize=FIGURE_SIZE, dpi=DPI, layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots()
    if not _draw_grid(axes, cells):  # (random samples, or a grid with holes: markers)
        size = _marker_size(cells, axes_names)
        for verdict, colour in COLOURS.items():
            points = [point for point, statuses in cells.items()
                      if _verdict(statuses) == verdict]
            if points:
                xs = [point[0] for point in points]
                ys = [point[1] if len(point) > 1 else 0.0 for point in points]
                axes.scatter(xs, ys, s=size, c=colour, marker="s", edgecolors="white",
                             linewidths=0.5)
    handles = [Line2D([], [], marker="s", linestyle="", color=colour, markersize=9)
               for colour in COLOURS.values()]
    axes.legend(handles, list(COLOURS), loc="upper left", bbox_to_anchor=(1.01, 1.0),
                fontsize="small")
    axes.set_xlabel(axes_names[0] if axes_names else "(no name varies)")
    if len(axes_names) > 1:
        axes.set_ylabel(axes_names[1])
    else:
        axes.set_yticks([])
    passed = sum(1 for row in results.rows if row["status"] == 0)
    others = [name for name in results.names if name not in axes_names]
    note = f" (each marker: every value of {', '.join(others)})" if others and \
        len(results.rows) > len(cells) else ""
    figure.suptitle(f"{path.name}: {passed} of {len(results.rows)} variants passed{note}",
                    fontsize="medium", fontweight="bold")
    axes.margins(0.08)
    _write(figure, output, image_format)
    return output


def _draw_grid(axes: Any, cells: dict[tuple[float, ...], list[int]]) -> bool:
    """Fill the plane with a grid's cells, each out to halfway to its neighbours.

    Only for a full grid over two names (every combination of their values, as ``--set``
    ranges make); False, drawing nothing, otherwise.
    """
    from matplotlib.colors import ListedColormap

    if any(len(point) != 2 for point in cells):
        return False
    xs = sorted({point[0] for point in cells})
    ys = sorted({point[1] for point in cells})
    if len(xs) < 2 or len(ys) < 2 or len(cells) != len(xs) * len(ys):
        return False
    verdicts = list(COLOURS)
    shade = [[float(verdicts.index(_verdict(cells[x, y]))) for x in xs] for y in ys]
    axes.pcolormesh(_edges(xs), _edges(ys), shade, cmap=ListedColormap(list(COLOURS.values())),
                    vmin=-0.5, vmax=len(verdicts) - 0.5, edgecolors="white", linewidth=0.5)
    if len(xs) <= 12:  # (the values themselves, where they are few enough to read)
        axes.set_xticks(xs)
    if len(ys) <= 12:
        axes.set_yticks(ys)
    return True


def _edges(values: list[float]) -> list[float]:
    """The cell edges around sorted values: halfway between neighbours, as far out at the ends."""
    middles = [(a + b) / 2.0 for a, b in zip(values[:-1], values[1:], strict=True)]
    return [2.0 * values[0] - middles[0], *middles, 2.0 * values[-1] - middles[-1]]


def _varied(results: Results) -> list[str]:
    """The first two names' columns whose values differ over the rows (or the first one)."""
    varied = [name for name in results.names
              if len({row[name] for row in results.rows}) > 1]
    return varied[:2] if varied else results.names[:1]


def _cells(results: Results, names: list[str]) -> dict[tuple[float, ...], list[int]]:
    """The statuses of the variants at each point of the map."""
    cells: dict[tuple[float, ...], list[int]] = defaultdict(list)
    for row in results.rows:
        point = tuple(float(row[name]) if row[name] is not None else 0.0 for name in names)
        cells[point or (0.0,)].append(int(row["status"]))
    return cells


def _verdict(statuses: list[int]) -> str:
    judged = [status for status in statuses if status != ERROR]
    if not judged:
        return "error"
    passed = sum(1 for status in judged if status == 0)
    return "passed" if passed == len(judged) else "failed" if passed == 0 else "some passed"


def _marker_size(cells: dict[tuple[float, ...], Any], names: list[str]) -> float:
    """Markers [pt^2] that about fill a grid's cells, smaller for many scattered points."""
    across = max(len({point[k] for point in cells}) for k in range(max(1, len(names))))
    side = min(60.0, 320.0 / max(across, 1))  # [pt]
    return max(side, 3.0) ** 2
