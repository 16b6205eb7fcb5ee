"""Verification (cosmos.verify, cosmos.observers.margins): `cosmos check --simulate` and the API
that a sweep's workers call, checked against the trace of `cosmos run` of the same program."""

from __future__ import annotations

import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosmos.cli import main
from cosmos.robot import puma560
from cosmos.verify import Report, Thresholds, Verifier

PROGRAMS = Path(__file__).resolve().parent.parent / "programs"
# A post in the way of a short move: a clearance, torques and a tracking error to compare.
AVOIDING = """\
AVOID CYLINDER post BASE (0.55, 0, 0) AXIS (0, 0, 1) RADIUS 0.04 LENGTH 0.8
MOVE TO (0.45, 0.25, 0.45) IN 1.5 S
MOVE BY (0, 0, 0.05) IN 0.5 S
PRINT HERE
"""
# A guarded move that meets nothing: it fails at line 2 when it reaches its target.
GUARDED = """\
MOVE TO (0.5, 0.1, 0.4) IN 1 S
MOVE BY (0, 0, -0.02) IN 0.3 S UNTIL CONTACT
MOVE BY (0, 0, 0.02) IN 0.3 S
"""
# A guarded move onto a table, a tool 10 cm long: a surface margin and a contact force.
TOUCHING = """\
TOOL (0, 0, 0.10)
MOVE JOINTS (0, 45, -180, 0, -45, 0) IN 1.5 S
SURFACE table PLANE THROUGH (0, 0, 0.25) NORMAL (0, 0, 1) STIFFNESS 50000 N/M FRICTION 0.3
MOVE TO (0.55, -0.05, 0.27) IN 1 S
MOVE BY (0, 0, -0.05) SPEED 0.02 UNTIL CONTACT
"""
# Everything a program may leave behind: a tool, gains, an obstacle (moving), a surface, a
# compliance and a PRESS still on, a push, and a failure in the middle of it all (line 12:
# out of reach).
LEAVES_BEHIND = """\
TOOL (0, 0, 0.10)
GAINS KP 900
MOVE JOINTS (0, 45, -180, 0, -45, 0) IN 1.5 S
AVOID SPHERE post CENTER (0.3, 0.5, 0.3) RADIUS 0.05
SHIFT post TO (0.3, 0.6, 0.3) IN 5 S
SURFACE table PLANE THROUGH (0, 0, 0.25) NORMAL (0, 0, 1) FRICTION 0.2
MOVE TO (0.55, -0.10, 0.27) IN 1 S
MOVE BY (0, 0, -0.05) SPEED 0.02 UNTIL CONTACT
COMPLY IN PLANE THROUGH HERE NORMAL (0, 0, 1)
PRESS 10 N ALONG (0, 0, -1)
PUSH (0, 8, 0) N FOR 0.3 S
MOVE BY (2, 0, 0) IN 1 S
"""


@pytest.fixture(scope="module")
def verifier() -> Verifier:
    return Verifier()


def simulate(*args: str, stdin: str = "") -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    status = main(["check", "--simulate", *args], stdin=io.StringIO(stdin), stdout=out,
                  stderr=err)
    return status, out.getvalue(), err.getvalue()


def trace_margins(path: Path) -> dict[int, dict[str, float]]:
    """Per line of a trace, its margins computed from the trace's columns alone."""
    from cosmos.observers.trace import read_trace

    columns = read_trace(path)
    robot = puma560()
    limit = np.asarray(robot.torque_limit, dtype=float)
    tau = np.stack([columns[f"tau{i}"] for i in range(1, 7)], axis=1)
    q = np.stack([columns[f"q{i}"] for i in range(1, 7)], axis=1)
    share = np.max(np.abs(tau) / limit, axis=1)
    joint = np.min(np.minimum(q - robot.lower, robot.upper - q), axis=1)
    off = np.hypot.reduce([columns[a] - columns[a + "d"] for a in "xyz"], axis=0)
    contact = np.hypot.reduce([columns[c] for c in ("cfx", "cfy", "cfz")], axis=0)
    lines = columns["line"].astype(int)
    found = {}
    for line in np.unique(lines):
        at = lines == line
        clearance = columns["clearance"][at]
        found[int(line)] = {
            "peak_torque": float(share[at].max()), "least_joint_margin": float(joint[at].min()),
            "least_clearance": float(np.nanmin(clearance)) if np.isfinite(clearance).any()
            else None, "peak_tracking": float(off[at].max()),
            "peak_contact_force": float(contact[at].max()), "z": columns["z"][at], "q": q[at]}
    return found


