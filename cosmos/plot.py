"""``cosmos plot``: one image of a run from its trace, four panels over the same time axis.

The panels, top to bottom: the tool path against its set-point, the tracking error, the joint
torques as fractions of their limits and the clearance to obstacles. Thin vertical lines mark
the ticks where the program moved on to another line, and the top axis names those lines.

Matplotlib is used through its Agg canvas directly (no pyplot, no global backend), so plotting
has no side effect on the process; ``cosmos`` and ``cosmos.cli`` import this module only when
the ``plot`` subcommand runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from cosmos.errors import CosmosError
from cosmos.observers.trace import read_trace
from cosmos.robot import puma560_spec

__all__ = ["plot_trace"]

FIGURE_SIZE = (10.67, 8.0)  # [in], 1600 x 1200 px at DPI
DPI = 150
RESOLUTION = 1e-3  # [mm]: the trace holds positions to the micrometre
LOG_SPAN = 100.0  # the error axis is logarithmic when the error spans more than this ratio
MAX_LINE_LABELS = 40  # more program-line changes than this are marked, not labelled
AXIS_COLOURS = ("tab:blue", "tab:orange", "tab:green")
MARK_COLOUR = "0.75"  # the program-line marks
LIMIT_COLOUR = "tab:red"


def plot_trace(trace: str | Path, output: str | Path) -> Path:
    r"""Draw a trace written by ``cosmos run --trace`` as one image and return its path.

    The panels share the time axis ``t`` [s]:

    (a) the tool point ``x, y, z`` (solid) and its set-point ``xd, yd, zd`` (dashed) [m], one
        colour per axis;
    (b) the tracking error :math:`\lVert x - x_d \rVert` [mm]; the axis is logarithmic when
        the error spans more than two decades, with the values below the trace's resolution
        (1 µm) drawn at 1 µm;
    (c) the joint torques as fractions of the PUMA 560's torque limits,
        :math:`\tau_i / \tau_{max,i}`, with the limits as the lines at +-1;
    (d) the least clearance between the arm and an obstacle [mm], with the contact line at 0
        and its minimum marked, or "no obstacles" when the trace has none.

    Thin vertical lines mark the ticks where the program line changes; the top axis labels
    them with the line number (up to 40 changes, and not so close that the labels overlap).

    Args:
        trace: the trace CSV.
        output: the image to write; its format follows the suffix (PNG by default).

    Returns:
        The path of the image written.

    Raises:
        CosmosError: the trace cannot be read, is not a COSMOS trace, or has no rows; or the
            image cannot be written.
    """
    trace, output = Path(trace), Path(output)
    data = _load(trace)
    limit = puma560_spec().torque_limit  # [N m]
    n = len(limit)
    if sum(name.startswith("tau") for name in data) != n:
        raise CosmosError(f"'{trace}' is not a trace of the PUMA 560: it does not have {n} joints")
    t = data["t"]  # [s]

    figure = Figure(figsize=FIGURE_SIZE, dpi=DPI, layout="constrained")
    FigureCanvasAgg(figure)
    path_axes, error_axes, torque_axes, clearance_axes = figure.subplots(4, 1, sharex=True)
    _plot_path(path_axes, data)
    _plot_error(error_axes, data)
    _plot_torques(torque_axes, t, np.column_stack([data[f"tau{i + 1}"] for i in range(n)]) / limit)
    _plot_clearance(clearance_axes, t, data["clearance"])
    _mark_lines((path_axes, error_axes, torque_axes, clearance_axes), t, data["line"])
    clearance_axes.set_xlabel("t [s]")
    clearance_axes.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1e-3)
    figure.suptitle(f"{trace.name}: {t[-1] - t[0]:.3f} s simulated, {len(t)} ticks",
                    fontweight="bold")
    try:
        figure.savefig(output)
    except (OSError, ValueError) as error:  # a missing folder, a suffix with no format
        detail = error.strerror if isinstance(error, OSError) and error.strerror else error
        raise CosmosError(f"cannot write '{output}': {detail}") from None
    return output


def _load(trace: Path) -> dict[str, np.ndarray]:
    """The trace's columns, after checking that it is a COSMOS trace with at least one row."""
    data = read_trace(trace)
    if len(data["t"]) == 0:
        raise CosmosError(f"'{trace}' is an empty trace: it has a header and no rows")
    return data


