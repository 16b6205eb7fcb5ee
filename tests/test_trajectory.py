"""Set-point generation: straight lines with a quintic profile, orientation on the shortest arc."""

from __future__ import annotations

import numpy as np
import pytest

from cosmos.control import orientation as ori
from cosmos.control import setpoint as sp
from cosmos.errors import ArgumentError
from cosmos.plan.trajectory import CartesianLine, JointMove, quintic


def test_quintic_has_zero_rate_and_acceleration_at_both_ends():
    s, ds, dds = quintic(np.array([0.0, 1.0]))
    assert np.allclose(s, [0, 1]) and np.allclose(ds, 0) and np.allclose(dds, 0)
    tau = np.linspace(0, 1, 10001)
    s, ds, dds = quintic(tau)
    assert np.allclose(np.gradient(s, tau)[1:-1], ds[1:-1], atol=1e-6)
    assert np.allclose(np.gradient(ds, tau)[1:-1], dds[1:-1], atol=1e-5)
    assert np.all(np.diff(s) >= 0)


def make_line(duration=2.0):
    q0 = ori.quat_from_rpy(np.pi, 0.0, 0.0)
    q1 = ori.quat_from_rpy(np.pi, 0.3, 0.5)
    return CartesianLine([0.5, 0.0, 0.4], q0, [0.4, 0.2, 0.3], q1, duration), q0, q1


def test_line_is_straight_and_ends_at_rest_on_target():
    line, q0, q1 = make_line()
    rows = line.samples(1000.0)
    assert len(rows) == 2001
    p = rows[:, sp.POSITION]
    direction = (line.p1 - line.p0) / np.linalg.norm(line.p1 - line.p0)
    offsets = p - line.p0
    off_line = offsets - np.outer(offsets @ direction, direction)
    assert np.abs(off_line).max() < 1e-12
    assert np.allclose(p[-1], line.p1) and np.allclose(rows[-1, sp.VELOCITY], 0)
    assert np.allclose(rows[[0, -1]][:, sp.ACCELERATION], 0)
    assert np.allclose(ori.orientation_error(rows[-1, sp.ORIENTATION], q1), 0, atol=1e-12)


def test_rates_are_the_derivatives_of_the_set_point():
    line, _, _ = make_line()
    t = np.linspace(0, 2, 20001)
    rows = line.at(t)
    dt = t[1] - t[0]
    assert np.allclose(np.gradient(rows[:, sp.POSITION], dt, axis=0)[1:-1],
                       rows[1:-1, sp.VELOCITY], atol=1e-6)
    assert np.allclose(np.gradient(rows[:, sp.VELOCITY], dt, axis=0)[1:-1],
                       rows[1:-1, sp.ACCELERATION], atol=1e-5)
    # Angular velocity: the rotation between successive set-points, over dt.
    quats = rows[:, sp.ORIENTATION]
    omega = np.array([ori.orientation_error(quats[i + 1], quats[i]) / dt
                      for i in range(0, len(t) - 1, 500)])
    mid = 0.5 * (rows[:-1:500, sp.ANGULAR_VELOCITY] + rows[1::500, sp.ANGULAR_VELOCITY])
    assert np.allclose(omega, mid, atol=1e-6)


def test_orientation_turns_on_the_shortest_arc():
    q0 = ori.quat_from_axis_angle([0, 0, 1], 0.0)
    q1 = -ori.quat_from_axis_angle([0, 0, 1], np.radians(340.0))  # same as -20 deg, sign flipped
    line = CartesianLine([0.5, 0, 0.4], q0, [0.5, 0, 0.4], q1, 1.0)
    assert np.allclose(line.rotation, [0, 0, -np.radians(20.0)])


def test_bad_moves_are_refused():
    with pytest.raises(ArgumentError, match="duration"):
        CartesianLine([0, 0, 0], [1, 0, 0, 0], [1, 0, 0], [1, 0, 0, 0], 0.0)
    with pytest.raises(ArgumentError, match="p1"):
        CartesianLine([0, 0, 0], [1, 0, 0, 0], [1, 0], [1, 0, 0, 0], 1.0)


def test_joint_move_is_quintic_in_each_joint():
    move = JointMove(np.zeros(6), np.ones(6), 2.0)
    samples = move.samples(100.0)
    assert np.allclose(samples[0, 0], 0) and np.allclose(samples[-1, 0], 1)
    assert np.allclose(samples[[0, -1], 1], 0) and np.allclose(samples[[0, -1], 2], 0)
    assert np.isclose(samples[100, 1, 0], 30 * 0.25 * 0.25 / 2.0)  # mid-move rate
