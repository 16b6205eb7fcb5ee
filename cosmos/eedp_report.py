"""``cosmos eedp``: fit the EEDP approximations of sections 9-11, and compare them (a report).

The report puts the PUMA 560's figures beside the paper's claims for the Renault V80: the
memory of a look-up table at 8 levels and of polynomials of order k = 1..4, their global
relative error on a held-out sample of the workspace (and the worst case), the arithmetic and
the measured time of one evaluation, the exact computation's time, and the tracking errors of
the same program run on each source.
"""

from __future__ import annotations

import io
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from cosmos.control import approximation as A
from cosmos.control.eedp import ExactEEDP
from cosmos.errors import CosmosError, ExecutionError
from cosmos.robot import Robot, puma560

#: Where `cosmos eedp fit` writes and `cosmos run --eedp` reads, by default.
CACHE = Path.home() / ".cache" / "cosmos"
#: The tour of the closed-loop comparison (an example program, installed with the package).
TOUR = "eedp_tour.cos"
#: The closed-loop comparison's programs: the stiff tour, and an example at the default gains
#: (where a gravity error dp leaves a static error dp / (m KP) of 2.25 times more).
LOOP_PROGRAMS = (TOUR, "procedure.cos")
#: A closed-loop run: outcome, max and RMS tracking error [mm], ticks outside the domain, and
#: why it failed ("" if it did not).
Outcome = tuple[str, float, float, int, str]

# The paper's claims (section 9, 11), for the Renault V80.
PAPER: dict[str, float] = {
    "table_kb_n1": 2000.0,  # 8 levels over n - 1 coordinates
    "table_kb_n2": 250.0,  # 8 levels over n - 2 coordinates (the joint-space parameters)
    "poly_error": 0.01,  # k = 3: global relative error (mean squares) below 1 %
    "memory_saving": 0.84,  # k = 3 against the 8-level table
    "accuracy_ratio": 5.0,  # k = 3 five times more accurate than the 8-level table
    "poly_kb": 38.0,  # for about 60 EEDPs
}
PAPER_ARITHMETIC = (9, 9)  # multiplications and additions per EEDP


def default_path(kind: str) -> Path:
    """The default file of an approximation of ``kind`` (``table`` or ``poly``)."""
    return CACHE / f"eedp-{kind}.npz"


#: The order of the gravity EEDPs' polynomials that `cosmos eedp fit poly` uses by default.
GRAVITY_ORDER = 6


def fit(kind: str, *, levels: int = 8, order: int = 3, nodes: int = 8,
        gravity_order: int | None = GRAVITY_ORDER, robot: Robot | None = None
        ) -> A.Approximation:
    """Fit an approximation: a look-up table of ``levels``, or polynomials of ``order``.

    The gravity EEDPs' polynomials are of ``gravity_order`` (None: ``order``).
    """
    robot = robot or puma560()
    if kind == "table":
        return A.TableEEDP.fit(robot, levels)
    if kind == "poly":
        return A.PolynomialEEDP.fit(robot, order, nodes, gravity_order=gravity_order)
    raise CosmosError(f"unknown EEDP source '{kind}' (there are exact, table and poly)")


def load_source(kind: str, path: str | None = None) -> A.Approximation | None:
    """The EEDP source of ``kind`` for the controller (None for the exact EEDPs).

    Raises:
        CosmosError: if its file is missing (the message says how to make it), is not a sound
            approximation (see :func:`cosmos.control.approximation.load`), or is given for
            the exact EEDPs.
    """
    if kind == "exact":
        if path:
            raise CosmosError(f"--eedp-file '{path}' is for an approximation: add --eedp table "
                              "or --eedp poly (the EEDPs are computed exactly by default)")
        return None
    if kind not in ("table", "poly"):
        raise CosmosError(f"unknown EEDP source '{kind}' (there are exact, table and poly)")
    file = Path(path) if path else default_path(kind)
    if not file.exists():
        output = f" -o {file}" if path else ""
        raise CosmosError(f"no fitted EEDPs at '{file}': make them with `cosmos eedp fit "
                          f"{kind}{output}`")
    source = A.load(file)
    if source.kind != kind:
        raise CosmosError(f"'{file}' holds a {source.kind} approximation, not a {kind}")
    return source


