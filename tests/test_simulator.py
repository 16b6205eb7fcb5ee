"""The simulated arm: forward dynamics of eq. (4), saturation, stops, pushes, blow-ups."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cosmos.errors import ArgumentError, SimulationError
from cosmos.robot import puma560
from cosmos.sim import Simulator

HOME = np.radians([0.0, 45.0, -180.0, 0.0, 45.0, 0.0])


def holding_torque(robot, q):
    return pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)


def test_gravity_compensated_arm_stays_put_and_time_is_simulated():
    robot = puma560()
    arm = Simulator(robot)
    g = holding_torque(robot, HOME)
    for _ in range(1000):
        arm.step(g)
    assert arm.t == pytest.approx(1.0)
    assert np.abs(arm.q - HOME).max() < 1e-9
    assert np.abs(arm.dq).max() < 1e-9


def test_acceleration_is_forward_dynamics_of_eq_4():
    robot = puma560()
    arm = Simulator(robot, dt=1e-5, period=1e-5)
    tau = holding_torque(robot, HOME) + np.array([5.0, -3.0, 2.0, 0.5, -0.4, 0.3])
    arm.step(tau)
    A = pin.crba(robot.model, robot.model.createData(), HOME)
    expected = np.linalg.solve(A, tau - holding_torque(robot, HOME))  # at rest: b = 0
    assert np.allclose(arm.dq / 1e-5, expected, rtol=1e-3)


def test_free_swing_conserves_energy():
    robot = puma560()
    arm = Simulator(robot, dt=1e-4, period=1e-3)
    model, data = robot.model, robot.model.createData()

    def energy():
        return (pin.computeKineticEnergy(model, data, arm.q, arm.dq)
                + pin.computePotentialEnergy(model, data, arm.q))

    start = energy()
    for _ in range(300):  # 0.3 s of free fall from home
        arm.step(np.zeros(6))
    assert abs(energy() - start) < 1e-3 * abs(start)


def test_torques_are_saturated_at_the_limits():
    robot = puma560()
    arm = Simulator(robot)
    arm.step(np.full(6, 1e4))
    assert np.allclose(arm.tau, robot.torque_limit)
    arm.step(np.full(6, -1e4))
    assert np.allclose(arm.tau, -robot.torque_limit)


def test_joint_limits_cannot_be_passed():
    robot = puma560()
    arm = Simulator(robot)
    push = holding_torque(robot, HOME)
    push[0] = robot.torque_limit[0]  # drive joint 1 into its stop at full torque
    highest = 0.0
    for _ in range(3000):
        arm.step(push + 0.0)
        highest = max(highest, arm.q[0])
    assert highest <= robot.upper[0]
    assert arm.q[0] == pytest.approx(robot.upper[0])
    assert abs(arm.dq[0]) < 1e-9


def test_external_force_acts_at_the_tool_point():
    """Holding torque minus J^T F balances a push F at the tool: the arm does not move."""
    robot = puma560(tool=(0.0, 0.0, 0.1))
    arm = Simulator(robot)
    arm.set_tool((0.0, 0.0, 0.1))
    force = np.array([0.0, 8.0, -5.0])
    data = robot.model.createData()
    J = pin.computeFrameJacobian(robot.model, data, HOME, robot.tool_frame,
                                 pin.LOCAL_WORLD_ALIGNED)
    arm.apply_force(force)
    for _ in range(500):
        arm.step(holding_torque(robot, HOME) - J[:3].T @ force)
    # Not exactly still: the balancing torque is for the start configuration only.
    assert np.abs(arm.q - HOME).max() < 1e-6
    arm.reset(HOME)
    arm.apply_force(force)
    for _ in range(100):
        arm.step(holding_torque(robot, HOME))
    assert np.abs(arm.q - HOME).max() > 1e-3  # unbalanced, the push moves the arm


def test_friction_dissipates():
    robot = puma560()
    plain, rubbing = Simulator(robot), Simulator(robot, friction=True)
    spin = np.zeros(6)
    spin[0] = 1.0
    for arm in (plain, rubbing):
        arm.reset(HOME, spin)
        for _ in range(200):
            arm.step(holding_torque(robot, arm.q))
    assert plain.dq[0] > 0.9
    # Coulomb (24.7 N m) plus viscous (5.8 N m s) friction stop joint 1 within 0.2 s.
    assert abs(rubbing.dq[0]) < 0.05


def test_a_blown_up_state_is_an_error_that_says_so():
    robot = puma560()
    arm = Simulator(robot)
    with pytest.raises(SimulationError, match="not finite"):
        arm.step(np.array([np.nan, 0, 0, 0, 0, 0]))
    arm = Simulator(robot, max_rate=5.0)
    with pytest.raises(SimulationError, match="blew up at t = "):
        for _ in range(5000):
            arm.step(np.array([0.0, 0.0, 0.0, 24.2, 0.0, 0.0]))
    assert np.all(np.isfinite(arm.q)) and np.all(np.abs(arm.dq) <= 5.0)


@pytest.mark.parametrize("kwargs, words", [
    ({"dt": 0.0}, "dt: expected a finite number > 0"),
    ({"dt": 3e-4, "period": 1e-3}, "period: expected a whole number of integration steps"),
    ({"q0": np.zeros(5)}, "q: expected a vector of 6 numbers"),
    ({"q0": np.radians([0, 45, -180, 0, 120, 0])}, "joint 5 = 2.094 outside"),
])
def test_bad_construction_is_refused(kwargs, words):
    with pytest.raises(ArgumentError) as info:
        Simulator(puma560(), **kwargs)
    assert words in str(info.value)


def test_bad_step_and_force_are_refused():
    arm = Simulator(puma560())
    with pytest.raises(ArgumentError, match="tau: expected a vector of 6 torques"):
        arm.step(np.zeros(3))
    with pytest.raises(ArgumentError, match="force: expected a vector of 3"):
        arm.apply_force([1.0, 2.0])


def test_restore_puts_the_arm_back_as_it_was_at_its_snapshot():
    robot = puma560()
    arm = Simulator(robot)
    snapshot = arm.snapshot()
    home = robot.posture("home")
    pose = arm.tool_pose().translation.copy()
    arm.set_tool((0.0, 0.0, 0.1))
    tool = arm.tool_pose().translation
    arm.add_surface("table", "plane", tool + [0.0, 0.0, 0.001])  # (1 mm into the tool)
    assert arm.contact_force[2] == pytest.approx(50.0, rel=1e-6)  # k = 50 000 N/m
    arm.apply_force((5.0, 0.0, 0.0))
    for _ in range(50):
        arm.step(np.zeros(6))
    assert arm.t > 0.0 and arm.dq.any()
    arm.restore(snapshot, home)
    assert arm.surfaces == [] and not arm.force.any() and not arm.force_sensed.any()
    assert arm.t == 0.0 and np.array_equal(arm.q, home) and not arm.dq.any()
    assert np.allclose(arm.tool_pose().translation, pose, atol=1e-12)  # the tool as it was
    fresh = Simulator(robot)
    for _ in range(20):
        arm.step(np.zeros(6))
        fresh.step(np.zeros(6))
    assert np.array_equal(arm.q, fresh.q)  # the same arm as a new one
