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


# -- the approximated tick (docs/eedp.md, "The approximated tick") --------------------------

#: A configuration inside the domain, away from the joint limits, and its rates.
Q_IN = np.radians([25.0, 30.0, -160.0, 20.0, 50.0, 30.0])
DQ_IN = np.array([0.3, -0.2, 0.4, 0.5, -0.3, 0.6])
TOOL = np.array([0.02, -0.03, 0.15])  # [m], in the flange frame


def _controller(tool=(0.0, 0.0, 0.0)):
    from cosmos.control import OperationalSpaceController

    controller = OperationalSpaceController(puma560(tool))
    return controller


def _setpoint_near(robot, q, shift=(0.01, -0.005, 0.008)):
    """A pose set-point a few mm from the tool's pose at ``q``, moving."""
    from cosmos.control import orientation as ori
    from cosmos.control.setpoint import SetPoint

    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    placement = data.oMf[robot.tool_frame]
    setpoint = SetPoint(6)
    setpoint.hold(placement.translation + shift, ori.quat_from_matrix(placement.rotation))
    setpoint.cartesian[7:10] = (0.05, 0.0, -0.02)  # a velocity set-point: damping acts
    return setpoint


def _flange_eedps(source, robot, q, dq):
    """The approximation's flange EEDPs at (q, dq), assembled here in numpy (section 10)."""
    values = source.values(q, A.wrist_coordinates(robot, q[None, :])[0])
    L0 = np.zeros((6, 6))
    for n, (i, j) in enumerate(A.UPPER):
        L0[i, j] = L0[j, i] = values[n]
    assert np.linalg.eigvalsh(L0 / np.outer(A.SCALE, A.SCALE)).min() > A.MIN_INERTIA
    C = values[A.GROUPS["mu"]].reshape(len(A.PAIRS), 6)
    mu0 = sum(C[n] * dq[a] * dq[b] for n, (a, b) in enumerate(A.PAIRS))
    c, s = np.cos(q[0]), np.sin(q[0])
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    R = np.kron(np.eye(2), Rz)
    return R @ L0 @ R.T, R @ mu0, R @ values[A.GROUPS["p"]]


def _to_tool(Lam, mu, p, rho, omega):
    """The flange's EEDPs moved to the tool point ``rho`` from it, in numpy (T as in the docs)."""
    cross = np.array([[0.0, -rho[2], rho[1]], [rho[2], 0.0, -rho[0]], [-rho[1], rho[0], 0.0]])
    T = np.eye(6)
    T[0:3, 3:6] = -cross
    Ti = np.linalg.inv(T)
    c = np.concatenate([np.cross(omega, np.cross(omega, rho)), np.zeros(3)])
    return Ti.T @ Lam @ Ti, Ti.T @ (mu - Lam @ c), Ti.T @ p


def _tool_kinematics(robot, q, dq):
    """J, h = J-dot q-dot and the rotation of the tool at (q, dq), from Pinocchio."""
    model, data = robot.model, robot.model.createData()
    pin.forwardKinematics(model, data, q, dq, np.zeros(6))
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    frame = robot.tool_frame
    J = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
    h = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED).vector
    return J, h, data.oMf[frame].rotation.copy()


@pytest.fixture(scope="module")
def small_poly(robot):
    """A quick source (k = 2 on 3 x 3 nodes, gravity k = 4): the arithmetic, not the accuracy."""
    return A.PolynomialEEDP.fit(robot, 2, 3, gravity_order=4)


