"""Contact in the simulator: surfaces, the wrist force sensor, links into surfaces, the trace.

The controller here is the plain motion controller with its default gains (no force law):
a position set-point below a surface presses on it through the controller's stiffness.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.image import imread

from cosmos.control import OperationalSpaceController, TaskMode
from cosmos.control import orientation as ori
from cosmos.errors import ArgumentError
from cosmos.observers.trace import Trace, read_trace
from cosmos.plot import plot_trace
from cosmos.robot import puma560
from cosmos.servo import ProtectiveStop, ServoLoop
from cosmos.sim import Simulator

TOOL = (0.0, 0.0, 0.10)  # a tool 10 cm out of the flange (the wrist stays clear of the table)
DOWN = np.radians([0.0, 45.0, -180.0, 0.0, -45.0, 0.0])  # the tool pointing down


def pressing_loop(tool=TOOL, q0=DOWN) -> tuple[ServoLoop, Simulator]:
    """A servo loop (default gains) holding the tool where it is, pointing down."""
    robot = puma560()
    controller = OperationalSpaceController(robot)
    arm = Simulator(robot)
    controller.set_tool(tool)
    arm.set_tool(tool)
    arm.reset(q0)
    loop = ServoLoop(controller, arm)
    pose = arm.tool_pose()
    loop.setpoint.hold(pose.translation, ori.quat_from_matrix(pose.rotation))
    loop.mode = TaskMode.POSE
    return loop, arm


def tool_point(arm: Simulator) -> np.ndarray:
    return arm.tool_pose().translation.copy()


def descend(loop: ServoLoop, arm: Simulator, stop_z: float, seconds: float,
            speed: float = 0.02) -> dict[str, np.ndarray]:
    """Bring the set-point down at ``speed`` [m/s] to ``stop_z`` and hold; record each tick."""
    start = loop.setpoint.cartesian[2]
    record: dict[str, list] = {"z": [], "contact": [], "sensed": [], "t": []}
    for k in range(round(seconds * 1000)):
        loop.setpoint.cartesian[2] = max(start - speed * k * 1e-3, stop_z)
        loop.tick()
        record["t"].append(arm.t)
        record["z"].append(tool_point(arm)[2])
        record["contact"].append(arm.contact_force.copy())
        record["sensed"].append(arm.force_sensed.copy())
    return {key: np.array(value) for key, value in record.items()}


# -- static penetration and the sensor -------------------------------------------------------


def test_pressing_on_a_table_settles_at_k_times_depth_and_the_sensor_reads_plus_z():
    loop, arm = pressing_loop()
    z_table = tool_point(arm)[2] - 0.002
    arm.add_surface("table", "plane", (0.0, 0.0, z_table), normal=(0, 0, 1))
    run = descend(loop, arm, z_table - 0.004, 1.5)
    depth = z_table - run["z"][-1]
    force = run["contact"][-1]
    assert 1e-5 < depth < 1e-3
    assert force[2] == pytest.approx(50_000.0 * depth, rel=0.01)
    assert math.hypot(force[0], force[1]) <= 0.3 * force[2]  # (friction holds what it can)
    assert np.allclose(run["sensed"][-1], force)  # contact only: the sensor reads it
    assert run["sensed"][-1][2] > 5.0  # pressing down on a table reads +z
    assert loop.controller.force_sensed is arm.force_sensed  # handed over with the state
    assert arm.touching() == ["table"] and arm.touching(threshold=2.0) == ["table"]
    assert arm.surface_force[0] == pytest.approx(np.linalg.norm(force))
    assert arm.collision is None


def test_the_sensor_adds_the_push_to_the_contact():
    loop, arm = pressing_loop()
    z_table = tool_point(arm)[2] - 0.002
    arm.add_surface("table", "plane", (0.0, 0.0, z_table), normal=(0, 0, 1))
    descend(loop, arm, z_table - 0.004, 1.0)
    arm.apply_force((3.0, 0.0, -4.0))
    assert np.allclose(arm.force_sensed, arm.contact_force + [3.0, 0.0, -4.0])
    loop.tick()
    assert np.allclose(arm.force_sensed, arm.contact_force + [3.0, 0.0, -4.0])
    arm.apply_force((0.0, 0.0, 0.0))
    assert np.allclose(arm.force_sensed, arm.contact_force)


def test_without_surfaces_the_sensor_reads_the_push_alone():
    loop, arm = pressing_loop()
    arm.apply_force((0.0, 2.0, 0.0))
    for _ in range(20):
        loop.tick()
    assert np.array_equal(arm.force_sensed, [0.0, 2.0, 0.0])
    assert not arm.contact_force.any()
    assert arm.touching() == []



def test_the_force_is_the_state_s_while_the_tool_sinks_and_slides():
    """The kernel carries the tool from the last dynamics' kinematics to the state: exact to
    well under a micrometre at these speeds (the force to 0.01 N at 50 000 N/m)."""
    loop, arm = pressing_loop()
    z_table = tool_point(arm)[2] - 0.002
    arm.add_surface("table", "plane", (0.0, 0.0, z_table), normal=(0, 0, 1), friction=0.0)
    damper = arm.surface("table")[-3]  # (its row: the shape, then k, c, mu, the force)
    x0 = loop.setpoint.cartesian[0]
    compared = 0
    for k in range(1500):  # down at 20 mm/s to 4 mm under it, then 5 cm along x at 0.1 m/s
        loop.setpoint.cartesian[2] = max(z_table + 0.002 - 0.02 * k * 1e-3, z_table - 0.004)
        loop.setpoint.cartesian[0] = x0 + 0.1 * max(k - 800, 0) * 1e-3 if k < 1300 else \
            x0 + 0.05
        loop.tick()
        depth = z_table - tool_point(arm)[2]  # (Pinocchio's kinematics at the state)
        sinking = -arm.tool_velocity()[2]
        expected = max(50_000.0 * depth + damper * sinking, 0.0) if depth > 0.0 else 0.0
        assert arm.contact_force[2] == pytest.approx(expected, abs=0.01)
        compared += expected > 5.0
    assert compared > 1000  # (pressed through most of it, sliding in 500 ticks)


# -- stability against stiff surfaces --------------------------------------------------------


@pytest.mark.parametrize("stiffness", [5e3, 5e4, 2e5])
def test_a_tool_brought_down_at_20_mm_s_comes_to_rest_without_bouncing(stiffness):
    loop, arm = pressing_loop()
    assert arm.dt == 5e-4 and arm.period == 1e-3  # the default integration step
    z_table = tool_point(arm)[2] - 0.005
    arm.add_surface("table", "plane", (0.0, 0.0, z_table), normal=(0, 0, 1),
                    stiffness=stiffness)
    run = descend(loop, arm, z_table - 0.003, 1.5)
    normal = run["contact"][:, 2]
    assert np.all(normal >= 0.0)  # only pushing
    first = int(np.argmax(normal > 0.0))
    assert 0.25 < run["t"][first] < 0.4  # 5 mm at 20 mm/s, the tool 2 mm behind its set-point
    assert np.all(normal[first:] > 0.0)  # never lost once touched: no bounce
    settled = normal[-500:]  # the last 0.5 s: a slow drift (the controller settling), no ring
    assert np.max(np.abs(np.diff(settled))) < 1e-3 * settled.mean()
    creep = np.abs(np.diff(run["z"][-500:]))  # [m per tick]: below 0.2 mm/s, and slowing
    assert creep.max() < 2e-7 and creep[-1] < 0.6 * creep[0] + 1e-9
    assert abs(settled[-1] - settled[0]) < 0.1 * settled.mean()
    assert normal.max() < 2.5 * settled.mean() + 10.0  # (the impact's peak, bounded)
    # The settled force is the controller's pull: K_p Lambda (x - x_d) against k depth.
    depth = z_table - run["z"][-1]
    assert settled[-1] == pytest.approx(stiffness * depth, rel=0.01)


def test_the_explicit_step_is_far_inside_its_stability_limit_at_the_stiffest_surface():
    """sqrt(k / m_ref) T, with m_ref the tool point's lightest effective mass, against 2."""
    _, arm = pressing_loop()
    omega = math.sqrt(2e5 / arm.contact_mass)
    assert 1.0 < arm.contact_mass < 20.0
    assert omega * arm.period < 0.5  # (the symplectic Euler step's limit is 2)


