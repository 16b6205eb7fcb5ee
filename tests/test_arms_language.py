"""The language and the command line on any arm: --robot, POSTURE, joint vectors, the examples.

The example programs run through the real command line (a new process each); their traces
are read for the figures (final pose, straight lines, joint margins, torques, the null
space). The compiler's checks of another arm are tested in this process.
"""

from __future__ import annotations

import argparse
import io
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosmos.cli import main
from cosmos.control import orientation as ori
from cosmos.errors import ProgramErrors
from cosmos.lang.compiler import compile_source
from cosmos.observers.trace import columns, read_header, read_trace
from cosmos.plan import plan as P
from cosmos.repl import run_repl
from cosmos.robot import load
from cosmos.robot.kinematics import ModelKinematics, kinematics_of

PROGRAMS = Path(__file__).resolve().parents[1] / "programs"


@pytest.fixture(scope="module")
def arms():
    """The Panda and the UR5, loaded once, with what the compiler reads of them."""
    return {name: (robot, kinematics_of(robot))
            for name, robot in (("panda", load("panda")), ("ur5", load("ur5")))}


def cosmos(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """The ``cosmos`` command as a user runs it (a new process)."""
    return subprocess.run([sys.executable, "-m", "cosmos", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=900)


def cli(*args: str) -> tuple[int, str, str]:
    """The command line in this process: status, standard output, standard error."""
    out, err = io.StringIO(), io.StringIO()
    try:
        status = main(list(args), stdin=io.StringIO(""), stdout=out, stderr=err)
    except SystemExit as exit_:  # (argparse's own errors)
        status = int(exit_.code or 0)
    return status, out.getvalue(), err.getvalue()


def errors_of(source: str, kinematics) -> list:
    with pytest.raises(ProgramErrors) as caught:
        compile_source(source, "arm.cos", robot=kinematics)
    return caught.value.errors


# -- the compiler on another arm ------------------------------------------------------------


def test_a_panda_program_checks_with_seven_joint_angles(tmp_path):
    program = tmp_path / "seven.cos"
    program.write_text("MOVE JOINTS (0, -30, 0, -120, 0, 90, 45) DEG\n"
                       "POSTURE (10, -45, 0, -135, 0, 90, 45) DEG\nHOME\n")
    status, out, err = cli("check", str(program), "--robot", "panda")
    assert (status, err) == (0, "")
    assert "no errors (3 steps" in out


def test_six_angles_on_the_panda_are_an_error_at_the_vector_naming_seven(arms):
    _, panda = arms["panda"]
    [error] = errors_of("HOME\nMOVE JOINTS (0, -45, 0, -135, 0, 90) DEG\n", panda)
    assert (error.line, error.column) == (2, 13)
    assert "MOVE JOINTS must be a vector of 7 components, found a vector of 6" in error.message


def test_the_puma_still_takes_six_angles_and_refuses_seven():
    compile_source("MOVE JOINTS (0, -45, 0, 0, 45, 0) DEG\n", "puma.cos")
    with pytest.raises(ProgramErrors) as caught:
        compile_source("MOVE JOINTS (0, -45, 0, 0, 45, 0, 0) DEG\n", "puma.cos")
    assert "must be a vector of 6 components" in caught.value.errors[0].message


def test_a_target_3_m_away_is_out_of_the_panda_reach(arms):
    _, panda = arms["panda"]
    [error] = errors_of("MOVE TO (3, 0, 0.5)\n", panda)
    assert (error.line, error.column) == (1, 1)
    assert "out of reach: its flange would be 3.005 m from the shoulder, beyond the arm's " \
           "reach of 0.986 m" in error.message


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_the_reach_bound_never_refuses_a_pose_the_arm_takes(arms, name):
    """Sound: 2000 random configurations within the limits, each pose accepted (any tool)."""
    robot, kinematics = arms[name]
    rng = np.random.default_rng(14)
    tool = np.array([0.0, 0.05, 0.12])
    model_tool = robot.copy()
    model_tool.set_tool(tool)
    data = model_tool.model.createData()
    for q in rng.uniform(robot.lower, robot.upper, size=(2000, robot.nv)):
        placement = model_tool.tool_placement(q, data)
        assert kinematics.workspace.pose_problem(placement.translation, placement.rotation,
                                                 tool) is None
        assert kinematics.workspace.pose_problem(placement.translation, None, tool) is None


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_home_and_a_joint_move_end_where_pinocchio_puts_the_flange(arms, name):
    robot, kinematics = arms[name]
    q = robot.lower + 0.3 * (robot.upper - robot.lower)
    for angles in (robot.posture("home"), q):
        T = np.array(kinematics.flange_transform(tuple(angles)))
        placement = robot.tool_placement(angles)
        assert np.allclose(T[:3, 3], placement.translation, atol=1e-12)
        assert np.allclose(T[:3, :3], placement.rotation, atol=1e-12)


def test_posture_is_checked_against_the_limits_at_its_component(arms):
    _, panda = arms["panda"]
    found = errors_of("POSTURE (0, -45, 0, -135, 0, 90, 400) DEG\nPOSTURE (0, 0) DEG\n",
                      panda)
    assert [(e.line, e.column) for e in found] == [(1, 34), (2, 9)]
    assert "joint 7 = 400.0 deg is outside its range -166 .. 166 deg" in found[0].message
    assert "POSTURE must be a vector of 7 components, found a vector of 2" in found[1].message


def test_posture_compiles_to_radians_deg_by_default(arms):
    _, panda = arms["panda"]
    plan = compile_source("posture (0, -45, 0, -135, 0, 90, 45)\n", "p.cos", robot=panda)
    [step] = plan.steps
    assert isinstance(step, P.SetPosture)
    assert np.allclose(step.q, np.radians([0, -45, 0, -135, 0, 90, 45]))


def test_press_estimates_joint_1_about_its_own_axis(arms):
    """The UR5's joint 1 turns about the base's z axis, as the PUMA's: 150 N sideways at
    0.45 m is 67.5 N m, within its 150 N m."""
    _, ur5 = arms["ur5"]
    assert isinstance(ur5, ModelKinematics)
    assert ur5.joint1_axis[1] == pytest.approx((0.0, 0.0, 1.0))
    compile_source("MOVE TO (0.45, 0, 0.3)\nPRESS 150 N ALONG (0, 1, 0)\n", "press.cos",
                   robot=ur5)
    [error] = errors_of("MOVE TO (0.45, 0, 0.3)\nPRESS 400 N ALONG (0, 1, 0)\n", ur5)
    assert "needs 180.0 N m at joint 1 here, more than its limit of 150 N m" in error.message


# -- the command line -----------------------------------------------------------------------


@pytest.mark.parametrize("args, words", [
    (("--robot", "kuka"), "robot: expected one of puma560, panda, ur5, or the path of a "
     ".urdf file, got 'kuka'"),
    (("--robot", "missing.urdf"), "cannot use the robot description 'missing.urdf': No such "
     "file"),
    (("--robot", "panda", "--tool-frame", "panda_hand"), "--tool-frame names a frame of a "
     "URDF file: give it with --robot PATH.urdf"),
    (("--robot", "ur5", "--eedp", "table"), "--eedp table is the PUMA 560's"),
    (("--robot", "panda", "--eedp", "poly"), "--eedp poly is the PUMA 560's"),
])
def test_a_bad_robot_is_an_error_before_anything_moves(tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    program = tmp_path / "p.cos"
    program.write_text("MOVE BY (0, 0, 0.01)\n")
    status, out, err = cli("run", str(program), "--trace", "out.csv", *args)
    assert status == 2
    assert err.startswith("cosmos: error: ") and words in err
    assert "Traceback" not in err
    assert not (tmp_path / "out.csv").exists()
    if "--eedp" not in args:
        status, _, err = cli("check", str(program), *args)
        assert status == 2 and words in err


def test_a_urdf_whose_meshes_do_not_load_is_used_with_a_warning(tmp_path):
    """A link's collision mesh that is not there: the arm is used (check exits 0), and the
    command says, as a warning naming the file, what did not load and what the capsules
    obstacles are kept from were made of instead."""
    from test_robots import urdf_missing_a_mesh

    path = urdf_missing_a_mesh(tmp_path)
    program = tmp_path / "p.cos"
    program.write_text("MOVE JOINTS (10, 10) DEG IN 0.5 S\n")
    status, out, err = cli("check", str(program), "--robot", str(path))
    assert status == 0 and "no errors" in out
    lines = err.splitlines()
    assert lines[0].startswith(f"cosmos: warning: {path}: its collision geometry could not be "
                               "loaded (") and "nowhere/x.stl" in lines[0]
    assert lines[1] == (f"cosmos: warning: {path}: the capsules of link1, link2 (what "
                        "obstacles are kept from) are made from their inertias, and may not "
                        "cover their bodies")
    assert len(lines) == 2


def test_a_urdf_path_with_its_tool_frame_checks(tmp_path):
    from cosmos.robot.urdf import ARMS, robots_folder

    urdf = robots_folder() / ARMS["ur5"][0]
    program = tmp_path / "p.cos"
    program.write_text("MOVE JOINTS (0, -90, 90, -90, -90, 0) DEG\nMOVE TO (2, 0, 0)\n")
    status, _, err = cli("check", str(program), "--robot", str(urdf), "--tool-frame", "tool0")
    assert status == 2
    assert "p.cos:2:1: error: target (2.000, 0.000, 0.000) is out of reach" in err
    status, _, err = cli("check", str(program), "--robot", str(urdf), "--tool-frame", "nose")
    assert status == 2 and "has no frame 'nose' for the tool" in err


def test_the_repl_drives_the_panda(arms):
    out, err = io.StringIO(), io.StringIO()
    text = ("MOVE JOINTS (0, -30, 0, -120, 0, 90, 45) DEG\nPOSTURE (0, -30, 0, -120, 0, 90, 45)"
            "\nMOVE BY (0, 0, 0.02)\nPRINT HERE\nMOVE JOINTS (0, 0, 0, 0, 0, 0, 0) DEG\n")
    stdin = io.TextIOWrapper(io.BytesIO(text.encode()))
    args = argparse.Namespace(view=False, host="127.0.0.1", servo_rate=1000.0, history=None,
                              robot="panda", tool_frame=None)
    status = run_repl(args, stdin, out, err)
    robot, _ = arms["panda"]
    q = np.radians([0, -30, 0, -120, 0, 90, 45])
    expected = robot.tool_placement(q).translation + [0, 0, 0.02]
    printed = [float(v) for v in out.getvalue().split("(")[1].split(")")[0].split(",")]
    assert status == 1  # (the last line: joint 4 = 0 deg is outside -176 .. -4 deg)
    assert np.allclose(printed[:3], expected, atol=1e-3)
    said = err.getvalue()
    assert "<repl>:5:" in said and "joint 4 = 0.0 deg is outside its range" in said


# -- the examples through the real command line ---------------------------------------------


@pytest.fixture(scope="module")
def runs(tmp_path_factory, arms):
    """Each example run once on its arm: (trace, plan, robot)."""
    folder = tmp_path_factory.mktemp("arms")
    done = {}
    for program, name in (("panda_tour", "panda"), ("panda_null_space", "panda"),
                          ("ur5_tour", "ur5")):
        trace = folder / f"{program}.csv"
        result = cosmos("run", str(PROGRAMS / f"{program}.cos"), "--robot", name, "--trace",
                        str(trace), cwd=folder)
        assert result.returncode == 0, result.stderr
        assert "Traceback" not in result.stderr
        robot, kinematics = arms[name]
        plan = compile_source((PROGRAMS / f"{program}.cos").read_text(), program,
                              robot=kinematics)
        done[program] = (read_trace(trace), plan, robot, trace)
    return done


def _positions(trace: dict) -> np.ndarray:
    return np.column_stack([trace[c] for c in ("x", "y", "z")])


@pytest.mark.parametrize("program", ["panda_tour", "ur5_tour"])
def test_each_move_ends_on_its_target_along_a_straight_line(runs, program):
    trace, plan, _, _ = runs[program]
    x, lines = _positions(trace), trace["line"].astype(int)
    quat = np.column_stack([trace[c] for c in ("qw", "qx", "qy", "qz")])
    moves = [step for step in plan.steps if type(step) is P.Move]
    assert len(moves) >= 4
    for step in moves:
        rows = np.flatnonzero(lines == step.location.line)
        start = x[rows[0] - 1]
        target = np.array(step.target.position if isinstance(step.target, P.Pose)
                          else step.target) + (start if step.relative else 0.0)
        assert np.linalg.norm(x[rows[-1]] - target) < 1e-3, step.location.line
        if isinstance(step.target, P.Pose):
            error = ori.orientation_error(quat[rows[-1]], np.array(step.target.orientation))
            assert math.degrees(np.linalg.norm(error)) < 0.1
        u = (target - start) / np.linalg.norm(target - start)
        relative = x[rows] - start
        off_line = np.linalg.norm(relative - np.outer(relative @ u, u), axis=1)
        assert off_line.max() < 1e-3, step.location.line


@pytest.mark.parametrize("program", ["panda_tour", "panda_null_space", "ur5_tour"])
def test_no_joint_reaches_its_limit_and_the_torques_stay_within_theirs(runs, program):
    trace, _, robot, path = runs[program]
    n = robot.nv
    assert read_header(path)[:12 + 3 * n] == columns(n)[:12 + 3 * n]
    q = np.column_stack([trace[f"q{i}"] for i in range(1, n + 1)])
    tau = np.column_stack([trace[f"tau{i}"] for i in range(1, n + 1)])
    margin = np.minimum(q - robot.lower, robot.upper - q).min()
    assert margin > math.radians(5.0)
    assert (np.abs(tau) / robot.torque_limit).max() < 0.9


def test_posture_swings_the_panda_elbow_while_the_tool_holds_its_pose(runs):
    trace, plan, robot, _ = runs["panda_null_space"]
    lines = trace["line"].astype(int)
    postures = [step for step in plan.steps if isinstance(step, P.SetPosture)]
    assert len(postures) == 2
    held = np.flatnonzero(lines >= postures[0].location.line)
    x = _positions(trace)[held]
    quat = np.column_stack([trace[c] for c in ("qw", "qx", "qy", "qz")])[held]
    q = np.column_stack([trace[f"q{i}"] for i in range(1, 8)])[held]
    moved = np.linalg.norm(x - x[0], axis=1).max()
    turned = max(np.linalg.norm(ori.orientation_error(k, quat[0])) for k in quat[::10])
    assert moved < 0.5e-3 and math.degrees(turned) < 0.5
    # The elbow's swing (as tests/test_robots.py measures it): the angle of the elbow
    # (joint 4's origin) about the line from the shoulder to the wrist (joints 2 and 6).
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()

    def swivel(angles):
        pin.forwardKinematics(model, data, angles)
        shoulder, elbow, wrist = (data.oMi[j].translation for j in (2, 4, 6))
        axis = (wrist - shoulder) / np.linalg.norm(wrist - shoulder)
        out = elbow - shoulder - axis * ((elbow - shoulder) @ axis)
        reference = np.cross(axis, [0.0, 0.0, 1.0])
        return math.degrees(math.atan2(np.cross(reference, out) @ axis, reference @ out))

    start = swivel(q[0])
    for step, turn in zip(postures, (30.0, -30.0), strict=True):
        end = np.flatnonzero(lines[held] == step.location.line + 1)[-1]  # after its WAIT
        assert swivel(q[end]) - start == pytest.approx(turn, abs=0.5)
        assert np.abs(q[end] - np.array(step.q)).max() < math.radians(1.0)


def test_a_panda_trace_plots_with_its_own_limits(runs, tmp_path):
    _, _, _, trace = runs["panda_tour"]
    image = tmp_path / "panda.png"
    status, out, err = cli("plot", str(trace), "-o", str(image), "--robot", "panda")
    assert (status, err) == (0, "") and image.stat().st_size > 10_000
    status, _, err = cli("plot", str(trace), "-o", str(image))
    assert status == 2
    assert "is not a trace of the PUMA 560: it has 7 joints, not 6 (give the arm it is of " \
           "with --robot)" in err


def test_check_simulate_reports_the_ur5_margins(runs):
    status, out, err = cli("check", "--simulate", "--json", str(PROGRAMS / "ur5_tour.cos"),
                           "--robot", "ur5")
    assert (status, err) == (0, "")
    assert '"status": 0' in out


def test_a_loaded_arms_hand_is_its_last_links_capsule_in_the_obstacle_check(arms):
    """The tool point 180 mm from a ball's surface: clear for the PUMA's 40 mm hand, not for
    the Panda's (its last capsule, link 7 with the hand, 113 mm)."""
    source = ("AVOID SPHERE ball CENTER (0.45, 0.0, 0.45) RADIUS 0.05\n"
              "MOVE TO (0.45, 0.0, 0.68) IN 2 S\n")
    compile_source(source, "arm.cos")  # the PUMA: 180 - 40 mm is beyond the 100 mm margin
    panda, kinematics = arms["panda"]
    hand = panda.spec.capsules[-1].radius
    assert 0.1 < hand < 0.13
    [error] = errors_of(source, kinematics)
    assert (error.line, error.column) == (2, 1)
    assert f"the hand (radius {hand * 1e3:.0f} mm) would be within its margin" in error.message
