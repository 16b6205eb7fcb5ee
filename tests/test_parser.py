"""The parser: source text -> syntax tree, and the syntax errors it reports."""

from __future__ import annotations

import dataclasses
import logging
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lark import Lark

from cosmos.errors import ArgumentError, CosmosSyntaxError
from cosmos.lang import parser as PM
from cosmos.lang import syntax as S
from cosmos.lang.parser import MAX_DEPTH, MAX_ERRORS, parse, parse_all
from cosmos.lang.units import UNITS

ROOT = Path(__file__).resolve().parents[1]
GRAMMAR = ROOT / "grammar" / "cosmos.lark"
PROGRAMS = sorted((ROOT / "programs").glob("*.cos"))


# ---------------------------------------------------------------- helpers


#: The units a message lists.
KNOWN = "(M, MM, CM, DEG, RAD, S, MS, N, M/S, MM/S, N/M, N/MM)"


def show(node: object) -> str:
    """A node without its positions, compactly: ``MoveTo(target=p1, ..., via=())``.

    A plain move's ``until=None`` is left out."""
    match node:
        case tuple():
            trailing = "," if len(node) == 1 else ""
            return "(" + ", ".join(show(item) for item in node) + trailing + ")"
        case S.Number(value, unit):
            return f"{value:g}" + (f" {unit}" if unit else "")
        case S.Vector(components, unit):
            return show(components) + (f" {unit}" if unit else "")
        case S.Name(name):
            return name
        case S.Here():
            return "HERE"
        case S.Force():
            return "FORCE"
        case S.BinOp(op, left, right):
            return f"({show(left)} {op} {show(right)})"
        case S.Neg(operand):
            return f"-{show(operand)}"
        case S.Rpy(angles):
            return f"RPY {show(angles)}"
        case S.Quat(wxyz):
            return f"QUAT {show(wxyz)}"
        case S.OrientFree():
            return "FREE"
        case str():
            return repr(node)
        case None:
            return "None"
    fields = [f for f in type(node).__match_args__ if f not in ("pos", "end_pos")
              and not (f == "until" and getattr(node, f) is None)]  # (a plain move)
    inner = ", ".join(f"{f}={show(getattr(node, f))}" for f in fields)
    return f"{type(node).__name__}({inner})"


def one(source: str) -> str:
    """The one statement of a program, shown."""
    (statement,) = parse(source).statements
    return show(statement)


def error_of(source: str) -> tuple[int, int, str]:
    """Line, column and message of the first syntax error of a program."""
    with pytest.raises(CosmosSyntaxError) as caught:
        parse(source, "t.cos")
    return caught.value.line, caught.value.column, caught.value.message


def nodes(node: object):
    """Every node in a tree, the node first."""
    yield node
    for field in type(node).__match_args__:
        value = getattr(node, field)
        for part in value if isinstance(value, tuple) else (value,):
            if hasattr(part, "__match_args__") and not isinstance(part, S.Pos):
                yield from nodes(part)


def assert_located(error: CosmosSyntaxError, source: str) -> None:
    """The error's place lies inside the source, and carries its line's text."""
    lines = source.split("\n")
    location = error.location
    assert location is not None
    assert 1 <= location.line <= len(lines), (error.render(), source)
    text = lines[location.line - 1]
    assert 1 <= location.column <= len(text) + 1, (error.render(), source)
    assert location.source_line == text
    error.render()  # renders without failing


def assert_inside(program: S.Program, source: str) -> None:
    """Every node's span lies on one line of the source."""
    lines = source.split("\n")
    for statement in program.statements:
        for node in nodes(statement):
            for pos in (node.pos, getattr(node, "end_pos", node.pos)):
                assert pos.line == pos.end_line
                assert 1 <= pos.line <= len(lines)
                assert 1 <= pos.column <= pos.end_column <= len(lines[pos.line - 1]) + 1


# ---------------------------------------------------------------- every statement form

