"""Contact and force in real runs: guarded moves, PRESS, wiping, collisions (issue 13).

Every figure is read from the trace of ``cosmos run`` (its own entry point, or a process for
the example programs): the tool's path, the surfaces' force on it (``cfx..cfz``), the
orientation and the torques.
"""

from __future__ import annotations

import io
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosmos.cli import main
from cosmos.observers.trace import read_trace
from cosmos.robot import puma560_spec

PROGRAMS = Path(__file__).resolve().parent.parent / "programs"
HEADER = re.compile(r"^(?P<file>[^:]+):(?P<line>\d+):(?P<col>\d+): (?P<kind>[a-z ]+): "
                    r"(?P<message>.*)$")
TABLE_Z = 0.25
DOWN = ("TOOL (0, 0, 0.10)\n"  # line 1
        "MOVE JOINTS (0, 45, -180, 0, -45, 0) IN 2 S\n"  # line 2: the pad pointing down
        "SURFACE table PLANE THROUGH (0, 0, 0.25) NORMAL (0, 0, 1) STIFFNESS {k}\n"  # line 3
        "MOVE TO (0.55, -0.05, 0.27)\n"  # line 4: 2 cm above it
        "MOVE BY (0, 0, -0.05) SPEED 0.02 UNTIL CONTACT\n")  # line 5: down at 20 mm/s


def run(source: str, tmp_path: Path) -> tuple[int, str, str, dict]:
    """``cosmos run`` of ``source``: status, standard output, standard error, trace."""
    path = tmp_path / "prog.cos"
    path.write_text(source, encoding="utf-8")
    trace = tmp_path / "trace.csv"
    out, err = io.StringIO(), io.StringIO()
    status = main(["run", str(path), "--trace", str(trace)], stdout=out, stderr=err)
    return status, out.getvalue(), err.getvalue(), read_trace(trace)


def first_error(err: str) -> re.Match[str]:
    match = HEADER.match(err.splitlines()[0])
    assert match, err
    assert "Traceback" not in err
    return match


def angle_deg(trace: dict, rows: np.ndarray) -> np.ndarray:
    """The tool's rotation [deg] at ``rows`` from its orientation at the first of them."""
    q = np.stack([trace[c][rows] for c in ("qw", "qx", "qy", "qz")], axis=1)
    return np.degrees(2.0 * np.arccos(np.clip(np.abs(q @ q[0]), 0.0, 1.0)))


def torque_shares(trace: dict, rows: np.ndarray) -> float:
    """The largest |tau_i| / limit_i at ``rows``."""
    limits = puma560_spec().torque_limit
    return max(float(np.abs(trace[f"tau{i + 1}"][rows]).max() / limits[i]) for i in range(6))


def test_a_guarded_move_stops_on_the_table_gently(tmp_path):
    status, out, err, trace = run(DOWN.format(k=50000) + "PRINT HERE\nWAIT 0.5 S\n", tmp_path)
    assert status == 0, err
    guarded = trace["line"] == 5
    force = np.linalg.norm(np.stack([trace[c] for c in ("cfx", "cfy", "cfz")]), axis=0)
    assert force[guarded].max() <= 25.0  # the touch at 20 mm/s, the stop
    assert 5.0 < force[guarded].max()  # (it did meet the table)
    z = trace["z"]
    # Where it stopped: on the surface, within 1 mm, no deeper than the force explains.
    assert np.all(z[guarded] > TABLE_Z - force[guarded] / 50000 - 1e-4)
    assert abs(z[-1] - TABLE_Z) < 1e-3
    here = [float(v) for v in re.findall(r"-?\d+\.\d+", out.splitlines()[0])]
    assert abs(here[2] - TABLE_Z) < 1e-3  # HERE is where it stopped
    assert abs(here[0] - 0.55) < 1e-3 and abs(here[1] + 0.05) < 1e-3
    # It did not go on to its target, 3 cm further down.
    assert z.min() > TABLE_Z - 1e-3


def test_a_guarded_move_on_a_force_along_a_direction(tmp_path):
    source = DOWN.format(k=50000).replace("UNTIL CONTACT", "UNTIL FORCE ALONG (0, 0, 1) > 8 N")
    status, _, err, trace = run(source + "PRINT FORCE\n", tmp_path)
    assert status == 0, err
    guarded = trace["line"] == 5
    assert trace["cfz"][guarded].max() > 8.0  # it pressed on until 8 N, then stopped
    assert trace["cfz"][guarded].max() < 25.0


