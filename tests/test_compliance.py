"""Compliance in a line, a plane, a circle and a sphere: pushes, measured from the traces."""

from __future__ import annotations

import io
import math
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from test_programs import lines_starting, run_program

from cosmos.cli import main
from cosmos.control import orientation as ori
from cosmos.control import shapes
from cosmos.observers.trace import read_trace
from cosmos.robot import puma560


def positions(trace):
    return np.column_stack([trace["x"], trace["y"], trace["z"]])


def quats(trace):
    return np.column_stack([trace[c] for c in ("qw", "qx", "qy", "qz")])


# Distance from a point to each constraint, by its definition (not the controller's code).
def off_line(x, through, along):
    d = x - through
    return np.linalg.norm(d - np.outer(d @ along, along), axis=1)


def off_plane(x, through, normal):
    return np.abs((x - through) @ normal)


def off_circle(x, centre, normal, radius):
    d = x - centre
    height = d @ normal
    radial = np.linalg.norm(d - np.outer(height, normal), axis=1)
    return np.hypot(radial - radius, height)


def off_sphere(x, centre, radius):
    return np.abs(np.linalg.norm(x - centre, axis=1) - radius)


CASES = {
    # program: (distance off the constraint, given where the tool was when COMPLY ran)
    "comply_line": lambda start: (lambda x: off_line(x, start, np.array([0.0, 1.0, 0.0]))),
    "comply_plane": lambda start: (lambda x: off_plane(x, start, np.array([0.0, 0.0, 1.0]))),
    "comply_circle": lambda start: (lambda x: off_circle(
        x, start - [0.12, 0.0, 0.0], np.array([0.0, 0.0, 1.0]), 0.12)),
    "comply_sphere": lambda start: (lambda x: off_sphere(x, start - [0.0, 0.0, 0.15], 0.15)),
}


@pytest.mark.parametrize("name", list(CASES))
def test_pushes_move_the_tool_along_the_constraint_not_off_it(tmp_path, name):
    trace, _ = run_program(name, tmp_path)
    x, q, line = positions(trace), quats(trace), trace["line"]
    comply = lines_starting(name, "COMPLY")[0]
    normal_push, tangent_push, stiff_push = lines_starting(name, "PUSH")
    # HERE, when the COMPLY line ran: it took no tick (the tool was on the constraint already).
    start = x[np.nonzero(line > comply)[0][0]]
    off = CASES[name](start)

    # A 10 N push normal to the constraint: less than 5 mm off it.
    rows = line == normal_push
    assert np.abs(np.column_stack([trace["fx"], trace["fy"], trace["fz"]])[rows]).max() == 10.0
    assert off(x[rows]).max() < 5e-3

    # A 10 N push tangent to it: a few cm along it (the default damping, 20 1/s), still on it.
    rows = line == tangent_push
    path = np.linalg.norm(np.diff(x[rows], axis=0), axis=1).sum()
    assert 0.02 < np.linalg.norm(x[rows][-1] - x[rows][0]) < 0.10 and 0.02 < path < 0.10
    assert off(x[rows]).max() < 5e-3

    # The orientation, held throughout the compliance: less than 1 degree of change.
    during = (line > comply) & (line < stiff_push)
    held = q[during][0]
    turned = max(np.linalg.norm(ori.orientation_error(qq, held)) for qq in q[during][::20])
    assert np.degrees(turned) < 1.0

    # After STIFF, the same push: less than 5 mm.
    rows = line == stiff_push
    assert np.linalg.norm(x[rows] - x[rows][0], axis=1).max() < 5e-3


def test_a_move_while_complying_goes_along_the_constraint_to_the_projection(tmp_path):
    trace, _ = run_program("comply_plane", tmp_path)
    x, line = positions(trace), trace["line"]
    move = [n for n in lines_starting("comply_plane", "MOVE TO")][-1]
    rows = line == move
    plane_z = x[line > lines_starting("comply_plane", "COMPLY")[0]][0][2]
    assert np.abs(x[rows][:, 2] - plane_z).max() < 2e-3  # it stayed in the plane
    assert np.linalg.norm(x[rows][-1] - [0.50, 0.10, plane_z]) < 1e-3  # above the target


# -- DAMPING, and the edge of the workspace ----------------------------------------------------

HEADER = re.compile(r"^(?P<file>[^:]+):(?P<line>\d+):(?P<col>\d+): (?P<kind>(runtime )?error): "
                    r"(?P<message>.*)$")