FORMS = [
    # values and names
    ("POINT p1 = (0.55, 0.10, 0.40)", "PointDef(name='p1', value=(0.55, 0.1, 0.4))"),
    ("POINT p2 = p1 + (0, 0, -50) MM", "PointDef(name='p2', value=(p1 + (0, 0, -50) MM))"),
    (
        "FRAME f1 = (0.55, 0.10, 0.40) RPY (180, 0, 0)",
        "FrameDef(name='f1', position=(0.55, 0.1, 0.4), orientation=RPY (180, 0, 0))",
    ),
    (
        "FRAME f2 = (0.55, 0.10, 0.40) QUAT (0, 1, 0, 0)",
        "FrameDef(name='f2', position=(0.55, 0.1, 0.4), orientation=QUAT (0, 1, 0, 0))",
    ),
    ("FRAME f3 = HERE", "FrameDef(name='f3', position=HERE, orientation=None)"),
    ("FRAME f4 = p1 RPY r", "FrameDef(name='f4', position=p1, orientation=RPY r)"),
    ("POINT here1 = HERE", "PointDef(name='here1', value=HERE)"),
    ("LET n = 3", "LetDef(name='n', value=3)"),
    ("LET t = (n + 1) * 2 / 4 - -n", "LetDef(name='t', value=((((n + 1) * 2) / 4) - -n))"),
    ("LET u = 2 - 3 - 4", "LetDef(name='u', value=((2 - 3) - 4))"),
    ("LET v = 1 + 2 * 3", "LetDef(name='v', value=(1 + (2 * 3)))"),
    ("LET w = -(1, 2) MM * 2", "LetDef(name='w', value=(-(1, 2) MM * 2))"),
    ("LET x = - 2 MM", "LetDef(name='x', value=-2 MM)"),
    # motion
    ("MOVE TO p1", "MoveTo(target=p1, orient=None, duration=None, speed=None, via=())"),
    ("MOVE TO f1", "MoveTo(target=f1, orient=None, duration=None, speed=None, via=())"),
    (
        "MOVE TO p1 ORIENT RPY (180,0,0)",
        "MoveTo(target=p1, orient=RPY (180, 0, 0), duration=None, speed=None, via=())",
    ),
    (
        "MOVE TO p1 ORIENT QUAT q",
        "MoveTo(target=p1, orient=QUAT q, duration=None, speed=None, via=())",
    ),
    ("MOVE TO p1 ORIENT FREE", "MoveTo(target=p1, orient=FREE, duration=None, speed=None, via=())"),
    ("MOVE TO p1 IN 2 S", "MoveTo(target=p1, orient=None, duration=2 S, speed=None, via=())"),
    ("MOVE TO p1 SPEED 0.2", "MoveTo(target=p1, orient=None, duration=None, speed=0.2, via=())"),
    ("MOVE TO p2 VIA p1", "MoveTo(target=p2, orient=None, duration=None, speed=None, via=(p1,))"),
    (
        "MOVE TO p3 VIA p1, p2 ORIENT FREE IN 4 S",
        "MoveTo(target=p3, orient=FREE, duration=4 S, speed=None, via=(p1, p2))",
    ),
    (
        "MOVE TO (1, 2, 3) MM SPEED 20 MM/S ORIENT FREE",
        "MoveTo(target=(1, 2, 3) MM, orient=FREE, duration=None, speed=20 MM/S, via=())",
    ),
    (
        "MOVE TO (1,2,3) S",
        "MoveTo(target=(1, 2, 3) S, orient=None, duration=None, speed=None, via=())",
    ),
    ("MOVE BY (0, 0, -0.05)", "MoveBy(offset=(0, 0, -0.05), duration=None, speed=None)"),
    ("MOVE BY (0, 0, -5) CM IN 1 S", "MoveBy(offset=(0, 0, -5) CM, duration=1 S, speed=None)"),
    ("MOVE BY d SPEED 0.1 M/S", "MoveBy(offset=d, duration=None, speed=0.1 M/S)"),
    (
        "MOVE JOINTS (0, 45, -180, 0, 45, 0) DEG",
        "MoveJoints(joints=(0, 45, -180, 0, 45, 0) DEG, duration=None)",
    ),
    (
        "MOVE JOINTS (0, 45, -180, 0, 45, 0) DEG IN 3 S",
        "MoveJoints(joints=(0, 45, -180, 0, 45, 0) DEG, duration=3 S)",
    ),
    ("MOVE BY (0, 0, -0.1) SPEED 0.02 UNTIL CONTACT",
     "MoveBy(offset=(0, 0, -0.1), duration=None, speed=0.02, "
     "until=Until(threshold=None, along=None))"),
    ("MOVE TO p UNTIL FORCE > 5 N IN 2 S",
     "MoveTo(target=p, orient=None, duration=2 S, speed=None, via=(), "
     "until=Until(threshold=5 N, along=None))"),
    ("MOVE BY d UNTIL FORCE ALONG (0, 0, 1) > f",
     "MoveBy(offset=d, duration=None, speed=None, until=Until(threshold=f, along=(0, 0, 1)))"),
    ("HOME", "Home()"),
    ("WAIT 1.5 S", "Wait(duration=1.5 S)"),
    ("WAIT 300 MS", "Wait(duration=300 MS)"),
    # settings
    ("SPEED 0.2", "Speed(value=0.2)"),
    ("GAINS KP 400 KV 40", "Gains(kp=400, kv=40)"),
    ("GAINS KP 400", "Gains(kp=400, kv=None)"),
    ("TOOL (0, 0, 0.10)", "Tool(offset=(0, 0, 0.1))"),
    # compliance
    ("COMPLY IN LINE THROUGH p ALONG d", "ComplyLine(through=p, along=d, damping=None)"),
    ("COMPLY IN PLANE THROUGH p NORMAL n", "ComplyPlane(through=p, normal=n, damping=None)"),
    (
        "COMPLY IN PLANE THROUGH HERE NORMAL (0, 0, 1)",
        "ComplyPlane(through=HERE, normal=(0, 0, 1), damping=None)",
    ),
    (
        "COMPLY ON CIRCLE CENTER c NORMAL n RADIUS r",
        "ComplyCircle(center=c, normal=n, radius=r, damping=None)",
    ),
    ("COMPLY ON SPHERE CENTER c RADIUS r", "ComplySphere(center=c, radius=r, damping=None)"),
    (
        "COMPLY IN PLANE THROUGH HERE NORMAL (0, 0, 1) DAMPING 2 * k",
        "ComplyPlane(through=HERE, normal=(0, 0, 1), damping=(2 * k))",
    ),
    ("COMPLY IN LINE THROUGH p ALONG d damping 40",
     "ComplyLine(through=p, along=d, damping=40)"),
    (
        "COMPLY ON CIRCLE CENTER c NORMAL n RADIUS r DAMPING k",
        "ComplyCircle(center=c, normal=n, radius=r, damping=k)",
    ),
    ("COMPLY ON SPHERE CENTER c RADIUS r DAMPING 5", "ComplySphere(center=c, radius=r, damping=5)"),
    ("STIFF", "Stiff()"),
    ("PUSH (5, 0, 0) N FOR 1 S", "Push(force=(5, 0, 0) N, duration=1 S)"),
    # obstacles
    (
        "AVOID SPHERE ball CENTER (0.5, 0.2, 0.4) RADIUS 0.05",
        "AvoidSphere(name='ball', center=(0.5, 0.2, 0.4), radius=0.05, margin=None)",
    ),
    (
        "AVOID SPHERE ball CENTER (0.5, 0.2, 0.4) RADIUS 0.05 MARGIN 0.10",
        "AvoidSphere(name='ball', center=(0.5, 0.2, 0.4), radius=0.05, margin=0.1)",
    ),
    (
        "AVOID CYLINDER post BASE (0.5, 0, 0) AXIS (0, 0, 1) RADIUS 0.04 LENGTH 0.6",
        "AvoidCylinder(name='post', base=(0.5, 0, 0), axis=(0, 0, 1), radius=0.04, length=0.6,"
        " margin=None)",
    ),
    (
        "AVOID CYLINDER post BASE (0.5, 0, 0) AXIS (0, 0, 1) RADIUS 0.04 LENGTH 0.6 MARGIN 0.10",
        "AvoidCylinder(name='post', base=(0.5, 0, 0), axis=(0, 0, 1), radius=0.04, length=0.6,"
        " margin=0.1)",
    ),
    (
        "AVOID BOX crate CENTER (0.6, -0.2, 0.1) SIZE (0.2, 0.2, 0.2)",
        "AvoidBox(name='crate', center=(0.6, -0.2, 0.1), size=(0.2, 0.2, 0.2), orientation=None,"
        " margin=None)",
    ),
    (
        "AVOID BOX crate CENTER (0.6, -0.2, 0.1) SIZE (0.2, 0.2, 0.2) RPY (0,0,30)",
        "AvoidBox(name='crate', center=(0.6, -0.2, 0.1), size=(0.2, 0.2, 0.2),"
        " orientation=RPY (0, 0, 30), margin=None)",
    ),
    (
        "AVOID BOX crate CENTER (0.6, -0.2, 0.1) SIZE (0.2, 0.2, 0.2) MARGIN 0.10",
        "AvoidBox(name='crate', center=(0.6, -0.2, 0.1), size=(0.2, 0.2, 0.2), orientation=None,"
        " margin=0.1)",
    ),
    (
        "AVOID BOX crate CENTER (0.6, -0.2, 0.1) SIZE (0.2, 0.2, 0.2) RPY (0,0,30) MARGIN 0.10",
        "AvoidBox(name='crate', center=(0.6, -0.2, 0.1), size=(0.2, 0.2, 0.2),"
        " orientation=RPY (0, 0, 30), margin=0.1)",
    ),
    (
        "AVOID CONE horn APEX (0.5, 0, 0.6) AXIS (0, 0, -1) ANGLE 20 LENGTH 0.3",
        "AvoidCone(name='horn', apex=(0.5, 0, 0.6), axis=(0, 0, -1), angle=20, length=0.3,"
        " margin=None)",
    ),
    (
        "AVOID CONE horn APEX (0.5, 0, 0.6) AXIS (0, 0, -1) ANGLE 20 LENGTH 0.3 MARGIN 0.10",
        "AvoidCone(name='horn', apex=(0.5, 0, 0.6), axis=(0, 0, -1), angle=20, length=0.3,"
        " margin=0.1)",
    ),
    (
        "AVOID PLANE table THROUGH (0, 0, 0.05) NORMAL (0, 0, 1)",
        "AvoidPlane(name='table', through=(0, 0, 0.05), normal=(0, 0, 1), margin=None)",
    ),
    (
        "AVOID PLANE table THROUGH (0, 0, 0.05) NORMAL (0, 0, 1) MARGIN 0.05",
        "AvoidPlane(name='table', through=(0, 0, 0.05), normal=(0, 0, 1), margin=0.05)",
    ),
    (
        "SHIFT ball TO (0.5, -0.2, 0.4) IN 4 S",
        "Shift(name='ball', to=(0.5, -0.2, 0.4), by=None, duration=4 S)",
    ),
    (
        "SHIFT ball BY (0, 0.1, 0) IN 1 S",
        "Shift(name='ball', to=None, by=(0, 0.1, 0), duration=1 S)",
    ),
    ("SHIFT ball BY (0, 0.1, 0)", "Shift(name='ball', to=None, by=(0, 0.1, 0), duration=None)"),
    ("FORGET ball", "Forget(name='ball')"),
    # contact
    ("SURFACE t PLANE THROUGH (0, 0, 0.3) NORMAL (0, 0, 1) STIFFNESS 50 N/MM FRICTION 0.3",
     "SurfacePlane(name='t', through=(0, 0, 0.3), normal=(0, 0, 1), stiffness=50 N/MM, "
     "friction=0.3)"),
    ("SURFACE t PLANE THROUGH p NORMAL n FRICTION 0 STIFFNESS 5000 N/M",
     "SurfacePlane(name='t', through=p, normal=n, stiffness=5000 N/M, friction=0)"),
    ("SURFACE b BOX CENTER c SIZE (1, 2, 3) CM RPY (0, 0, 30) STIFFNESS k",
     "SurfaceBox(name='b', center=c, size=(1, 2, 3) CM, orientation=RPY (0, 0, 30), "
     "stiffness=k, friction=None)"),
    ("SURFACE b BOX CENTER c SIZE s",
     "SurfaceBox(name='b', center=c, size=s, orientation=None, stiffness=None, friction=None)"),
    ("SURFACE s SPHERE CENTER c RADIUS 5 CM",
     "SurfaceSphere(name='s', center=c, radius=5 CM, stiffness=None, friction=None)"),
    ("PRESS 15 N ALONG (0, 0, -1)", "Press(force=15 N, along=(0, 0, -1))"),
    ("PRINT FORCE", "Print(items=(FORCE,))"),
    # control and output
    ("wiggle", "Call(name='wiggle')"),
    ('PRINT "at", HERE', "Print(items=('at', HERE))"),
    ('PRINT "x =", x, "mm"', "Print(items=('x =', x, 'mm'))"),
    (
        r'PRINT "say \"hi\"\t\\ # not a comment\n"',
        "Print(items=('say \"hi\"\\t\\\\ # not a comment\\n',))",
    ),
    ('PRINT "", 1, "é ünïcode"', "Print(items=('', 1, 'é ünïcode'))"),
]


