"""The EEDP approximations of sections 9-11: assembly, convergence, files, fallback, closed loop."""

from __future__ import annotations

import io
import re

import numpy as np
import pinocchio as pin
import pytest

from cosmos.cli import main
from cosmos.control import approximation as A
from cosmos.control.eedp import ExactEEDP
from cosmos.eedp_report import GRAVITY_ORDER, tour_errors
from cosmos.errors import ArgumentError, CosmosError
from cosmos.robot import puma560


@pytest.fixture(scope="module")
def robot():
    arm = puma560()
    arm.set_tool((0.0, 0.0, 0.0))  # the approximations are of the flange
    return arm


@pytest.fixture(scope="module")
def held_out(robot):
    """Held-out configurations of the domain, their exact EEDPs and wrist coordinates."""
    qs = A.Domain().sample(150, np.random.default_rng(7))
    return qs, A.exact_values(robot, qs), A.wrist_coordinates(robot, qs)


def global_error(source, held_out) -> float:
    qs, exact, rz = held_out
    approximate = np.array([source.values(q, r) for q, r in zip(qs, rz, strict=True)])
    return A.relative_errors(approximate, exact)["all"][0]


def test_153_eedps_assemble_to_the_exact_model_at_any_q1_q6_and_rates(robot):
    """Section 10's properties: the EEDPs at (0, q2..q5) give Lambda, mu, p at every q1, q6."""
    rng = np.random.default_rng(3)
    eedp = ExactEEDP(robot)
    Lam, mu, p = np.zeros((6, 6)), np.zeros(6), np.zeros(6)
    for q_star in A.Domain().sample(8, rng):
        values = A.exact_values(robot, q_star[None, :])[0]
        assert values.shape == (A.N_EEDP,) == (153,)
        q = q_star.copy()
        q[0], q[5] = rng.uniform(-2.5, 2.5), rng.uniform(-3.0, 3.0)
        dq = rng.uniform(-1.5, 1.5, 6)
        A.assemble(values, q, dq, Lam, mu, p)
        eedp.update(q, dq)
        np.testing.assert_allclose(Lam, eedp.Lambda, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(p, eedp.p, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(mu, eedp.mu, rtol=1e-8, atol=1e-9)


def test_an_indefinite_approximated_inertia_is_floored_to_positive_definite():
    values = np.zeros(A.N_EEDP)
    n = 0
    for i in range(6):
        for j in range(i, 6):
            values[n] = (-3.0 if i == j == 2 else 5.0) if i == j else 0.0
            n += 1
    Lam, mu, p = np.zeros((6, 6)), np.zeros(6), np.zeros(6)
    A.assemble(values, np.zeros(6), np.zeros(6), Lam, mu, p)
    scaled = Lam / np.outer(A.SCALE, A.SCALE)
    assert np.linalg.eigvalsh(scaled).min() == pytest.approx(A.MIN_INERTIA, rel=1e-9)
    assert Lam[0, 0] == pytest.approx(5.0)  # the positive directions are left alone


def test_the_table_converges_with_its_levels(robot, held_out):
    errors = [global_error(A.TableEEDP.fit(robot, levels), held_out) for levels in (2, 4, 6)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.7 * errors[0]


def test_the_polynomials_converge_with_their_order_at_the_nodes(robot):
    """At (q4, q5) on a node, only the polynomial in (r0, z0) approximates: k = 1..4 converge."""
    domain, rng = A.Domain(), np.random.default_rng(11)
    qs = domain.sample(120, rng)
    qs[:, 3] = rng.choice(domain.axis(2, 4), len(qs))
    qs[:, 4] = rng.choice(domain.axis(3, 4), len(qs))
    on_nodes = qs, A.exact_values(robot, qs), A.wrist_coordinates(robot, qs)
    by_order = [global_error(A.PolynomialEEDP.fit(robot, k, 4), on_nodes) for k in (1, 2, 3, 4)]
    assert by_order == sorted(by_order, reverse=True)
    assert by_order[3] < 0.5 * by_order[0]


def test_the_polynomials_converge_with_their_nodes(robot, held_out):
    by_nodes = [global_error(A.PolynomialEEDP.fit(robot, 3, n), held_out) for n in (3, 5, 8)]
    assert by_nodes == sorted(by_nodes, reverse=True)
    assert by_nodes[2] < 0.7 * by_nodes[0]


def test_order_3_on_8x8_nodes_is_within_20_percent_and_beats_the_8_level_table(robot, held_out):
    """The report's figures (docs/eedp.md): k = 3 about 15 %, the table about 22 %."""
    poly = A.PolynomialEEDP.fit(robot, 3, 8)
    table = A.TableEEDP.fit(robot, 8)
    assert global_error(poly, held_out) < 0.20
    assert global_error(poly, held_out) < global_error(table, held_out)
    assert poly.stored < 0.2 * table.stored  # the paper's 84 % saving


@pytest.mark.parametrize("kind", ["table", "poly", "poly with gravity"])
def test_an_approximation_survives_its_file(robot, held_out, tmp_path, kind):
    source = (A.TableEEDP.fit(robot, 3) if kind == "table" else
              A.PolynomialEEDP.fit(robot, 2, 3, gravity_order=4 if "gravity" in kind else None))
    path = tmp_path / "source.npz"
    source.save(path)
    again = A.load(path)
    assert again.kind == source.kind and again.stored == source.stored
    qs, _, rz = held_out
    for q, r in zip(qs[:20], rz[:20], strict=True):
        np.testing.assert_array_equal(again.values(q, r), source.values(q, r))


def test_a_file_that_is_not_an_approximation_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_text("not numpy")
    with pytest.raises(CosmosError, match="not a file written by `cosmos eedp fit` "
                                          r"\(not a NumPy archive\)"):
        A.load(bad)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(CosmosError, match=r"written by `cosmos eedp fit` \(no 'kind' in it\)"):
        A.load(other)
    with pytest.raises(CosmosError, match="no such file"):
        A.load(tmp_path / "missing.npz")


def test_save_writes_exactly_the_path_given(robot, tmp_path):
    """numpy adds .npz to a name without it; the file goes where it was asked to."""
    source = A.TableEEDP.fit(robot, 2)
    source.save(tmp_path / "table")
    assert (tmp_path / "table").exists() and not (tmp_path / "table.npz").exists()
    assert A.load(tmp_path / "table").stored == source.stored
    with pytest.raises(CosmosError, match=r"cannot write '/dev/full': No space left"):
        source.save("/dev/full")
    with pytest.raises(CosmosError, match="cannot write .*missing.*No such file"):
        source.save(tmp_path / "missing" / "table.npz")


def test_the_constructors_refuse_arrays_that_do_not_fit_together():
    """What the compiled look-ups index is checked where a source is made, not in the servo."""
    domain = A.Domain()
    axes = [domain.axis(i, 3) for i in range(4)]  # 3, 3, 3 and 2 values
    table = np.zeros((3, 3, 3, 2, A.N_EEDP))
    assert A.TableEEDP(axes, table, domain).stored == table.size
    cases = [
        (lambda: A.TableEEDP(axes, table[:2], domain), r"table: expected shape \(3, 3, 3, 2, "
         r"153\) \(the lengths of axis0..axis3, then the 153 EEDPs\), got \(2, 3, 3, 2, 153\)"),
        (lambda: A.TableEEDP(axes[:3], table, domain), r"axes: expected 4 axes"),
        (lambda: A.TableEEDP([axes[0][::-1], *axes[1:]], table, domain),
         r"axis0: expected angles \[rad\] in increasing order"),
        (lambda: A.TableEEDP(axes, np.full(table.shape, 1e39), domain),
         r"table: expected finite numbers \(within float32's range\), got 8262 that are not"),
        (lambda: A.PolynomialEEDP(2, axes[2], axes[3], np.zeros((3, 2, 3, A.N_EEDP)),
                                  [0.2, 0.9, -0.5, 0.8], domain),
         r"coefficients: expected shape \(3, 2, 6, 153\)"),
        (lambda: A.PolynomialEEDP(10**6, axes[2], axes[3], [], [0, 1, 0, 1], domain),
         r"order: expected 0 to 16, got 1000000"),
        (lambda: A.PolynomialEEDP(1.0, axes[2], axes[3], [], [0, 1, 0, 1], domain),
         r"order: expected a whole number 0 to 16, got 1.0"),
        (lambda: A.PolynomialEEDP(0, axes[2], axes[3], np.zeros((3, 2, 1, A.N_EEDP)),
                                  [0.5, 0.5, 0.0, 1.0], domain),
         r"scale: expected r_lo < r_hi and z_lo < z_hi \[m\], at least 1 mm apart"),
        (lambda: A.PolynomialEEDP(0, axes[2], axes[3], np.zeros((3, 2, 1, A.N_EEDP)),
                                  [0.0, 1.0, 0.0, 1.0], domain, gravity=np.zeros((3, 2, 1, 6))),
         r"gravity_order: expected the order of the gravity polynomials"),
        (lambda: A.Domain(q5=(0.0, 1.0)), r"bounds: expected \(lo, hi\) of \|q5\| with 0 < lo"),
        (lambda: A.Domain(q2=(0.0, float("nan"))), r"bounds: expected \(lo, hi\) of q2"),
    ]
    for make, words in cases:
        with pytest.raises(ArgumentError, match=words):
            make()


def test_outside_the_domain_the_controller_falls_back_to_the_exact_eedps(robot):
    from cosmos.control.setpoint import SetPoint
    from cosmos.session import simulated_loop

    loop = simulated_loop()
    controller = loop.controller
    controller.robot.set_tool((0.0, 0.0, 0.0))
    source = A.PolynomialEEDP.fit(robot, 2, 3)
    q = np.radians([10.0, 20.0, -150.0, 0.0, 5.0, 0.0])  # q5 = 5 deg: outside
    assert not source.inside(q)
    dq = np.full(6, 0.2)
    setpoint = SetPoint(6)
    setpoint.hold((0.5, 0.0, 0.5), (1.0, 0.0, 0.0, 0.0))
    exact = controller.command(q, dq, setpoint).copy()
    controller.set_source(source)
    approximated = controller.command(q, dq, setpoint).copy()
    assert controller.fallbacks == 1
    np.testing.assert_allclose(approximated, exact, rtol=1e-12)
    inside = np.radians([10.0, 20.0, -150.0, 0.0, 45.0, 0.0])
    assert source.inside(inside)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, inside)
    placement = data.oMf[robot.tool_frame]
    x, y, z, w = pin.Quaternion(placement.rotation).coeffs()
    setpoint.hold(placement.translation, (w, x, y, z))  # still, at the pose: mostly gravity
    controller.set_source(None)
    exact = controller.command(inside, dq, setpoint).copy()
    controller.set_source(source)
    approximated = controller.command(inside, dq, setpoint)
    assert controller.fallbacks == 0  # (set_source counts afresh) this tick was approximated
    assert 0.0 < np.linalg.norm(approximated - exact) < 0.3 * np.linalg.norm(exact)


@pytest.fixture(scope="module")
def poly(robot):
    """The source `cosmos eedp fit poly` makes: k = 3 on 8 x 8 nodes, the gravity at k = 6."""
    return A.PolynomialEEDP.fit(robot, 3, 8, gravity_order=GRAVITY_ORDER)


def test_a_higher_order_for_gravity_brings_its_error_down(robot, held_out, poly):
    qs, exact, rz = held_out
    plain = A.PolynomialEEDP.fit(robot, 3, 8)
    errors = [A.relative_errors(np.array([s.values(q, r) for q, r in zip(qs, rz, strict=True)]),
                                exact) for s in (plain, poly)]
    assert errors[1]["p"][0] < 0.4 * errors[0]["p"][0]
    assert errors[1]["p"][0] < 0.03  # (3 % and less: a static error of a few tenths of a mm)
    assert poly.stored < 1.1 * plain.stored


def reported_errors(row: str) -> dict[str, float]:
    """The global relative RMS errors of a source's row in the report of docs/eedp.md."""
    from pathlib import Path

    doc = (Path(__file__).parents[1] / "docs" / "eedp.md").read_text(encoding="utf-8")
    report = doc.split("$ cosmos eedp report\n")[1]
    line = next(line for line in report.splitlines() if line.startswith(row))
    cells = [float(x) / 100 for x in re.findall(r"(\d+\.\d+)% \(", line)]
    return dict(zip(("Lambda", "p", "mu", "all"), cells, strict=True))


def test_the_fitted_eedps_at_held_out_samples_match_the_exact_ones_to_the_reported_error(
        robot, poly):
    """The report's figures for `cosmos eedp fit poly`'s source, recomputed on 600 other
    samples (another seed than the report's): within 30 % of themselves, the spread of these
    figures over sets of 600 (Lambda 13.9-17.6 %, p 1.4-2.2 %, all 11.8-15.6 % over six
    seeds)."""
    qs = A.Domain().sample(600, np.random.default_rng(100))
    exact, rz = A.exact_values(robot, qs), A.wrist_coordinates(robot, qs)
    approximate = np.array([poly.values(q, r) for q, r in zip(qs, rz, strict=True)])
    measured = A.relative_errors(approximate, exact)
    reported = reported_errors(f"poly k=3, gravity k={GRAVITY_ORDER}")
    for group in ("Lambda", "p", "mu", "all"):
        assert measured[group][0] == pytest.approx(reported[group], rel=0.3), group
    assert 0.05 < reported["all"] < 0.30 and reported["p"] < 0.03  # (the row was read)


#: Example programs the flange's EEDPs mostly cover (no tool offset, pose tasks), and how far
#: the polynomials' tracking error may exceed the exact EEDPs' [mm]: max, RMS.
ON_POLY = {"eedp_tour.cos": (1.0, 0.3), "procedure.cos": (2.0, 0.6),
           "singular.cos": (1.0, 0.5)}


@pytest.mark.parametrize("program", sorted(ON_POLY))
def test_the_polynomials_run_an_example_within_its_bound_of_the_exact_eedps(poly, program):
    exact = tour_errors(None, program)
    outcome, worst, rms, _, reason = tour_errors(poly, program)
    assert exact[0] == "completed"
    assert outcome == "completed", reason
    bound_max, bound_rms = ON_POLY[program]
    assert worst <= exact[1] + bound_max
    assert rms <= exact[2] + bound_rms


@pytest.mark.parametrize("program", ["avoid_cylinder.cos", "moving_obstacle.cos"])
def test_the_polynomials_run_the_obstacle_examples(poly, program):
    outcome, _, _, _, reason = tour_errors(poly, program)
    assert outcome == "completed", reason


def test_the_tour_runs_on_the_polynomials_without_falling_back(poly):
    assert tour_errors(poly)[3] == 0  # every tick on the approximation


def test_cosmos_eedp_fit_then_run_on_it(tmp_path, capsys):
    path = tmp_path / "poly.npz"
    assert main(["eedp", "fit", "poly", "--order", "2", "--nodes", "4", "-o", str(path)]) == 0
    assert path.exists() and "poly" in capsys.readouterr().out
    program = tmp_path / "p.cos"
    program.write_text("FRAME a = (0.60, -0.15, 0.55) RPY (0, 90, 0)\nMOVE TO a IN 0.5 S\n")
    assert main(["run", str(program), "--eedp", "poly", "--eedp-file", str(path)]) == 0


def test_cosmos_run_on_a_missing_approximation_says_how_to_make_it(tmp_path, capsys):
    program = tmp_path / "p.cos"
    program.write_text("MOVE BY (0, 0, 0.01) IN 0.2 S\n")
    missing = tmp_path / "none.npz"
    assert main(["run", str(program), "--eedp", "table", "--eedp-file", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "no fitted EEDPs" in err and "cosmos eedp fit table" in err


def test_the_report_compares_with_the_paper():
    from cosmos.eedp_report import report

    out = io.StringIO()
    report(out, samples=40, quick=True, levels=4, nodes=3)
    text = out.getvalue()
    for row in ("table, 4 levels", *(f"poly k={k}, 3x3 nodes" for k in (1, 2, 3, 4)),
                "poly k=3, nearest node", f"poly k=3, gravity k={GRAVITY_ORDER}"):
        assert row in text
    assert "against the paper" in text and "less than the table (the paper: 84 % less" in text
