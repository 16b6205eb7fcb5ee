"""Arms from URDF files (cosmos.robot.load): the Panda, the UR5, and a file's refusals.

The EEDPs of each arm are checked against computations independent of cosmos.control's
kernels: Pinocchio's CRBA, frame Jacobians, RNEA and forward dynamics, and numpy's solves.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pinocchio as pin
import pytest
from conftest import pose_of, run_line
from test_controller import closed_form_step

from cosmos.control import ExactEEDP, OperationalSpaceController, SetPoint
from cosmos.control import orientation as ori
from cosmos.errors import ArgumentError, CosmosError
from cosmos.robot import load
from cosmos.robot.urdf import HOME, RobotFileError
from cosmos.servo import ServoLoop
from cosmos.sim import Simulator

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
UNCAPPED = 1e12  # [kg] an inertia cap that cannot act: the EEDPs as the paper defines them


@pytest.fixture(scope="module", params=["panda", "ur5"])
def arm(request):
    return load(request.param)


def configurations(arm, count, seed):
    """Joint angles near HOME, away from singularities (the smallest singular value of the
    Jacobian, angular rows scaled by 0.1 m, above 2 cm)."""
    rng = np.random.default_rng(seed)
    model, data = arm.model, arm.model.createData()
    found = []
    while len(found) < count:
        q = np.clip(arm.posture("home") + rng.uniform(-0.5, 0.5, arm.nv),
                    arm.lower + 0.05, arm.upper - 0.05)
        J = pin.computeFrameJacobian(model, data, q, arm.tool_frame, LWA)
        if np.linalg.svd(np.diag([1, 1, 1, 0.1, 0.1, 0.1]) @ J, compute_uv=False)[-1] > 0.02:
            found.append(q)
    return found


def independent(arm, q, dq):
    """A, J, h = J'dq, b - g and -g at (q, dq) from Pinocchio's own algorithms."""
    model, data = arm.model, arm.model.createData()
    A = pin.crba(model, data, q)
    A = np.triu(A) + np.triu(A, 1).T
    J = pin.computeFrameJacobian(model, data, q, arm.tool_frame, LWA)
    pin.forwardKinematics(model, data, q, dq, np.zeros(arm.nv))
    h = pin.getFrameClassicalAcceleration(model, data, arm.tool_frame, LWA).vector
    nle = pin.rnea(model, data, q, dq, np.zeros(arm.nv))
    gravity = pin.computeGeneralizedGravity(model, data, q)
    return A, J, h, nle, gravity


def test_the_named_arms_load_with_their_joints_limits_and_home():
    panda, ur5 = load("panda"), load("ur5")
    assert (panda.nv, ur5.nv) == (7, 6)
    assert panda.spec.joints == tuple(f"panda_joint{i}" for i in range(1, 8))  # fingers locked
    assert ur5.spec.joints[0] == "shoulder_pan_joint" and ur5.spec.flange == "tool0"
    for robot, name in ((panda, "panda"), (ur5, "ur5")):
        assert robot.model.existFrame("flange") and robot.model.existFrame("tool")
        assert np.allclose(np.degrees(robot.posture("home")), HOME[name], atol=1e-9)
        assert np.all(robot.lower < robot.posture("home"))
        assert np.all(robot.posture("home") < robot.upper)
    # The limits are the files' (<limit>): the Panda's joint 4 never straightens.
    assert panda.upper[3] == pytest.approx(-0.0698) and panda.lower[3] == pytest.approx(-3.0718)
    assert list(panda.torque_limit) == [87.0] * 4 + [12.0] * 3
    assert list(panda.speed_limit) == pytest.approx([2.175] * 4 + [2.61] * 3)
    assert list(ur5.torque_limit) == [150.0] * 3 + [28.0] * 3
    # The Panda's flange (panda_link8) at HOME, 0.107 m beyond joint 7 along its axis.
    flange = panda.tool_placement(panda.posture("home"))
    assert np.allclose(flange.translation, [0.3069, 0.0, 0.5903], atol=1e-3)
    assert np.allclose(flange.rotation[:, 2], [0, 0, -1], atol=1e-9)  # pointing down


def test_the_locked_fingers_ride_with_the_hand():
    """The reduced Panda's mass is the whole file's (fingers and hand included)."""
    from cosmos.robot.urdf import ARMS, robots_folder

    full = pin.buildModelFromUrdf(str(robots_folder() / ARMS["panda"][0]))
    reduced = load("panda").model
    assert sum(i.mass for i in reduced.inertias) == pytest.approx(
        sum(i.mass for i in full.inertias), rel=1e-12)


def test_lambda_inverts_j_a_inv_jt_and_jbar_is_the_dynamically_consistent_inverse(arm):
    eedp = ExactEEDP(arm, max_inertia=UNCAPPED)
    for q in configurations(arm, 8, seed=5):
        eedp.update(q, np.zeros(arm.nv))
        A, J, *_ = independent(arm, q, np.zeros(arm.nv))
        assert not eedp.capped
        assert np.abs(eedp.Lambda @ J @ np.linalg.solve(A, J.T) - np.eye(6)).max() < 1e-9
        Jbar = np.linalg.solve(A, J.T) @ eedp.Lambda  # eq. (46)
        assert np.allclose(eedp.Jbar, Jbar, rtol=1e-9, atol=1e-12)
        assert np.abs(J @ eedp.Jbar - np.eye(6)).max() < 1e-9  # a generalized inverse
        if arm.nv == 6:
            assert np.abs(J.T @ eedp.Lambda @ J - A).max() < 1e-9 * np.abs(A).max()


def test_mu_and_p_are_the_redundant_forms_of_eq_45(arm):
    """mu = Jbar^T b - Lambda h and p = Jbar^T g, with b, g and h from Pinocchio's RNEA and
    the frame's classical acceleration; and the task dynamics hold for forward dynamics."""
    rng = np.random.default_rng(11)
    eedp = ExactEEDP(arm, max_inertia=UNCAPPED)
    model, data = arm.model, arm.model.createData()
    for q in configurations(arm, 5, seed=7):
        dq = rng.uniform(-1.0, 1.0, arm.nv)
        eedp.update(q, dq)
        A, J, h, nle, gravity_torque = independent(arm, q, dq)
        b = nle - gravity_torque  # Coriolis and centrifugal
        Jbar = np.linalg.solve(A, J.T) @ eedp.Lambda
        assert np.allclose(eedp.mu, Jbar.T @ b - eedp.Lambda @ h, rtol=1e-9, atol=1e-9)
        assert np.allclose(eedp.p, Jbar.T @ (-gravity_torque), rtol=1e-9, atol=1e-9)
        F = rng.uniform(-20.0, 20.0, 6)
        ddq = pin.aba(model, data, q, dq, J.T @ F)
        assert np.allclose(eedp.Lambda @ (J @ ddq + h) + eedp.mu - eedp.p, F, atol=1e-8)