@pytest.mark.parametrize(("source", "expected"), FORMS)
def test_each_statement_form_gives_its_node(source: str, expected: str) -> None:
    assert one(source) == expected


def test_blocks_nest_their_statements() -> None:
    program = parse(
        "REPEAT 3\n"
        "    MOVE BY (0, 0.1, 0)\n"
        "    REPEAT n + 1\n"
        "        wiggle\n"
        "    END\n"
        "END\n"
        "DEFINE wiggle\n"
        "    MOVE BY (0, 0, 0.02)\n"
        "    MOVE BY (0, 0, -0.02)\n"
        "END\n"
        "wiggle\n"
    )
    repeat, define, call = program.statements
    assert show(repeat) == (
        "Repeat(count=3, body=(MoveBy(offset=(0, 0.1, 0), duration=None, speed=None),"
        " Repeat(count=(n + 1), body=(Call(name='wiggle'),))))"
    )
    assert show(define) == (
        "Define(name='wiggle', body=(MoveBy(offset=(0, 0, 0.02), duration=None, speed=None),"
        " MoveBy(offset=(0, 0, -0.02), duration=None, speed=None)))"
    )
    assert show(call) == "Call(name='wiggle')"
    assert repeat.pos == S.Pos(1, 1, 1, 9)
    assert repeat.end_pos == S.Pos(6, 1, 6, 4)
    assert repeat.body[1].pos == S.Pos(3, 5, 3, 17)
    assert repeat.body[1].end_pos == S.Pos(5, 5, 5, 8)
    assert define.pos == S.Pos(7, 1, 7, 14)
    assert define.end_pos == S.Pos(10, 1, 10, 4)


def test_empty_blocks_and_nested_definitions_parse() -> None:
    program = parse("REPEAT 2\nEND\nREPEAT 1\n  DEFINE inner\n  END\nEND\n")
    assert show(program) == (
        "Program(statements=(Repeat(count=2, body=()),"
        " Repeat(count=1, body=(Define(name='inner', body=()),))),"
        " source='REPEAT 2\\nEND\\nREPEAT 1\\n  DEFINE inner\\n  END\\nEND\\n', file='<program>')"
    )


# ---------------------------------------------------------------- LANGUAGE.md, line by line

