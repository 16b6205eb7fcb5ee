"""Obstacle avoidance by potential fields (section 14): every link kept off every obstacle."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from test_programs import lines_starting, run_program

from cosmos.errors import ExecutionError, ProgramErrors
from cosmos.interp.interpreter import Interpreter
from cosmos.lang.compiler import compile_source
from cosmos.session import simulated_loop

SET_UP = """\
TOOL (0, 0, 0.10)
MOVE JOINTS (0, 45, -180, 0, -45, 0) IN 1.5 S
MOVE TO (0.55, -0.20, 0.42) IN 1 S
"""
TARGET = np.array([0.55, 0.20, 0.42])
MOVE = "MOVE TO (0.55, 0.20, 0.42) IN 2 S\n"


class Watch:
    """The smallest clearance over every tick, and where the tool was."""

    def __init__(self) -> None:
        self.clearance = math.inf

    def on_tick(self, loop) -> None:
        c = loop.controller.clearance
        if c == c:
            self.clearance = min(self.clearance, c)


def run(source: str) -> tuple[bool, float, np.ndarray, str]:
    """Compile and run in this process: (completed, least clearance, tool position, error)."""
    plan = compile_source(source, "scene.cos")
    loop = simulated_loop()
    watch = Watch()
    loop.observers.append(watch)
    interpreter = Interpreter(loop, stdout=io.StringIO())
    try:
        interpreter.run(plan)
        completed, message = True, ""
    except ExecutionError as error:
        completed, message = False, error.message
    return completed, watch.clearance, interpreter.here()[0], message


PRIMITIVES = {  # each near the straight path, within its margin (0.10 m) of some link
    "sphere": "AVOID SPHERE it CENTER (0.55, 0.0, 0.62) RADIUS 0.05",  # above the hand
    "cylinder": "AVOID CYLINDER it BASE (0.64, 0.0, 0.0) AXIS (0, 0, 1) RADIUS 0.04 LENGTH 0.8",
    "box": "AVOID BOX it CENTER (0.55, 0.0, 0.30) SIZE (0.3, 0.08, 0.1) RPY (0, 0, 20)",
    "cone": "AVOID CONE it APEX (0.55, 0.0, 0.34) AXIS (0, 0, -1) ANGLE 20 LENGTH 0.2",
    "plane": "AVOID PLANE it THROUGH (0, 0, 1.05) NORMAL (0, 0, -1)",  # a ceiling over the elbow
}


@pytest.mark.parametrize("kind", list(PRIMITIVES))
def test_a_path_that_passes_close_to_each_primitive(kind):
    """The straight path passes within the obstacle's margin; the arm keeps off it, and arrives."""
    completed, clearance, position, message = run(SET_UP + PRIMITIVES[kind] + "\n" + MOVE)
    assert completed, message
    assert 0.0 < clearance < 0.10  # it came within the margin, and never touched
    assert np.linalg.norm(position - TARGET) < 1e-3


def start_configuration() -> np.ndarray:
    """The arm's joint angles after SET_UP."""
    loop = simulated_loop()
    Interpreter(loop, stdout=io.StringIO()).run(compile_source(SET_UP, "set_up.cos"))
    return loop.arm.q.copy()


def clearance_at(q: np.ndarray, source_line: str) -> float:
    """The least clearance of the arm at ``q`` to the obstacle of an AVOID line."""
    plan = compile_source(SET_UP + source_line + "\n", "scene.cos")
    loop = simulated_loop()
    avoid = plan.steps[-1]
    loop.controller.obstacles.add(avoid.name, avoid.obstacle)
    loop.arm.reset(q)
    loop.settle_observation()
    return loop.controller.clearance


def scenes(count: int, seed: int):
    """Random spheres and posts near the path (not head-on), none touching the arm at first."""
    rng = np.random.default_rng(seed)
    q_start = start_configuration()
    made = []
    while len(made) < count:
        side = rng.choice([-1.0, 1.0])
        gap = rng.uniform(0.02, 0.10)  # from the hand's surface to the obstacle's, if straight
        if len(made) % 2 == 0:
            radius = rng.uniform(0.03, 0.07)
            centre = (0.55 + side * (0.04 + radius + gap), rng.uniform(-0.08, 0.08),
                      0.40 + rng.uniform(-0.1, 0.1))
            line = f"AVOID SPHERE it CENTER ({centre[0]:.4f}, {centre[1]:.4f}, {centre[2]:.4f}) " \
                   f"RADIUS {radius:.4f}"
        else:  # a post; beside the forearm (side -1) it is short enough to pass under it
            radius = rng.uniform(0.02, 0.05)
            x = 0.55 + side * (0.04 + radius + gap)
            length = rng.uniform(0.3, 0.9) if side > 0 else rng.uniform(0.2, 0.4)
            line = f"AVOID CYLINDER it BASE ({x:.4f}, {rng.uniform(-0.08, 0.08):.4f}, 0) " \
                   f"AXIS (0, 0, 1) RADIUS {radius:.4f} LENGTH {length:.3f}"
        source = SET_UP + line + "\n" + MOVE
        try:
            compile_source(source, "scene.cos")
        except ProgramErrors:
            continue  # the target within its margin: not a scene of this test
        if clearance_at(q_start, line) < 0.015:
            continue  # in or against the arm where it starts: not a scene of this test
        made.append(source)
    return made


