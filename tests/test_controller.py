"""The operational-space servo in closed loop: decoupling, error dynamics, singularities."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import HOME, pose_of, run_line

from cosmos.control import Gains, OperationalSpaceController, SetPoint, TaskMode, _avoid, shapes
from cosmos.control import controller as C
from cosmos.control import orientation as ori
from cosmos.errors import ArgumentError
from cosmos.robot import puma560

MAX_JOINT_SPEED = 3.0  # [rad/s]
DOCS = Path(__file__).resolve().parents[1] / "docs"


def straight_elbow(robot) -> float:
    """q3 [rad] where the elbow is straight: the upper arm (a2) in line with the forearm (a3, d4).

    From the DH table, not the controller: the wrist centre's distance from the shoulder is
    largest there.
    """
    rows = robot.spec.dh
    a3, d4 = rows[2][1], rows[3][0]
    data = robot.model.createData()

    def reach(q3: float) -> float:
        q = np.zeros(robot.nv)
        q[2] = q3
        pin.forwardKinematics(robot.model, data, q)
        return float(np.linalg.norm(data.oMi[5].translation - data.oMi[2].translation))

    guess = -math.pi / 2 + math.atan2(abs(a3), abs(d4))
    best = max(np.linspace(guess - 0.05, guess + 0.05, 2001), key=reach)
    return float(best)


@pytest.mark.parametrize("axis", [0, 1, 2], ids=["x", "y", "z"])
def test_straight_line_along_a_base_axis_is_decoupled(robot, axis):
    p0, q0 = pose_of(robot, HOME)
    p1 = p0.copy()
    p1[axis] += 0.2 if axis != 2 else -0.2
    run = run_line(HOME, p1, q0, 1.5, settle=1.0)
    others = [i for i in range(3) if i != axis]
    # Off the line: the other two coordinates never leave their (constant) set-points.
    assert np.abs(run.x[:, others] - p0[others]).max() < 1e-3
    # Along the line: the tracking error of the moving coordinate.
    assert np.abs(run.x[:, axis] - run.x_d[:, axis]).max() < 1e-3
    assert np.linalg.norm(run.x[-1] - p1) < 1e-3
    assert np.degrees(np.abs(run.error[:, 3:]).max()) < 0.1  # orientation held


def closed_form_step(t, kp, kv):
    """Unit step response of x'' + kv x' + kp x = kp: (value, overshoot, 2% settling time)."""
    w = np.sqrt(kp)
    zeta = kv / (2 * w)
    wd = w * np.sqrt(1 - zeta**2)
    x = 1 - np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    return x


def overshoot_and_settling(t, x):
    overshoot = x.max() - 1.0
    outside = np.nonzero(np.abs(x - 1.0) > 0.02)[0]
    settling = t[outside[-1] + 1] if len(outside) else 0.0
    return overshoot, settling


@pytest.mark.parametrize("axis", [0, 1, 2], ids=["x", "y", "z"])
def test_step_response_is_the_second_order_system_of_kp_and_kv(robot, axis):
    kp, kv = 400.0, 16.0  # zeta = 0.4: an overshoot of 25 %
    p0, q0 = pose_of(robot, HOME)
    step = np.zeros(3)
    step[axis] = 0.005
    run = run_line(HOME, p0 + step, q0, 1.0, kp=kp, kv=kv, feedforward=False, settle=0.0)
    response = (run.x[:, axis] - p0[axis]) / 0.005
    t = run.t + 1e-3  # the position at the end of each tick
    overshoot, settling = overshoot_and_settling(t, response)
    t_fine = np.linspace(0, 1.0, 100001)
    ref_overshoot, ref_settling = overshoot_and_settling(t_fine, closed_form_step(t_fine, kp, kv))
    assert ref_overshoot == pytest.approx(0.254, abs=0.001)
    assert overshoot == pytest.approx(ref_overshoot, rel=0.10)
    assert settling == pytest.approx(ref_settling, rel=0.10)
    others = [i for i in range(3) if i != axis]
    assert np.abs(run.x[:, others] - p0[others]).max() < 2e-5  # decoupled from the others