# The program examples of LANGUAGE.md, as written there; "[...]" marks an optional part.
LANGUAGE_EXAMPLES = """
POINT p1 = (0.55, 0.10, 0.40)              # a position in the base frame
POINT p2 = p1 + (0, 0, -50) MM             # vector arithmetic: + - between vectors, * / by numbers
FRAME f1 = (0.55, 0.10, 0.40) RPY (180, 0, 0)   # a pose: position + orientation
FRAME f2 = (0.55, 0.10, 0.40) QUAT (0, 1, 0, 0) # (w, x, y, z), normalised on read
POINT here1 = HERE                          # the tool point's current position (FRAME ... = HERE: pose)
LET n = 3                                   # a number; expressions with + - * / and parentheses
COMPLY IN PLANE THROUGH HERE NORMAL (0, 0, 1)
MOVE TO (1,2,3) S
MOVE TO p1                       # straight line in operational space; orientation held
MOVE TO f1                       # position and orientation (orientation interpolated on the shortest arc)
MOVE TO p1 ORIENT RPY (180,0,0)  # an explicit orientation for a point target
MOVE TO p1 ORIENT FREE           # position-only task: the arm is redundant for it
MOVE TO p1 IN 2 S                # duration; or SPEED 0.2 (m/s); default: the current SPEED
MOVE TO p2 VIA p1                # through intermediate points, without stopping
MOVE BY (0, 0, -0.05)            # relative to the current position
MOVE JOINTS (0, 45, -180, 0, 45, 0) DEG [IN 3 S]   # joint-space move, for set-up postures
HOME                             # MOVE JOINTS to the home posture (0, 45, -180, 0, 45, 0) deg
WAIT 1.5 S                       # hold (servo keeps running; compliance and obstacles stay active)
SPEED 0.2                        # default Cartesian speed for MOVE [m/s]
GAINS KP 400 KV 40               # operational-space gains of F_m [1/s^2], [1/s]; KV defaults to 2*sqrt(KP)
TOOL (0, 0, 0.10)                # tool point offset from the flange, in the flange frame [m]
COMPLY IN LINE THROUGH p ALONG d               # free along the line, stiff across it
COMPLY IN PLANE THROUGH p NORMAL n             # free in the plane, stiff along n
COMPLY ON CIRCLE CENTER c NORMAL n RADIUS r    # free along the circle, stiff off it
COMPLY ON SPHERE CENTER c RADIUS r             # free on the sphere, stiff along its radius
STIFF                                           # end compliance; hold the current pose
PUSH (5, 0, 0) N FOR 1 S                        # an external force on the tool point (a simulated hand);
                                                # the statement lasts while the force acts, like WAIT
AVOID SPHERE ball CENTER (0.5, 0.2, 0.4) RADIUS 0.05 [MARGIN 0.10]
AVOID CYLINDER post BASE (0.5, 0, 0) AXIS (0, 0, 1) RADIUS 0.04 LENGTH 0.6 [MARGIN 0.10]
AVOID BOX crate CENTER (0.6, -0.2, 0.1) SIZE (0.2, 0.2, 0.2) [RPY (0,0,30)] [MARGIN 0.10]
AVOID CONE horn APEX (0.5, 0, 0.6) AXIS (0, 0, -1) ANGLE 20 LENGTH 0.3 [MARGIN 0.10]
AVOID PLANE table THROUGH (0, 0, 0.05) NORMAL (0, 0, 1) [MARGIN 0.05]
SHIFT ball TO (0.5, -0.2, 0.4) IN 4 S          # a moving obstacle: it moves while the next statements run
SHIFT ball BY (0, 0.1, 0) IN 1 S
FORGET ball                                     # stop avoiding it
REPEAT 3                         # a block; blocks nest
    MOVE BY (0, 0.1, 0)
    MOVE BY (0, -0.1, 0)
END
DEFINE wiggle                    # a procedure; called by its name as a statement
    MOVE BY (0, 0, 0.02)
    MOVE BY (0, 0, -0.02)
END
wiggle
PRINT "at", HERE                 # text and values to standard output
MOVE TO SPEED 0.2
"""  # noqa: E501


def optional_variants(text: str) -> list[str]:
    """The text with every "[...]" part kept, and with every one left out."""
    return [re.sub(r"\[([^\]]*)\]", r"\1", text), re.sub(r"\s*\[[^\]]*\]", "", text)]


def test_every_example_line_of_the_language_parses() -> None:
    *examples, wrong = LANGUAGE_EXAMPLES.strip("\n").split("\n")
    for variant in optional_variants("\n".join(examples)):
        program = parse(variant)
        assert len(program.statements) == 39
    assert error_of(wrong) == (1, 9, "expected a vector or a name after TO, found 'SPEED'")


def test_the_contract_error_renders_as_in_the_contract() -> None:
    source = "\n" * 11 + "MOVE TO SPEED 0.2\n"
    with pytest.raises(CosmosSyntaxError) as caught:
        parse(source, "prog.cos")
    assert caught.value.render() == (
        "prog.cos:12:9: error: expected a vector or a name after TO, found 'SPEED'\n"
        "    MOVE TO SPEED 0.2\n"
        "            ^^^^^"
    )


@pytest.mark.parametrize("path", PROGRAMS, ids=[p.name for p in PROGRAMS])
def test_the_example_programs_parse(path: Path) -> None:
    program = parse(path.read_text(), str(path))
    assert program.statements
    assert_inside(program, program.source)


# ---------------------------------------------------------------- lexical rules


@pytest.mark.parametrize(
    "source",
    ["", "\n", "\n\n\n", "   \n\t\n", "# only a comment", "\n# c\n\n  # indented\n\n", "\r\n"],
)
def test_a_program_of_no_statements_is_valid(source: str) -> None:
    assert parse(source).statements == ()
    assert parse_all(source)[1] == []


def test_blank_lines_and_comments_may_stand_anywhere() -> None:
    program = parse("\n\n# start\nHOME   # go home\n\n\n  # middle\nSTIFF\n# end\n\n")
    assert [show(s) for s in program.statements] == ["Home()", "Stiff()"]
    assert [s.pos.line for s in program.statements] == [4, 8]


def test_a_last_line_without_a_newline_parses() -> None:
    program = parse("HOME\nMOVE TO p1")
    assert show(program.statements[1]) == show(parse("MOVE TO p1\n").statements[0])
    assert program.source == "HOME\nMOVE TO p1"


def test_windows_line_ends_and_tabs() -> None:
    program = parse("HOME\r\n\tMOVE TO p1\r\n")
    assert program.statements[1].pos == S.Pos(2, 2, 2, 12)
    assert error_of("HOME\r\nMOVE TO\r\n") == (2, 8, "missing value after TO")


@pytest.mark.parametrize(
    "source", ["move to p1", "MOVE TO p1", "Move To p1", "mOvE tO p1"],
)
def test_keywords_are_case_insensitive(source: str) -> None:
    assert one(source) == "MoveTo(target=p1, orient=None, duration=None, speed=None, via=())"


def test_case_insensitivity_reaches_every_keyword_and_unit() -> None:
    assert one("avoid box b center c size s rpy r margin 2 mm") == one(
        "AVOID BOX b CENTER c SIZE s RPY r MARGIN 2 MM"
    )
    assert one("point p = here") == "PointDef(name='p', value=HERE)"
    assert one("move by d speed 2 Mm/s") == "MoveBy(offset=d, duration=None, speed=2 MM/S)"


