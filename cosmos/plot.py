"""``cosmos plot``: one image of a run from its trace, five panels over the same time axis.

The panels, top to bottom: the tool path against its set-point, the tracking error, the joint
torques as fractions of their limits, the clearance to obstacles and the forces on the tool
(PUSH, and contact where the trace has it). Thin vertical lines mark the ticks where the
program moved on to another line, and the top axis names those lines.

Only the columns drawn are read (:func:`cosmos.observers.trace.read_trace`), and a long trace
is drawn from its min-max envelope (:func:`envelope`), so the memory is about that of those
columns whatever the trace's length, and the figure's is bounded.

Matplotlib is used through its Agg canvas directly (no pyplot, no global backend), so plotting
has no side effect on the process; ``cosmos`` and ``cosmos.cli`` import this module only when
the ``plot`` subcommand runs.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from cosmos import _checks
from cosmos.errors import CosmosError
from cosmos.observers.trace import (
    CONTACT_COLUMNS,
    LARGEST,
    PRESS_COLUMNS,
    read_header,
    read_trace,
)
from cosmos.robot import puma560_spec

__all__ = ["default_output", "envelope", "plot_trace"]

FIGURE_SIZE = (10.67, 10.0)  # [in], 1600 x 1500 px at DPI
DPI = 150
RESOLUTION = 1e-3  # [mm]: the trace holds positions to the micrometre
LOG_SPAN = 100.0  # the error axis is logarithmic when the error spans more than this ratio
MAX_LINE_LABELS = 40  # more program-line changes than this are marked, not labelled
MAX_LINE_MARKS = 400  # more than this are neither (they would fill the panels)
BUCKETS = 2000  # a curve of more points is drawn from this many buckets' min and max
AXIS_COLOURS = ("tab:blue", "tab:orange", "tab:green")
MARK_COLOUR = "0.75"  # the program-line marks
LIMIT_COLOUR = "tab:red"
NOTE_COLOUR = "0.4"  # "no obstacles", "no force"
PUSH_COLUMNS = ("fx", "fy", "fz")


def default_output(trace: str | Path) -> Path:
    """The image ``cosmos plot`` writes when not told: the trace's name with ``.png``."""
    return Path(trace).with_suffix(".png")


def plot_trace(trace: str | Path, output: str | Path, torque_limit: npt.ArrayLike | None = None,
               arm: str = "PUMA 560") -> Path:
    r"""Draw a trace written by ``cosmos run --trace`` as one image and return its path.

    The panels share the time axis ``t`` [s]:

    (a) the tool point ``x, y, z`` (solid) and its set-point ``xd, yd, zd`` (dashed) [m], one
        colour per axis;
    (b) the tracking error :math:`\lVert x - x_d \rVert` [mm]; the axis is logarithmic when
        the error spans more than two decades, with the values below the trace's resolution
        (1 µm) drawn at 1 µm;
    (c) the joint torques as fractions of the arm's torque limits (the PUMA 560's unless
        ``torque_limit`` is given: a trace does not say which arm it is of),
        :math:`\tau_i / \tau_{max,i}`, with the limits as the lines at +-1;
    (d) the least clearance between the arm and an obstacle [mm], with the contact line at 0
        and its minimum marked, or "no obstacles" when the trace has none;
    (e) the force of a PUSH on the tool ``fx, fy, fz`` [N] (solid) and, when the trace has
        them, the contact forces ``cfx, cfy, cfz`` (dashed) and the contact force a PRESS
        commands, ``pfx, pfy, pfz`` (dotted, when a PRESS ran), or "no PUSH" when there is
        none.

    Thin vertical lines mark the ticks where the program line changes; the top axis labels
    them with the line number (up to 40 changes, and not so close that the labels overlap;
    beyond 400 changes they are not marked). A curve of more than 4000 points is drawn from
    its envelope (:func:`envelope`), which keeps every peak. A value that is not finite (the
    writer writes any of magnitude 1e12 or more as ``inf``) is left out of its curve, a gap,
    and the panel's title counts them.

    Args:
        trace: the trace CSV.
        output: the image to write, exactly this path; its format follows the suffix (PNG
            when it has none).
        torque_limit: the arm's torque limits (n,) [N m] (default: the PUMA 560's).
        arm: the arm's name, for the figure's title and for the error when the trace has
            another number of joints.

    Returns:
        The path of the image written (``output``).

    Raises:
        CosmosError: the image cannot be written there (a missing folder, a suffix that is no
            image format, the trace itself), checked before the trace is read; the trace
            cannot be read, is not a COSMOS trace, or has no rows; or writing fails.
    """
    trace, output = Path(trace), Path(output)
    image_format = _check_output(trace, output)
    limit = np.asarray(puma560_spec().torque_limit if torque_limit is None else torque_limit,
                       dtype=float)  # [N m]
    data = _load(trace, len(limit), arm)
    t = data["t"]  # [s]

    figure = Figure(figsize=FIGURE_SIZE, dpi=DPI, layout="constrained")
    FigureCanvasAgg(figure)
    panels = figure.subplots(5, 1, sharex=True)
    path_axes, error_axes, torque_axes, clearance_axes, force_axes = panels
    _plot_path(path_axes, data)
    _plot_error(error_axes, data)
    _plot_torques(torque_axes, data, limit)
    _plot_clearance(clearance_axes, t, data["clearance"])
    _plot_forces(force_axes, t, data)
    _mark_lines(tuple(panels), t, data["line"])
    force_axes.set_xlabel("t [s]")
    force_axes.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1e-3)
    figure.suptitle(f"{trace.name}, {arm}: {t[-1] - t[0]:.3f} s simulated, {len(t)} ticks",
                    fontweight="bold")
    _write(figure, output, image_format)
    return output


