"""The composition root: a simulated PUMA 560, its controller and the servo loop, wired up.

Everything that runs programs (the command line, the REPL, the tests, the benchmarks)
builds its arm here, so there is one place that says what a run is made of.
"""

from __future__ import annotations

import math

from cosmos import _checks
from cosmos.control import OperationalSpaceController
from cosmos.robot import Robot, puma560
from cosmos.servo import ServoLoop
from cosmos.sim import Simulator

#: The simulator's largest integration step [s]; each servo period is cut into equal steps.
MAX_STEP = 5e-4


def simulated_loop(rate: float = 1000.0, robot: Robot | None = None, *,
                   max_step: float = MAX_STEP, friction: bool = False) -> ServoLoop:
    """A servo loop at ``rate`` [Hz] driving a simulated arm at rest in its home posture.

    The integration step is the largest that divides the servo period and is no more than
    ``max_step`` [s].
    """
    rate = _checks.positive("servo rate", rate)
    robot = robot if robot is not None else puma560()
    period = 1.0 / rate
    steps = max(1, math.ceil(period / max_step - 1e-9))
    arm = Simulator(robot, dt=period / steps, period=period, friction=friction)
    return ServoLoop(OperationalSpaceController(robot), arm, rate)