def run_text(source: str, tmp_path: Path) -> tuple[int, str, dict]:
    """``cosmos run`` of ``source`` (its own entry point): status, standard error, trace."""
    path = tmp_path / "prog.cos"
    path.write_text(source, encoding="utf-8")
    trace = tmp_path / "trace.csv"
    err = io.StringIO()
    status = main(["run", str(path), "--trace", str(trace)], stdout=io.StringIO(), stderr=err)
    return status, err.getvalue(), read_trace(trace)


def pushed(start: str, damping: str = "", push: str = "(10, 0, 0)", seconds: float = 1.0,
           wait: str = "WAIT 2 S") -> str:
    """The issue's program: a plane compliance at ``start``, a push in the plane, a WAIT."""
    return (f"MOVE TO {start} IN 1.5 S\n"
            f"COMPLY IN PLANE THROUGH HERE NORMAL (0, 0, 1){damping}\n"
            f"PUSH {push} N FOR {seconds:g} S\n"
            f"{wait}\n")


@pytest.mark.parametrize("start", ["(0.5963, -0.1501, 0.6575)", "(0.50, -0.05, 0.45)"])
def test_a_10_n_push_for_1_s_moves_the_tool_a_few_cm_at_the_default_damping(tmp_path, start):
    """It slid 27-31 cm at the old 5 1/s; at 20 1/s, 3-10 cm (docs/controller.md)."""
    status, err, trace = run_text(pushed(start), tmp_path)
    assert status == 0, err
    x = positions(trace)
    first = np.nonzero(trace["line"] == 3)[0][0]
    moved = np.linalg.norm(x[-1] - x[first])
    assert 0.03 < moved < 0.10
    assert np.linalg.norm(x[-1] - x[-101]) < 1e-5  # at rest by the end of the WAIT
    assert np.abs(x[first:, 2] - x[first, 2]).max() < 3e-3  # on the plane


def in_plane_speed(trace, rows) -> np.ndarray:
    x = positions(trace)[rows]
    return np.linalg.norm(np.diff(x[:, :2], axis=0), axis=1) / np.diff(trace["t"][rows])


@pytest.mark.parametrize("damping", [8.0, 20.0, 50.0])
def test_damping_gives_the_first_order_response_along_the_free_direction(tmp_path, damping):
    """Along the plane the closed loop is v' = a - k v (eq. 17 with F_m = -k v there): under
    the push the speed rises as (a/k)(1 - exp(-k t)), after it falls as exp(-k t)."""
    status, err, trace = run_text(pushed("(0.50, -0.05, 0.45)", f" DAMPING {damping:g}",
                                         seconds=0.5, wait="WAIT 1 S"), tmp_path)
    assert status == 0, err
    t = trace["t"]
    push, after = np.nonzero(trace["line"] == 3)[0], np.nonzero(trace["line"] == 4)[0]
    # After the push: the rate of the speed's decay over 1 to 3 time constants.
    speed = in_plane_speed(trace, after)
    time = t[after][1:] - t[after][0]
    window = (time > 1.0 / damping) & (time < 3.0 / damping)
    rate = -np.polyfit(time[window], np.log(speed[window]), 1)[0]
    assert rate == pytest.approx(damping, rel=0.05)
    # Under the push: v(2/k) / v(1/k) = (1 - exp(-2)) / (1 - exp(-1)) = 1 + exp(-1), whatever
    # a is (it varies by a few % over the window, as the tool moves and Lambda with it).
    speed = in_plane_speed(trace, push)
    time = t[push][1:] - t[push][0]
    one, two = np.searchsorted(time, 1.0 / damping), np.searchsorted(time, 2.0 / damping)
    assert speed[two] / speed[one] == pytest.approx(1.0 + math.exp(-1.0), rel=0.04)


def elbow_from_straight(trace) -> np.ndarray:
    """|q3 - q3 straight| [deg] at each tick (the straight elbow from the DH table)."""
    rows = puma560().spec.dh
    straight = -math.pi / 2 + math.atan2(abs(rows[2][1]), abs(rows[3][0]))
    return np.degrees(np.abs(trace["q3"] - straight))


def coupling_deflection(trace, rows, force, kp) -> np.ndarray:
    """The normal (z) deflection [m] a push ``force`` (3,) [N] gives at the rows' postures.

    Under the decoupled law the closed loop is x'' = F_m + Lambda^-1 F_ext (docs/controller.md):
    a push along the plane accelerates the stiff direction too, by (J A^-1 J^T F_ext)_z, which
    K_p e balances at e = (J A^-1 J^T F_ext)_z / K_p. From Pinocchio's A and the tool's J at the
    trace's postures, not the controller's code.
    """
    robot = puma560()
    model, data = robot.model, robot.model.createData()
    wrench = np.concatenate([force, np.zeros(3)])
    out = []
    for k in np.nonzero(rows)[0]:
        q = np.array([trace[f"q{i}"][k] for i in range(1, robot.nv + 1)])
        A = pin.crba(model, data, q)
        A = np.triu(A) + np.triu(A, 1).T
        pin.framesForwardKinematics(model, data, q)
        J = pin.computeFrameJacobian(model, data, q, robot.tool_frame, pin.LOCAL_WORLD_ALIGNED)
        out.append((J @ np.linalg.solve(A, J.T @ wrench))[2] / kp)
    return np.array(out)