@pytest.fixture(scope="module")
def wipe(tmp_path_factory) -> dict:
    """PRESS 15 N, a 10 cm wipe in 2 s, PRESS 20 N (5 N more), WAIT, the wipe back."""
    source = DOWN.format(k=50000) + ("PRESS 15 N ALONG (0, 0, -1)\n"  # line 6
                                     "MOVE BY (0.10, 0, 0) IN 2 S\n"  # line 7
                                     "PRESS 20 N ALONG (0, 0, -1)\n"  # line 8
                                     "WAIT 0.5 S\n"  # line 9
                                     "MOVE BY (-0.10, 0, 0) IN 2 S\n"  # line 10
                                     "STIFF\n"
                                     "MOVE BY (0, 0, 0.05) IN 1 S\n")  # line 12
    status, _, err, trace = run(source, tmp_path_factory.mktemp("wipe"))
    assert status == 0, err
    return trace


def test_pressing_while_wiping_holds_the_force_the_path_and_the_orientation(wipe):
    rows = np.nonzero(wipe["line"] == 7)[0]
    force = wipe["cfz"][rows]
    assert force.min() > 5.0  # contact never lost
    assert abs(force.mean() - 15.0) <= 1.0
    assert math.sqrt(np.mean((force - 15.0) ** 2)) <= 1.5
    assert wipe["x"][rows[-1]] - wipe["x"][rows[0]] == pytest.approx(0.10, abs=1e-3)
    assert np.abs(wipe["y"][rows] + 0.05).max() < 1e-3  # the straight line, across the force
    assert angle_deg(wipe, rows).max() < 0.5
    assert torque_shares(wipe, rows) < 1.0


def test_a_change_of_the_force_does_not_move_the_tool_across_it(wipe):
    rows = np.nonzero(np.isin(wipe["line"], (8, 9)))[0]
    assert wipe["cfz"][rows[-1]] == pytest.approx(20.0, rel=0.05)
    across = np.hypot(wipe["x"][rows] - wipe["x"][rows[0]], wipe["y"][rows] - wipe["y"][rows[0]])
    assert across.max() < 2e-4


def test_lifting_off_after_stiff_ends_the_contact(wipe):
    lift = wipe["line"] == 12
    assert wipe["cfz"][lift][-1] == 0.0
    assert wipe["z"][-1] == pytest.approx(TABLE_Z + 0.05, abs=1e-3)


@pytest.mark.parametrize("stiffness", [5000, 50000, 200000])
def test_a_force_step_settles_fast_without_overshoot_or_bouncing(tmp_path, stiffness):
    source = DOWN.format(k=stiffness) + ("PRESS 5 N ALONG (0, 0, -1)\n"  # line 6
                                         "WAIT 0.5 S\n"
                                         "PRESS 15 N ALONG (0, 0, -1)\n"  # line 8: the step
                                         "WAIT 1 S\n")  # line 9
    status, _, err, trace = run(source, tmp_path)
    assert status == 0, err
    rows = np.nonzero(np.isin(trace["line"], (8, 9)))[0]
    t, force = trace["t"][rows] - trace["t"][rows[0]], trace["cfz"][rows]
    outside = np.nonzero(np.abs(force - 15.0) > 0.05 * 15.0)[0]
    assert t[outside[-1]] <= 0.5  # settled within 5 % in 0.5 s
    assert force.max() <= 1.25 * 15.0
    pressing = np.nonzero(trace["line"] >= 6)[0]
    touched = pressing[np.nonzero(trace["cfz"][pressing] > 0.5)[0][0]]
    assert np.all(trace["cfz"][touched:] > 0.0)  # never bounced off once pressing


def test_press_and_comply_let_a_push_slide_the_tool_on_the_table(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "cosmos", "run", str(PROGRAMS / "press_push.cos"),
                           "--trace", str(tmp_path / "t.csv")], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    trace = read_trace(tmp_path / "t.csv")
    push = np.nonzero(trace["fy"] > 0)[0]
    assert trace["y"][push[-1]] - trace["y"][push[0]] > 0.01  # it slid along the push
    assert np.all(trace["cfz"][push] > 8.0)  # pressing all the while (10 N)
    assert np.abs(trace["z"][push] - TABLE_Z).max() < 1e-3