def test_the_panda_null_space_torque_does_not_accelerate_the_task():
    """Eq. (46): a torque N^T G0 = (I - J^T Jbar^T) G0 leaves J A^-1 ... = 0, relatively < 1e-9."""
    panda = load("panda")
    eedp = ExactEEDP(panda, max_inertia=UNCAPPED)
    rng = np.random.default_rng(2)
    for q in configurations(panda, 6, seed=9):
        eedp.update(q, np.zeros(7))
        A, J, *_ = independent(panda, q, np.zeros(7))
        torque = rng.uniform(-30.0, 30.0, 7)
        null = torque - J.T @ (eedp.Jbar.T @ torque)
        effect = J @ np.linalg.solve(A, null)
        alone = J @ np.linalg.solve(A, torque)
        assert np.linalg.norm(null) > 0.1 * np.linalg.norm(torque)  # the null space is real
        assert np.linalg.norm(effect) < 1e-9 * np.linalg.norm(alone)


def test_a_tool_offset_moves_the_tool_frame_of_a_loaded_arm():
    ur5 = load("ur5", tool=(0.0, 0.0, 0.1))
    q = ur5.posture("home")
    flange = load("ur5").tool_placement(q)
    tool = ur5.tool_placement(q)
    assert np.allclose(tool.translation, flange.translation + flange.rotation @ [0, 0, 0.1],
                       atol=1e-12)