def joint_speeds(trace) -> np.ndarray:
    return np.column_stack([trace[f"dq{i}"] for i in range(1, 7)])


EDGE = "(0.75, -0.15, 0.30)"  # the push from here takes the elbow to straight


def test_near_the_elbow_singularity_the_tool_stays_on_the_plane(tmp_path):
    """The push takes the arm to the edge of the workspace, the elbow to straight. Its joints
    meet their rate limits there (the PUMA's published speeds, 95 % of them) and joint 2 its
    torque limit: the free directions give way, the stiff one does not. The push's own
    coupling off the plane, (J A^-1 J^T F)_z / K_p (2.4-2.9 mm at the default K_p = 400), is
    cancelled with the wrist sensor's reading: the tool stays within 1 mm of the plane under
    the push and through the WAITs. (Before the free directions gave way, the joints' clamp
    took the tool 4.2 mm off in the WAIT; before the sensor's feed-forward, the coupling left it
    2.7 mm off at the push's end.)"""
    status, err, trace = run_text(pushed(EDGE, wait="WAIT 1 S\nWAIT 2 S"), tmp_path)
    assert status == 0, err
    line, z, t = trace["line"], trace["z"], trace["t"]
    plane = z[np.nonzero(line == 3)[0][0]]
    off = np.abs(z - plane)
    elbow = elbow_from_straight(trace)
    push, wait = line == 3, line == 4
    assert elbow[push].min() < 0.5  # the push reached the straight elbow
    late = push & (t > t[push][0] + 0.2)
    expected = coupling_deflection(trace, late, np.array([10.0, 0.0, 0.0]), 400.0)
    assert 2e-3 < np.abs(expected).min()  # what the coupling alone would do: 2-3 mm
    assert off[push | wait | (line == 5)].max() < 1e-3  # the plane held within 1 mm
    assert off[line == 5].max() < 1e-4  # and at rest on it
    assert elbow[wait | (line == 5)].max() < 6.0  # near the singularity all along
    # The joints within their speed limits (the model's; the controller keeps 95 % of them,
    # up to what the push adds in a servo period).
    speed = np.abs(joint_speeds(trace)) / puma560().model.velocityLimit
    assert speed.max() < 0.96


class Watch:
    """An observer: each tick's line, tool height, joint rates, commanded torques, flags, q3."""

    def __init__(self) -> None:
        self.rows: list[tuple] = []

    def on_tick(self, loop) -> None:
        c = loop.controller
        self.rows.append((loop.line, loop.arm.tool_pose().translation[2], *loop.arm.dq, *c.tau,
                          c.limited, c.slowed, loop.arm.q[2]))


def run_watched(source: str) -> np.ndarray:
    """Run ``source`` on the simulated arm: one :class:`Watch` row per tick (an array)."""
    from cosmos.interp.interpreter import Interpreter
    from cosmos.lang.compiler import compile_source
    from cosmos.session import simulated_loop

    loop = simulated_loop()
    watch = Watch()
    loop.observers.append(watch)
    Interpreter(loop, stdout=io.StringIO()).run(compile_source(source, "prog.cos", 1000.0))
    return np.array(watch.rows, dtype=float)


def test_with_stiffer_gains_the_tool_holds_the_plane_within_1_mm_at_the_straight_elbow():
    """At K_p = 1600 the push's coupling deflects the stiff direction by 0.6-0.7 mm: the tool
    is within 1 mm of the plane through the whole push, the straight elbow and both WAITs. The
    joints meet their limits there, and at every such tick the free directions gave way alone
    (the command never LIMITED, the stiff directions never changed); the joint rates and the
    commanded torques stay within the arm's limits."""
    rows = run_watched("GAINS KP 1600\n" + pushed(EDGE, wait="WAIT 1 S\nWAIT 2 S"))
    robot = puma560()
    line, z, dq, tau = rows[:, 0], rows[:, 1], rows[:, 2:8], rows[:, 8:14]
    limited, slowed = rows[:, 14].astype(bool), rows[:, 15].astype(bool)
    push, after = line == 4, line >= 4  # the push, and from it on
    plane = z[np.nonzero(push)[0][0]]
    assert elbow_from_straight({"q3": rows[:, 16]})[push].min() < 0.5
    assert np.abs(z[after] - plane).max() < 1e-3
    assert slowed[push].sum() > 50 and not limited[after].any()
    assert np.all(np.abs(dq) <= robot.model.velocityLimit)
    assert np.all(np.abs(tau) <= robot.torque_limit)


