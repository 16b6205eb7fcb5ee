"""The operational-space servo in closed loop: decoupling, error dynamics, singularities."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import HOME, pose_of, run_line

from cosmos.control import Gains, OperationalSpaceController, SetPoint, TaskMode
from cosmos.control import orientation as ori
from cosmos.errors import ArgumentError
from cosmos.robot import puma560

MAX_JOINT_SPEED = 3.0  # [rad/s]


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


@pytest.mark.parametrize("kp", [100.0, 400.0, 1600.0])
def test_move_to_the_edge_of_the_workspace(kp):
    """To the flange position of the stretched posture: the elbow straight, J singular."""
    robot = puma560()
    p1, _ = pose_of(robot, robot.posture("stretched"))
    _, q_home = pose_of(robot, HOME)
    run = run_line(HOME, p1, q_home, 3.0, kp=kp, settle=5.0)
    elbow = np.degrees(np.abs(run.q[:, 2] + np.pi / 2))  # q3 = -90 deg is straight
    assert elbow.min() < 5.0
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