@pytest.mark.parametrize("tool", [(0.0, 0.0, 0.0), tuple(TOOL)], ids=["flange", "tool"])
def test_the_approximated_tick_is_the_law_on_the_approximations_eedps(small_poly, robot, tool):
    """Gamma = J^T (Lambda F_m + mu - p) on the approximation's EEDPs, and the model they imply."""
    from cosmos.control import TaskMode

    controller = _controller(tool)
    controller.set_source(small_poly)
    arm = controller.robot
    setpoint = _setpoint_near(arm, Q_IN)
    tau = controller.command(Q_IN, DQ_IN, setpoint, TaskMode.POSE).copy()
    assert controller.approximated == 1 and controller.fallbacks == 0
    assert not controller.limited and not controller.eedp.capped
    Lam, mu, p = _flange_eedps(small_poly, robot, Q_IN, DQ_IN)
    J, h, R = _tool_kinematics(arm, Q_IN, DQ_IN)
    if any(tool):
        Lam, mu, p = _to_tool(Lam, mu, p, R @ TOOL, (J @ DQ_IN)[3:6])
    F_m = controller._ws.state[12:18]  # the law's input (the state row's F_m)
    expected = J.T @ (Lam @ F_m + mu - p)
    np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    eedp = controller.eedp
    np.testing.assert_allclose(eedp.Lambda, Lam, rtol=1e-9, atol=1e-9 * np.abs(Lam).max())
    # The pose it wrote to Pinocchio's frame, and the joint-space model the EEDPs imply.
    placement = arm.tool_placement(Q_IN)
    np.testing.assert_allclose(eedp.position, placement.translation, atol=1e-12)
    np.testing.assert_allclose(eedp.rotation, placement.rotation, atol=1e-12)
    np.testing.assert_allclose(controller.error[0:3], placement.translation - setpoint.position,
                               atol=1e-12)
    A_hat = J.T @ Lam @ J
    np.testing.assert_allclose(eedp.A, A_hat, rtol=1e-9, atol=1e-9 * np.abs(A_hat).max())
    b_hat = J.T @ (mu + Lam @ h - p)
    np.testing.assert_allclose(eedp.b_minus_g, b_hat, rtol=1e-9, atol=1e-9 * np.abs(b_hat).max())
    np.testing.assert_allclose(eedp.gravity_torque, -J.T @ p, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("mode", ["pose", "position"])
@pytest.mark.parametrize("tool", [(0.0, 0.0, 0.0), tuple(TOOL)], ids=["flange", "tool"])
def test_on_the_exact_eedps_the_approximated_tick_is_the_exact_tick(robot, mode, tool):
    """A one-point table holding the exact flange EEDPs at q*: the tick of the exact model.

    (To the table's float32 storage: 6e-8 of each EEDP.)
    """
    from cosmos.control import TaskMode

    q_star = Q_IN.copy()
    q_star[0] = q_star[5] = 0.0
    table = A.TableEEDP([[q] for q in q_star[1:5]], A.exact_values(robot, q_star[None, :])
                        .reshape(1, 1, 1, 1, A.N_EEDP), A.Domain())
    task = TaskMode.POSE if mode == "pose" else TaskMode.POSITION
    exact, approximated = _controller(tool), _controller(tool)
    approximated.set_source(table)
    setpoint = _setpoint_near(exact.robot, Q_IN)
    tau = exact.command(Q_IN, DQ_IN, setpoint, task).copy()
    A_exact = exact.eedp.A.copy()
    tau_hat = approximated.command(Q_IN, DQ_IN, setpoint, task)
    assert approximated.approximated == 1
    np.testing.assert_allclose(approximated.eedp.A, A_exact, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(tau_hat, tau, rtol=1e-5, atol=1e-5 * np.abs(tau).max())
    assert np.linalg.norm(tau_hat - tau) > 0.0  # (the table's rounding: not the same path)


def test_the_tool_points_eedps_follow_from_the_flanges_by_the_rigid_transformation(robot):
    """tool_point on the flange's exact EEDPs gives the tool point's exact EEDPs, to 1e-9."""
    flange, tool = ExactEEDP(robot, 1e9), ExactEEDP(puma560(TOOL), 1e9)  # (uncapped)
    rng = np.random.default_rng(5)
    Lam, mu, p, X = np.zeros((6, 6)), np.zeros(6), np.zeros(6), np.zeros((6, 6))
    for q in A.Domain().sample(6, rng):
        q[0], q[5] = rng.uniform(-2.0, 2.0, 2)
        dq = rng.uniform(-1.5, 1.5, 6)
        flange.update(q, dq)
        tool.update(q, dq)
        assert not flange.capped and not tool.capped
        Lam[:], mu[:], p[:] = flange.Lambda, flange.mu, flange.p
        rho = flange.rotation @ TOOL
        A.tool_point(Lam, mu, p, rho, flange.J[3:6] @ dq, X)
        scale = np.abs(tool.Lambda).max()
        np.testing.assert_allclose(Lam, tool.Lambda, rtol=1e-9, atol=1e-9 * scale)
        np.testing.assert_allclose(mu, tool.mu, rtol=1e-9, atol=1e-9 * np.abs(tool.mu).max())
        np.testing.assert_allclose(p, tool.p, rtol=1e-9, atol=1e-9 * np.abs(tool.p).max())
        assert np.abs(Lam - flange.Lambda).max() > 1e-3 * scale  # (the offset matters)


def test_a_position_tasks_eedps_follow_from_the_full_ones(robot, small_poly):
    r"""Lambda_p = ((Lambda^-1)_pp)^-1, mu_p = Lambda_p (Lambda^-1 mu)_p, p_p likewise.

    Against the exact redundant forms (eq. 45) to 1e-9; and the approximated position tick's
    EEDPs are these of the approximation's full ones.
    """
    from cosmos.control import TaskMode

    def position_part(Lam, mu, p):
        inverse = np.linalg.inv(Lam)
        Lam_p = np.linalg.inv(inverse[0:3, 0:3])
        return Lam_p, Lam_p @ (inverse @ mu)[0:3], Lam_p @ (inverse @ p)[0:3]

    eedp = ExactEEDP(puma560(TOOL), 1e9)  # (uncapped)
    rng = np.random.default_rng(9)
    for q in A.Domain().sample(5, rng):
        dq = rng.uniform(-1.5, 1.5, 6)
        eedp.update(q, dq)
        expected = position_part(eedp.Lambda.copy(), eedp.mu.copy(), eedp.p.copy())
        eedp.update(q, dq, 3)
        for got, want in zip((eedp.Lambda, eedp.mu, eedp.p), expected, strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    controller = _controller(tuple(TOOL))
    controller.set_source(small_poly)
    controller.command(Q_IN, DQ_IN, _setpoint_near(controller.robot, Q_IN), TaskMode.POSITION)
    assert controller.approximated == 1 and controller.eedp.m == 3
    Lam, mu, p = _flange_eedps(small_poly, robot, Q_IN, DQ_IN)
    J, _, R = _tool_kinematics(controller.robot, Q_IN, DQ_IN)
    for got, want in zip((controller.eedp.Lambda, controller.eedp.mu, controller.eedp.p),
                         position_part(*_to_tool(Lam, mu, p, R @ TOOL, (J @ DQ_IN)[3:6])),
                         strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-8 * np.abs(want).max())


def test_j_dot_q_dot_from_the_joint_jacobians_alone_is_pinocchios(robot):
    from cosmos.control._kinematics import point_acceleration, point_acceleration_of_rates

    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(2)
    point, h, h_rates = np.array([0.3, -0.2, 0.6]), np.zeros(6), np.zeros(6)
    for _ in range(5):
        q, dq = rng.uniform(-2.0, 2.0, 6), rng.uniform(-2.0, 2.0, 6)
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)
        point_acceleration(data.J, data.dJ, dq, point, 5, h)
        point_acceleration_of_rates(data.J, dq, point, 5, h_rates)
        np.testing.assert_allclose(h_rates, h, rtol=1e-12, atol=1e-12 * np.abs(h).max())
        assert np.abs(h).max() > 0.1


def test_the_fallbacks_are_counted_with_their_reasons(small_poly):
    from cosmos.control import TaskMode
    from cosmos.control.controller import OUTSIDE

    controller = _controller(tuple(TOOL))
    controller.set_source(small_poly)
    setpoint = _setpoint_near(controller.robot, Q_IN)
    outside = Q_IN.copy()
    outside[4] = np.radians(8.0)  # |q5| under 20 deg
    for q, mode in [(Q_IN, TaskMode.POSE), (Q_IN, TaskMode.POSITION), (outside, TaskMode.POSE),
                    (outside, TaskMode.POSITION), (Q_IN, TaskMode.JOINT)]:
        controller.command(q, DQ_IN, setpoint, mode)
    assert controller.approximated == 2
    assert controller.fallbacks == 2 and controller.fallback_reasons[OUTSIDE] == 2
    assert sum(controller.fallback_reasons.values()) == 2  # (the joint-space tick: not counted)
    exact = _controller(tuple(TOOL))
    np.testing.assert_array_equal(controller.command(outside, DQ_IN, setpoint),
                                  exact.command(outside, DQ_IN, setpoint))
    controller.set_source(small_poly)
    assert controller.approximated == controller.fallbacks == 0  # (counted afresh)


def test_cosmos_run_stats_say_how_many_ticks_fell_back_and_why(small_poly, tmp_path, capsys):
    from importlib import resources

    path = tmp_path / "poly.npz"
    small_poly.save(path)
    program = tmp_path / "p.cos"
    program.write_text("MOVE JOINTS (0, 45, -180, 0, 10, 0) DEG IN 1 S  # |q5| < 20 deg\n"
                       "MOVE BY (0, 0, 0.01) IN 0.3 S\n"
                       "HOME\n"
                       "MOVE BY (0, 0, 0.01) IN 0.3 S\n")
    main(["run", str(program), "--eedp", "poly", "--eedp-file", str(path), "--stats"])
    err = capsys.readouterr().err
    line = next(row for row in err.splitlines() if "EEDPs from" in row)
    found = re.search(r"EEDPs from the poly approximation at (\d+) % of the (\d+) "
                      r"operational-space ticks; (\d+) on the exact EEDPs: (\d+) outside its "
                      r"domain$", line)
    assert found, line
    share, ticks, fallbacks, outside = (int(g) for g in found.groups())
    assert fallbacks == outside >= 300  # the first move's 0.3 s at 1000 Hz, and its settling
    assert ticks - fallbacks >= 300 and share == round(100 * (ticks - fallbacks) / ticks)
    tour = tmp_path / "orient_free.cos"  # a tool offset and position-only moves
    tour.write_text(resources.files("cosmos.programs").joinpath("orient_free.cos")
                    .read_text(encoding="utf-8"))
    main(["run", str(tour), "--eedp", "poly", "--eedp-file", str(path), "--stats"])
    err = capsys.readouterr().err
    assert re.search(r"EEDPs from the poly approximation at 100 % of the \d+ operational-space "
                     r"ticks \(none on the exact EEDPs\)", err), err


def test_the_approximated_tick_keeps_the_joints_within_their_torque_and_rate_limits(small_poly):
    """The limits clamp the approximated command as the exact one's (on the implied model)."""
    from cosmos.control import TaskMode

    controller = _controller()
    controller.set_source(small_poly)
    setpoint = _setpoint_near(controller.robot, Q_IN, shift=(0.25, -0.2, 0.2))  # far: a big F_m
    dq = DQ_IN.copy()
    dq[0] = 0.99 * controller.joint_rate[0]  # joint 1 about at its rate limit
    tau = controller.command(Q_IN, dq, setpoint, TaskMode.POSE)
    assert controller.approximated == 1 and controller.limited
    assert np.all(np.abs(tau) <= controller.torque_limit)
    eedp = controller.eedp  # (the servo period: 1 ms until a clock says otherwise)
    qdd = np.linalg.solve(eedp.A, tau - eedp.b_minus_g)
    ahead = np.abs(dq + 1e-3 * qdd)
    assert np.all(ahead <= controller.joint_rate * (1.0 + 1e-9))
    at_rate = np.isclose(ahead, controller.joint_rate, rtol=1e-6)
    at_torque = np.isclose(np.abs(tau), 0.999 * controller.torque_limit, rtol=1e-6)
    assert at_rate.any() or at_torque.any()  # (a limit is what holds the command back)