def test_names_are_case_sensitive() -> None:
    assert one("POINT Ab = aB") == "PointDef(name='Ab', value=aB)"


@pytest.mark.parametrize("name", ["moveit", "speedy", "here1", "tool_a", "_end", "ENDS", "toX"])
def test_names_may_start_with_a_keyword(name: str) -> None:
    assert one(f"POINT {name} = {name}") == f"PointDef(name='{name}', value={name})"
    assert one(name) == f"Call(name='{name}')"


@pytest.mark.parametrize("name", ["n", "s", "m", "mm", "deg", "N", "rad", "ms"])
def test_unit_words_are_names_except_after_a_value(name: str) -> None:
    assert one(f"LET {name} = 2 {name}") == f"LetDef(name='{name}', value=2 {name.upper()})"
    assert one(f"COMPLY IN PLANE THROUGH p NORMAL {name}") == (
        f"ComplyPlane(through=p, normal={name}, damping=None)"
    )


@pytest.mark.parametrize(
    ("source", "word"),
    [
        ("POINT move = (1, 2, 3)", "move"),
        ("FRAME here = p", "here"),
        ("LET speed = 3", "speed"),
        ("DEFINE end", "end"),
        ("AVOID SPHERE Sphere CENTER c RADIUS 1", "Sphere"),
        ("SHIFT to BY d", "to"),
        ("FORGET margin", "margin"),
    ],
)
def test_keywords_are_not_names(source: str, word: str) -> None:
    message = f"'{word}' is a keyword and cannot be used as a name"
    assert error_of(source) == (1, source.index(word) + 1, message)


@pytest.mark.parametrize("unit", list(UNITS))
def test_every_unit_attaches_to_numbers_and_vectors(unit: str) -> None:
    assert one(f"LET a = 2 {unit}") == f"LetDef(name='a', value=2 {unit})"
    assert one(f"LET a = 2{unit.lower()}") == f"LetDef(name='a', value=2 {unit})"
    assert one(f"TOOL (1, 2, 3) {unit}") == f"Tool(offset=(1, 2, 3) {unit})"


def test_a_unit_is_kept_as_written_not_converted() -> None:
    (statement,) = parse("MOVE BY (0, 0, -50) MM IN 300 ms").statements
    assert statement.offset.unit == "MM"
    assert [c.value for c in statement.offset.components] == [0.0, 0.0, -50.0]
    assert statement.duration == S.Number(300.0, "MS", S.Pos(1, 27, 1, 33))


def test_speed_units_are_one_word_only_without_spaces() -> None:
    assert one("LET v = 2 M/S") == "LetDef(name='v', value=2 M/S)"
    assert one("LET v = 2 M / s") == "LetDef(name='v', value=(2 M / s))"


@pytest.mark.parametrize(
    ("literal", "value"),
    [("12", 12.0), ("-0.5", -0.5), ("1e-3", 1e-3), ("1E+3", 1e3), (".5", 0.5), ("5.", 5.0)],
)
def test_numbers(literal: str, value: float) -> None:
    (statement,) = parse(f"LET a = {literal}").statements
    assert statement.value == S.Number(value, None, S.Pos(1, 9, 1, 9 + len(literal)))


def test_a_minus_before_anything_but_a_number_is_a_negation() -> None:
    assert one("LET a = -x") == "LetDef(name='a', value=-x)"
    assert one("LET a = --2") == "LetDef(name='a', value=2)"
    assert one("LET a = 2 * -3") == "LetDef(name='a', value=(2 * -3))"
    assert one("LET a = 3 -0.5") == "LetDef(name='a', value=(3 - 0.5))"


def test_vectors_have_any_number_of_components_and_groups_are_not_vectors() -> None:
    assert one("LET a = (1, 2)") == "LetDef(name='a', value=(1, 2))"
    assert one("LET a = (1, 2, 3, 4, 5, 6, 7)") == "LetDef(name='a', value=(1, 2, 3, 4, 5, 6, 7))"
    assert one("LET a = ((1))") == "LetDef(name='a', value=1)"
    assert one("LET a = ((1, 2), (3, p))") == "LetDef(name='a', value=((1, 2), (3, p)))"


# ---------------------------------------------------------------- positions


def test_positions_of_statements_and_expressions() -> None:
    program = parse("POINT p1 = (0.55, 0.10, 0.40)\n\nMOVE TO p1   # there\n")
    point, move = program.statements
    assert move.target == S.Name("p1", S.Pos(3, 9, 3, 11))
    assert move.pos == S.Pos(3, 1, 3, 11)
    assert point.pos == S.Pos(1, 1, 1, 30)
    assert point.value.pos == S.Pos(1, 12, 1, 30)
    assert [c.pos.column for c in point.value.components] == [13, 19, 25]


def test_positions_of_units_operators_and_options() -> None:
    (move,) = parse("  MOVE TO p1 + (0, 0, 5) MM VIA a, b ORIENT RPY r IN 2 S").statements
    assert move.pos == S.Pos(1, 3, 1, 57)
    assert move.target.pos == S.Pos(1, 11, 1, 28)  # p1 + (0, 0, 5) MM
    assert move.target.right.pos == S.Pos(1, 16, 1, 28)
    assert [v.pos.column for v in move.via] == [33, 36]
    assert move.orient.pos == S.Pos(1, 45, 1, 50)
    assert move.duration.pos == S.Pos(1, 54, 1, 57)


def test_a_statement_spans_its_text_from_first_keyword_to_last_part() -> None:
    source = "    AVOID SPHERE ball CENTER c RADIUS 1 MARGIN 0.1 MM   # near\n"
    (avoid,) = parse(source).statements
    assert source[avoid.pos.column - 1 : avoid.pos.end_column - 1] == (
        "AVOID SPHERE ball CENTER c RADIUS 1 MARGIN 0.1 MM"
    )
    assert avoid.margin.pos == S.Pos(1, 48, 1, 54)


def test_nodes_are_frozen() -> None:
    (statement,) = parse("HOME").statements
    with pytest.raises(dataclasses.FrozenInstanceError):
        statement.pos = S.Pos(1, 1, 1, 1)  # type: ignore[misc]


# ---------------------------------------------------------------- syntax errors