# -- friction --------------------------------------------------------------------------------


def drag(friction: float, speed: float = 0.05) -> dict[str, np.ndarray]:
    """Press on a table, then drag the set-point along x at ``speed`` [m/s] for 0.4 s."""
    loop, arm = pressing_loop()
    z_table = tool_point(arm)[2] - 0.002
    arm.add_surface("table", "plane", (0.0, 0.0, z_table), normal=(0, 0, 1),
                    friction=friction)
    descend(loop, arm, z_table - 0.004, 0.8)
    x0 = loop.setpoint.cartesian[0]
    forces, velocities = [], []
    for k in range(400):
        loop.setpoint.cartesian[0] = x0 + speed * k * 1e-3
        loop.tick()
        forces.append(arm.contact_force.copy())
        velocities.append(arm.tool_velocity()[:3].copy())
    return {"force": np.array(forces), "v": np.array(velocities)}


def test_friction_is_at_most_mu_n_and_opposes_the_sliding():
    run = drag(0.3)
    force, v = run["force"], run["v"]
    N = force[:, 2]
    tangential = force[:, :2]
    sliding = np.hypot(v[:, 0], v[:, 1])
    assert np.all(N > 1.0)  # pressed throughout
    assert np.all(np.hypot(*tangential.T) <= 0.3 * N * (1.0 + 1e-9))
    moving = sliding > 0.01
    assert moving.sum() > 200
    along = np.sum(tangential[moving] * v[moving, :2], axis=1) / sliding[moving]
    assert np.all(along < 0.0)  # against the sliding velocity
    # Sliding well above the regularisation: the full Coulomb force, mu N.
    assert np.allclose(-along, 0.3 * N[moving], rtol=0.01)