def _check_output(trace: Path, output: Path) -> str:
    """The image's format, after checking that ``output`` can be written and is not the trace.

    Raises:
        CosmosError: the suffix is not an image format, the folder is missing, the path is a
            folder or neither a regular file nor a device, or it is the trace.
    """
    formats = FigureCanvasAgg.get_supported_filetypes()
    image_format = output.suffix[1:].lower() or "png"
    if image_format not in formats:
        raise CosmosError(f"cannot write '{output}': '{output.suffix}' is not an image format "
                          f"(the suffix chooses one of {', '.join(sorted(formats))})")
    status = _checks.writable_file(output)
    if status is None:
        return image_format
    if not (stat.S_ISREG(status.st_mode) or stat.S_ISCHR(status.st_mode)):
        raise CosmosError(f"cannot write '{output}': it is not a regular file")  # (a pipe)
    if trace.exists() and os.path.samefile(trace, output):
        raise CosmosError(f"the image '{output}' would overwrite the trace it is drawn from: "
                          "name another with -o")
    return image_format


def _write(figure: Figure, output: Path, image_format: str) -> None:
    """Save the figure to exactly ``output``; a failure leaves no partial new file."""
    existed = output.exists()
    try:
        with output.open("wb") as file:
            figure.savefig(file, format=image_format)
    except (OSError, ValueError, RuntimeError) as error:
        if not existed and output.is_file():
            output.unlink()
        detail = error.strerror if isinstance(error, OSError) and error.strerror else error
        raise CosmosError(f"cannot write '{output}': {detail}") from None