ERRORS = [
    ("MOVE TO SPEED 0.2", 1, 9, "expected a vector or a name after TO, found 'SPEED'"),
    ("MOV TO p1", 1, 1, "unknown statement 'MOV' (did you mean MOVE?)"),
    ("moveto p1", 1, 1, "unknown statement 'moveto' (did you mean MOVE?)"),
    ("wiggle 3", 1, 1, "unknown statement 'wiggle'"),
    ("p1 = (1, 2, 3)", 1, 1,
     "unknown statement 'p1': a definition starts with POINT, FRAME or LET"),
    ("HERE = 3", 1, 1, "expected a statement, found 'HERE'"),
    ("AVOID SPHERE ball CENTER (0.5, 0.2, 0.4) RADIUS", 1, 48, "missing value after RADIUS"),
    ("GAINS KP 400 KV", 1, 16, "missing value after KV"),
    ("MOVE TO p1 IN", 1, 14, "missing value after IN"),
    ("LET a = 2 *", 1, 12, "missing value after '*'"),
    ("\tMOVE TO # nothing", 1, 9, "missing value after TO"),
    ("MOVE", 1, 5, "expected TO, BY or JOINTS after MOVE, found end of line"),
    ("MOVE TOO p1", 1, 6, "expected TO, BY or JOINTS after MOVE, found 'TOO' (did you mean TO?)"),
    ("MOVE TOp1", 1, 6, "expected TO, BY or JOINTS after MOVE, found 'TOp1' (did you mean TO?)"),
    ("MOVE TO p1 SPED 0.2", 1, 12,
     "expected ORIENT, VIA, IN, SPEED, UNTIL or end of line after 'p1', found 'SPED'"
     " (did you mean SPEED?)"),
    ("MOVE TO p1 ORIENT SIDEWAYS", 1, 19,
     "expected RPY, QUAT or FREE after ORIENT, found 'SIDEWAYS'"),
    ("MOVE BY (0, 0, 1) ORIENT FREE", 1, 19,
     "expected IN, SPEED, UNTIL or end of line after ')', found 'ORIENT'"),
    ("MOVE JOINTS (0, 45, -180, 0, 45, 0) DEG SPEED 1", 1, 41,
     "expected IN or end of line after 'DEG', found 'SPEED'"),
    ("HOME 5", 1, 6, "expected end of line after HOME, found '5'"),
    ("SHIFT ball", 1, 11, "expected TO or BY after 'ball', found end of line"),
    ("COMPLY IN CIRCLE CENTER c NORMAL n RADIUS r", 1, 11,
     "expected LINE or PLANE after IN, found 'CIRCLE'"),
    ("PUSH (5, 0, 0) N 1 S", 1, 18, "expected FOR after 'N', found '1'"),
    ("POINT p1 (1, 2, 3)", 1, 10, "expected '=' after 'p1', found '('"),
    ("POINT 3 = 4", 1, 7, "expected a name after POINT, found '3'"),
    ("FORGET", 1, 7, "expected a name after FORGET, found end of line"),
    ('PRINT "at" HERE', 1, 12, "expected ',' or end of line after '\"at\"', found 'HERE'"),
    ("POINT p = (1, 2, 3", 1, 19, "missing ')' after '3'"),
    ("POINT p = 1, 2, 3)", 1, 12, "expected end of line after '1', found ','"),
    ("END", 1, 1, "unbalanced END: no REPEAT or DEFINE is open"),
    ("REPEAT 2\nEND\nEND", 3, 1, "unbalanced END: no REPEAT or DEFINE is open"),
    ("HOME\n\nREPEAT 3\n  HOME\n", 3, 1, "REPEAT at line 3 has no END"),
    ("DEFINE wiggle\n  HOME", 1, 1, "DEFINE at line 1 has no END"),
    ("MOVE TO p1 @", 1, 12, "unexpected character '@'"),
    ("   ; HOME", 1, 4, "unexpected character ';'"),
    ("POINT pé = 1", 1, 8,
     "unexpected character U+00E9 'é': outside strings and comments a program is plain ASCII"),
    ("HOME\x00", 1, 5,
     "unexpected character U+0000: outside strings and comments a program is plain ASCII"),
    ("\u00a0HOME", 1, 1,
     "unexpected character U+00A0: outside strings and comments a program is plain ASCII"),
    ('PRINT "abc', 1, 7, "unterminated string: it needs a closing '\"' on the same line"),
    ('PRINT "a\\q"', 1, 9, "unknown escape '\\q' in a string (known: \\\" \\\\ \\n \\t)"),
    ("MOVE TO (1, 2, 3) KG", 1, 19,
     f"unit 'KG' is not a unit COSMOS knows {KNOWN}"),
    ("WAIT 2 SECONDS", 1, 8,
     f"unit 'SECONDS' is not a unit COSMOS knows {KNOWN}"),
    ("MOVE TO p1 MM", 1, 12, "unit 'MM' must follow a number or a vector"),
    ("LET a = (1 + 2) MM", 1, 17, "unit 'MM' must follow a number or a vector"),
    ("TOOL (0, 0, 0.1) MM MM", 1, 21, "unit 'MM' must follow a number or a vector"),
    ("POINT move = (1, 2, 3)", 1, 7, "'move' is a keyword and cannot be used as a name"),
    ("DEFINE move\nEND", 1, 8, "'move' is a keyword and cannot be used as a name"),
    ("MOVE TO p1 IN 2 S IN 3 S", 1, 19, "IN is given twice"),
    ("MOVE TO p1 IN 2 S SPEED 0.2", 1, 19, "a move takes IN or SPEED, not both"),
    ("LET a = 1e999", 1, 9, "number '1e999' is too large"),
    ("REPEAT 3x", 1, 9,
     f"unit 'x' is not a unit COSMOS knows {KNOWN}"),
    ("REPEAT 2\n  MOVE BY (0, 0, 0.1\nEND", 2, 21, "missing ')' after '0.1'"),
]  # fmt: skip


@pytest.mark.parametrize(("source", "line", "column", "message"), ERRORS)
def test_syntax_errors_name_their_place_and_cause(
    source: str, line: int, column: int, message: str
) -> None:
    assert error_of(source) == (line, column, message)


def test_an_error_carries_the_file_and_source_line_and_renders_a_caret() -> None:
    with pytest.raises(CosmosSyntaxError) as caught:
        parse("HOME\n  AVOID SPHERE b CENTER c RADIUS\n", "cell.cos")
    error = caught.value
    assert error.location.file == "cell.cos"
    assert error.location.source_line == "  AVOID SPHERE b CENTER c RADIUS"
    assert error.render() == (
        "cell.cos:2:33: error: missing value after RADIUS\n"
        "      AVOID SPHERE b CENTER c RADIUS\n"
        "    " + " " * 32 + "^"
    )


def test_a_source_that_is_not_text_is_refused() -> None:
    with pytest.raises(ArgumentError):
        parse(b"HOME")  # type: ignore[arg-type]


# ---------------------------------------------------------------- every error in one pass