def _plot_path(axes: Axes, data: dict[str, np.ndarray]) -> None:
    """Panel (a): the tool point (solid) and its set-point (dashed) [m]."""
    t = data["t"]
    for axis, colour in zip("xyz", AXIS_COLOURS, strict=True):
        axes.plot(t, data[axis], color=colour, linewidth=1.5, label=axis)
        axes.plot(t, data[f"{axis}d"], color=colour, linewidth=1.2, linestyle="--")
    handles, labels = axes.get_legend_handles_labels()
    handles.append(Line2D([], [], color="0.3", linestyle="--", linewidth=1.2))
    labels.append("set-point")
    axes.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    axes.set_ylabel("tool point [m]")
    axes.set_title("(a) tool path against its set-point", loc="left", fontsize="medium")


def _plot_error(axes: Axes, data: dict[str, np.ndarray]) -> None:
    """Panel (b): the tracking error ||x - x_d|| [mm], logarithmic when it spans decades."""
    position = np.column_stack([data["x"], data["y"], data["z"]])  # [m]
    setpoint = np.column_stack([data["xd"], data["yd"], data["zd"]])  # [m]
    error = np.linalg.norm(position - setpoint, axis=1) * 1e3  # [mm]
    largest = np.nanmax(error) if np.any(np.isfinite(error)) else 0.0
    logarithmic = largest > LOG_SPAN * RESOLUTION
    if logarithmic:
        error = np.maximum(error, RESOLUTION)
    axes.plot(data["t"], error, color="tab:purple", linewidth=1.2, label="|x - x_d|")
    if logarithmic:
        axes.set_yscale("log")
        axes.set_ylim(bottom=RESOLUTION / 2)
    axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    axes.set_ylabel("error [mm]")
    axes.set_title("(b) tracking error" + (" (log scale, floor 1 µm)" if logarithmic else ""),
                   loc="left", fontsize="medium")


def _plot_torques(axes: Axes, t: np.ndarray, fraction: np.ndarray) -> None:
    """Panel (c): the commanded torques over their limits, ``tau_i / limit_i`` (N, n)."""
    for i in range(fraction.shape[1]):
        axes.plot(t, fraction[:, i], color=f"C{i}", linewidth=1.0, label=f"tau{i + 1}")
    for bound in (-1.0, 1.0):
        axes.axhline(bound, color=LIMIT_COLOUR, linewidth=1.0, linestyle="--",
                     label="limit" if bound > 0 else None)
    axes.set_ylim(-1.15, 1.15)
    axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", ncols=1)
    axes.set_ylabel("tau / limit [1]")
    axes.set_title("(c) joint torques over their limits", loc="left", fontsize="medium")


def _plot_clearance(axes: Axes, t: np.ndarray, clearance: np.ndarray) -> None:
    """Panel (d): the least clearance to an obstacle [mm], or "no obstacles"."""
    axes.set_title("(d) clearance to obstacles", loc="left", fontsize="medium")
    axes.set_ylabel("clearance [mm]")
    if not np.any(np.isfinite(clearance)):
        axes.text(0.5, 0.5, "no obstacles", transform=axes.transAxes, ha="center",
                  va="center", fontsize="large", color="0.4")
        axes.set_yticks([])
        return
    clearance_mm = clearance * 1e3
    axes.plot(t, clearance_mm, color="tab:brown", linewidth=1.2, label="least clearance")
    axes.axhline(0.0, color=LIMIT_COLOUR, linewidth=1.0, linestyle="--", label="contact")
    closest = int(np.nanargmin(clearance_mm))
    axes.plot(t[closest], clearance_mm[closest], "o", color="tab:brown", markersize=5,
              label=f"min {clearance_mm[closest]:.1f} mm\nat {t[closest]:.3f} s")
    top = np.nanmax(clearance_mm)
    axes.set_ylim(min(0.0, np.nanmin(clearance_mm)) - 0.05 * max(top, 1.0), 1.08 * max(top, 1.0))
    axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")


def _mark_lines(panels: tuple[Axes, ...], t: np.ndarray, line: np.ndarray) -> None:
    """Thin vertical lines where the program line changes; their numbers on the top axis."""
    changes = np.flatnonzero(np.diff(line) != 0) + 1  # the first tick of each new line
    for axes in panels:
        for k in changes:
            axes.axvline(t[k], color=MARK_COLOUR, linewidth=0.8, zorder=0)
    top = panels[0].secondary_xaxis("top")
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
        labels.append(f"{line[k]:.0f}")
    top.set_xticks(ticks, labels, fontsize="small")