def arithmetic(source: A.Approximation) -> tuple[int, int, str]:
    """Multiplications and additions per EEDP of one evaluation, and how they are counted."""
    if not isinstance(source, A.PolynomialEEDP):
        return 0, 0, "a look-up: 4 searches of a sorted axis, then a copy"
    terms = len(source.exponents)
    if source.gravity_order != source.order:
        g_terms = len(A.monomials(source.gravity_order))  # the mean over the EEDPs
        terms = round(((A.N_EEDP - A.N_P) * terms + A.N_P * g_terms) / A.N_EEDP)
    if source.blend:  # four nodes' polynomials, weighted: c_t = w b_t shared, then sums
        return 4 * terms, 4 * terms - 1, f"4 x {terms} terms, blended (monomials shared)"
    return terms, terms - 1, f"{terms} terms (monomials shared)"


def kilobytes(numbers: int) -> float:
    """The memory [KB] of ``numbers`` stored values at 4 bytes each (as the paper counts)."""
    return numbers * 4 / 1024


def median_us(fn: Callable[[], object], repeats: int = 7, batch: int = 300) -> float:
    """Median over ``repeats`` batches of ``batch`` calls of the time of one call of ``fn`` [us]."""
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(batch):
            fn()
        samples.append((time.perf_counter() - start) / batch * 1e6)
    return statistics.median(samples)


def _evaluation(source: A.Approximation, q: np.ndarray, r0z0: np.ndarray, dq: np.ndarray
                ) -> Callable[[], None]:
    """One evaluation of Lambda, mu and p from ``source``, as the controller makes it."""
    L, mu, p = np.zeros((6, 6)), np.zeros(6), np.zeros(6)

    def evaluate() -> None:
        A.assemble(source.values(q, r0z0), q, dq, L, mu, p)
    return evaluate


def _tick_us(source: A.Approximation | None, q: np.ndarray, dq: np.ndarray) -> float:
    """The median time [us] of one servo tick on ``source`` at (q, dq)."""
    from cosmos.control.setpoint import SetPoint
    from cosmos.session import simulated_loop

    controller = simulated_loop().controller
    controller.set_source(source)
    setpoint = SetPoint(6)
    setpoint.hold((0.5, 0.0, 0.5), (1.0, 0.0, 0.0, 0.0))
    return median_us(lambda: controller.command(q, dq, setpoint))


@dataclass
class Row:
    """One source's line of the report."""

    name: str
    stored: int
    errors: dict[str, tuple[float, float]]
    mults: int
    adds: int
    note: str
    time_us: float
    #: per program of :data:`LOOP_PROGRAMS`, the outcome of :func:`tour_errors`
    loops: list[Outcome] = field(default_factory=list)

    @property
    def kb(self) -> float:
        """Memory [KB] at 4 bytes a number."""
        return kilobytes(self.stored)


def tour_errors(source: A.Approximation | None, program: str = TOUR) -> Outcome:
    """Run the example ``program`` on ``source`` (None: the exact EEDPs).

    The tracking error is measured while a Cartesian task holds every direction (not in
    joint moves, not while complying).
    """
    from importlib import resources

    from cosmos.control.setpoint import TaskMode
    from cosmos.interp.interpreter import Interpreter
    from cosmos.lang.compiler import compile_source
    from cosmos.servo.loop import ServoLoop
    from cosmos.session import simulated_loop

    text = resources.files("cosmos.programs").joinpath(program).read_text(encoding="utf-8")
    plan = compile_source(text, program)
    loop = simulated_loop()
    loop.controller.set_source(source)
    errors: list[float] = []

    class Watch:  # the error of a Cartesian task that holds every direction
        def on_tick(self, loop: ServoLoop) -> None:
            if loop.mode is not TaskMode.JOINT and not loop.controller.complying:
                e = loop.controller.error
                errors.append(float(np.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)))

    loop.observers.append(Watch())
    try:
        Interpreter(loop, stdout=io.StringIO()).run(plan)
        outcome, reason = "completed", ""
    except ExecutionError as error:
        outcome, reason = f"failed at line {error.line}", error.message
    e = np.array(errors)
    return (outcome, float(e.max()) * 1e3, float(np.sqrt((e**2).mean())) * 1e3,
            loop.controller.fallbacks, reason)