def run_and_simulate(tmp_path: Path, source: str) -> tuple[dict, dict, dict]:
    """``cosmos run --trace`` and ``check --simulate --json`` of one program (both exit 0):
    the report, its rows by line, and the margins found in the trace."""
    program = tmp_path / "program.cos"
    program.write_text(source)
    trace = tmp_path / "program.csv"
    assert main(["run", str(program), "--trace", str(trace)], stdout=io.StringIO()) == 0
    status, out, _ = simulate(str(program), "--json")
    assert status == 0
    report = json.loads(out)
    return report, {row["line"]: row for row in report["lines"]}, trace_margins(trace)


def test_check_simulate_agrees_with_the_trace_of_cosmos_run(tmp_path: Path) -> None:
    report, rows, expected = run_and_simulate(tmp_path, AVOIDING)
    assert sorted(rows) == sorted(expected) == [2, 3, 4]
    for line, margins in expected.items():
        row = rows[line]
        assert row["peak_torque"] == pytest.approx(margins["peak_torque"], abs=1e-3)  # 0.1 %
        assert row["least_clearance"] == pytest.approx(margins["least_clearance"], abs=1e-4)
        assert row["least_joint_margin"] == pytest.approx(margins["least_joint_margin"],
                                                          abs=1e-5)
        assert row["peak_tracking"] == pytest.approx(margins["peak_tracking"], abs=1e-5)
        assert row["least_surface_margin"] is None and row["peak_contact_force"] is None
    assert rows[2]["least_clearance"] < 0.05  # (the post is in the way: it came near)
    margins = report["margins"]
    assert margins["least_clearance_line"] == 2
    assert margins["least_clearance"] == min(r["least_clearance"] for r in rows.values())
    assert margins["peak_torque"] == max(r["peak_torque"] for r in rows.values())
    assert margins["ticks"] == sum(r["ticks"] for r in rows.values())
    assert margins["ticks"] == len(expected[2]["z"]) + len(expected[3]["z"]) \
        + len(expected[4]["z"]) - 1  # (the trace's last row is the final state, not a tick)


def test_surface_margin_and_contact_force_agree_with_the_trace(tmp_path: Path) -> None:
    _, rows, expected = run_and_simulate(tmp_path, TOUCHING)
    assert rows[2]["least_surface_margin"] is None  # (no surface yet)
    # Line 4 moves the tool to 2 cm over the table: its least height over it, from the trace.
    height = expected[4]["z"] - 0.25
    assert rows[4]["least_surface_margin"] == pytest.approx(height[height > 0].min(), abs=1e-5)
    assert rows[4]["least_surface_margin"] == pytest.approx(0.02, abs=1e-3)
    assert rows[4]["peak_contact_force"] == 0.0
    # Line 5 comes down until it touches: its force from the trace's cfx..cfz, to 1 mN.
    assert rows[5]["peak_contact_force"] == pytest.approx(expected[5]["peak_contact_force"],
                                                          abs=1e-3)
    assert rows[5]["peak_contact_force"] > 1.0
    assert rows[5]["least_surface_margin"] < 1e-3  # (the last tick before the touch)


def test_least_singular_value_of_SJ_agrees_with_numpy_on_the_trace(tmp_path: Path,
                                                                     verifier: Verifier) -> None:
    # singular.cos passes q5 = 0 (line 10), moves in joint space (line 11), passes near it
    # again (line 13): sigma_min of S J from numpy's SVD at each tick's angles of the trace.
    import pinocchio as pin

    source = (PROGRAMS / "singular.cos").read_text()
    trace = tmp_path / "singular.csv"
    assert main(["run", str(PROGRAMS / "singular.cos"), "--trace", str(trace)],
                stdout=io.StringIO()) == 0
    report = verifier.run(source, "singular.cos")
    rows = {row.line: row for row in report.lines}
    robot = puma560()
    data = robot.model.createData()
    scale = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])[:, None]
    expected = trace_margins(trace)
    for line in (10, 13):
        least = min(np.linalg.svd(scale * pin.computeFrameJacobian(
            robot.model, data, q, robot.tool_frame, pin.LOCAL_WORLD_ALIGNED),
            compute_uv=False)[-1] for q in expected[line]["q"])
        assert rows[line].least_singular == pytest.approx(least, abs=2e-5)  # 0.02 mm
        assert rows[line].capped_ticks > 0  # (near q5 = 0 the inertia was capped)
    assert rows[11].least_singular is None  # (a joint move: J is not used)
    assert rows[11].capped_ticks == 0
    # tour.cos's Cartesian moves keep the wrist bent: far from a singularity.
    tour = verifier.run((PROGRAMS / "tour.cos").read_text(), "tour.cos")
    assert all(r.least_singular is None or r.least_singular > 0.01 for r in tour.lines[1:])


