r"""``cosmos eedp study``: the approximations' error against the domain's size (section 11).

Over the PUMA 560's domain (:class:`cosmos.control.approximation.Domain`) the polynomials of
order k = 3 leave an error of Lambda many times the paper's "under 1 %". This study shows
where that error comes from: the same fits (:func:`cosmos.control.approximation.fit_nodes`,
as :meth:`PolynomialEEDP.fit <cosmos.control.approximation.PolynomialEEDP.fit>` makes them)
at k = 1..6 over a family of nested domains that keep the elbow and the wrist further from
their singularities — q3's upper bound from -120 deg to -150 and -180 deg (the straight elbow,
a singularity, is at -87.31 deg), |q5|'s lower bound from 20 deg to 30, 40 and 60 deg (the wrist
singularity is q5 = 0) — for Lambda and for its inverse :math:`J A^{-1} J^T`, which stays
bounded at a singularity where Lambda grows as the inverse of the distance squared. Beside
them the look-up table's error at 4, 8 and 16 levels on the same domains.

Each error is the global relative RMS error of :func:`~cosmos.control.approximation.relative_error`
over held-out samples of the domain, in scaled units (masses [kg] for Lambda, their inverse
for :math:`J A^{-1} J^T`). The table's error is that of its nearest grid point, computed at the
grid points nearest to the held-out samples (the value a table of that grid returns there),
without filling the whole grid.
"""

from __future__ import annotations

import json
import math
import stat
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from cosmos import _checks
from cosmos.control import approximation as A
from cosmos.eedp_report import GRAVITY_ORDER, PAPER, square, tour_errors
from cosmos.errors import CosmosError
from cosmos.robot import Robot, puma560

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Where the straight elbow is [deg]: q3 = -90 deg tilted by the forearm's offset,
#: atan(a3 / d4) = 2.69 deg (see :mod:`cosmos.control.approximation`).
ELBOW_SINGULAR_DEG = -87.31
#: The family of domains: q3's upper bound [deg] and |q5|'s lower bound [deg] (-120 and 30
#: are the domain's own; |q5| >= 20 deg was, until this study).
ELBOW_BOUNDS_DEG = (-120.0, -150.0, -180.0)
WRIST_BOUNDS_DEG = (20.0, 30.0, 40.0, 60.0)
ORDERS = (1, 2, 3, 4, 5, 6)
LEVELS = (4, 8, 16)


@dataclass(frozen=True)
class Settings:
    """The size of a study: nodes of (q4, q5), held-out samples, which domains and orders."""

    nodes: int = 8
    held_out: int = 2000
    orders: tuple[int, ...] = ORDERS
    elbow: tuple[float, ...] = ELBOW_BOUNDS_DEG
    wrist: tuple[float, ...] = WRIST_BOUNDS_DEG
    levels: tuple[int, ...] = LEVELS
    samples: int | None = None  # per node (default: PolynomialEEDP.fit's rule)


#: ``--quick``: the largest and the smallest domain, k = 1..4, 4 x 4 nodes of 40 samples
#: (640 in all) and 200 held out.
QUICK = Settings(nodes=4, held_out=200, orders=(1, 2, 3, 4), elbow=(-120.0, -180.0),
                 wrist=(20.0, 60.0), samples=40)


@dataclass
class Errors:
    """The global relative RMS errors of one quantity on one domain."""

    poly: dict[int, float] = field(default_factory=dict)  # by order k
    #: by order k, at samples whose (q4, q5) is a node's: the polynomial in (r0, z0) alone
    nodes: dict[int, float] = field(default_factory=dict)
    table: dict[int, float] = field(default_factory=dict)  # by levels


@dataclass
class Result:
    """One domain of the study."""

    elbow_deg: float  # q3's upper bound
    wrist_deg: float  # |q5|'s lower bound
    max_inertia: float  # [kg] the largest eigenvalue of the scaled Lambda at the held-out samples
    Lambda: Errors
    inverse: Errors

    @property
    def elbow_margin_deg(self) -> float:
        """How far q3 stays from the straight elbow [deg]."""
        return ELBOW_SINGULAR_DEG - self.elbow_deg

    @property
    def name(self) -> str:
        """``q3 <= -120, |q5| >= 20`` (deg)."""
        return f"q3 <= {self.elbow_deg:.0f}, |q5| >= {self.wrist_deg:.0f}"