def test_no_friction_gives_no_tangential_force():
    run = drag(0.0)
    force = run["force"]
    assert np.all(force[:, 2] > 1.0)
    assert np.max(np.hypot(force[:, 0], force[:, 1])) < 1e-9


# -- the normal of boxes and spheres ---------------------------------------------------------


def at_rest() -> tuple[Simulator, np.ndarray]:
    arm = Simulator(puma560())
    arm.set_tool(TOOL)
    arm.reset(DOWN)
    return arm, tool_point(arm)


@pytest.mark.parametrize("direction", [(0, 0, 1), (1, 0, 0), (0.3, -0.5, 0.8), (-1, -1, -1)])
def test_a_sphere_pushes_along_its_radius(direction):
    arm, p = at_rest()
    u = np.array(direction, float) / np.linalg.norm(direction)
    radius, depth = 0.05, 0.002
    arm.add_surface("ball", "sphere", p - (radius - depth) * u, radius=radius,
                    stiffness=1e5)
    force = arm.contact_force
    assert np.allclose(force / np.linalg.norm(force), u, atol=1e-9)
    assert np.linalg.norm(force) == pytest.approx(1e5 * depth, rel=1e-6)


def rotation_z(degrees: float) -> np.ndarray:
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize(("inside", "face"), [
    ((0.001, 0.030, 0.030), 0),  # near the middle of the +x face: its normal
    ((0.001, 0.003, 0.030), 0),  # near the edge of the +x and +y faces, nearer +x
    ((0.004, 0.002, 0.030), 1),  # the same edge, nearer +y
    ((0.003, 0.002, 0.001), 2),  # near the corner: the +z face is nearest
])
def test_a_box_pushes_along_the_normal_of_the_nearest_face_edges_and_corners_too(inside, face):
    """``inside``: how deep the tool point is inside each of the +x, +y, +z faces [m]."""
    arm, p = at_rest()
    R = rotation_z(30.0)
    half = np.array([0.05, 0.04, 0.06])
    centre = p - R @ (half - np.array(inside))
    arm.add_surface("block", "box", centre, size=2 * half, rotation=R, stiffness=1e5)
    force = arm.contact_force
    assert np.allclose(force / np.linalg.norm(force), R[:, face], atol=1e-9)
    assert np.linalg.norm(force) == pytest.approx(1e5 * min(inside), rel=1e-6)


def test_just_outside_a_box_edge_there_is_no_force():
    arm, p = at_rest()
    centre = p - np.array([0.05 + 0.0005, 0.04 + 0.0005, 0.0])  # 0.7 mm off the edge
    arm.add_surface("block", "box", centre, size=(0.1, 0.08, 0.1))
    assert not arm.contact_force.any()
    assert arm.touching() == []


def test_a_tilted_plane_pushes_along_its_normal():
    arm, p = at_rest()
    n = np.array([0.0, 0.6, 0.8])
    arm.add_surface("slope", "plane", p + 0.001 * n, normal=2.0 * n)
    force = arm.contact_force
    assert np.allclose(force, 50_000.0 * 0.001 * n, rtol=1e-6)


# -- links into surfaces ---------------------------------------------------------------------


