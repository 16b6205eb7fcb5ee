"""Euler parameters: conversions, the angular error vector, and shortest arcs."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cosmos.control import orientation as ori
from cosmos.errors import ArgumentError


def random_rotations(count, seed=0):
    rng = np.random.default_rng(seed)
    return [pin.exp3(rng.normal(size=3) * 1.5) for _ in range(count)]


def test_matrix_and_quaternion_round_trip():
    for R in random_rotations(50):
        q = ori.quat_from_matrix(R)
        assert q[0] >= 0.0
        assert np.isclose(np.linalg.norm(q), 1.0)
        assert np.allclose(ori.matrix_from_quat(q), R, atol=1e-12)


def test_rpy_follows_the_urdf_convention():
    roll, pitch, yaw = np.radians([30.0, -20.0, 110.0])
    rotate = pin.utils.rotate
    expected = rotate("z", yaw) @ rotate("y", pitch) @ rotate("x", roll)
    assert np.allclose(ori.matrix_from_quat(ori.quat_from_rpy(roll, pitch, yaw)), expected)
    assert np.allclose(ori.rpy_from_quat(ori.quat_from_rpy(roll, pitch, yaw)), [roll, pitch, yaw])


def test_error_vector_is_the_rotation_from_desired_to_current():
    for R_d in random_rotations(20, seed=1):
        rotvec = np.array([0.3, -1.1, 2.0])  # 2.3 rad, beyond a quarter turn
        R = pin.exp3(rotvec) @ R_d
        error = ori.orientation_error(ori.quat_from_matrix(R), ori.quat_from_matrix(R_d))
        assert np.allclose(error, rotvec, atol=1e-10)


def test_error_takes_the_shortest_arc_and_ignores_the_quaternion_sign():
    q_d = ori.quat_from_axis_angle([0, 0, 1], 0.0)
    q = ori.quat_from_axis_angle([0, 0, 1], np.radians(350.0))  # 10 degrees the other way
    assert np.allclose(ori.orientation_error(q, q_d), [0, 0, -np.radians(10.0)])
    assert np.allclose(ori.orientation_error(-q, q_d), [0, 0, -np.radians(10.0)])


def test_no_orientation_is_a_singularity_of_representation():
    # Gimbal-lock orientations of Euler angles (pitch = +-90 deg) behave like any other.
    for pitch in (np.pi / 2, -np.pi / 2):
        q = ori.quat_from_rpy(0.4, pitch, -0.7)
        small = ori.quat_multiply(ori.quat_from_rotation_vector([1e-4, -2e-4, 3e-4]), q)
        assert np.allclose(ori.orientation_error(small, q), [1e-4, -2e-4, 3e-4], atol=1e-12)


def test_zero_length_axis_and_quaternion_are_refused():
    with pytest.raises(ArgumentError, match="axis: expected a direction of non-zero length"):
        ori.quat_from_axis_angle([0, 0, 0], 1.0)
    with pytest.raises(ArgumentError, match="quaternion"):
        ori.normalize_quat([0, 0, 0, 0])
    with pytest.raises(ArgumentError, match="finite"):
        ori.normalize_quat([1, np.nan, 0, 0])


def rotation_angle(q_a, q_b):
    return float(np.linalg.norm(ori.orientation_error(np.asarray(q_a), np.asarray(q_b))))


def test_rpy_at_gimbal_lock_is_canonical_roll_zero_and_the_yaw_carries_the_turn():
    for pitch, combined in ((90.0, lambda r, y: y - r), (-90.0, lambda r, y: y + r)):
        for roll, yaw in ((23.05, 23.05), (10.0, 30.0), (-120.0, 75.0)):
            for off in (0.0, 1e-4, 5e-4):  # [deg] from the lock: the servo holds it to 1e-4
                sign = 1.0 if pitch > 0 else -1.0
                q = ori.quat_from_rpy(*np.radians([roll, pitch - sign * off, yaw]))
                rpy = np.degrees(ori.rpy_from_quat(q))
                expected = (combined(roll, yaw) + 180.0) % 360.0 - 180.0
                assert rpy[0] == 0.0 and rpy[1] == pitch
                assert abs((rpy[2] - expected + 180.0) % 360.0 - 180.0) < 1e-3
                assert rotation_angle(ori.quat_from_rpy(*np.radians(rpy)), q) < 2e-5


def test_rpy_away_from_the_lock_is_exact():
    for pitch in (89.99, 45.0, -89.99):
        q = ori.quat_from_rpy(*np.radians([23.05, pitch, 40.0]))
        assert np.allclose(np.degrees(ori.rpy_from_quat(q)), [23.05, pitch, 40.0], atol=1e-6)


def test_print_shows_the_home_pose_canonically_and_never_negative_zero():
    from cosmos.interp.interpreter import format_value
    from cosmos.plan.plan import Pose

    position = np.array([0.5963, -0.1501, 0.6575])
    held = ori.quat_from_rpy(*np.radians([23.05, 90.0 - 1e-4, 23.05]))  # as the issue saw it
    assert format_value(Pose(position, held)) == \
        "(0.5963, -0.1501, 0.6575) RPY (0.0000, 90.0000, 0.0000)"
    assert format_value(Pose(position, ori.quat_from_rpy(0, np.pi / 2, -3.5e-17))) == \
        "(0.5963, -0.1501, 0.6575) RPY (0.0000, 90.0000, 0.0000)"
    assert format_value(np.array([-1e-9, -0.0, -0.00004])) == "(0.0000, 0.0000, 0.0000)"
    assert format_value(np.array([-0.00005001, 1e12, -2e9])) == \
        "(-0.0001, 1.0000e+12, -2.0000e+09)"
    assert format_value(-0.0) == "0" and format_value(-1e-20) == "-1e-20"
    flipped = ori.quat_from_rpy(np.pi, 0.0, 0.0)
    for q in (flipped, -flipped, ori.quat_from_matrix(np.diag([1.0, -1.0, -1.0]))):
        assert format_value(Pose(position, q)).endswith("RPY (180.0000, 0.0000, 0.0000)")


def test_the_compiler_s_tuple_arithmetic_agrees_with_the_arrays():
    # cosmos.lang.vectors does on tuples, for the compiler, what this module does on arrays.
    from cosmos.lang import vectors as V

    rng = np.random.default_rng(7)
    for R in random_rotations(200, seed=5):
        q = ori.quat_from_matrix(R)
        assert np.allclose(V.quat_from_matrix(R.tolist()), q, rtol=0.0, atol=1e-15)
        assert np.allclose(V.matrix_from_quat(tuple(q)), ori.matrix_from_quat(q), rtol=0.0,
                           atol=1e-15)
        roll, pitch, yaw = rng.uniform(-4.0, 4.0, 3)
        assert np.allclose(V.quat_from_rpy(roll, pitch, yaw), ori.quat_from_rpy(roll, pitch, yaw),
                           rtol=0.0, atol=1e-15)
        v = rng.normal(size=3) * 10.0 ** rng.integers(-300, 300)
        assert V.norm(tuple(v)) == pytest.approx(np.linalg.norm(v / abs(v).max()) * abs(v).max(),
                                                 rel=1e-15)
        scaled = v / abs(v).max()
        assert np.allclose(V.unit(tuple(v)), scaled / np.linalg.norm(scaled), rtol=0.0,
                           atol=1e-15)
        assert np.allclose(V.matrix_vector(R.tolist(), (1.0, 2.0, 3.0)), R @ [1.0, 2.0, 3.0],
                           rtol=0.0, atol=1e-14)
    # At each of Shepperd's four branches, and at a half turn (w = 0).
    for R in [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]),
              np.diag([-1.0, -1.0, 1.0])]:
        assert np.array_equal(V.quat_from_matrix(R.tolist()), ori.quat_from_matrix(R))