def test_parse_all_reports_every_error_in_one_pass() -> None:
    source = (
        "HOME\n"  # 1
        "MOV TO p1\n"  # 2
        "REPEAT 3\n"  # 3
        "    MOVE BY (0, 0, 0.1\n"  # 4: an error inside a block, at its own line
        "    WAIT 1 S\n"  # 5
        "END\n"  # 6
        "END\n"  # 7: unbalanced
        "POINT p = @\n"  # 8
        "REPEAT 2x\n"  # 9: an opening line in error still opens a block
        "    STIFF\n"  # 10
        "END\n"  # 11
        "DEFINE twice\n"  # 12: never closed
        "    HOME\n"
    )
    program, errors = parse_all(source, "many.cos")
    assert program is not None  # what did parse, for the compiler to check in the same pass
    assert [type(st).__name__ for st in program.statements][:1] == ["Home"]
    assert [(e.line, e.column, e.message) for e in errors] == [
        (2, 1, "unknown statement 'MOV' (did you mean MOVE?)"),
        (4, 23, "missing ')' after '0.1'"),
        (7, 1, "unbalanced END: no REPEAT or DEFINE is open"),
        (8, 11, "unexpected character '@'"),
        (9, 9, f"unit 'x' is not a unit COSMOS knows {KNOWN}"),
        (12, 1, "DEFINE at line 12 has no END"),
    ]
    assert all(e.location.file == "many.cos" for e in errors)
    with pytest.raises(CosmosSyntaxError) as caught:
        parse(source, "many.cos")
    assert caught.value.render() == errors[0].render()


def test_parse_all_of_a_valid_program_is_the_program() -> None:
    source = LANGUAGE_EXAMPLES.replace("[", "").replace("]", "").rsplit("MOVE TO SPEED", 1)[0]
    program, errors = parse_all(source, "ok.cos")
    assert errors == []
    assert program == parse(source, "ok.cos")


def test_parse_all_stops_after_max_errors() -> None:
    program, errors = parse_all("HOME 1\n" * (MAX_ERRORS * 3))
    assert program is None
    assert len(errors) == MAX_ERRORS
    assert [e.line for e in errors] == list(range(1, MAX_ERRORS + 1))


# ---------------------------------------------------------------- size and depth


def test_deep_parentheses_parse_without_recursion() -> None:
    source = "LET a = " + "(" * 2000 + "1" + ")" * 2000
    (statement,) = parse(source).statements
    assert statement.value.value == 1.0
    assert error_of("(" * 2000 + "1" + ")" * 2000) == (1, 1, "expected a statement, found '('")


def test_too_deep_expressions_are_a_clean_error() -> None:
    limit = f"expression nested more than {MAX_DEPTH} deep"
    assert error_of("LET a = " + "-(" * 2000 + "x" + ")" * 2000)[::2] == (1, limit)
    assert error_of("LET a = " + "(1 + " * 3000 + "1" + ")" * 3000)[::2] == (1, limit)
    assert error_of("LET a = " + "(" * 2000 + "1" + ", 1)" * 2000)[::2] == (1, limit)
    assert one("LET a = " + "-(" * (MAX_DEPTH - 5) + "x" + ")" * (MAX_DEPTH - 5))


def test_a_long_sum_is_long_not_deep() -> None:
    (statement,) = parse("LET a = " + "1 + " * 3000 + "1").statements
    assert statement.value.op == "+" and statement.value.right == S.Number(
        1.0, None, S.Pos(1, 12009, 1, 12010))


def test_too_deep_blocks_are_a_clean_error() -> None:
    source = "REPEAT 2\n" * 2000 + "HOME\n" + "END\n" * 2000
    assert error_of(source) == (MAX_DEPTH + 1, 1, f"blocks nested more than {MAX_DEPTH} deep")
    fine = "REPEAT 2\n" * MAX_DEPTH + "HOME\n" + "END\n" * MAX_DEPTH
    (outer,) = parse(fine).statements
    assert outer.end_pos.line == 2 * MAX_DEPTH + 1


def test_a_hundred_thousand_lines_parse() -> None:
    source = "HOME   # home\n\n# a comment\n\n" * 24_999 + "\n\n\nwiggle"
    program = parse(source, "big.cos")
    assert len(program.statements) == 25_000
    assert program.statements[-1] == S.Call("wiggle", S.Pos(100_000, 1, 100_000, 7))


def test_an_error_at_the_end_of_a_long_program_is_at_its_line() -> None:
    source = "HOME\n" * 10_000 + "MOVE TO\n"
    assert error_of(source) == (10_001, 8, "missing value after TO")


# ---------------------------------------------------------------- the grammar


def test_the_grammar_builds_an_lalr_parser_without_conflicts(
    caplog: pytest.LogCaptureFixture,
) -> None:
    caplog.set_level(logging.DEBUG, logger="lark")
    Lark(GRAMMAR.read_text(), parser="lalr", lexer="contextual", keep_all_tokens=True, debug=True)
    conflicts = [r.getMessage() for r in caplog.records if "conflict" in r.getMessage().lower()]
    assert conflicts == []


def test_the_grammar_knows_the_units_of_the_units_table() -> None:
    unit_rule = re.search(r"^UNIT\.\d+: /(.*)/i$", GRAMMAR.read_text(), re.M)
    assert unit_rule is not None
    pattern = re.compile(unit_rule.group(1), re.I)
    assert {u for u in UNITS if pattern.fullmatch(u)} == set(UNITS)
    for word in ["KG", "MMS", "SEC", "DEGS", "NM", "MS2", "M/"]:
        assert not pattern.fullmatch(word)


# ---------------------------------------------------------------- any text at all


def check_any_text(source: str) -> None:
    """Parsing gives a program or CosmosSyntaxError, located inside the text; nothing else."""
    try:
        program = parse(source)
    except CosmosSyntaxError as error:
        assert_located(error, source)
        first: CosmosSyntaxError | None = error
    else:
        first = None
        assert_inside(program, source)
    whole, errors = parse_all(source)
    assert bool(errors) == (first is not None)
    assert (whole is None) == (len(errors) >= MAX_ERRORS)
    assert len(errors) <= MAX_ERRORS
    for error in errors:
        assert isinstance(error, CosmosSyntaxError)
        assert_located(error, source)
    assert [e.line for e in errors] == sorted(e.line for e in errors)
    if first is not None:
        assert (errors[0].message, errors[0].location) == (first.message, first.location)


CORPUS = [
    LANGUAGE_EXAMPLES.replace("[", "").replace("]", ""),
    *(path.read_text() for path in PROGRAMS),
    'REPEAT n\n  DEFINE d\n    PRINT "x", (1, 2) MM\n  END\n  d\nEND\n',
]
PIECES = [
    "MOVE", "TO", "BY", "REPEAT", "END", "DEFINE", "PRINT", "HERE", "RPY", "MARGIN", "IN", "S",
    "MM/S", "(", ")", ",", "=", "-", "*", "/", "+", "1e-3", "-0.5", "p1", "\n", "\r\n", "\t",
    " ", "#", '"', '\\', "\x00", "é", "@", "((((", "))))", "REPEAT 2\n", "END\n",
]  # fmt: skip
TOKEN = re.compile(r"\w+|\s+|.", re.S)