# ------------------------------------------------------------------------- a file's refusals

LINK = """
  <link name="{name}">
    <inertial><origin xyz="0 0 0.1"/><mass value="{mass}"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>"""
JOINT = """
  <joint name="{name}" type="{kind}">
    <parent link="{parent}"/><child link="{child}"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
    {limit}
  </joint>"""
LIMIT = '<limit lower="-2" upper="2" effort="50" velocity="2"/>'


def urdf(tmp_path, kinds=("revolute", "revolute"), masses=(1.0, 1.0), limit=LIMIT,
         name="arm.urdf"):
    """A small arm: base, then a link per joint of ``kinds``."""
    parts = ['<robot name="small">', LINK.format(name="base", mass=1.0)]
    for i, (kind, mass) in enumerate(zip(kinds, masses, strict=True)):
        parts.append(LINK.format(name=f"link{i + 1}", mass=mass))
        parts.append(JOINT.format(name=f"j{i + 1}", kind=kind, parent=f"link{i}" if i else "base",
                                  child=f"link{i + 1}", limit=limit))
    parts.append("</robot>")
    path = tmp_path / name
    path.write_text("\n".join(parts))
    return path


def urdf_missing_a_mesh(tmp_path):
    """:func:`urdf`'s arm whose link1 has a collision mesh that is not there."""
    path = urdf(tmp_path)
    path.write_text(path.read_text().replace(
        '<link name="link1">', '<link name="link1"><collision><geometry><mesh '
        'filename="package://nowhere/x.stl"/></geometry></collision>'))
    return path


def test_a_small_urdf_loads_with_its_last_link_as_the_flange(tmp_path):
    robot = load(urdf(tmp_path))
    assert robot.nv == 2 and robot.name == "small" and robot.spec.flange == "link2"
    assert np.all(robot.posture("home") == 0.0)
    assert list(robot.torque_limit) == [50.0, 50.0] and list(robot.upper) == [2.0, 2.0]
    assert robot.tool_placement(np.zeros(2)).translation == pytest.approx([0, 0, 0.4])
    three = urdf(tmp_path, kinds=("revolute",) * 3, masses=(1.0,) * 3, name="three.urdf")
    by_name = load(three, tool_frame="link2")  # joint 3, beyond it, is locked
    assert by_name.nv == 2 and by_name.spec.joints == ("j1", "j2")
    assert by_name.tool_placement(np.zeros(2)).translation == pytest.approx([0, 0, 0.4])
    with pytest.raises(RobotFileError, match="its chain has one joint, 'j1': COSMOS drives "
                       "arms of two joints or more"):
        load(urdf(tmp_path), tool_frame="link1")  # (Pinocchio's J of one joint is a vector)


def test_a_continuous_joint_is_taken_as_revolute_within_a_turn_either_way(tmp_path):
    """A continuous joint (no range in the file; Pinocchio would store its angle as a cosine
    and a sine) loads as a revolute joint of range +-2 pi, one coordinate for one speed, with
    the file's effort and velocity limits, and the arm's notes say so; the other joint keeps
    its own range."""
    path = urdf(tmp_path, kinds=("continuous", "revolute"),
                limit='<limit lower="-2" upper="2" effort="50" velocity="2"/>')
    path.write_text(path.read_text().replace(
        '<limit lower="-2" upper="2" effort="50" velocity="2"/>',
        '<limit effort="40" velocity="3"/>', 1))
    robot = load(path)
    assert robot.model.nq == robot.model.nv == 2
    assert list(robot.lower) == [-2 * math.pi, -2.0] and list(robot.upper) == [2 * math.pi, 2.0]
    assert list(robot.torque_limit) == [40.0, 50.0] and list(robot.speed_limit) == [3.0, 2.0]
    assert robot.spec.notes == ("its continuous joint 'j1' taken as revolute within +-360 deg "
                                "(a full turn either way from the zero)",)
    q = np.array([3 * math.pi / 2, 0.0])  # three quarters of a turn: the tool where -90 deg puts it
    assert robot.tool_placement(q).translation == pytest.approx(
        robot.tool_placement(np.array([-math.pi / 2, 0.0])).translation, abs=1e-12)


