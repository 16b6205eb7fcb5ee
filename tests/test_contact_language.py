"""The contact and force statements (LANGUAGE.md v1): SURFACE, UNTIL, FORCE, PRESS, FORGET.

What ``cosmos check`` makes of them: the plan's steps and their values in SI units, and each
mistake an error at its line and column, before anything moves (the runs are in
test_contact_runs.py).
"""

from __future__ import annotations

import io
import math
import re

import numpy as np
import pytest

from cosmos.cli import main
from cosmos.control import shapes
from cosmos.lang.compiler import compile_source
from cosmos.plan import plan as P

HEADER = re.compile(r"^(?P<file>[^:]+):(?P<line>\d+):(?P<col>\d+): error: (?P<message>.*)$")
ABOVE = "MOVE TO (0.5, 0.1, 0.35)\n"
TABLE = "SURFACE table PLANE THROUGH (0, 0, 0.30) NORMAL (0, 0, 1)"


def steps(source: str) -> list[P.Step]:
    return list(compile_source(source, "t.cos").leaves())


def test_surfaces_are_steps_with_their_shape_stiffness_and_friction():
    plan = steps(f"{TABLE} STIFFNESS 20 N/MM FRICTION 0.5\n"
                 "SURFACE block BOX CENTER (0.6, -0.2, 0.1) SIZE (200, 100, 50) MM "
                 "RPY (0, 0, 30)\n"
                 "SURFACE ball SPHERE CENTER (0.5, 0.2, 0.9) RADIUS 5 CM STIFFNESS 5000\n")
    table, block, ball = plan
    assert isinstance(table, P.Surface) and table.name == "table"
    assert table.stiffness == 20_000.0 and table.friction == 0.5
    assert table.shape[shapes.KIND] == shapes.PLANE
    assert np.allclose(table.shape[shapes.ORIGIN], (0, 0, 0.3))
    assert np.allclose(table.shape[shapes.AXIS], (0, 0, 1))
    assert block.shape[shapes.KIND] == shapes.BOX
    assert np.allclose(block.shape[shapes.HALF], (0.1, 0.05, 0.025))
    rotation = np.reshape(block.shape[shapes.ROTATION], (3, 3))
    assert np.allclose(rotation[:, 0], (math.cos(math.radians(30)),
                                        math.sin(math.radians(30)), 0))
    assert (block.stiffness, block.friction) == (P.DEFAULT_STIFFNESS, P.DEFAULT_FRICTION)
    assert ball.shape[shapes.RADIUS] == pytest.approx(0.05) and ball.stiffness == 5000.0


def test_guarded_moves_carry_their_condition():
    move_contact, move_force, move_along = steps(
        f"{ABOVE}MOVE BY (0, 0, -0.10) SPEED 0.02 UNTIL CONTACT\n"
        "MOVE TO (0.5, 0.1, 0.2) UNTIL FORCE > 5 N\n"
        "MOVE BY (0, 0, -50) MM UNTIL FORCE ALONG (0, 0, 2) > 8\n")[1:]
    assert move_contact.until == P.Until(P.CONTACT_FORCE, None, contact=True)
    assert move_contact.speed == 0.02 and move_contact.relative
    assert move_force.until.threshold == 5.0 and move_force.until.along is None
    assert move_along.until.threshold == 8.0
    assert np.allclose(move_along.until.along, (0, 0, 1))
    assert move_along.until.holds(np.array([0.0, 3.0, 8.5]))
    assert not move_along.until.holds(np.array([30.0, 0.0, 7.9]))
    assert move_force.until.holds(np.array([3.0, 4.0, 0.0])) is False  # |F| = 5, not over
    assert move_force.until.holds(np.array([3.0, 4.0, 0.1]))


def test_press_is_a_step_and_moves_after_it_are_checked_when_they_run():
    press, wipe, stiff = steps(f"{TABLE}\n{ABOVE}PRESS 15 N ALONG (0, 0, -1)\n"
                               "MOVE BY (0.10, 0, 0) IN 2 S\nSTIFF\n")[2:]
    assert isinstance(press, P.Press) and press.force == 15.0
    assert np.allclose(press.direction, (0, 0, -1))
    assert not wipe.checked  # its component along the force is dropped at run time
    assert isinstance(stiff, P.Stiff)


def test_a_guarded_move_may_aim_into_a_surface_a_plain_one_may_not():
    steps(f"{TABLE}\n{ABOVE}MOVE TO (0.5, 0.1, 0.25) UNTIL CONTACT\n")  # no error
    errors = check(f"{TABLE}\n{ABOVE}MOVE TO (0.5, 0.1, 0.25)\n")
    assert errors[0][:2] == (3, 1)
    assert "is 50.0 mm inside surface 'table': a plain move" in errors[0][2]


def test_forget_removes_a_surface_and_moves_may_then_go_there():
    plan = steps(f"{TABLE}\n{ABOVE}FORGET table\nMOVE TO (0.5, 0.1, 0.25)\n")
    forget = plan[2]
    assert isinstance(forget, P.Forget) and forget.surface and forget.name == "table"


def test_print_force_is_deferred_to_the_run():
    (printed,) = steps("PRINT FORCE\n")
    assert isinstance(printed.items[0], P.Deferred)