@st.composite
def mutated_programs(draw: st.DrawFn) -> str:
    """A valid program with characters, pieces, tokens or lines deleted, inserted or swapped."""
    text = draw(st.sampled_from(CORPUS))
    for _ in range(draw(st.integers(1, 8))):
        at = draw(st.integers(0, len(text)))
        edit = draw(st.sampled_from(["cut", "insert", "piece", "swap", "tokens", "lines"]))
        if edit == "cut":
            text = text[:at] + text[at + draw(st.integers(1, 12)) :]
        elif edit == "insert":
            text = text[:at] + draw(st.text(max_size=4)) + text[at:]
        elif edit == "piece":
            text = text[:at] + draw(st.sampled_from(PIECES)) + text[at:]
        elif edit == "swap" and len(text) > 1:
            i, j = sorted((min(at, len(text) - 1), draw(st.integers(0, len(text) - 1))))
            text = text[:i] + text[j] + text[i + 1 : j] + text[i] + text[j + 1 :] if i < j else text
        elif edit == "tokens":
            tokens = TOKEN.findall(text)
            if len(tokens) > 1:
                i, j = (draw(st.integers(0, len(tokens) - 1)) for _ in range(2))
                tokens[i], tokens[j] = tokens[j], tokens[i]
                text = "".join(tokens)
        elif edit == "lines":
            lines = text.split("\n")
            i = draw(st.integers(0, len(lines) - 1))
            lines.insert(draw(st.integers(0, len(lines))), lines.pop(i))
            text = "\n".join(lines)
    return text


SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(st.text(max_size=300))
def test_random_text_raises_only_syntax_errors(source: str) -> None:
    check_any_text(source)


@SETTINGS
@given(st.text(alphabet='MOVETREPAIDHSN()=,.-+*/#"\\ \n\t0123456789p', max_size=300))
def test_random_program_like_text_raises_only_syntax_errors(source: str) -> None:
    check_any_text(source)


@SETTINGS
@given(mutated_programs())
def test_mutated_programs_raise_only_syntax_errors(source: str) -> None:
    check_any_text(source)


@SETTINGS
@given(st.binary(max_size=200))
def test_binary_garbage_raises_only_syntax_errors(data: bytes) -> None:
    check_any_text(data.decode("latin-1"))
    check_any_text(data.decode("utf-8", errors="surrogateescape"))


# ---------------------------------------------------------------- recipes


class _Forgetful(dict):
    """A recipe cache that keeps nothing: every line then goes to Lark itself."""

    def __setitem__(self, key: object, value: object) -> None:
        pass


def scanned(source: str, parser: PM._Parser) -> tuple[list, list]:
    text = PM._Source(source if source.endswith("\n") else source + "\n", "t.cos")
    items, errors = parser.scan(text)
    return items, [(e.line, e.column, e.message) for e in errors]


LARK_ONLY = PM._Parser()
LARK_ONLY.recipes = _Forgetful()

NUMBERS = st.one_of(st.integers(-10**6, 10**6).map(str),
                    st.floats(allow_nan=False, allow_infinity=False).map(repr),
                    st.sampled_from(["1e999", ".5", "5.", "1e-3", "0"]))
WORDS = st.sampled_from(["p1", "n", "s", "mm", "m", "a_b", "HERE", "x9"])


@st.composite
def same_shapes(draw: st.DrawFn) -> str:
    """Lines of the corpus again with their numbers, names and strings replaced."""
    lines = draw(st.sampled_from(CORPUS)).split("\n")
    out = []
    for line in lines:
        def number(_: re.Match[str]) -> str:
            return draw(NUMBERS)

        def name(match: re.Match[str]) -> str:
            word = match.group()
            return draw(WORDS) if word.islower() else word

        def string(_: re.Match[str]) -> str:
            return '"' + draw(st.sampled_from(["", "x", 'a\\"b', "\\n", "\\q", "é"])) + '"'

        line = re.sub(r'"(?:[^"\\]|\\.)*"', string, line)
        line = re.sub(r"(?<![A-Za-z_])[0-9]+(?:\.[0-9]*)?(?:e-?[0-9]+)?", number, line)
        line = re.sub(r"\b[A-Za-z_][A-Za-z0-9_]*\b", name, line)
        out.append(line)
    return "\n".join(out * draw(st.integers(1, 3)))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(same_shapes(), mutated_programs()))
def test_a_line_built_from_a_recipe_is_the_line_lark_parses(source: str) -> None:
    # The shared parser keeps recipes across programs; LARK_ONLY parses every line itself.
    assert scanned(source, PM._parser()) == scanned(source, LARK_ONLY)


def test_recipes_are_kept_per_shape_of_line() -> None:
    parser = PM._Parser()
    source = "".join(f"MOVE TO ({i}, {i + 1}, 0.5) MM IN {i} S\nWAIT {i}\n" for i in range(1, 500))
    items, errors = scanned(source, parser)
    assert not errors and len(items) == 998 and len(parser.recipes) == 2
    assert items[-2].target.components[1] == S.Number(500.0, None, S.Pos(997, 15, 997, 18))
    assert items[-2].duration == S.Number(499.0, "S", S.Pos(997, 31, 997, 36))


def test_a_repeated_line_is_built_at_each_of_its_lines() -> None:
    # The tokens of a line's text are made once and reused: the nodes built from its first
    # occurrence keep their own line when the text comes again, here and in a later parse.
    source = "MOVE BY (0, -2, 1) MM IN 3 S\nWAIT 0\nMOVE BY (0, -2, 1) MM IN 3 S\n"
    first = parse(source).statements
    again = parse("WAIT 1\n" + source).statements
    for statements, line in ((first, 1), (first, 3), (again, 2), (again, 4)):
        move = statements[line - 1]
        assert move.pos == S.Pos(line, 1, line, 29)
        assert move.offset.components[1] == S.Number(-2.0, None, S.Pos(line, 13, line, 15))
        assert move.duration == S.Number(3.0, "S", S.Pos(line, 26, line, 29))


def test_blanks_at_the_end_of_a_line_are_no_token() -> None:
    wait = parse("WAIT 2 S \t \f\r\nHOME   # done  \n").statements
    assert wait[0] == S.Wait(S.Number(2.0, "S", S.Pos(1, 6, 1, 9)), S.Pos(1, 1, 1, 9))
    assert wait[1] == S.Home(S.Pos(2, 1, 2, 5))
    with pytest.raises(CosmosSyntaxError, match="unexpected character") as caught:
        parse("WAIT 2 \v\n")
    assert (caught.value.line, caught.value.column) == (1, 8)