def test_orientation_step_response_is_second_order_too(robot):
    kp, kv = 400.0, 16.0
    p0, q0 = pose_of(robot, HOME)
    angle = np.radians(2.0)
    q1 = ori.quat_multiply(ori.quat_from_axis_angle([0, 1, 1], angle), q0)
    run = run_line(HOME, p0, q1, 1.0, kp=kp, kv=kv, feedforward=False, settle=0.0)
    turned = np.array([np.linalg.norm(ori.orientation_error(q, q0)) for q in run.quat]) / angle
    t_fine = np.linspace(0, 1.0, 100001)
    ref_overshoot, ref_settling = overshoot_and_settling(t_fine, closed_form_step(t_fine, kp, kv))
    overshoot, settling = overshoot_and_settling(run.t + 1e-3, turned)
    assert overshoot == pytest.approx(ref_overshoot, rel=0.10)
    assert settling == pytest.approx(ref_settling, rel=0.10)
    assert np.abs(run.x - p0).max() < 2e-5


def assert_well_behaved(run):
    assert np.all(np.isfinite(run.q)) and np.all(np.isfinite(run.tau))
    assert np.all(np.abs(run.tau) <= run.robot.torque_limit)  # commanded, before saturation
    assert np.abs(run.dq).max() <= MAX_JOINT_SPEED


@pytest.mark.parametrize("kp", [100.0, 400.0, 1600.0])
def test_move_through_the_wrist_singularity(kp):
    """The wrist turns from q5 = 45 to -45 deg: it passes q5 = 0, where J loses rank."""
    robot = puma560()
    target = np.radians([0.0, 45.0, -180.0, 0.0, -45.0, 0.0])
    p1, q1 = pose_of(robot, target)
    run = run_line(HOME, p1, q1, 2.0, kp=kp, settle=1.0)
    assert np.degrees(np.abs(run.q[:, 4]).min()) < 1.0
    assert run.capped.any()
    assert_well_behaved(run)
    assert np.linalg.norm(run.x[-1] - p1) < 1e-3
    assert np.degrees(np.linalg.norm(ori.orientation_error(run.quat[-1], q1))) < 0.5


@pytest.mark.parametrize("kp", [100.0, 400.0, 1600.0])
def test_move_that_passes_near_the_wrist_singularity_while_translating(kp):
    robot = puma560()
    target = np.radians([20.0, 40.0, -170.0, 10.0, -40.0, 5.0])
    p1, q1 = pose_of(robot, target)
    run = run_line(HOME, p1, q1, 2.0, kp=kp, settle=1.0)
    assert np.degrees(np.abs(run.q[:, 4]).min()) < 1.0
    assert_well_behaved(run)
    assert np.linalg.norm(run.x[-1] - p1) < 1e-3
    assert np.degrees(np.linalg.norm(ori.orientation_error(run.quat[-1], q1))) < 0.5


def test_the_straight_elbow_is_at_minus_87_3_degrees(robot):
    """Not at -90 deg: the forearm's offset a3 tilts it by atan(a3 / d4) = 2.69 deg."""
    assert math.degrees(straight_elbow(robot)) == pytest.approx(-87.31, abs=0.01)


@pytest.mark.parametrize("kp", [100.0, 400.0, 1600.0])
@pytest.mark.parametrize("posture", ["stretched", "straight"])
def test_move_to_the_edge_of_the_workspace(kp, posture):
    """To the flange position of the stretched posture (2.7 deg from straight, q5 = 0) and of
    the elbow truly straight: J singular at the end."""
    robot = puma560()
    q_end = robot.posture("stretched")
    if posture == "straight":
        q_end[2] = straight_elbow(robot)
    p1, _ = pose_of(robot, q_end)
    _, q_home = pose_of(robot, HOME)
    run = run_line(HOME, p1, q_home, 3.0, kp=kp, settle=5.0)
    elbow = np.degrees(np.abs(run.q[:, 2] - straight_elbow(robot)))
    assert elbow.min() < (3.0 if posture == "stretched" else 0.5)
    assert run.capped[-1]
    assert_well_behaved(run)
    assert np.linalg.norm(run.x[-1] - p1) < 1e-3


@pytest.mark.parametrize("kp", [100.0, 400.0, 1600.0])
def test_position_only_task_keeps_the_wrist_settled(robot, kp):
    p0, _ = pose_of(robot, HOME)
    p1 = p0 + np.array([-0.15, 0.2, -0.1])
    run = run_line(HOME, p1, None, 1.5, kp=kp, settle=1.0, mode=TaskMode.POSITION)
    assert_well_behaved(run)
    assert np.linalg.norm(run.x[-1] - p1) < 1e-3
    # The wrist does not drift: it holds its posture in the null space, and is at rest.
    assert np.degrees(np.abs(run.q[:, 3:] - HOME[3:]).max()) < 1.0
    assert np.abs(run.dq[-100:]).max() < 1e-3


