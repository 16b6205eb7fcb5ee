"""Shared helpers: poses from joint angles, and a closed loop that records what it did."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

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


# ---------------------------------------------------------------- numba's cache, warmed once

PROGRAMS = Path(__file__).resolve().parents[1] / "programs"


def _warming_lanes(folder: str) -> list[list[list[str]]]:
    """Commands that between them compile every kernel the suite uses, in three lanes."""
    cosmos = [sys.executable, "-m", "cosmos"]
    poly = os.path.join(folder, "poly.npz")

    def run(program: str, *options: str) -> list[str]:
        return [*cosmos, "run", str(PROGRAMS / program), *options]

    return [
        [[*cosmos, "eedp", "fit", "poly", "--order", "1", "--gravity-order", "1", "--nodes",
          "2", "-o", poly],  # (a coarse fit: only its kernels matter here)
         run("eedp_tour.cos", "--eedp", "poly", "--eedp-file", poly),
         run("orient_free.cos", "--eedp", "poly", "--eedp-file", poly)],
        [run("tour.cos"), run("orient_free.cos"), run("press_push.cos"),
         run("avoid_cylinder.cos"), run("comply_plane.cos")],
        [run("panda_tour.cos", "--robot", "panda"), run("ur5_tour.cos", "--robot", "ur5")],
    ]


def pytest_sessionstart(session: pytest.Session) -> None:
    """Under pytest-xdist, compile the kernels into numba's cache before the workers start.

    On a new install numba compiles each kernel the first time it is called (several minutes
    in all, the servo ticks being large functions), and each worker that calls it first
    compiles it again. Run here once, in lanes side by side (a program each, their outcome
    not looked at: the tests judge the programs), the workers then load every kernel from the
    cache. With the cache already warm this takes the programs' own few seconds.
    """
    config = session.config
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return  # (a worker, or a run without workers: each test compiles what it needs)
    began = time.monotonic()
    with tempfile.TemporaryDirectory() as folder:  # (the cwd too: the installed package runs)
        lanes = [iter(lane) for lane in _warming_lanes(folder)]

        def start(lane: Iterator[list[str]]) -> subprocess.Popen | None:
            command = next(lane, None)
            return None if command is None else subprocess.Popen(
                command, cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

        running = {i: start(lane) for i, lane in enumerate(lanes)}
        deadline = time.monotonic() + 1800.0
        while any(process is not None for process in running.values()):
            time.sleep(0.2)
            for i, process in running.items():
                if process is not None and (process.poll() is not None
                                            or time.monotonic() > deadline):
                    if process.returncode is None:
                        process.kill()
                        process.wait()
                    running[i] = start(lanes[i])
    config.stash[_WARMED] = time.monotonic() - began


_WARMED = pytest.StashKey[float]()


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter,
                            config: pytest.Config) -> None:
    """Say how long the warming took: pytest's own time of the session leaves it out."""
    if _WARMED in config.stash:
        terminalreporter.write_line(f"numba's kernels compiled into its cache before the "
                                    f"tests (pytest_sessionstart): {config.stash[_WARMED]:.0f} s")