@pytest.mark.parametrize("name", ["press_wipe.cos", "edge_find.cos"])
def test_the_contact_examples_run_through_the_command_line(tmp_path, name):
    proc = subprocess.run([sys.executable, "-m", "cosmos", "run", str(PROGRAMS / name),
                           "--trace", str(tmp_path / "t.csv")], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    trace = read_trace(tmp_path / "t.csv")
    assert trace["cfz"].max() > 2.0  # it touched
    assert trace["cfz"][-1] == 0.0  # and left
    if name == "edge_find.cos":
        lines = proc.stdout.splitlines()
        top = [float(v) for v in re.findall(r"-?\d+\.\d+", lines[0])]
        side = [float(v) for v in re.findall(r"-?\d+\.\d+", lines[1])]
        assert top[2] == pytest.approx(0.30, abs=1e-3)  # the block's top
        assert side[0] == pytest.approx(0.55, abs=1e-3)  # its side at x = 0.55


# (program, line, words): failures at run time, exit 1, the line and the reason.
FAILURES = [
    ("SURFACE table PLANE THROUGH (0, 0, 0.05) NORMAL (0, 0, 1)\n"
     "MOVE TO (0.55, -0.05, 0.35)\nMOVE BY (0, 0, -0.05) UNTIL CONTACT\n", 3,
     "the guarded move reached its target without CONTACT"),
    ("SURFACE table PLANE THROUGH (0, 0, 0.05) NORMAL (0, 0, 1)\n"
     "MOVE TO (0.55, -0.05, 0.35)\nPRESS 10 N ALONG (0, 0, -1)\n", 3,
     "PRESS found no contact within 200 mm"),
    ("TOOL (0, 0, 0.10)\nMOVE JOINTS (0, 45, -180, 0, -45, 0) IN 2 S\n"
     "SURFACE table PLANE THROUGH (0, 0, 0.25) NORMAL (0, 0, 1)\n"
     "MOVE TO (0.45, -0.05, 0.27)\nMOVE TO HERE + (0, 0, -0.03) IN 1 S\n", 5,
     "collision: the tool met surface 'table' with"),
    ("MOVE TO (0.55, -0.15, 0.35)\n"
     "SURFACE block BOX CENTER (0.55, 0, 0.35) SIZE (0.1, 0.05, 0.1)\n"
     "MOVE TO (0.55, 0.15, 0.35) IN 2 S\n", 3,
     "inside surface 'block' (a collision)"),
]


@pytest.mark.parametrize("source, line, words", FAILURES)
def test_failures_stop_at_their_line_the_arm_holding(tmp_path, source, line, words):
    status, _, err, trace = run(source, tmp_path)
    assert status == 1
    match = first_error(err)
    assert match["kind"] == "runtime error" and int(match["line"]) == line
    assert words in match["message"]
    assert trace["t"][-1] > 0.0  # the trace was written to the end
    speed = np.abs(np.stack([trace[f"dq{i}"][-1] for i in range(1, 7)])).max()
    assert speed < 0.05  # at rest (the brake or the hold)


def test_a_link_driven_into_the_table_is_named(tmp_path):
    source = ("SURFACE table PLANE THROUGH (0, 0, 0.40) NORMAL (0, 0, 1)\n"  # the shoulder at 0.672
              "MOVE JOINTS (0, 0, -180, 0, 45, 0) IN 3 S\n")  # the forearm down to z = 0.24
    status, _, err, _ = run(source, tmp_path)
    assert status == 1
    match = first_error(err)
    assert int(match["line"]) == 2
    assert "inside surface 'table' (a collision)" in match["message"]
    assert re.search(r"the (upper arm|forearm|elbow|hand)", match["message"])


def test_a_recording_shows_the_surfaces_of_a_real_run(tmp_path):
    (tmp_path / "p.cos").write_text(DOWN.format(k=50000) + "PRESS 10 N ALONG (0, 0, -1)\n")
    out = tmp_path / "p.html"
    status = main(["run", str(tmp_path / "p.cos"), "--record", str(out)], stdout=io.StringIO(),
                  stderr=io.StringIO())
    assert status == 0
    from test_view import commands_of  # (the recording's decoded Meshcat commands)

    objects = {c["path"]: c["object"] for c in commands_of(out) if c["type"] == "set_object"}
    table = objects["/meshcat/surfaces/table/body"]
    assert table["materials"][0]["opacity"] == 1.0  # drawn solid
    assert table["geometries"][0]["type"] == "BoxGeometry"  # the plane's slab
    assert any(path.startswith("/meshcat/contact") for path in objects)  # the force's arrow


def test_the_plot_draws_the_sensed_force_against_the_commanded(wipe):
    from matplotlib.figure import Figure

    from cosmos.plot import _plot_forces

    axes = Figure().add_subplot()
    _plot_forces(axes, wipe["t"], wipe)
    styles = {line.get_label(): line.get_linestyle() for line in axes.get_lines()}
    assert styles["cfz"] == "--" and styles["pfz"] == ":"  # sensed dashed, commanded dotted
    commanded = next(line for line in axes.get_lines() if line.get_label() == "pfz")
    assert set(np.unique(commanded.get_ydata())) <= {0.0, 15.0, 20.0}  # -f d: 15 N, then 20
    assert "PRESS" in axes.get_title(loc="left")


def test_a_guarded_via_move_stops_on_the_way(tmp_path):
    source = DOWN.format(k=50000).replace(
        "MOVE BY (0, 0, -0.05) SPEED 0.02 UNTIL CONTACT",
        "MOVE TO (0.60, -0.05, 0.20) VIA (0.57, -0.05, 0.26) IN 4 S UNTIL CONTACT")
    status, _, err, trace = run(source + "PRINT HERE\n", tmp_path)
    assert status == 0, err
    guarded = trace["line"] == 5
    assert trace["cfz"][guarded].max() < 25.0
    assert abs(trace["z"][-1] - TABLE_Z) < 1e-3  # stopped on the table, short of its target
    assert trace["x"][-1] < 0.60 - 5e-3