def test_a_forearm_driven_into_a_block_is_a_protective_stop_naming_the_link_and_the_surface():
    loop, arm = pressing_loop(tool=(0.0, 0.0, 0.0), q0=puma560().posture("home"))
    # A block beside the forearm (elbow to wrist, 5 cm radius), 1 cm from it along +y.
    arm.add_surface("block", "box", (0.44, -0.04, 0.81), size=(0.1, 0.1, 0.1))
    assert arm.collision is None
    y0 = loop.setpoint.cartesian[1]
    with pytest.raises(ProtectiveStop) as caught:
        for k in range(2000):
            loop.setpoint.cartesian[1] = y0 + 0.05 * k * 1e-3
            loop.tick()
    stop = caught.value
    assert stop.link == "forearm" and stop.surface == "block"
    assert 0.0 < stop.depth < 1e-3  # found at once
    assert "the forearm is" in str(stop) and "inside surface 'block'" in str(stop)
    assert not arm.contact_force.any()  # the tool itself is not touching
    assert 0.18 < arm.t < 0.4  # 1 cm at 50 mm/s, and the lag of the tool behind the set-point
    braking = loop.brake()
    assert braking < 0.5
    assert np.max(np.abs(arm.dq)) <= 1e-3  # braked to rest, and held


def test_a_forearm_swung_down_at_a_table_at_1_m_s_is_caught_within_a_tick_of_it():
    """The links are watched again only when they could have crossed their clearance at 10 m/s:
    a forearm falling onto a table at almost 1 m/s is caught as it enters it."""
    robot = puma560()
    controller, arm = OperationalSpaceController(robot), Simulator(robot)
    loop = ServoLoop(controller, arm)
    loop.mode = TaskMode.JOINT
    arm.add_surface("table", "plane", (0.0, 0.0, 0.45), normal=(0, 0, 1))
    assert arm.collision is None
    q0, joints = robot.posture("home").copy(), loop.setpoint.joints
    with pytest.raises(ProtectiveStop) as caught:
        for k in range(1000):  # the shoulder (joint 2) to -1.4 rad/s in 0.2 s, then on
            t = k * 1e-3
            joints[0] = q0
            joints[0][1] -= 1.4 * (t * t / 0.4 if t < 0.2 else t - 0.1)
            joints[1] = 0.0
            joints[1][1] = -1.4 * min(t / 0.2, 1.0)
            joints[2] = 0.0
            loop.tick()
    stop = caught.value
    assert stop.link == "forearm" and stop.surface == "table"
    assert 0.0 < stop.depth < 1.5e-3  # (it moves about 1 mm a tick)
    assert 0.25 < arm.t < 0.35


def test_the_tool_s_own_link_and_the_pedestal_are_not_collisions():
    """A table 1 mm into the tool: the hand (4 cm round the tool) and the column are in it."""
    loop, arm = pressing_loop()
    z = tool_point(arm)[2]
    arm.add_surface("table", "plane", (0.0, 0.0, z + 0.001), normal=(0, 0, 1))
    assert arm.collision is None  # the hand (carrying the tool) and the column: excluded
    assert arm.touching() == ["table"]
    loop.tick()
    # The same table at the shoulder's height (the upper arm's lowest point is 1 cm in it).
    arm.remove_surface("table")
    arm.add_surface("table", "plane", (0.0, 0.0, 0.6718 - 0.06), normal=(0, 0, 1))
    assert arm.collision is not None and arm.collision.link == "upper_arm"
    assert arm.collision.depth == pytest.approx(0.01, abs=1e-3)


def test_a_forearm_inside_a_surface_at_the_start_is_reported():
    _, arm = pressing_loop(tool=(0.0, 0.0, 0.0), q0=puma560().posture("home"))
    arm.add_surface("block", "box", (0.44, -0.09, 0.81), size=(0.1, 0.1, 0.1))
    assert arm.collision is not None
    assert arm.collision.link == "forearm" and arm.collision.surface == "block"
    assert arm.collision.depth == pytest.approx(0.05 - 0.01, abs=2e-3)
    arm.remove_surface("block")
    assert arm.collision is None


# -- the trace -------------------------------------------------------------------------------