def test_a_statement_that_fails_at_run_time_exits_1_at_its_line(tmp_path: Path) -> None:
    status, out, _ = simulate("-", stdin=GUARDED)
    assert status == 1
    table, verdict = out.rstrip("\n").rsplit("\n", 1)
    assert verdict.startswith("<stdin>:2: failed: the guarded move reached its target without "
                              "CONTACT")
    assert [r.split()[0] for r in table.splitlines()[1:]] == ["1", "2!"]  # 3 never ran
    status, out, _ = simulate("-", "--json", stdin=GUARDED)
    report = json.loads(out)
    assert (status, report["status"], report["line"]) == (1, 1, 2)
    assert verdict == f"<stdin>:2: failed: {report['reason']}"
    assert [row["line"] for row in report["lines"]] == [1, 2]
    assert report["violations"] == []  # (the failure is the statement's, not a margin's)
    assert report["margins"]["least_clearance"] is None  # (no obstacle)


def test_a_margin_over_its_threshold_exits_1_naming_the_line_and_the_margin() -> None:
    status, out, _ = simulate("-", "--min-clearance", "0.05", stdin=AVOIDING)
    assert status == 1
    verdict = out.rstrip("\n").rsplit("\n", 1)[1]
    assert verdict.startswith("<stdin>:2: failed: least clearance ")
    assert verdict.endswith(" m is under --min-clearance 0.05 m")


def test_a_compile_error_exits_2_as_a_plain_check_does() -> None:
    status, out, err = simulate("-", stdin="MOVE TO p2 IN 2 S\n")
    assert status == 2
    assert out == ""
    assert err.startswith("<stdin>:1:9: error: unknown name 'p2'")


def test_the_verifier_reports_the_same_after_other_programs(verifier: Verifier) -> None:
    # A fresh Verifier's report of each program, and the same Verifier's after programs
    # that leave everything changed (and one that fails midway): equal, to the last bit.
    fresh = {name: Verifier().run(text, name) for name, text in
             (("avoid", AVOIDING), ("touch", TOUCHING), ("leaves", LEAVES_BEHIND))}
    for name, text in (("leaves", LEAVES_BEHIND), ("avoid", AVOIDING), ("leaves", LEAVES_BEHIND),
                       ("touch", TOUCHING), ("guarded", GUARDED), ("avoid", AVOIDING)):
        report = verifier.run(text, name)
        if name in fresh:
            assert report == fresh[name], name
    assert fresh["avoid"].status == 0 and fresh["touch"].status == 0
    leaves = fresh["leaves"]
    assert (leaves.status, leaves.line) == (1, 12)
    assert leaves.reason is not None and "is out of reach" in leaves.reason
    assert [r.line for r in leaves.lines] == [3, 7, 8, 10, 11, 12]


def test_a_verifier_reports_a_compile_error_without_raising(verifier: Verifier) -> None:
    report = verifier.run("MOVE TO p2 IN 2 S\n", "bad.cos")
    assert isinstance(report, Report)
    assert (report.status, report.line, report.column) == (2, 1, 9)
    assert report.reason is not None and "unknown name 'p2'" in report.reason
    assert report.lines == []