def test_a_mesh_given_by_a_path_beside_the_file_is_found(tmp_path):
    """``meshes/x.stl`` relative to the URDF's own folder (Pinocchio looks for a relative
    path only in the folders it is given): the link's capsule comes from its vertices."""
    import shutil

    from cosmos.robot.urdf import ARMS, robots_folder

    ur5 = robots_folder() / ARMS["ur5"][0]
    stl = next(p for p in ur5.parents[1].rglob("*.stl"))
    (tmp_path / "meshes").mkdir()
    shutil.copy(stl, tmp_path / "meshes" / "x.stl")
    path = urdf(tmp_path)
    path.write_text(path.read_text().replace(
        '<link name="link1">', '<link name="link1"><collision><geometry><mesh '
        'filename="meshes/x.stl"/></geometry></collision>'))
    robot = load(path)
    assert robot.spec.sources == ("collision", "inertia", "tool")
    assert robot.spec.notes == ()


def test_a_simulator_of_an_arm_whose_tool_cannot_move_at_home_sizes_its_dampers(tmp_path):
    """The small arm with both joints about z, the line of its links: its tool lies on both
    axes and cannot move, it has no effective mass, and the surfaces' dampers are sized for
    the arm's whole mass, without a division by zero."""
    import warnings

    path = urdf(tmp_path)
    path.write_text(path.read_text().replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0 1"/>'))
    robot = load(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        arm = Simulator(robot)
    assert arm.contact_mass == pytest.approx(sum(i.mass for i in robot.model.inertias))


@pytest.mark.parametrize(("change", "words"), [
    (dict(kinds=("revolute", "prismatic")), "joint 'j2' is prismatic"),
    (dict(masses=(1.0, 0.0)), "the link moved by joint 'j2' has no mass"),
    (dict(limit=""), "Joint [j1] is of type REVOLUTE but it does not specify limits"),
    (dict(limit='<limit lower="-2" upper="2" effort="0" velocity="2"/>'), "no effort limit"),
    (dict(limit='<limit lower="-2" upper="2" effort="5" velocity="0"/>'),
     "no velocity limit"),
])
def test_a_file_that_cannot_drive_an_arm_is_refused_naming_the_joint(tmp_path, change, words):
    with pytest.raises(RobotFileError) as raised:
        load(urdf(tmp_path, **change))
    message = str(raised.value)
    assert message.startswith(f"cannot use the robot description '{tmp_path / 'arm.urdf'}'")
    assert words in message


def test_files_that_are_not_descriptions_are_refused(tmp_path):
    garbage = tmp_path / "garbage.urdf"
    garbage.write_bytes(b"\x00\xffnot xml at all<<<")
    with pytest.raises(RobotFileError, match="not a valid URDF description: "):
        load(garbage)
    fixed = tmp_path / "fixed.urdf"
    fixed.write_text('<robot name="r">' + LINK.format(name="base", mass=1.0) + "</robot>")
    with pytest.raises(RobotFileError, match="it has no joints"):
        load(fixed)
    with pytest.raises(RobotFileError, match="No such file"):
        load(tmp_path / "missing.urdf")
    folder = tmp_path / "folder.urdf"
    folder.mkdir()
    with pytest.raises(RobotFileError, match="not a file"):
        load(folder)
    huge = tmp_path / "huge.urdf"
    with open(huge, "wb") as file:
        file.truncate(64 * 2**20)  # (sparse: no disk used)
    with pytest.raises(RobotFileError, match="64 MB, more than"):
        load(huge)
    with pytest.raises(RobotFileError, match="no frame 'hand' for the tool"):
        load(urdf(tmp_path), tool_frame="hand")


def test_names_and_options_that_are_not_arms_are_refused():
    with pytest.raises(ArgumentError, match="puma560, panda, ur5, or the path of a .urdf"):
        load("kuka")
    with pytest.raises(ArgumentError, match="tool_frame"):
        load("panda", tool_frame="panda_hand")
    assert issubclass(RobotFileError, CosmosError)
    assert load("puma560").name == load("puma560").spec.name  # the PUMA as before


def test_the_loaded_models_are_independent_copies():
    first, second = load("panda"), load("panda")
    assert first.model is not second.model
    first.set_tool((0.0, 0.0, 0.2))
    home = first.posture("home")
    assert not np.allclose(first.tool_placement(home).translation,
                           second.tool_placement(home).translation)
    assert os.path.isfile(first.spec.path) and first.spec is second.spec  # (read once)


# ---------------------------------------------------------------------- the closed loop


@pytest.mark.parametrize("axis", [0, 1, 2], ids=["x", "y", "z"])
def test_a_straight_line_of_20_cm_leaves_the_line_by_under_a_tenth_of_a_mm(arm, axis):
    home = arm.posture("home")
    p0, q0 = pose_of(arm, home)
    p1 = p0.copy()
    p1[axis] += 0.2 if axis != 2 else -0.2
    run = run_line(home, p1, q0, 1.5, settle=0.5, robot=arm)
    others = [i for i in range(3) if i != axis]
    assert np.abs(run.x[:, others] - p0[others]).max() < 1e-4
    assert np.abs(run.x[:, axis] - run.x_d[:, axis]).max() < 1e-4
    assert np.linalg.norm(run.x[-1] - p1) < 1e-4
    assert np.degrees(np.abs(run.error[:, 3:]).max()) < 0.01  # orientation held
    assert not run.capped.any()
    assert (np.abs(run.tau) / arm.torque_limit).max() < 0.5  # within the limits, far


@pytest.mark.parametrize("axis", [0, 1, 2], ids=["x", "y", "z"])
def test_a_5_mm_step_is_the_closed_form_second_order_response_within_2_percent(arm, axis):
    kp, kv = 400.0, 16.0  # zeta = 0.4
    home = arm.posture("home")
    p0, q0 = pose_of(arm, home)
    step = np.zeros(3)
    step[axis] = 0.005
    run = run_line(home, p0 + step, q0, 1.0, kp=kp, kv=kv, feedforward=False, settle=0.0,
                   robot=arm)
    response = (run.x[:, axis] - p0[axis]) / 0.005
    expected = closed_form_step(run.t + 1e-3, kp, kv)  # (the position at each tick's end)
    assert np.abs(response - expected).max() < 0.02
    assert response.max() - 1.0 == pytest.approx(0.254, abs=0.01)  # the overshoot of zeta 0.4
    others = [i for i in range(3) if i != axis]
    assert np.abs(run.x[:, others] - p0[others]).max() < 2e-6  # 0.04 % of the step


def swivel(robot, q):
    """The Panda's elbow angle about the shoulder-wrist line [rad] (joints 2, 4 and 6)."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    shoulder, elbow, wrist = (data.oMi[j].translation for j in (2, 4, 6))
    axis = (wrist - shoulder) / np.linalg.norm(wrist - shoulder)
    out = elbow - shoulder
    out -= axis * (out @ axis)
    reference = np.cross(axis, [0.0, 0.0, 1.0])
    return math.atan2(np.cross(reference, out) @ axis, reference @ out)


def self_motion(robot, q, turn):
    """Joint angles of the same tool pose as ``q`` with the elbow turned by ``turn`` [rad]:
    small steps along the Jacobian's null space, each followed by a Newton step back onto the
    pose (independent of the controller)."""
    model, data = robot.model, robot.model.createData()
    goal = robot.tool_placement(q)
    start, q = swivel(robot, q), q.copy()
    while abs(swivel(robot, q) - start) < abs(turn):
        J = pin.computeFrameJacobian(model, data, q, robot.tool_frame, LWA)
        direction = np.linalg.svd(J)[2][-1]
        ahead = swivel(robot, q + 1e-4 * direction) - swivel(robot, q)
        q = q + 2e-3 * direction * np.sign(ahead) * np.sign(turn)
        for _ in range(3):
            error = pin.log6(robot.tool_placement(q).actInv(goal)).vector
            J = pin.computeFrameJacobian(model, data, q, robot.tool_frame, pin.LOCAL)
            q = q + np.linalg.pinv(J) @ error
    return q


def test_posture_swings_the_panda_elbow_30_degrees_while_the_tool_holds_its_pose():
    panda = load("panda")
    home = panda.posture("home")
    target = self_motion(panda, home, math.radians(30.0))
    assert np.all((panda.lower < target) & (target < panda.upper))
    arm = Simulator(panda, q0=home)
    controller = OperationalSpaceController(panda)
    loop = ServoLoop(controller, arm)
    p0, quat0 = pose_of(panda, home)
    loop.setpoint.cartesian[:] = 0.0
    loop.setpoint.cartesian[0:3], loop.setpoint.cartesian[3:7] = p0, quat0
    moved, turned = 0.0, 0.0
    for k in range(2500):  # POSTURE moved to the target over 1.5 s, then held
        controller.set_posture(home + min(1.0, k / 1500) * (target - home))
        loop.tick()
        moved = max(moved, float(np.linalg.norm(controller.eedp.position - p0)))
        quat = ori.quat_from_matrix(controller.eedp.rotation)
        turned = max(turned, float(np.linalg.norm(ori.orientation_error(quat, quat0))))
    assert math.degrees(abs(swivel(panda, arm.q) - swivel(panda, home))) == pytest.approx(
        30.0, abs=0.5)
    assert np.abs(arm.q - target).max() < math.radians(0.5)
    assert moved < 0.5e-3 and math.degrees(turned) < 0.5


def test_the_controllers_null_space_torque_leaves_the_task_acceleration_alone():
    """The torque the controller adds for POSTURE, J A^-1 of it: < 1e-9 of its own effect."""
    panda = load("panda")
    home = panda.posture("home")
    controller = OperationalSpaceController(panda)
    setpoint = SetPoint(7)
    p0, quat0 = pose_of(panda, home)
    setpoint.cartesian[0:3], setpoint.cartesian[3:7] = p0, quat0
    q, dq = home + 0.05, np.linspace(-0.2, 0.2, 7)
    controller.set_posture(home)
    held = controller.command(q, dq, setpoint).copy()
    controller.set_posture(home + 0.4)
    swung = controller.command(q, dq, setpoint).copy()
    A, J, *_ = independent(panda, q, dq)
    difference = swung - held  # the posture's torque alone
    assert np.linalg.norm(difference) > 0.1  # [N m] it acts
    effect = J @ np.linalg.solve(A, difference)
    assert np.linalg.norm(effect) < 1e-9 * np.linalg.norm(np.linalg.solve(A, difference))


# ---------------------------------------------------------------------- the links' capsules


def collision_points(robot, q):
    """Each joint's collision vertices (base frame, at ``q``), from the file anew: {joint: (k, 3)}.

    (The Panda's fingers are boxes: their corners.)"""
    from cosmos.robot.urdf import geometry

    full = pin.buildModelFromUrdf(robot.spec.path)
    locked = [full.getJointId(name) for name in robot.spec.locked]
    geom = geometry(full, robot.spec.path, pin.GeometryType.COLLISION, locked)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    points = {}
    for obj in geom.geometryObjects:
        oMg = data.oMi[obj.parentJoint] * obj.placement
        shape = obj.geometry
        if hasattr(shape, "vertices"):
            local = np.asarray(shape.vertices()) * obj.meshScale
        else:
            local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
                             ) * shape.halfSide
        points.setdefault(obj.parentJoint, []).append(local @ oMg.rotation.T + oMg.translation)
    return {joint: np.vstack(p) for joint, p in points.items()}


def segment_distances(points, a, b):
    t = np.clip((points - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1)


def test_each_link_has_a_capsule_along_it_holding_every_vertex_of_its_collision_mesh(arm):
    """One capsule per link (the base's unprotected); its segment parallel to the line of its
    joint origins (the joint's axis where they meet), the joint origins and every collision
    vertex of the link inside it (to 0.1 mm, its radius being rounded up to it), 2-15 cm."""
    *capsules, tool = arm.spec.capsules
    model = arm.model
    assert len(capsules) == arm.nv + 1 and tool.name == "tool"
    assert [c.protected for c in capsules] == [False] + [True] * arm.nv
    assert arm.spec.sources == ("collision",) * (arm.nv + 1) + ("tool",)
    assert arm.spec.notes == ()
    rng = np.random.default_rng(3)
    for q in (arm.posture("home"), rng.uniform(arm.lower, arm.upper)):
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        vertices = collision_points(arm, q)
        for joint, capsule in enumerate(capsules):
            start = data.oMf[model.getFrameId(capsule.start)].translation
            end = data.oMf[model.getFrameId(capsule.end)].translation
            assert model.frames[model.getFrameId(capsule.end)].parentJoint == joint
            a = data.oMi[joint].translation
            b = (data.oMi[joint + 1].translation if joint < arm.nv
                 else data.oMf[arm.flange_frame].translation)
            if np.linalg.norm(b - a) > 0.01:
                along = (b - a) / np.linalg.norm(b - a)
            else:  # (the Panda's joints 1 and 2, 5 and 6 share their origins)
                along = data.oMi[joint].rotation[:, 2]
            u = (end - start) / np.linalg.norm(end - start)
            assert abs(u @ along) == pytest.approx(1.0, abs=1e-9)
            assert segment_distances(np.array([a, b]), start, end).max() <= capsule.radius
            farthest = segment_distances(vertices[joint], start, end).max()
            assert farthest <= capsule.radius <= farthest + 1e-4 + 1e-12
            assert 0.02 <= capsule.radius <= 0.15


def test_a_link_without_geometry_has_a_capsule_from_its_inertia(tmp_path):
    """The small arm has no geometry: r = sqrt(2 I_u / m) about its segment (0.01 kg m^2 and
    1 kg: 0.1414 m), from joint origin to joint origin; its base link (no mass) none."""
    robot = load(urdf(tmp_path))
    assert robot.spec.sources == ("inertia", "inertia", "tool")
    assert [c.name for c in robot.spec.capsules] == ["link1", "link2", "tool"]
    assert robot.spec.notes == ()  # (no geometry is not geometry that failed to load)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.zeros(2))
    first = robot.spec.capsules[0]
    assert first.radius == pytest.approx(math.sqrt(2 * 0.01 / 1.0), abs=1e-4)
    assert data.oMf[robot.model.getFrameId(first.start)].translation == pytest.approx(
        [0, 0, 0.2])
    assert data.oMf[robot.model.getFrameId(first.end)].translation == pytest.approx(
        [0, 0, 0.4])


def test_a_loaded_arms_tool_has_a_capsule_that_follows_its_tool_offset():
    """The UR5 with a tool 20 cm out from its flange: a ball 10 cm beside the tool's middle is
    at 10 cm - 3 cm - the tool capsule's radius from it (the capsule runs from the flange to
    the tool point, so the repulsion covers the tool, as the PUMA's hand capsule does); with
    the tool back at the flange the same ball is farther from it by the 10 cm the tool spans."""
    from cosmos.control.shapes import obstacle_row

    ur5 = load("ur5")
    home = ur5.posture("home")
    model, data = ur5.model, ur5.model.createData()
    pin.framesForwardKinematics(model, data, home)
    flange = data.oMf[ur5.flange_frame]
    centre = flange.act(np.array([0.0, 0.0, 0.1])) + 0.1 * flange.rotation[:, 0]
    radius = ur5.spec.capsules[-1].radius
    for offset, expected in ((0.2, 0.1), (0.0, math.hypot(0.1, 0.1))):
        arm, controller = Simulator(ur5, q0=home), OperationalSpaceController(ur5)
        controller.set_tool((0.0, 0.0, offset))
        controller.obstacles.add("ball", obstacle_row("sphere", centre, radius=0.03))
        loop = ServoLoop(controller, arm)
        loop.tick()
        tool = controller.capsule_names.index("tool")
        assert controller.clearances[tool, 0] == pytest.approx(expected - 0.03 - radius,
                                                               abs=1e-9)


def test_the_panda_keeps_its_forearm_off_a_ball_it_passes_and_arrives():
    """A ball 3 cm round beside the forearm (within the 10 cm margin) while the tool moves
    15 cm along x: the forearm comes within the margin, never touches, and the tool arrives
    within 3 mm (the field still pushes at the end)."""
    from cosmos.control.shapes import obstacle_row
    from cosmos.plan.trajectory import CartesianLine

    panda = load("panda")
    home = panda.posture("home")
    arm, controller = Simulator(panda, q0=home), OperationalSpaceController(panda)
    controller.set_posture(home)
    controller.obstacles.add("ball", obstacle_row("sphere", (0.15, -0.17, 0.70), radius=0.03))
    loop = ServoLoop(controller, arm)
    p0, quat0 = pose_of(panda, home)
    p1 = p0 + [0.15, 0.0, 0.0]
    rows = CartesianLine(p0, quat0, p1, quat0, 1.5).samples(1000.0)
    least, nearest = math.inf, set()
    for k in range(2000):
        loop.setpoint.cartesian[:] = rows[min(k, len(rows) - 1)]
        loop.tick()
        least = min(least, controller.clearance)
        nearest.add(controller.capsule_names[int(np.argmin(controller.clearances[:, 0]))])
    assert 0.0 < least < 0.10
    assert nearest == {"panda_link4"}  # the forearm
    assert np.linalg.norm(controller.eedp.position - p1) < 3e-3


def test_the_panda_s_links_are_watched_against_a_surface():
    """A table 1 cm above the lowest protected link (not the hand's): that link is 1 cm in it;
    a table 1 cm below it touches none."""
    panda = load("panda")
    home = panda.posture("home")
    model, data = panda.model, panda.model.createData()
    pin.framesForwardKinematics(model, data, home)
    tool_joint = model.frames[panda.tool_frame].parentJoint
    lowest = {}
    for capsule in panda.spec.capsules:
        end = model.getFrameId(capsule.end)
        if capsule.protected and model.frames[end].parentJoint != tool_joint:
            ends = [data.oMf[model.getFrameId(capsule.start)], data.oMf[end]]
            lowest[capsule.name] = min(p.translation[2] for p in ends) - capsule.radius
    link = min(lowest, key=lowest.get)
    arm = Simulator(panda, q0=home)
    arm.add_surface("table", "plane", (0.0, 0.0, lowest[link] - 0.01), normal=(0, 0, 1))
    assert arm.collision is None
    arm.remove_surface("table")
    arm.add_surface("table", "plane", (0.0, 0.0, lowest[link] + 0.01), normal=(0, 0, 1))
    assert arm.collision is not None and arm.collision.link == link
    assert arm.collision.depth == pytest.approx(0.01, abs=1e-6)


def test_collision_primitives_bound_the_capsule_and_missing_meshes_fall_back_to_inertia(
        tmp_path):
    """A link whose collision is a cylinder 5 cm round from its joint to the next gets a
    capsule 5 cm round, a link without geometry its inertia's; a file whose meshes are not
    there gets its inertias' capsules, and no error."""
    cylinder = ('<collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.05" '
                'length="0.2"/></geometry></collision>')
    missing = ('<collision><geometry><mesh filename="package://nowhere/x.stl"/></geometry>'
               '</collision><visual><geometry><mesh filename="missing.dae"/></geometry></visual>')
    for geometry, sources in ((cylinder, ("collision", "inertia", "tool")),
                              (cylinder + missing, ("inertia", "inertia", "tool"))):
        path = urdf(tmp_path)
        path.write_text(path.read_text().replace('<link name="link1">',
                                                 '<link name="link1">' + geometry))
        robot = load(path)
        assert robot.spec.sources == sources
        first, second, tool = robot.spec.capsules
        assert tool.radius == second.radius
        if geometry is cylinder:
            assert robot.spec.notes == ()
        else:  # said: what did not load (Pinocchio's reason), and what the capsules are from
            collision, visual, guessed = robot.spec.notes
            assert collision.startswith("its collision geometry could not be loaded (")
            assert "nowhere/x.stl" in collision
            assert visual.startswith("its visual geometry could not be loaded (")
            assert "missing.dae" in visual
            assert guessed.startswith("the capsules of link1, link2 (what obstacles are kept "
                                      "from) are made from their inertias")
        inertia = math.sqrt(2 * 0.01 / 1.0)
        assert first.radius == pytest.approx(0.05 if sources[0] == "collision" else inertia,
                                             abs=1e-4)
        assert second.radius == pytest.approx(inertia, abs=1e-4)