def test_the_trace_of_a_run_with_contact_has_the_contact_force(tmp_path):
    loop, arm = pressing_loop()
    z_table = tool_point(arm)[2] - 0.002
    arm.add_surface("table", "plane", (0.0, 0.0, z_table), normal=(0, 0, 1))
    recorded = []
    with Trace(tmp_path / "contact.csv", 6, puma560().torque_limit) as trace:
        loop.observers.append(trace)
        for _ in range(600):
            loop.setpoint.cartesian[2] = max(loop.setpoint.cartesian[2] - 2e-5, z_table - 0.004)
            loop.tick()
            recorded.append(arm.contact_force.copy())
    data = read_trace(tmp_path / "contact.csv")
    # A row is the tick's state: its contact force is the one after the step before it.
    written = np.column_stack([data["cfx"], data["cfy"], data["cfz"]])
    assert np.allclose(written[1:], recorded[:-1], atol=1e-3)
    assert data["cfz"][0] == 0.0 and data["cfz"][-1] > 5.0
    png = plot_trace(tmp_path / "contact.csv", tmp_path / "contact.png")
    image = imread(png)[..., :3]
    bottom = image[int(0.8 * image.shape[0]):int(0.97 * image.shape[0])]  # the force panel
    green = np.all(np.abs(bottom - (0.173, 0.627, 0.173)) < 0.04, axis=-1)  # cfz, dashed
    assert green.sum() > 100


def test_the_trace_without_contact_has_zero_contact_force(tmp_path):
    loop, arm = pressing_loop()
    with Trace(tmp_path / "free.csv", 6, puma560().torque_limit) as trace:
        loop.observers.append(trace)
        for _ in range(50):
            loop.tick()
    data = read_trace(tmp_path / "free.csv")
    assert len(data["t"]) == 50
    assert not np.any(data["cfx"]) and not np.any(data["cfy"]) and not np.any(data["cfz"])


# -- the API's edge --------------------------------------------------------------------------


@pytest.mark.parametrize(("kwargs", "words"), [
    ({"kind": "plane", "normal": (0, 0, 0)}, "normal: expected a direction of non-zero length"),
    ({"kind": "plane", "stiffness": 0.0}, "stiffness: expected a finite number > 0"),
    ({"kind": "plane", "stiffness": -5.0}, "stiffness: expected a finite number > 0"),
    ({"kind": "plane", "friction": -0.1}, "friction: expected a finite number >= 0"),
    ({"kind": "sphere", "radius": 0.0}, "radius: expected a finite number > 0"),
    ({"kind": "box", "size": (0.1, 0.0, 0.1)}, "size: expected three sizes > 0"),
    ({"kind": "box", "size": (0.1, 0.1, 0.1), "rotation": np.diag([1.0, 1.0, -1.0])},
     "rotation: expected a rotation matrix"),
    ({"kind": "cone"}, "surface kind: expected one of plane, box, sphere"),
    ({"kind": "plane", "stiffness": float("nan")}, "stiffness: expected a finite number > 0"),
])
def test_bad_surfaces_are_refused_with_the_value_named(kwargs, words):
    arm = Simulator(puma560())
    with pytest.raises(ArgumentError, match=words.replace("(", r"\(").replace(")", r"\)")):
        arm.add_surface("s", origin=(0.5, 0.0, 0.0), **kwargs)
    assert arm.surfaces == []


def test_names_are_unique_and_removing_an_unknown_one_lists_those_there_are():
    arm = Simulator(puma560())
    arm.add_surface("table", "plane", (0, 0, 0.1))
    with pytest.raises(ArgumentError, match="a name no other surface has"):
        arm.add_surface("table", "sphere", (0.5, 0, 0.5), radius=0.1)
    with pytest.raises(ArgumentError, match=r"one of the surfaces \(table\), got 'ball'"):
        arm.remove_surface("ball")
    arm.remove_surface("table")
    assert arm.surfaces == []


def test_many_surfaces_grow_their_table_and_removing_one_keeps_the_others():
    arm, p = at_rest()
    for i in range(12):  # (past the first table's 8 rows)
        arm.add_surface(f"far{i}", "sphere", p + [0.0, 0.0, 1.0 + i], radius=0.1)
    arm.add_surface("ball", "sphere", p - [0.0, 0.0, 0.049], radius=0.05)
    assert arm.touching() == ["ball"]
    arm.remove_surface("far3")
    assert arm.touching() == ["ball"] and len(arm.surfaces) == 12
    assert arm.contact_force[2] == pytest.approx(50.0, rel=1e-6)  # 1 mm at 50 000 N/m
    arm.remove_surface("ball")
    assert not arm.contact_force.any()