def test_position_only_task_with_a_tool_offset_is_redundant():
    robot = puma560(tool=(0.0, 0.0, 0.15))
    p0, _ = pose_of(robot, HOME)
    run = run_line(HOME, p0 + [0.0, 0.1, 0.1], None, 1.5, settle=1.5, mode=TaskMode.POSITION,
                   tool=(0.0, 0.0, 0.15))
    assert_well_behaved(run)
    assert np.linalg.norm(run.x[-1] - (p0 + [0.0, 0.1, 0.1])) < 1e-3
    assert np.abs(run.dq[-200:]).max() < 1e-2


def test_integration_step_does_not_change_the_motion(robot):
    p0, q0 = pose_of(robot, HOME)
    fine = run_line(HOME, p0 + [0.0, 0.2, 0.0], q0, 1.0, settle=0.2, dt=1e-4)
    coarse = run_line(HOME, p0 + [0.0, 0.2, 0.0], q0, 1.0, settle=0.2, dt=1e-3)
    assert np.abs(fine.x - coarse.x).max() < 5e-5


def test_paper_servo_rate_still_tracks(robot):
    """At the paper's 50 Hz the same law tracks a slow line, with softer gains."""
    p0, q0 = pose_of(robot, HOME)
    run = run_line(HOME, p0 + [0.0, 0.1, 0.0], q0, 2.0, kp=100.0, settle=1.0, rate=50.0)
    assert np.linalg.norm(run.x[-1] - (p0 + [0.0, 0.1, 0.0])) < 1e-3


def test_joint_task_reaches_its_posture():
    robot = puma560()
    controller = OperationalSpaceController(robot)
    setpoint = SetPoint(6)
    target = np.radians([10.0, 30.0, -160.0, 5.0, 30.0, -5.0])
    setpoint.hold_joints(target)
    from cosmos.sim import Simulator
    arm = Simulator(robot)
    for _ in range(2000):
        arm.step(controller.command(arm.q, arm.dq, setpoint, TaskMode.JOINT))
    assert np.abs(arm.q - target).max() < 1e-4


@pytest.mark.parametrize("build, words", [
    (lambda: Gains(kp=-1.0), "kp: expected a finite number >= 0"),
    (lambda: Gains(kp=np.eye(6)), "kv: expected a value when kp is a matrix"),
    (lambda: Gains(kp=np.eye(5), kv=np.eye(6)), "kp: expected a 6x6 matrix"),
    (lambda: OperationalSpaceController(puma560(), null_kv=float("nan")), "null_kv"),
    (lambda: OperationalSpaceController(puma560()).set_posture([0.0] * 4), "posture"),
    (lambda: SetPoint(6).hold([0.0, 0.0], [1, 0, 0, 0]), "position: expected a vector of 3"),
])
def test_bad_input_names_the_argument(build, words):
    with pytest.raises(ArgumentError) as info:
        build()
    assert words in str(info.value)


# -- the decoupling near singularities -----------------------------------------------------

SCALE = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])  # angles times L = 0.1 m: every inertia a mass