def report(out: TextIO, *, samples: int = 1000, quick: bool = False, levels: int = 8,
           nodes: int = 8) -> None:
    """Write the comparison to ``out``.

    Args:
        out: where.
        samples: held-out configurations for the errors.
        quick: leave out the closed loop.
        levels: the table's levels (the paper: 8).
        nodes: the polynomials' nodes per coordinate of (q4, q5).
    """
    robot = puma560()
    rng = np.random.default_rng(20261214)
    qs = A.Domain().sample(samples, rng)
    start = time.perf_counter()
    exact = A.exact_values(robot, qs)
    rz = A.wrist_coordinates(robot, qs)
    out.write(f"EEDPs of the PUMA 560's flange: {A.N_EEDP} (Lambda {A.N_LAMBDA}, p {A.N_P}, "
              f"Coriolis and centrifugal {A.N_MU}), functions of q2..q5; {samples} held-out "
              f"samples of the domain ({time.perf_counter() - start:.1f} s)\n")
    largest = max(float(np.linalg.eigvalsh(square(row) / np.outer(A.SCALE, A.SCALE)).max())
                  for row in exact[:, A.GROUPS["Lambda"]])
    out.write(f"the reference: the exact EEDPs, uncapped (the largest eigenvalue of the scaled "
              f"Lambda at these samples is {largest:.0f} kg, under the cap of "
              f"{A.REFERENCE_MAX_INERTIA:g} kg, and a fit refuses a sample where the cap "
              "acts)\n")
    sources: list[tuple[str, A.Approximation]] = [
        (f"table, {levels} levels", A.TableEEDP.fit(robot, levels))]
    for k in (1, 2, 3, 4):
        sources.append((f"poly k={k}, {nodes}x{nodes} nodes",
                        A.PolynomialEEDP.fit(robot, k, nodes)))
    nearest = A.PolynomialEEDP.fit(robot, 3, nodes)
    nearest.blend = False
    sources.append(("poly k=3, nearest node", nearest))
    sources.append((f"poly k=3, gravity k={GRAVITY_ORDER}",
                    A.PolynomialEEDP.fit(robot, 3, nodes, gravity_order=GRAVITY_ORDER)))
    eedp = ExactEEDP(robot)
    q, dq = qs[0], np.full(6, 0.5)
    exact_us = median_us(lambda: eedp.update(q, dq))
    rows = []
    for name, source in sources:
        approximate = np.array([source.values(a, b) for a, b in zip(qs, rz, strict=True)])
        mults, adds, note = arithmetic(source)
        r0z0 = rz[0]
        us = median_us(_evaluation(source, q, r0z0, dq))
        rows.append(Row(name, source.stored, A.relative_errors(approximate, exact), mults,
                        adds, note, us))
    ticks = [(name, _tick_us(source, q, dq)) for name, source in
             [("exact", None), (rows[-1].name, sources[-1][1])]]
    exact_loops: list[Outcome] = []
    if not quick:
        exact_loops = [tour_errors(None, program) for program in LOOP_PROGRAMS]
        for row, (_, source) in zip(rows, sources, strict=True):
            row.loops = [tour_errors(source, program) for program in LOOP_PROGRAMS]
    _write(out, rows, exact_us, exact_loops, levels)
    out.write("\na whole servo tick (controller.command, a pose task): "
              + ", ".join(f"{name} {us:.1f} us" for name, us in ticks)
              + " (the approximated tick still runs the rigid-body kinematics, for J, the "
              "J-dot q-dot term and the null space, and calls three compiled kernels where "
              "the exact tick calls one)\n")


def square(upper: np.ndarray) -> np.ndarray:
    """The symmetric 6 x 6 matrix of the elements (i, j), i <= j, of :data:`A.UPPER`."""
    M = np.empty((6, 6))
    for value, (i, j) in zip(upper, A.UPPER, strict=True):
        M[i, j] = M[j, i] = value
    return M


