"""The PUMA 560 model against the published parameters and reference values (puma560.md)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from cosmos.errors import ArgumentError, CosmosError
from cosmos.robot import puma560

HOME = np.radians([0.0, 45.0, -180.0, 0.0, 45.0, 0.0])

# Reference values of puma560.md, at home, rotor inertia included.
GRAVITY_TORQUE = np.array([0.0, 31.6399, 6.0351, 0.0, 0.0283, 0.0])
A_DIAGONAL = np.array([3.6594, 4.4137, 0.9378, 0.1925, 0.1713, 0.1941])
LAMBDA_DIAGONAL = np.array([17.2954, 12.1909, 13.3348, 0.1941, 0.1713, 0.5791])
def close_relative(value, reference, rel=1e-3):
    """Within 1e-3 relative, or within the rounding of the 4-decimal reference (0.5e-4)."""
    value, reference = np.asarray(value), np.asarray(reference)
    return np.all(np.abs(value - reference) <= np.maximum(rel * np.abs(reference), 0.5e-4))


def test_flange_at_home_matches_the_published_position():
    robot = puma560()
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, HOME)
    flange = data.oMf[robot.flange_frame]
    assert np.allclose(flange.translation, [0.5963, -0.1501, 0.6575], atol=1e-4)
    assert np.allclose(flange.rotation[:, 2], [1.0, 0.0, 0.0], atol=1e-9)  # z along base +x


def test_pinocchio_model_agrees_with_the_table_s_dh_products_everywhere():
    robot = puma560()
    data = robot.model.createData()
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.uniform(robot.lower, robot.upper)
        pin.framesForwardKinematics(robot.model, data, q)
        expected = robot.spec.flange_transform(q)
        assert np.allclose(data.oMf[robot.flange_frame].homogeneous, expected, atol=1e-12)


def test_the_compiler_s_table_is_the_spec_s_without_numpy():
    # The kinematics the compiler reads (tuples, read from the table without numpy) are the
    # arrays of the spec, exactly; its DH product is Pinocchio's forward kinematics.
    from cosmos.robot.spec import puma560_kinematics

    robot = puma560()
    table = puma560_kinematics()
    assert table == robot.spec.kinematics
    assert table.lower == tuple(robot.spec.lower) and table.upper == tuple(robot.spec.upper)
    assert table.posture("home") == tuple(robot.spec.posture("home"))
    assert table.dh == robot.spec.dh and table.capsules == robot.spec.capsules
    data = robot.model.createData()
    rng = np.random.default_rng(2)
    for _ in range(50):
        q = rng.uniform(robot.lower, robot.upper)
        pin.framesForwardKinematics(robot.model, data, q)
        expected = data.oMf[robot.flange_frame].homogeneous
        assert np.allclose(table.flange_transform(tuple(q)), expected, rtol=0.0, atol=1e-12)
    with pytest.raises(ArgumentError, match="posture"):
        table.posture("nowhere")


def test_gravity_torque_at_home_matches_the_reference():
    robot = puma560()
    g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), HOME)
    assert close_relative(g, GRAVITY_TORQUE), g


def test_mass_matrix_diagonal_at_home_matches_the_reference():
    robot = puma560()
    A = pin.crba(robot.model, robot.model.createData(), HOME)
    assert close_relative(np.diag(A), A_DIAGONAL), np.diag(A)


def test_task_inertia_diagonal_at_home_matches_the_reference():
    robot = puma560()
    data = robot.model.createData()
    A = pin.crba(robot.model, data, HOME)
    J = pin.computeFrameJacobian(robot.model, data, HOME, robot.flange_frame,
                                 pin.LOCAL_WORLD_ALIGNED)
    Lambda = np.linalg.inv(J @ np.linalg.solve(A, J.T))
    assert close_relative(np.diag(Lambda), LAMBDA_DIAGONAL), np.diag(Lambda)


def test_rotor_inertia_is_the_armature():
    robot = puma560()
    assert robot.model.armature[0] == pytest.approx(200e-6 * 62.6111**2, rel=1e-12)
    assert robot.model.armature[0] == pytest.approx(0.7840, abs=1e-4)
    assert robot.model.armature[5] == pytest.approx(33e-6 * 76.686**2, rel=1e-12)


def test_limits_postures_and_friction_come_from_the_table():
    robot = puma560()
    assert np.allclose(np.degrees(robot.lower), [-160, -45, -225, -110, -100, -266])
    assert np.allclose(np.degrees(robot.upper), [160, 225, 45, 170, 100, 266])
    assert np.allclose(robot.model.lowerPositionLimit, robot.lower)
    assert np.allclose(robot.torque_limit, [97.6, 186.4, 89.4, 24.2, 20.1, 21.3])
    assert np.allclose(robot.model.effortLimit, robot.torque_limit)
    # Joint speed limits (Lin, Chang and Luh 1983), where Pinocchio keeps them too.
    assert np.allclose(np.degrees(robot.speed_limit), [100, 95, 100, 150, 130, 110])
    assert np.allclose(robot.model.velocityLimit, robot.speed_limit)
    assert np.allclose(robot.copy().model.velocityLimit, robot.speed_limit)
    assert np.allclose(np.degrees(robot.posture("ready")), [0, 90, -90, 0, 0, 0])
    assert np.allclose(robot.viscous_friction[0], 1.48e-3 * 62.6111**2)
    assert np.allclose(robot.coulomb_friction[0], [0.395 * 62.6111, -0.435 * 62.6111])


def test_link_frames_are_the_dh_frames():
    robot = puma560()
    data = robot.model.createData()
    q = np.radians([10, 20, -30, 40, -50, 60])
    pin.framesForwardKinematics(robot.model, data, q)
    for i in range(1, 7):
        partial = dataclasses.replace(robot.spec, dh=robot.spec.dh[:i])
        frame = robot.model.getFrameId(f"link{i}")
        assert np.allclose(data.oMf[frame].homogeneous, partial.flange_transform(q[:i]),
                           atol=1e-12)


def test_tool_point_is_offset_in_the_flange_frame():
    robot = puma560(tool=(0.0, 0.0, 0.1))
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, HOME)
    flange, tool = data.oMf[robot.flange_frame], data.oMf[robot.tool_frame]
    assert np.allclose(tool.translation, flange.translation + 0.1 * flange.rotation[:, 2])
    robot.set_tool((0.02, 0.0, 0.0))
    pin.framesForwardKinematics(robot.model, data, HOME)
    assert np.allclose(data.oMf[robot.tool_frame].translation,
                       flange.translation + 0.02 * flange.rotation[:, 0])
    assert np.allclose(robot.tool_offset, [0.02, 0.0, 0.0])


def test_copies_are_independent():
    robot = puma560()
    other = robot.copy()
    other.set_tool((0.0, 0.0, 0.2))
    assert np.allclose(robot.tool_offset, 0.0)
    assert np.allclose(other.tool_offset, [0.0, 0.0, 0.2])


def test_jacobian_matches_finite_differences_of_the_forward_kinematics():
    robot = puma560(tool=(0.03, -0.02, 0.1))
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(2)
    eps = 1e-6
    for _ in range(10):
        q = rng.uniform(robot.lower + 0.1, robot.upper - 0.1)
        J = pin.computeFrameJacobian(model, data, q, robot.tool_frame, pin.LOCAL_WORLD_ALIGNED)
        numeric = np.zeros((6, 6))
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = eps
            pin.framesForwardKinematics(model, data, q + dq)
            plus = data.oMf[robot.tool_frame].copy()
            pin.framesForwardKinematics(model, data, q - dq)
            minus = data.oMf[robot.tool_frame].copy()
            numeric[:3, i] = (plus.translation - minus.translation) / (2 * eps)
            numeric[3:, i] = pin.log3(plus.rotation @ minus.rotation.T) / (2 * eps)
        assert np.allclose(J, numeric, atol=1e-7)


@pytest.mark.parametrize("bad, words", [
    ([0.0] * 5, "vector of 6"),
    ([0.0, np.nan, 0, 0, 0, 0], "finite"),
    ([3.0, 0, 0, 0, 0, 0], "joint 1 = 3 outside"),
    ("home", "vector of 6"),
])
def test_bad_configurations_name_the_argument(bad, words):
    robot = puma560()
    with pytest.raises(ArgumentError) as info:
        robot.check_configuration(bad, "q")
    assert str(info.value).startswith("q: ")
    assert words in str(info.value)
    assert isinstance(info.value, CosmosError)


def test_unknown_posture_lists_the_known_ones():
    with pytest.raises(ArgumentError, match="one of home, ready, stretched, zero"):
        puma560().posture("hom")


def test_bad_tool_offset_is_refused():
    with pytest.raises(ArgumentError, match="tool offset"):
        puma560(tool=(0.0, 0.1))


def test_a_table_without_speed_limits_has_none():
    from cosmos.robot import load_spec, puma560_spec

    spec = puma560_spec()
    table = {"name": "arm", "gravity": [0, 0, -9.81], "postures": {},
             "joint": [{"d": d, "a": a, "alpha_deg": np.degrees(alpha), "limits_deg": [-90, 90],
                        "torque_limit": 10.0, "mass": 1.0, "com": [0, 0, 0],
                        "inertia": [1, 1, 1], "Jm": 0.0, "G": 1.0, "B": 0.0, "Tc": [0, 0]}
                       for d, a, alpha in spec.dh]}
    assert np.all(np.isinf(load_spec(table).speed_limit))


def test_a_straight_line_through_the_shoulder_axis_is_refused_by_one_test():
    from cosmos.robot.spec import puma560_spec
    from cosmos.robot.workspace import Workspace

    workspace = Workspace.of(puma560_spec())
    no_tool = np.zeros(3)
    across = workspace.line_problem(np.array([0.35, 0.35, 0.5]), np.array([-0.35, -0.35, 0.5]),
                                    no_tool)
    assert across == ("the straight line to (-0.350, -0.350, 0.500) passes 0.000 m from the "
                      "axis of joint 1, where the arm cannot reach (its shoulder offset is "
                      "0.150 m); add a VIA point around it")
    # 0.14 m from the axis at its nearest: inside d3 = 0.150 m, unless a tool of 2 cm gives
    # the wrist the room (the test is d3 - |tool|).
    start, goal = np.array([0.14, 0.4, 0.5]), np.array([0.14, -0.4, 0.5])
    assert "passes 0.140 m" in workspace.line_problem(start, goal, no_tool)
    assert workspace.line_problem(start, goal, np.array([0.0, 0.0, 0.02])) is None
    # Nearest at an end (checked as a target), vertical, or not finite: not this test's.
    assert workspace.line_problem(start, np.array([0.14, 0.1, 0.5]), no_tool) is None
    assert workspace.line_problem(start, start + [0, 0, 0.2], no_tool) is None
    assert workspace.line_problem(start, np.array([1e200, 1e200, 0.5]), no_tool) is None


def test_a_target_at_1e155_is_out_of_reach_not_an_overflow():
    from cosmos.robot.spec import puma560_spec
    from cosmos.robot.workspace import Workspace

    problem = Workspace.of(puma560_spec()).wrist_problem(np.array([1e155, 0.0, 0.5]))
    assert problem is not None and "beyond the arm's reach of 0.864 m" in problem
