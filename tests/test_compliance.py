"""Compliance in a line, a plane, a circle and a sphere: pushes, measured from the traces."""

from __future__ import annotations

import numpy as np
import pytest
from test_programs import lines_starting, run_program

from cosmos.control import orientation as ori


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

    # A 10 N push tangent to it: at least 5 cm along it, and still on it.
    rows = line == tangent_push
    path = np.linalg.norm(np.diff(x[rows], axis=0), axis=1).sum()
    assert np.linalg.norm(x[rows][-1] - x[rows][0]) > 0.05 and path > 0.05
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