def test_plain_check_loads_no_verification(tmp_path: Path) -> None:
    code = ("import io, sys; from cosmos.cli import main; "
            f"main(['check', {str(PROGRAMS / 'tour.cos')!r}], stdout=io.StringIO()); "
            "print([m for m in ('numpy', 'cosmos.verify', 'cosmos.observers.margins') "
            "if m in sys.modules])")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def test_the_table_and_the_json_give_the_same_figures_and_mark_the_worst() -> None:
    status, table, _ = simulate("-", stdin=AVOIDING)
    assert status == 0
    status, out, _ = simulate("-", "--json", stdin=AVOIDING)
    assert status == 0
    report = json.loads(out)
    head, *rows, verdict = table.rstrip("\n").split("\n")
    assert head.split()[:4] == ["line", "time", "[s]", "torque"]
    assert verdict == (f"<stdin>: ok: 3 lines ran, {report['time']:.3f} s simulated "
                       f"({report['margins']['ticks']:,} ticks), every margin within its "
                       "threshold")
    for text, row in zip(rows, report["lines"], strict=True):
        cells = text.split()
        assert int(cells[0]) == row["line"]
        assert float(cells[1]) == pytest.approx(row["duration"], abs=5e-4)
        assert float(cells[2].rstrip("*")) == pytest.approx(100 * row["peak_torque"], abs=0.05)
        assert int(cells[3]) == row["peak_torque_joint"]
        assert float(cells[4].rstrip("*")) == pytest.approx(
            math.degrees(row["least_joint_margin"]), abs=0.005)
        assert float(cells[6].rstrip("*")) == pytest.approx(1e3 * row["least_clearance"],
                                                            abs=0.05)
        assert cells[7:9] == ["-", "-"]  # (no surface)
        assert float(cells[11].rstrip("*")) == pytest.approx(1e3 * row["peak_tracking"],
                                                             abs=0.005)
    margins = report["margins"]
    marked = [text.split()[0] for text in rows if text.split()[6].endswith("*")]
    assert marked == [str(margins["least_clearance_line"])]  # the least clearance, marked
    marked = [text.split()[0] for text in rows if text.split()[2].endswith("*")]
    assert marked == [str(margins["peak_torque_line"])]


@pytest.mark.parametrize(("option", "value", "margin", "words"), [
    ("--max-torque", "0.1", "peak_torque", "peak torque "),
    ("--min-joint-margin", "1.0", "least_joint_margin", "least joint-limit margin "),
    ("--max-tracking", "0.001", "peak_tracking", "peak tracking error "),
    ("--min-singular", "0.2", "least_singular", "least singular value of S J "),
])
def test_each_threshold_is_held_at_every_line(option: str, value: str, margin: str,
                                              words: str) -> None:
    status, out, _ = simulate("-", "--json", option, value, stdin=AVOIDING)
    assert status == 1
    report = json.loads(out)
    bad = [v for v in report["violations"] if v["margin"] == margin]
    assert bad and all(v["limit"] == float(value) for v in bad)
    rows = {row["line"]: row[margin] for row in report["lines"]}
    over = option.startswith("--max")
    assert [v["line"] for v in bad] == [line for line, got in rows.items()
                                        if got is not None and (got > float(value) if over
                                                                else got < float(value))]
    assert report["line"] == report["violations"][0]["line"]
    assert report["reason"].startswith(words)
    assert f"{option} " in report["reason"]


def test_the_options_defaults_are_the_thresholds_defaults() -> None:
    from cosmos.cli import _THRESHOLDS

    defaults = Thresholds()
    assert (defaults.max_torque, defaults.min_clearance) == (0.9, 0.01)  # (the brief's)
    for option, _, words in _THRESHOLDS:
        value = getattr(defaults, option[2:].replace("-", "_"))
        if value is None or value == 0.0:
            assert "not checked" in words, option
        else:
            assert f"(default {value:g})" in words, option
    assert len(_THRESHOLDS) == len(defaults)


@pytest.mark.parametrize("option", [["--json"], ["--max-torque", "0.5"]])
def test_an_option_of_simulate_without_it_is_a_clear_error(option: list[str]) -> None:
    err = io.StringIO()
    status = main(["check", "-", *option], stdin=io.StringIO(AVOIDING), stdout=io.StringIO(),
                  stderr=err)
    assert status == 2
    assert err.getvalue() == (f"cosmos: error: {option[0]} is an option of check --simulate "
                              "(give --simulate too)\n")


@pytest.mark.parametrize(("option", "value", "message"), [
    ("--max-torque", "-1", "argument --max-torque: --max-torque must be a finite number >= 0, "
     "got -1"),
    ("--min-clearance", "near", "argument --min-clearance: expected a number, got 'near'"),
    ("--max-tracking", "inf", "argument --max-tracking: --max-tracking must be a finite "
     "number >= 0, got inf"),
])
def test_a_bad_threshold_is_a_clear_error(option: str, value: str, message: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as raised:
        main(["check", "--simulate", "-", option, value], stdin=io.StringIO(AVOIDING))
    assert raised.value.code == 2
    assert capsys.readouterr().err.endswith(f"cosmos: error: {message}\n")