def _write(out: TextIO, rows: list[Row], exact_us: float, exact_loops: list[Outcome],
           levels: int) -> None:
    out.write("\nsource                    memory   global relative RMS error (worst)"
              "                          per EEDP       time\n")
    out.write("                            [KB]   Lambda       p            Coriolis     all"
              "            mult  add     [us]\n")
    for row in rows:
        e = row.errors
        cells = "  ".join(f"{100 * e[g][0]:5.2f}% ({100 * e[g][1]:3.0f}%)"
                          for g in ("Lambda", "p", "mu", "all"))
        out.write(f"{row.name:24s} {row.kb:7.0f}   {cells}  {row.mults:4d} {row.adds:4d}  "
                  f"{row.time_us:6.2f}\n")
    out.write(f"{'exact (computeAllTerms + kernel)':32s}{'':87s}  {exact_us:6.2f}\n")
    out.write("\n(time: one evaluation of Lambda, mu and p for a (q, dq), the rotation by q1 "
              "included; the arithmetic is that of the EEDPs themselves)\n")
    notes = {TOUR: "GAINS KP 900", "procedure.cos": "the default gains, KP 400"}
    for n, program in enumerate(LOOP_PROGRAMS if exact_loops else ()):
        out.write(f"\nclosed loop: programs/{program} at 1000 Hz, {notes.get(program, '')} "
                  "(tracking error of the tool point)\n")
        for name, (outcome, top, rms, fallbacks, reason) in [
                ("exact", exact_loops[n]), *((row.name, row.loops[n]) for row in rows)]:
            outside = f"  ({fallbacks} ticks outside the domain)" if fallbacks else ""
            out.write(f"  {name:24s} {outcome:18s} max {top:7.3f} mm  RMS {rms:7.3f} mm"
                      f"{outside}\n")
            if reason:
                out.write(f"  {'':24s} ({reason})\n")
    table = rows[0]
    k3 = rows[3]
    nearest = next(r for r in rows if r.name.endswith("nearest node"))
    out.write("\nagainst the paper (Renault V80):\n")
    per_eedp = table.stored / A.N_EEDP / levels**4
    out.write(f"  table at {levels} levels: {table.kb:.0f} KB at 4 bytes a number "
              f"({A.N_EEDP} EEDPs over n - 2 = 4 coordinates, by section 10's properties; "
              f"{per_eedp:.0f} number "
              f"per EEDP and grid point); the paper: {PAPER['table_kb_n1']:.0f} KB over n - 1 "
              f"coordinates, {PAPER['table_kb_n2']:.0f} KB over n - 2, at about 1 byte a "
              "value.\n")
    saving = 1.0 - k3.stored / table.stored
    out.write(f"  polynomials {k3.name[5:]} of (q4, q5): {k3.kb:.0f} KB, {100 * saving:.0f} % "
              f"less than the table (the paper: {100 * PAPER['memory_saving']:.0f} % less, "
              f"{PAPER['poly_kb']:.0f} KB for about 60 EEDPs).\n")
    ratio = table.errors["all"][0] / k3.errors["all"][0]
    agree = "agrees" if ratio >= PAPER["accuracy_ratio"] else "does not agree"
    out.write(f"  accuracy: k=3 is {ratio:.1f} times more accurate than the table (the paper: "
              f"{PAPER['accuracy_ratio']:.0f} times): {agree}.\n")
    verdict = "agrees" if k3.errors["all"][0] < PAPER["poly_error"] else "does not agree"
    out.write(f"  error at k=3: {100 * k3.errors['all'][0]:.1f} % global relative RMS "
              f"({100 * nearest.errors['all'][0]:.1f} % with the nearest node, as the paper "
              f"evaluates); the paper: under {100 * PAPER['poly_error']:.0f} % for the V80: "
              f"{verdict} for the PUMA over this domain.\n")
    m, a = PAPER_ARITHMETIC
    out.write(f"  arithmetic: {nearest.mults} multiplications and {nearest.adds} additions per "
              f"EEDP with the nearest node (the paper: {m} and {a}, by Horner's scheme; here "
              f"the 10 monomials are shared by all EEDPs), {k3.mults} and {k3.adds} blending "
              "four nodes.\n")
    gravity = rows[-1]
    out.write(f"  the gravity EEDPs at k={GRAVITY_ORDER} (`cosmos eedp fit poly`'s default): p "
              f"within {100 * gravity.errors['p'][0]:.1f} % (against "
              f"{100 * k3.errors['p'][0]:.1f} % at k=3) for {gravity.kb - k3.kb:.0f} KB more; "
              "their error is what leaves a static error, and the examples complete on it at "
              "the default gains.\n")


def main_fit(kind: str, out_path: str | None, levels: int, order: int, nodes: int,
             gravity_order: int | None, stdout: TextIO) -> int:
    """``cosmos eedp fit``."""
    start = time.perf_counter()
    source = fit(kind, levels=levels, order=order, nodes=nodes, gravity_order=gravity_order)
    path = Path(out_path) if out_path else default_path(kind)
    path.parent.mkdir(parents=True, exist_ok=True)
    source.save(path)
    stdout.write(f"{path}: {source.kind}, {kilobytes(source.stored):.0f} KB, fitted in "
                 f"{time.perf_counter() - start:.1f} s\n")
    return 0