def check(source: str) -> list[tuple[int, int, str]]:
    """(line, column, message) of each error ``cosmos check`` prints, exit status 2."""
    stdin, stdout, stderr = io.StringIO(source), io.StringIO(), io.StringIO()
    status = main(["check", "-"], stdin=stdin, stdout=stdout, stderr=stderr)
    assert status == 2, stderr.getvalue()
    found = []
    for line in stderr.getvalue().splitlines():
        match = HEADER.match(line)
        if match:
            found.append((int(match["line"]), int(match["col"]), match["message"]))
    assert found and "Traceback" not in stderr.getvalue()
    return found


# (program, line, column, words)
ERRORS = [
    ("SURFACE t PLANE THROUGH (0, 0, 0.3) NORMAL (0, 0, 0)\n", 1, 44, "NORMAL has zero length"),
    ("SURFACE t PLANE THROUGH (0, 0, 0.3) NORMAL (0, 0, 1) STIFFNESS 0\n", 1, 64,
     "STIFFNESS must be more than 0"),
    ("SURFACE t PLANE THROUGH (0, 0, 0.3) NORMAL (0, 0, 1) STIFFNESS -5 N/MM\n", 1, 64,
     "STIFFNESS must be more than 0"),
    ("SURFACE t PLANE THROUGH (0, 0, 0.3) NORMAL (0, 0, 1) STIFFNESS 1e7\n", 1, 64,
     "STIFFNESS must be from 100 to 200000 N/m"),
    ("SURFACE t PLANE THROUGH (0, 0, 0.3) NORMAL (0, 0, 1) STIFFNESS 5 S\n", 1, 64,
     "STIFFNESS must be a stiffness (units N/M, N/MM)"),
    ("SURFACE t PLANE THROUGH (0, 0, 0.3) NORMAL (0, 0, 1) FRICTION -0.1\n", 1, 63,
     "FRICTION must be at least 0"),
    ("SURFACE t PLANE THROUGH (0, 0, 0.3) NORMAL (0, 0, 1) FRICTION 0.3 FRICTION 0.2\n", 1, 67,
     "FRICTION is given twice"),
    ("SURFACE b BOX CENTER (0.6, 0, 0.1) SIZE (0.2, 0, 0.2)\n", 1, 41,
     "a box needs three sizes more than 0"),
    ("SURFACE s SPHERE CENTER (0.5, 0, 0.4) RADIUS -1\n", 1, 46, "RADIUS must be more than 0"),
    ("SURFACE t PLANE THROUGH (0, 0, 1.0) NORMAL (0, 0, 1)\n", 1, 1,
     "inside surface 't' when it appears"),
    (f"{TABLE}\n{TABLE}\n", 2, 1, "surface 'table' is already defined at line 1"),
    (f"POINT table = (0.5, 0, 0.4)\n{TABLE}\n", 2, 1,
     "'table' is already a point (line 1); it cannot be redefined as a surface"),
    ("MOVE BY (0, 0, 0) UNTIL CONTACT\n", 1, 9, "a guarded move must move"),
    (f"{ABOVE}MOVE TO (0.5, 0.1, 0.35) UNTIL CONTACT\n", 2, 26, "a guarded move must move"),
    ("MOVE BY (0, 0, -0.1) UNTIL FORCE > 0 N\n", 1, 36, "the force of UNTIL must be more than 0"),
    ("MOVE BY (0, 0, -0.1) UNTIL FORCE > 5 MM\n", 1, 36, "the force of UNTIL must be a force"),
    ("MOVE BY (0, 0, -0.1) UNTIL FORCE > 5000 N\n", 1, 36, "at most 1000 N"),
    ("MOVE BY (0, 0, -0.1) UNTIL FORCE ALONG (0, 0, 0) > 5 N\n", 1, 40, "ALONG has zero length"),
    ("MOVE BY (0, 0, -0.1) UNTIL CONTACT UNTIL CONTACT\n", 1, 36, "UNTIL is given twice"),
    ("MOVE BY (0, 0, -0.1) UNTIL FORCE 5 N\n", 1, 34, "expected"),
    ("WAIT 1 UNTIL CONTACT\n", 1, 8, "UNTIL"),
    ("PRESS 0 N ALONG (0, 0, -1)\n", 1, 7, "PRESS must be more than 0"),
    ("PRESS 15 MM ALONG (0, 0, -1)\n", 1, 7, "PRESS must be a force"),
    ("PRESS 15 N ALONG (0, 0, 0)\n", 1, 18, "ALONG has zero length"),
    ("PRESS 2000 N ALONG (0, 0, -1)\n", 1, 7, "at most 1000 N"),
    ("PRESS 300 N ALONG (0, 1, 0)\n", 1, 7,
     "needs 178.9 N m at joint 1 here, more than its limit of 97.6 N m"),
    ("PRESS 15 N ALONG (0, 0, -1)\nMOVE BY (0, 0, -0.1) UNTIL CONTACT\n", 2, 22,
     "a guarded move while pressing would stop at once"),
    ("POINT p = (0.5, 0, 0.4)\nFORGET p\n", 2, 1, "'p' is a point, not an obstacle or a surface"),
    ("FORGET nothing\n", 1, 1, "unknown name 'nothing'"),
    ("POINT p = FORCE\n", 1, 11, "must be a length"),
]


@pytest.mark.parametrize("source, line, column, words", ERRORS)
def test_mistakes_are_errors_at_their_place(source, line, column, words):
    first = check(source)[0]
    assert first[:2] == (line, column), first
    assert words in first[2], first