def _load(trace: Path, n: int, arm: str) -> dict[str, np.ndarray]:
    """The columns drawn, after checking that it is a trace of an arm of ``n`` joints, with rows."""
    names = read_header(trace)
    joints = sum(name.startswith("tau") for name in names)
    if joints != n:
        raise CosmosError(f"'{trace}' is not a trace of the {arm}: it has {joints} joints, "
                          f"not {n} (give the arm it is of with --robot)")
    wanted = ["t", "line", "x", "y", "z", "xd", "yd", "zd", *(f"tau{i + 1}" for i in range(n)),
              "clearance", *PUSH_COLUMNS]
    wanted += [name for name in (*CONTACT_COLUMNS, *PRESS_COLUMNS) if name in names]
    data = read_trace(trace, wanted)
    if len(data["t"]) == 0:
        raise CosmosError(f"'{trace}' is an empty trace: it has a header and no rows")
    return data


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = BUCKETS
             ) -> tuple[np.ndarray, np.ndarray, int]:
    """A curve to draw for ``y`` (N,) over ``t`` (N,): its min-max envelope when it is long.

    Values that are not finite become NaN (gaps). A curve of more than ``2 buckets`` points
    is cut into ``buckets`` runs of consecutive points, and each run is drawn from its least
    and its greatest value, in their order and at their times: every peak and every trough
    stays, and each run spans less than a pixel of the panel.

    Returns:
        The times and values to draw (at most ``2 buckets`` of each, or N), and how many
        values were not finite.
    """
    finite = np.isfinite(y)
    bad = len(y) - int(np.count_nonzero(finite))
    values = np.where(finite, y, np.nan)
    del finite
    if len(values) <= 2 * buckets:
        return t, values, bad
    size = -(-len(values) // buckets)  # points per run; the last run is padded
    padded = np.full(buckets * size, np.nan)
    padded[:len(values)] = values
    runs = padded.reshape(buckets, size)
    gaps = np.isnan(runs)
    low = np.where(gaps, np.inf, runs).argmin(axis=1)
    high = np.where(gaps, -np.inf, runs).argmax(axis=1)
    del runs, gaps, padded
    index = np.sort(np.column_stack([low, high]), axis=1)
    index += (np.arange(buckets) * size)[:, None]
    index = np.minimum(index.reshape(-1), len(values) - 1)
    return t[index], values[index], bad


def _curve(axes: Axes, t: np.ndarray, y: np.ndarray, **style: object) -> int:
    """Draw ``y`` over ``t`` from its envelope; how many values were not finite."""
    times, values, bad = envelope(t, y)
    axes.plot(times, values, **style)  # type: ignore[arg-type]
    return bad


def _title(axes: Axes, title: str, bad: int) -> None:
    """The panel's title, with the count of values not drawn when there are some."""
    if bad:
        title += f"  [{bad} value{'s' if bad > 1 else ''} not finite, not drawn]"
    axes.set_title(title, loc="left", fontsize="medium")


def _plot_path(axes: Axes, data: dict[str, np.ndarray]) -> None:
    """Panel (a): the tool point (solid) and its set-point (dashed) [m]."""
    t, bad = data["t"], 0
    for axis, colour in zip("xyz", AXIS_COLOURS, strict=True):
        bad += _curve(axes, t, data[axis], color=colour, linewidth=1.5, label=axis)
        bad += _curve(axes, t, data[f"{axis}d"], color=colour, linewidth=1.2, linestyle="--")
    handles, labels = axes.get_legend_handles_labels()
    handles.append(Line2D([], [], color="0.3", linestyle="--", linewidth=1.2))
    labels.append("set-point")
    axes.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    axes.set_ylabel("tool point [m]")
    _title(axes, "(a) tool path against its set-point", bad)


def _plot_error(axes: Axes, data: dict[str, np.ndarray]) -> None:
    """Panel (b): the tracking error ||x - x_d|| [mm], logarithmic when it spans decades."""
    with np.errstate(invalid="ignore", over="ignore"):  # (inf - inf: not drawn)
        error = np.hypot(np.hypot(data["x"] - data["xd"], data["y"] - data["yd"]),
                         data["z"] - data["zd"]) * 1e3  # [mm]
    finite = np.isfinite(error)
    largest = float(error[finite].max()) if finite.any() else 0.0
    del finite
    logarithmic = largest > LOG_SPAN * RESOLUTION
    if logarithmic:
        np.maximum(error, RESOLUTION, out=error)
    bad = _curve(axes, data["t"], error, color="tab:purple", linewidth=1.2, label="|x - x_d|")
    if logarithmic:
        axes.set_yscale("log")
        axes.set_ylim(bottom=RESOLUTION / 2)
    axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    axes.set_ylabel("error [mm]")
    _title(axes, "(b) tracking error" + (" (log scale, floor 1 µm)" if logarithmic else ""),
           bad)


def _plot_torques(axes: Axes, data: dict[str, np.ndarray], limit: np.ndarray) -> None:
    """Panel (c): the commanded torques over their limits, ``tau_i / limit_i`` (n,) [N m]."""
    bad = 0
    for i in range(len(limit)):
        bad += _curve(axes, data["t"], data[f"tau{i + 1}"] / limit[i], color=f"C{i}",
                      linewidth=1.0, label=f"tau{i + 1}")
    for bound in (-1.0, 1.0):
        axes.axhline(bound, color=LIMIT_COLOUR, linewidth=1.0, linestyle="--",
                     label="limit" if bound > 0 else None)
    axes.set_ylim(-1.15, 1.15)
    axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", ncols=1)
    axes.set_ylabel("tau / limit [1]")
    _title(axes, "(c) joint torques over their limits", bad)


def _note(axes: Axes, text: str) -> None:
    """A grey note in the middle of an empty panel."""
    axes.text(0.5, 0.5, text, transform=axes.transAxes, ha="center", va="center",
              fontsize="large", color=NOTE_COLOUR)
    axes.set_yticks([])


def _plot_clearance(axes: Axes, t: np.ndarray, clearance: np.ndarray) -> None:
    """Panel (d): the least clearance to an obstacle [mm], or "no obstacles".

    An empty cell (NaN) is a tick with no obstacle; an infinite one is counted as not drawn.
    """
    axes.set_ylabel("clearance [mm]")
    bad = int(np.count_nonzero(np.isinf(clearance)))
    clearance_mm = np.where(np.isinf(clearance), np.nan, clearance) * 1e3
    if np.all(np.isnan(clearance_mm)):
        _title(axes, "(d) clearance to obstacles", bad)
        _note(axes, "no obstacles")
        return
    _curve(axes, t, clearance_mm, color="tab:brown", linewidth=1.2, label="least clearance")
    axes.axhline(0.0, color=LIMIT_COLOUR, linewidth=1.0, linestyle="--", label="contact")
    closest = int(np.nanargmin(clearance_mm))
    axes.plot(t[closest], clearance_mm[closest], "o", color="tab:brown", markersize=5,
              label=f"min {clearance_mm[closest]:.1f} mm\nat {t[closest]:.3f} s")
    top = float(np.nanmax(clearance_mm))
    axes.set_ylim(min(0.0, float(clearance_mm[closest])) - 0.05 * max(top, 1.0),
                  1.08 * max(top, 1.0))
    axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    _title(axes, "(d) clearance to obstacles", bad)


def _plot_forces(axes: Axes, t: np.ndarray, data: dict[str, np.ndarray]) -> None:
    """Panel (e): the forces on the tool [N].

    The PUSH force (solid), the contact force sensed (dashed) and, while a PRESS holds it,
    commanded (dotted).
    """
    contact = all(name in data for name in CONTACT_COLUMNS)
    pressed = all(name in data for name in PRESS_COLUMNS) and any(
        np.any(data[name] != 0.0) for name in PRESS_COLUMNS)
    title = "(e) forces on the tool: PUSH" + (" (solid), contact (dashed)" if contact else "")
    if pressed:
        title += ", PRESS's (dotted)"
    axes.set_ylabel("force [N]")
    groups = [(PUSH_COLUMNS, "-")] + ([(CONTACT_COLUMNS, "--")] if contact else []) + (
        [(PRESS_COLUMNS, ":")] if pressed else [])
    names = [name for columns, _ in groups for name in columns]
    if not any(np.any(data[name] != 0.0) for name in names):  # (NaN != 0: drawn, counted)
        _title(axes, title, 0)
        _note(axes, "no PUSH or contact force" if contact else "no PUSH")
        return
    bad = 0
    for columns, style in groups:
        for name, colour in zip(columns, AXIS_COLOURS, strict=True):
            bad += _curve(axes, t, data[name], color=colour, linewidth=1.2, linestyle=style,
                          label=name)
    _title(axes, title, bad)
    axes.axhline(0.0, color="0.5", linewidth=0.8)
    axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small",
                ncols=3 if pressed else 2 if contact else 1)