def response_errors(controller: OperationalSpaceController, q: np.ndarray) -> np.ndarray:
    """The decoupling at rest at ``q``: for F* along each eigenvector of the true task inertia,
    the relative error ||S (x'' - F*)|| / ||S F*|| of the acceleration the command produces.

    The acceleration is Pinocchio's, x'' = J A^-1 (Gamma - nle) at q' = 0, independent of the
    controller's arithmetic; the eigenvectors are of the exact (uncapped) inertia, so the
    direction that the cap or a singularity affects is among them.
    """
    robot = controller.robot
    model, data = robot.model, robot.model.createData()
    A = pin.crba(model, data, q)
    A = np.triu(A) + np.triu(A, 1).T
    nle = pin.nonLinearEffects(model, data, q, np.zeros(robot.nv))
    J = pin.computeFrameJacobian(model, data, q, robot.tool_frame,
                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    _, V = np.linalg.eigh(SCALE[:, None] * (J @ np.linalg.solve(A, J.T)) * SCALE[None, :])
    position, orientation = pose_of(robot, q)
    errors = []
    for i in range(6):
        wanted = 0.1 * V[:, i] / SCALE  # 0.1 m/s^2 or 1 rad/s^2 along an eigenvector
        setpoint = SetPoint(robot.nv)
        setpoint.hold(position, orientation)
        setpoint.acceleration[:] = wanted[:3]
        setpoint.angular_acceleration[:] = wanted[3:]
        tau = controller.command(q, np.zeros(robot.nv), setpoint, TaskMode.POSE)
        assert not controller.limited  # the law's own command, within the arm's limits
        got = J @ np.linalg.solve(A, tau - nle)
        errors.append(np.linalg.norm(SCALE * (got - wanted)) / np.linalg.norm(SCALE * wanted))
    return np.array(errors)


def near_singularities(robot, elbow_deg: float, wrist_deg: float, q2_deg: float) -> np.ndarray:
    """A configuration ``elbow_deg`` from the straight elbow (folded) and at q5 = wrist_deg."""
    q = np.radians([15.0, q2_deg, 0.0, 20.0, wrist_deg, -10.0])
    q[2] = straight_elbow(robot) - math.radians(elbow_deg)
    return q


# (elbow from straight, q5) [deg]: 2 deg from one singularity with the other beyond 15 deg,
# 4 deg from both at once: the distances docs/controller.md states.
DECOUPLED = [(2.0, 40.0), (-2.0, 40.0), (2.0, 70.0), (60.0, 2.0), (60.0, -2.0), (20.0, 2.0),
             (4.0, 4.0), (-4.0, -4.0)]


@pytest.mark.parametrize("elbow, wrist", DECOUPLED)
@pytest.mark.parametrize("q2", [-20.0, 30.0])
def test_the_decoupling_holds_within_2_percent_until_a_few_degrees_from_a_singularity(
        robot, elbow, wrist, q2):
    errors = response_errors(OperationalSpaceController(robot), near_singularities(
        robot, elbow, wrist, q2))
    assert errors.max() < 0.02


def test_closer_still_the_cap_gives_way_and_the_old_cap_did_so_over_a_wide_band(robot):
    """The band is where the cap acts: half a degree from the straight elbow it does (the test
    above is not vacuous), and the old 200 kg cap did 10 deg from it, and from q5 = 0."""
    assert response_errors(OperationalSpaceController(robot),
                           near_singularities(robot, 0.5, 40.0, 30.0)).max() > 0.02
    old = OperationalSpaceController(robot, max_inertia=200.0)
    for elbow, wrist in [(10.0, 40.0), (60.0, 10.0)]:
        assert response_errors(old, near_singularities(robot, elbow, wrist, 30.0)).max() > 0.3


def test_the_limits_keep_a_move_past_the_wrist_singularity_under_the_joint_rates():
    """Followed exactly, this line turns joint 4 at 3.4 rad/s when q5 is 6.5 deg: the limits
    clamp it at the controller's rate, the move still ends at its target."""
    robot = puma560()
    target = np.radians([20.0, 40.0, -170.0, 10.0, -40.0, 5.0])
    p1, q1 = pose_of(robot, target)
    run = run_line(HOME, p1, q1, 2.0, kp=400.0, settle=1.0)
    assert np.abs(run.dq).max() <= C.JOINT_RATE * 1.001
    assert np.abs(run.dq[:, 3]).max() > 0.99 * C.JOINT_RATE  # (it was the limit that held it)
    assert np.linalg.norm(run.x[-1] - p1) < 1e-3


def test_the_rate_limits_come_from_the_model_where_it_has_them():
    robot = puma560()  # (the PUMA's published joint speeds, in its model)
    np.testing.assert_allclose(OperationalSpaceController(robot).joint_rate,
                               C.RATE_SHARE * np.radians([100, 95, 100, 150, 130, 110]))
    robot.model.velocityLimit[:] = np.inf  # a model that gives none
    assert np.all(OperationalSpaceController(robot).joint_rate == C.JOINT_RATE)
    assert OperationalSpaceController(robot, joint_rate=1.5).joint_rate.tolist() == [1.5] * 6


def test_position_only_ticks_run_on_an_approximation_inside_its_domain():
    from cosmos.control.approximation import TableEEDP

    robot = puma560()
    controller = OperationalSpaceController(robot)
    controller.set_source(TableEEDP.fit(robot, 2))  # (HOME is inside its domain)
    setpoint = SetPoint(6)
    setpoint.hold(pose_of(robot, HOME)[0], (1.0, 0.0, 0.0, 0.0))
    for _ in range(3):
        controller.command(HOME, np.zeros(6), setpoint, TaskMode.POSITION)
    controller.command(HOME, np.zeros(6), setpoint, TaskMode.JOINT)  # no EEDPs: not counted
    assert controller.approximated == 3 and controller.fallbacks == 0


def test_the_repulsion_figures_in_the_docs_are_the_codes():
    """docs/controller.md quotes eta and the repulsion at 1 cm and 5 cm: computed here."""
    text = " ".join((DOCS / "controller.md").read_text().split())  # (lines as they wrap)
    found = re.search(r"η = ([0-9.]+)·10⁻([⁰¹²³⁴⁵⁶⁷⁸⁹]) m⁴/s² \(a repulsion of ([0-9.]+)·10² "
                      r"m/s² at 1 cm, ([0-9.]+) m/s² at 5 cm, for ρ₀ = ([0-9.]+) m\)", text)
    assert found, "the sentence on eta in docs/controller.md"
    eta = OperationalSpaceController(puma560()).eta
    exponent = "⁰¹²³⁴⁵⁶⁷⁸⁹".index(found[2])
    assert float(found[1]) * 10.0 ** -exponent == pytest.approx(eta)
    rho_0 = float(found[5])
    assert float(found[3]) * 100 == pytest.approx(_avoid.repulsion(eta, 0.01, rho_0), rel=0.01)
    assert float(found[4]) == pytest.approx(_avoid.repulsion(eta, 0.05, rho_0), rel=0.01)
    limit = re.search(r"η_q = ([0-9.]+) rad⁴/s²: .{0,80}?, ([0-9.]+) rad/s² at 2\.5° from the "
                      r"limit", text)
    assert limit, "the sentence on eta_q in docs/controller.md"
    controller = OperationalSpaceController(puma560())
    eta_q = controller._ws.params[C._law.LIMIT_ETA]
    assert float(limit[1]) == pytest.approx(eta_q)
    assert float(limit[2]) == pytest.approx(
        _avoid.repulsion(eta_q, math.radians(2.5), controller.limit_range), rel=0.01)


@pytest.mark.parametrize("build, words", [
    (lambda: OperationalSpaceController(puma560(), joint_rate=-1.0), "joint_rate"),
    (lambda: OperationalSpaceController(puma560(), joint_rate=[1.0, 2.0]), "joint_rate"),
    (lambda: OperationalSpaceController(puma560(), hold=0.0), "hold"),
    (lambda: OperationalSpaceController(puma560()).set_compliance(np.zeros(shapes.CONSTRAINT_ROW)
                                                                  + 1.0 * (np.arange(9) == 0)),
     "damping > 0"),
    (lambda: shapes.constraint_row("plane", (0, 0, 0), (0, 0, 1), damping=0.5),
     "damping: expected at least 1 1/s"),
])
def test_bad_limits_and_dampings_name_the_argument(build, words):
    with pytest.raises(ArgumentError) as info:
        build()
    assert words in str(info.value)


# -- complying at the joints' limits: the free directions give way ----------------------------

def feasible(rows, c, tol=1e-9):
    return np.all(rows[0] * c[0] + rows[1] * c[1] <= rows[2] + tol)


def test_least_norm_finds_the_nearest_point_of_a_polygon_and_says_when_there_is_none():
    """Checked against a grid (no feasible grid point is nearer the origin) and by its KKT
    conditions (c = -sum lambda_i a_i over the active rows, lambda >= 0)."""
    from cosmos.control._linalg import least_norm

    rng = np.random.default_rng(12)
    grid = np.stack(np.meshgrid(np.linspace(-3, 3, 301), np.linspace(-3, 3, 301)), -1)
    grid = grid.reshape(-1, 2)
    found = empty = 0
    for _ in range(150):
        count = int(rng.integers(1, 12))
        rows = np.zeros((3, 24))
        angle = rng.uniform(0, 2 * np.pi, count)
        rows[0, :count], rows[1, :count] = np.cos(angle), np.sin(angle)
        rows[2, :count] = rng.uniform(-1.5, 1.0, count)
        c = np.zeros(2)
        ok = least_norm(rows, count, 2, c)
        inside = np.all(grid @ rows[:2, :count] <= rows[2, :count], axis=1)
        if not ok:
            empty += 1
            assert not inside.any()
            continue
        found += 1
        assert feasible(rows[:, :count], c)
        if inside.any():
            assert np.linalg.norm(c) <= np.linalg.norm(grid[inside], axis=1).min() + 1e-9
        active = np.abs(rows[:2, :count].T @ c - rows[2, :count]) < 1e-7
        if np.linalg.norm(c) > 0.0:
            lam, *_ = np.linalg.lstsq(rows[:2, :count][:, active], -c, rcond=None)
            assert np.all(lam >= -1e-9)
            np.testing.assert_allclose(rows[:2, :count][:, active] @ lam, -c, atol=1e-9)
    assert found > 30 and empty > 10
    # One dimension: an interval; and two rows that no point meets.
    rows = np.array([[1.0, -1.0], [0.0, 0.0], [-0.5, 2.0]])
    c = np.zeros(2)
    assert least_norm(rows, 2, 1, c) and c[0] == -0.5
    rows[2] = [-0.5, -1.0]
    assert not least_norm(rows, 2, 1, c)


def test_at_the_joints_limits_the_free_directions_give_way_and_the_stiff_ones_keep_their_command():
    """Random arms (A, J, b - g, the exact Lambda), complying in a plane: a command over the
    rate or torque limits is brought within them by changing the task's acceleration along the
    plane only; its normal and its orientation accelerations are the law's."""
    from cosmos.control import _law

    rng = np.random.default_rng(7)
    period, slowed, limited = 1e-3, 0, 0
    for _ in range(300):
        M = rng.normal(size=(6, 6))
        A = M @ M.T + np.eye(6)
        J = rng.normal(size=(6, 6))
        Lam = np.linalg.inv(J @ np.linalg.solve(A, J.T))
        normal = rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        projector = np.outer(normal, normal)
        F_m = rng.normal(size=6) * 5.0
        bg = rng.normal(size=6) * 2.0
        dq = rng.uniform(-2.0, 2.0, 6)
        tau = J.T @ (Lam @ F_m) + bg
        rate = np.full(6, 2.5)
        torque = np.maximum(np.abs(tau) * rng.uniform(0.7, 1.5, 6), np.abs(bg) * 1.2 + 0.1)
        out, F_out = tau.copy(), F_m.copy()
        scratch = (np.empty(6), np.empty((2, 3)), np.empty((2, 6)), np.empty((2, 6)),
                   np.empty((3, 24)), np.empty(2))
        status = _law.slow_free_directions(A, bg, J, Lam, F_out, projector, 6, dq, rate, torque,
                                           period, out, np.linalg.cholesky(A), *scratch, 6)
        qdd_before = np.linalg.solve(A, tau - bg)
        within = np.all(np.abs(dq + period * qdd_before) <= rate) and np.all(
            np.abs(tau) <= torque)
        if within:
            assert status == 0 and np.array_equal(out, tau)
            continue
        if status == _law.LIMITED:
            limited += 1
            continue
        assert status == _law.SLOWED
        slowed += 1
        qdd = np.linalg.solve(A, out - bg)
        assert np.all(np.abs(dq + period * qdd) <= rate)
        assert np.all(np.abs(out) <= torque)
        change = J @ (qdd - qdd_before)  # the task's acceleration change (h is the same)
        assert abs(change[:3] @ normal) < 1e-8 * (1.0 + np.linalg.norm(change))
        assert np.linalg.norm(change[3:]) < 1e-8 * (1.0 + np.linalg.norm(change))
        np.testing.assert_allclose(change[:3], (F_out - F_m)[:3], atol=1e-8)
        assert np.array_equal(F_out[3:], F_m[3:])
    assert slowed > 50 and limited > 10


def test_restore_puts_the_controller_back_as_it_was_at_its_snapshot():
    robot = puma560()
    fresh, used = OperationalSpaceController(robot), OperationalSpaceController(robot)
    snapshot = used.snapshot()
    q, dq = robot.posture("home") + 0.1, np.full(6, 0.05)
    setpoint = SetPoint(6)
    setpoint.hold(pose_of(robot, q)[0] + [0.01, 0.0, 0.0], pose_of(robot, q)[1])
    used.set_tool((0.0, 0.0, 0.1))
    used.set_gains(Gains(kp=900.0))
    used.obstacles.add("ball", shapes.obstacle_row("sphere", (0.6, 0.0, 0.5), radius=0.05))
    used.set_press((0.0, 0.0, -1.0), 10.0)
    for t in range(5):
        used.command(q, dq, setpoint, TaskMode.POSE, t * 1e-3)
    used.restore(snapshot)
    assert not used.obstacles.names and not used.pressing and not used.complying
    for t in range(3):
        expected = fresh.command(q, dq, setpoint, TaskMode.POSE, t * 1e-3).copy()
        assert np.array_equal(used.command(q, dq, setpoint, TaskMode.POSE, t * 1e-3), expected)
