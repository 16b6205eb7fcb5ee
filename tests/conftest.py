"""Shared helpers: poses from joint angles, and a closed loop that records what it did."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from cosmos.control import Gains, OperationalSpaceController, TaskMode
from cosmos.control import orientation as ori
from cosmos.plan.trajectory import CartesianLine
from cosmos.robot import Robot, puma560
from cosmos.servo import ServoLoop
from cosmos.sim import Simulator


@pytest.fixture(scope="session")
def robot() -> Robot:
    return puma560()


def pose_of(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool position (3,) and orientation quaternion (w, x, y, z) at joint angles q."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, dtype=float))
    placement = data.oMf[robot.tool_frame]
    return placement.translation.copy(), ori.quat_from_matrix(placement.rotation)


@dataclass
class Run:
    """What a closed-loop run did, one row per tick."""

    t: np.ndarray
    x: np.ndarray  # tool position (N, 3)
    x_d: np.ndarray  # set-point position (N, 3)
    quat: np.ndarray  # tool orientation (N, 4)
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray  # commanded, before saturation
    error: np.ndarray  # controller's (x - x_d, dtheta) (N, 6)
    capped: np.ndarray
    robot: Robot


def run_line(q_start, p1, q1, duration, *, kp=400.0, kv=None, settle=1.0,
             mode=TaskMode.POSE, feedforward=True, tool=(0.0, 0.0, 0.0),
             dt=5e-4, rate=1000.0, robot=None) -> Run:
    """Servo the PUMA (or ``robot``) from rest at q_start along a straight line to (p1, q1)."""
    robot = puma560(tool) if robot is None else robot
    arm = Simulator(robot, dt=dt, period=1.0 / rate, q0=q_start)
    controller = OperationalSpaceController(robot, Gains(kp, kv))
    controller.set_posture(q_start)
    loop = ServoLoop(controller, arm, rate)
    loop.watch = False  # (the controller's own behaviour: these runs bound joint speeds themselves)
    loop.mode = mode
    p0, q0 = pose_of(robot, q_start)
    if q1 is None:
        q1 = q0
    rows = CartesianLine(p0, q0, p1, q1, duration).samples(rate)
    if not feedforward:
        rows[:, 7:] = 0.0
        rows[:, :7] = rows[-1, :7]
    n = int(round((duration + settle) * rate))
    log = {k: [] for k in ("t", "x", "x_d", "quat", "q", "dq", "tau", "error", "capped")}
    for k in range(n):
        loop.setpoint.cartesian[:] = rows[min(k, len(rows) - 1)]
        log["t"].append(arm.t)
        log["q"].append(arm.q.copy())
        log["dq"].append(arm.dq.copy())
        tau = loop.tick()
        eedp = controller.eedp
        log["x"].append(eedp.position.copy())
        log["x_d"].append(loop.setpoint.position.copy())
        log["quat"].append(ori.quat_from_matrix(eedp.rotation))
        log["tau"].append(tau.copy())
        log["error"].append(controller.error.copy())
        log["capped"].append(eedp.capped)
    arrays = {k: np.array(v) for k, v in log.items()}
    return Run(robot=robot, **arrays)


HOME = np.radians([0.0, 45.0, -180.0, 0.0, 45.0, 0.0])