def test_where_the_arm_cannot_hold_the_plane_the_program_stops_naming_the_line(tmp_path):
    """Low on the plane z = 0, the push drives joint 2 towards its limit: holding the plane
    would take it past, so the run stops at the PUSH with the reason, the arm holding."""
    status, err, trace = run_text(pushed("(0.50, -0.15, 0.0)"), tmp_path)
    assert status == 1
    first = err.splitlines()[0]
    match = HEADER.match(first)
    assert match and match["kind"] == "runtime error", first
    assert (int(match["line"]), int(match["col"])) == (3, 1)
    assert "the arm cannot hold the tool on the compliance constraint" in match["message"]
    assert "joint 2" in match["message"] and "lower limit" in match["message"]
    off = float(re.search(r"it is ([0-9.]+) mm off it", match["message"])[1])
    assert 1.0 < off <= 6.0
    assert 4 not in trace["line"]  # the WAIT never ran
    assert "Traceback" not in err


# (program, line, column, words): DAMPING's errors, before anything moves.
PLANE = "COMPLY IN PLANE THROUGH (0.5, 0, 0.4) NORMAL (0, 0, 1)"
DAMPING_ERRORS = [
    (f"{PLANE} DAMPING 0.5\n", 1, 64, "DAMPING must be at least 1 and below 1000"),
    (f"{PLANE} DAMPING 1000\n", 1, 64, "DAMPING must be at least 1 and below 1000"),
    (f"{PLANE} DAMPING -5\n", 1, 64, "found -5"),
    (f"{PLANE} DAMPING 20 S\n", 1, 64, "DAMPING is a plain number, found a number (time"),
    (f"{PLANE} DAMPING (1, 2, 3)\n", 1, 64, "DAMPING must be a number"),
    (f"{PLANE} DAMPING 1e308 * 10\n", 1, 64, "too large (it is not a finite number)"),
    (f"{PLANE} DAMPING HERE\n", 1, 64, "DAMPING is a plain number"),
    (f"{PLANE} DAMPING\n", 1, 63, "missing value after DAMPING"),
    (f"{PLANE} DAMPING 20 DAMPING 30\n", 1, 67, "expected end of line after '20'"),
    ("WAIT 1\nCOMPLY ON SPHERE CENTER (0.5, 0, 0.4) RADIUS 0.1 DAMPING 0\n", 2, 58,
     "DAMPING must be at least 1"),
    ("COMPLY ON CIRCLE CENTER (0.5, 0, 0.4) NORMAL (0, 0, 1) RADIUS 0.1 DAMPING 0.1\n", 1, 75,
     "DAMPING must be at least 1"),
    ("COMPLY IN LINE THROUGH HERE ALONG (0, 1, 0) DAMPING 2000\n", 1, 53, "found 2000"),
    ("LET damping = 3\n", 1, 5, "'damping' is a keyword"),
]


@pytest.mark.parametrize("source, line, column, words", DAMPING_ERRORS)
def test_a_bad_damping_is_reported_at_its_line_and_column(tmp_path, source, line, column, words):
    path = tmp_path / "bad.cos"
    path.write_text(source, encoding="utf-8")
    err = io.StringIO()
    assert main(["check", str(path)], stdout=io.StringIO(), stderr=err) == 2
    first = err.getvalue().splitlines()[0]
    match = HEADER.match(first)
    assert match and match["kind"] == "error", first
    assert (int(match["line"]), int(match["col"])) == (line, column), first
    assert words in match["message"], first
    assert "Traceback" not in err.getvalue()


@pytest.mark.parametrize("source, damping", [
    (f"{PLANE} DAMPING 35\n", 35.0),
    ("LET k = 12\nCOMPLY IN LINE THROUGH (0.5, 0, 0.4) ALONG (0, 1, 0) DAMPING 2 * k\n", 24.0),
    ("COMPLY ON SPHERE CENTER (0.5, 0, 0.4) RADIUS 0.1 damping 1\n", 1.0),
    (f"{PLANE}\n", shapes.DEFAULT_DAMPING),
])
def test_damping_reaches_the_constraint_row(source, damping):
    from cosmos.lang.compiler import compile_program
    from cosmos.lang.parser import parse
    from cosmos.plan import plan as P

    comply = [step for step in compile_program(parse(source)).steps
              if isinstance(step, P.Comply)][0]
    assert comply.constraint[shapes.DAMPING] == damping