def domain_of(elbow_deg: float, wrist_deg: float) -> A.Domain:
    """The default domain with q3's upper bound and |q5|'s lower bound moved [deg]."""
    base = A.Domain()
    return A.Domain(q2=base.q2, q3=(base.q3[0], math.radians(elbow_deg)), q4=base.q4,
                    q5=(math.radians(wrist_deg), base.q5[1]))


def _split(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lambda's and the inverse's columns of :func:`_inertias`' values, in scaled units."""
    n = A.N_LAMBDA
    return values[:, :n] * A.LAMBDA_WEIGHTS, values[:, n:] * A.INVERSE_WEIGHTS


def _inertias(robot: Robot, qs: np.ndarray) -> np.ndarray:
    """Lambda's 21 elements, then the inverse's, (N, 42) (a sample that is capped is refused)."""
    return np.hstack(A.inertia_values(robot, qs))


def _nearest_grid(domain: A.Domain, levels: int, qs: np.ndarray) -> np.ndarray:
    """The grid point of a table of ``levels`` nearest to each of ``qs`` (N, 6), q1 = q6 = 0."""
    out = np.zeros_like(qs)
    for index in range(4):
        axis = domain.axis(index, levels)
        out[:, index + 1] = axis[np.abs(qs[:, index + 1, None] - axis[None, :]).argmin(axis=1)]
    return out


def study_domain(robot: Robot, elbow_deg: float, wrist_deg: float, settings: Settings,
                 seed: int = 0) -> Result:
    """The errors of the polynomials and of the table on one domain of the family."""
    domain = domain_of(elbow_deg, wrist_deg)
    rng = np.random.default_rng(seed)
    q4, q5, scale, fits = A.fit_nodes(robot, settings.orders, settings.nodes, domain,
                                      _inertias, settings.samples, rng)
    qs = domain.sample(settings.held_out, np.random.default_rng(seed + 1))
    rz = A.wrist_coordinates(robot, qs)
    exact_L, exact_inverse = _split(_inertias(robot, qs))
    largest = max(float(np.linalg.eigvalsh(square(row)).max()) for row in exact_L)
    result = Result(elbow_deg, wrist_deg, largest, Errors(), Errors())
    for k in settings.orders:
        L, inverse = _split(A.evaluate_nodes(qs, rz, q4, q5, fits[k], scale, k))
        result.Lambda.poly[k] = A.relative_error(L, exact_L)[0]
        result.inverse.poly[k] = A.relative_error(inverse, exact_inverse)[0]
    on_nodes = domain.sample(settings.held_out, np.random.default_rng(seed + 2))
    pick = np.random.default_rng(seed + 3)
    on_nodes[:, 3] = pick.choice(q4, len(on_nodes))
    on_nodes[:, 4] = pick.choice(q5, len(on_nodes))
    rz_nodes = A.wrist_coordinates(robot, on_nodes)
    node_L, node_inverse = _split(_inertias(robot, on_nodes))
    for k in settings.orders:
        L, inverse = _split(A.evaluate_nodes(on_nodes, rz_nodes, q4, q5, fits[k], scale, k))
        result.Lambda.nodes[k] = A.relative_error(L, node_L)[0]
        result.inverse.nodes[k] = A.relative_error(inverse, node_inverse)[0]
    for levels in settings.levels:
        L, inverse = _split(_inertias(robot, _nearest_grid(domain, levels, qs)))
        result.Lambda.table[levels] = A.relative_error(L, exact_L)[0]
        result.inverse.table[levels] = A.relative_error(inverse, exact_inverse)[0]
    return result


def study(settings: Settings, robot: Robot | None = None) -> list[Result]:
    """Every domain of the family: q3's bounds (outer) by |q5|'s (inner)."""
    robot = robot or puma560()
    return [study_domain(robot, elbow, wrist, settings)
            for elbow in settings.elbow for wrist in settings.wrist]


#: The smaller domain of the closed-loop comparison [deg]: q3 <= -150, |q5| >= 40, the
#: smallest of the family that holds the whole of programs/eedp_tour.cos (q3 from -202.8 to
#: -177.1 deg, |q5| from 45 to 72 deg).
LOOP_DOMAIN_DEG = (-150.0, 40.0)


@dataclass
class LoopRow:
    """A source of the closed-loop comparison: its errors on the small domain, the tour's."""

    name: str
    errors: dict[str, tuple[float, float]]  # relative_errors at held-out samples of it
    outcome: tuple[str, float, float, int, str]  # eedp_report.tour_errors


def closed_loop(held_out: int, robot: Robot | None = None) -> list[LoopRow]:
    """The tour on the exact EEDPs and on polynomials fitted on the domain or a smaller one.

    The default polynomials (k = 3, gravity k = 6, 8 x 8 nodes) fitted on the whole domain
    and on :data:`LOOP_DOMAIN_DEG`, and k = 6 on the smaller one; their errors of all 153
    EEDPs at ``held_out`` samples of the smaller domain.
    """
    robot = robot or puma560()
    small = domain_of(*LOOP_DOMAIN_DEG)
    qs = small.sample(held_out, np.random.default_rng(5))
    exact, rz = A.exact_values(robot, qs), A.wrist_coordinates(robot, qs)
    label = f"q3 <= {LOOP_DOMAIN_DEG[0]:.0f}, |q5| >= {LOOP_DOMAIN_DEG[1]:.0f}"
    sources = [
        ("k=3, gravity k=6, the domain",
         A.PolynomialEEDP.fit(robot, 3, 8, gravity_order=GRAVITY_ORDER)),
        (f"k=3, gravity k=6, {label}",
         A.PolynomialEEDP.fit(robot, 3, 8, small, gravity_order=GRAVITY_ORDER)),
        (f"k=6, {label}", A.PolynomialEEDP.fit(robot, 6, 8, small)),
    ]
    rows = [LoopRow("exact", {}, tour_errors(None))]
    for name, source in sources:
        approximate = np.array([source.values(q, r) for q, r in zip(qs, rz, strict=True)])
        rows.append(LoopRow(name, A.relative_errors(approximate, exact), tour_errors(source)))
    return rows


def write_loop(out: TextIO, rows: list[LoopRow], held_out: int) -> None:
    """The closed-loop comparison as text."""
    out.write(f"\nclosed loop: programs/eedp_tour.cos at 1000 Hz (GAINS KP 900); errors of the "
              f"153 EEDPs at {held_out} held-out samples of q3 <= {LOOP_DOMAIN_DEG[0]:.0f}, "
              f"|q5| >= {LOOP_DOMAIN_DEG[1]:.0f} [%]\n")
    out.write(f"  {'source':40s} {'Lambda':>7s} {'p':>7s} {'mu':>7s} {'all':>7s}   "
              "tour: tracking error of the tool point\n")
    for row in rows:
        cells = (" ".join(f"{100 * row.errors[g][0]:7.2f}" for g in ("Lambda", "p", "mu", "all"))
                 if row.errors else f"{'':31s}")
        outcome, top, rms, fallbacks, reason = row.outcome
        outside = f" ({fallbacks} ticks outside its domain)" if fallbacks else ""
        out.write(f"  {row.name:40s} {cells}   {outcome}, max {top:.3f} mm, RMS {rms:.3f} mm"
                  f"{outside}\n")
        if reason:
            out.write(f"  {'':40s} ({reason})\n")


def write_table(out: TextIO, results: list[Result], settings: Settings) -> None:
    """The study as text: one table for Lambda, one for its inverse; a row per domain.

    The columns: the polynomials' error at k = 1..6, the table's at T levels, the ratio of
    the 8-level table's to k = 3's (the paper: 5), and at the nodes of (q4, q5) the error of
    the polynomial in (r0, z0) alone, at k = 3 and at the highest order.
    """
    top = settings.orders[-1]
    at_nodes = sorted({k for k in (3, top) if k in settings.orders})
    heads = ([f"k={k}" for k in settings.orders] + [f"T{levels}" for levels in settings.levels]
             + [f"n{k}" for k in at_nodes])
    ratio = 8 in settings.levels and 3 in settings.orders
    for label, pick in (("Lambda", lambda r: r.Lambda),
                        ("its inverse J A^-1 J^T", lambda r: r.inverse)):
        out.write(f"\n{label}: global relative RMS error [%], polynomials of order k on "
                  f"{settings.nodes}x{settings.nodes} nodes, look-up table of T levels, "
                  "k at the nodes nk\n")
        out.write(f"{'domain [deg]':26s} {'elbow':>5s} {'max':>6s}  "
                  + " ".join(f"{h:>6s}" for h in heads)
                  + ("  T8/k=3" if ratio else "") + "\n")
        out.write(f"{'':26s} {'[deg]':>5s} {'[kg]':>6s}\n")
        for r in results:
            e = pick(r)
            cells = ([e.poly[k] for k in settings.orders] + [e.table[n] for n in settings.levels]
                     + [e.nodes[k] for k in at_nodes])
            line = (f"{r.name:26s} {r.elbow_margin_deg:5.1f} {r.max_inertia:6.0f}  "
                    + " ".join(f"{100 * c:6.2f}" for c in cells))
            if ratio:
                line += f"  {e.table[8] / e.poly[3]:6.1f}"
            out.write(line + "\n")
    out.write("\n(elbow: how far q3 stays from the straight elbow, q3 = "
              f"{ELBOW_SINGULAR_DEG} deg; max: the largest eigenvalue of the scaled Lambda at "
              f"the {settings.held_out} held-out samples of each domain; nk: the error at k "
              "where (q4, q5) is a node's, that of the polynomial in (r0, z0) alone)\n")


def as_json(results: list[Result], settings: Settings) -> dict[str, Any]:
    """The study as JSON-ready data."""
    return {
        "nodes": settings.nodes, "held_out": settings.held_out,
        "domains": [{
            "q3_max_deg": r.elbow_deg, "abs_q5_min_deg": r.wrist_deg,
            "elbow_margin_deg": round(r.elbow_margin_deg, 2), "max_inertia_kg": r.max_inertia,
            **{name: {"poly": {str(k): v for k, v in e.poly.items()},
                      "table": {str(n): v for n, v in e.table.items()},
                      "at_nodes": {str(k): v for k, v in e.nodes.items()}}
               for name, e in (("Lambda", r.Lambda), ("inverse", r.inverse))},
        } for r in results],
    }


def figure(results: list[Result], settings: Settings) -> Figure:
    """Error against k, a curve per domain (log scale), the table's levels marked at the right.

    Two panels, Lambda and its inverse; the colour is q3's bound, the line style |q5|'s; the
    table's errors are markers at "T4", "T8", "T16" right of k = 6, in the domain's colour;
    the paper's 1 % a dotted line.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    drawing = Figure(figsize=(13, 4.8), layout="constrained")
    FigureCanvasAgg(drawing)
    colours = dict(zip(settings.elbow, ("tab:red", "tab:orange", "tab:green", "tab:blue"),
                       strict=False))
    styles = dict(zip(settings.wrist, ("-", "--", ":", "-."), strict=False))
    orders = list(settings.orders)
    at_table = [orders[-1] + 1.0 + n for n in range(len(settings.levels))]
    for n, (title, pick) in enumerate((("Lambda", lambda r: r.Lambda),
                                       ("its inverse J A$^{-1}$ J$^T$", lambda r: r.inverse))):
        axes = drawing.add_subplot(1, 2, n + 1)
        for r in results:
            e = pick(r)
            colour = colours.get(r.elbow_deg, "black")
            axes.plot(orders, [100 * e.poly[k] for k in orders], styles.get(r.wrist_deg, "-"),
                      color=colour, marker="o", markersize=3, label=r.name)
            axes.plot(at_table, [100 * e.table[m] for m in settings.levels], "s",
                      color=colour, markersize=4, fillstyle="none")
        axes.axhline(100 * PAPER["poly_error"], color="grey", linestyle=":", linewidth=1)
        axes.set_yscale("log")
        axes.set_xticks([*orders, *at_table],
                        [*map(str, orders), *(f"T{m}" for m in settings.levels)])
        axes.set_xlabel("polynomial order k            look-up table levels")
        axes.set_ylabel("global relative RMS error [%]")
        axes.set_title(title)
        axes.grid(True, which="both", alpha=0.3)
    drawing.legend(*drawing.axes[0].get_legend_handles_labels(), loc="outside right upper",
                   fontsize=7, title="domain [deg]", title_fontsize=7)
    drawing.suptitle("PUMA 560, EEDP approximations: error against the domain "
                     "(paper: under 1 % at k = 3, dotted)")
    return drawing


def plot(results: list[Result], settings: Settings, output: Path, image_format: str) -> None:
    """Write :func:`figure` to exactly ``output``; a failure leaves no partial new file.

    Raises:
        CosmosError: it cannot be written (the message says why).
    """
    drawing = figure(results, settings)
    existed = output.exists()
    try:
        with output.open("wb") as file:
            drawing.savefig(file, format=image_format, dpi=100)
    except (OSError, ValueError, RuntimeError) as error:
        if not existed and output.is_file():
            output.unlink()
        detail = error.strerror if isinstance(error, OSError) and error.strerror else error
        raise CosmosError(f"cannot write '{output}': {detail}") from None


def check_output(output: Path) -> str:
    """The image's format, after checking that ``output`` can be written.

    Raises:
        CosmosError: the suffix is not an image format, the folder is missing or not
            writable, or the path is a folder or not a regular file.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    formats = FigureCanvasAgg.get_supported_filetypes()
    image_format = output.suffix[1:].lower()
    if image_format not in formats:
        raise CosmosError(f"cannot write '{output}': '{output.suffix}' is not an image format "
                          f"(the suffix chooses one of {', '.join(sorted(formats))})")
    status = _checks.writable_file(output)
    if status is not None and not (stat.S_ISREG(status.st_mode) or stat.S_ISCHR(status.st_mode)):
        raise CosmosError(f"cannot write '{output}': it is not a regular file")
    return image_format


def main(stdout: TextIO, *, quick: bool = False, plot_path: str | None = None,
         as_json_output: bool = False, held_out: int | None = None, nodes: int | None = None
         ) -> int:
    """``cosmos eedp study``: the table (or JSON) to ``stdout``, the plot to ``plot_path``.

    The plot's path is checked before the study runs, so that a bad one loses no work.
    """
    output = Path(plot_path) if plot_path is not None else None
    image_format = check_output(output) if output is not None else ""
    settings = QUICK if quick else Settings()
    if held_out is not None:
        settings = replace(settings, held_out=held_out)
    if nodes is not None:
        settings = replace(settings, nodes=nodes)
    start = time.perf_counter()
    results = study(settings)
    loop = [] if quick else closed_loop(settings.held_out)
    if as_json_output:
        data = as_json(results, settings)
        if loop:
            data["closed_loop"] = [
                {"source": row.name, "errors": {g: e[0] for g, e in row.errors.items()},
                 "outcome": row.outcome[0], "max_mm": row.outcome[1], "rms_mm": row.outcome[2],
                 "outside_ticks": row.outcome[3]} for row in loop]
        json.dump(data, stdout, indent=1)
        stdout.write("\n")
    else:
        stdout.write(f"EEDP study, PUMA 560 flange: {len(results)} domains "
                     f"({time.perf_counter() - start:.0f} s)\n")
        write_table(stdout, results, settings)
        if loop:
            write_loop(stdout, loop, settings.held_out)
    if output is not None:
        plot(results, settings, output, image_format)
        if not as_json_output:
            stdout.write(f"\nplot: {output}\n")
    return 0