def _mark_lines(panels: tuple[Axes, ...], t: np.ndarray, line: np.ndarray) -> None:
    """Thin vertical lines where the program line changes; their numbers on the top axis."""
    changes = np.flatnonzero(np.diff(line) != 0) + 1  # the first tick of each new line
    top = panels[0].secondary_xaxis("top")
    if len(changes) > MAX_LINE_MARKS:
        top.set_xticks([])
        panels[0].set_title(f"{len(changes)} program-line changes, not marked", loc="right",
                            fontsize="small", color="0.3")
        return
    marks = [[(float(t[k]), 0.0), (float(t[k]), 1.0)] for k in changes]  # (x in data, y in axes)
    for axes in panels:
        axes.add_collection(LineCollection(marks, colors=MARK_COLOUR, linewidths=0.8, zorder=0,
                                           transform=axes.get_xaxis_transform()),
                            autolim=False)
    if len(changes) > MAX_LINE_LABELS:
        top.set_xticks([])
        panels[0].set_title(f"{len(changes)} program-line changes, not labelled", loc="right",
                            fontsize="small", color="0.3")
        return
    panels[0].set_title("program line", loc="right", fontsize="small", color="0.3")
    starts = np.concatenate([[0], changes])
    spacing = 0.025 * (t[-1] - t[0])  # [s]: nearer labels would overlap
    ticks: list[float] = []
    labels: list[str] = []
    for k in starts:
        if ticks and t[k] - ticks[-1] < spacing:
            continue
        ticks.append(float(t[k]))
        labels.append(f"{line[k]:.0f}" if abs(line[k]) < LARGEST else "?")
    top.set_xticks(ticks, labels, fontsize="small")