def test_random_spheres_and_posts_near_the_path_are_never_touched(capsys):
    reached, least = 0, math.inf
    sources = scenes(60, seed=11)
    for source in sources:
        completed, clearance, position, message = run(source)
        least = min(least, clearance)
        assert clearance > 0.0, (source, clearance)
        reached += completed and np.linalg.norm(position - TARGET) < 1e-3
    with capsys.disabled():
        print(f"\n  obstacles near the path: {reached} of {len(sources)} placements reached the "
              f"target; least clearance of any link at any tick {least * 1e3:.1f} mm")
    assert reached >= 0.8 * len(sources)


def test_a_moving_ball_pushes_the_holding_arm_aside_without_contact(tmp_path):
    trace, stdout = run_program("moving_obstacle", tmp_path)
    assert "the tool is back at (0.5500, -0.1000, 0.5500)" in stdout
    clearance = trace["clearance"]
    assert np.nanmin(clearance) > 0.0
    wait = trace["line"] == lines_starting("moving_obstacle", "WAIT")[0]
    x = np.column_stack([trace["x"], trace["y"], trace["z"]])[wait]
    assert np.linalg.norm(x - [0.55, -0.10, 0.55], axis=1).max() > 0.02  # it gave way


def test_the_brief_s_post_is_passed(tmp_path):
    trace, stdout = run_program("avoid_cylinder", tmp_path)
    assert np.nanmin(trace["clearance"]) > 0.0
    assert "clear of the post" in stdout


def test_a_table_under_a_descending_move(tmp_path):
    trace, stdout = run_program("table", tmp_path)
    assert "above the table, at (0.5500, 0.1000, 0.3300)" in stdout
    assert np.nanmin(trace["clearance"]) > 0.0


def test_a_wall_that_blocks_the_way_is_a_runtime_error_naming_it():
    source = SET_UP + "AVOID BOX wall CENTER (0.55, 0.0, 0.40) SIZE (0.5, 0.06, 0.5)\n" + MOVE
    completed, clearance, position, message = run(source)
    assert not completed
    assert "the move did not complete in its 2.00 s and 5 s more" in message
    assert "held back by obstacle 'wall'" in message and "mm)" in message
    assert clearance > 0.0  # stopped by the field, not pushed through
    assert position[1] < 0.0  # on the near side of the wall


def test_the_reported_clearance_is_the_exact_least_distance():
    """Near or far, the clearance is the least capsule-to-surface distance, not a bound."""
    import pinocchio as pin

    from cosmos.control import shapes
    from cosmos.control._avoid import nearest_on_segment
    from cosmos.control.setpoint import SetPoint, TaskMode

    loop = simulated_loop()
    controller = loop.controller
    rows = [shapes.obstacle_row("sphere", (0.7, -0.3, 0.6), radius=0.05),
            shapes.obstacle_row("cylinder", (0.3, 0.4, 0.0), radius=0.04, length=0.9),
            shapes.obstacle_row("box", (0.5, 0.2, 1.1), size=(0.2, 0.1, 0.1)),
            shapes.obstacle_row("cone", (0.6, 0.0, 0.3), axis=(0, 0, -1), angle=0.3, length=0.2)]
    for i, row in enumerate(rows):
        controller.obstacles.add(f"o{i}", row)
    rng = np.random.default_rng(5)
    model, data = controller.robot.model, controller.robot.model.createData()
    setpoint = SetPoint(6)
    for _ in range(30):
        q = rng.uniform(controller.robot.lower + 0.3, controller.robot.upper - 0.3)
        controller.command(q, np.zeros(6), setpoint, TaskMode.JOINT)
        pin.framesForwardKinematics(model, data, q)
        truth = min(
            nearest_on_segment(row, data.oMf[model.getFrameId(c.start)].translation,
                               data.oMf[model.getFrameId(c.end)].translation, np.zeros(3))[0]
            - c.radius
            for row in rows for c in controller.robot.spec.capsules if c.protected)
        assert controller.clearance == pytest.approx(truth, abs=1e-9)
