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
from cosmos.verify import LineMargins, Report, Thresholds, Verifier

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


@pytest.fixture(scope="module")
def verifier() -> Verifier:
    return Verifier()


def simulate(*args: str, stdin: str = "") -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    status = main(["check", "--simulate", *args], stdin=io.StringIO(stdin), stdout=out,
                  stderr=err)
    return status, out.getvalue(), err.getvalue()


def trace_margins(path: Path) -> dict[int, tuple[float, float, float]]:
    """Per line of a trace: (peak torque share, least clearance [m], peak tracking error [m])."""
    from cosmos.observers.trace import read_trace

    columns = read_trace(path)
    limit = np.asarray(puma560().torque_limit, dtype=float)
    tau = np.stack([columns[f"tau{i}"] for i in range(1, 7)], axis=1)
    share = np.max(np.abs(tau) / limit, axis=1)
    off = np.hypot.reduce([columns[a] - columns[a + "d"] for a in "xyz"], axis=0)
    lines = columns["line"].astype(int)
    return {int(line): (float(share[lines == line].max()),
                        float(np.nanmin(columns["clearance"][lines == line])),
                        float(off[lines == line].max()))
            for line in np.unique(lines)}


def test_check_simulate_agrees_with_the_trace_of_cosmos_run(tmp_path: Path) -> None:
    program = tmp_path / "avoid.cos"
    program.write_text(AVOIDING)
    trace = tmp_path / "avoid.csv"
    assert main(["run", str(program), "--trace", str(trace)], stdout=io.StringIO()) == 0
    status, out, _ = simulate(str(program), "--json")
    assert status == 0
    report = json.loads(out)
    expected = trace_margins(trace)
    rows = {row["line"]: row for row in report["lines"]}
    assert sorted(rows) == sorted(expected) == [2, 3, 4]
    for line, (share, clearance, tracking) in expected.items():
        assert rows[line]["peak_torque"] == pytest.approx(share, abs=1e-3)  # 0.1 %
        assert rows[line]["least_clearance"] == pytest.approx(clearance, abs=1e-4)  # 0.1 mm
        assert rows[line]["peak_tracking"] == pytest.approx(tracking, abs=1e-5)
    assert rows[2]["least_clearance"] < 0.05  # (the post is in the way: it came near)
    assert report["margins"]["least_clearance_line"] == 2


def test_a_statement_that_fails_at_run_time_exits_1_at_its_line(tmp_path: Path) -> None:
    status, out, _ = simulate("-", stdin=GUARDED)
    assert status == 1
    table, verdict = out.rstrip("\n").rsplit("\n", 1)
    assert verdict.startswith("<stdin>:2: failed: the guarded move reached its target without "
                              "CONTACT")
    assert [int(r.split()[0]) for r in table.splitlines()[1:]] == [1, 2]  # line 3 never ran


def test_a_margin_over_its_threshold_exits_1_naming_the_line_and_the_margin() -> None:
    status, out, _ = simulate("-", "--min-clearance", "0.05", stdin=AVOIDING)
    assert status == 1
    verdict = out.rstrip("\n").rsplit("\n", 1)[1]
    assert verdict.startswith("<stdin>:2: failed: least clearance ")
    assert "is under --min-clearance 50 mm" in verdict


def test_a_compile_error_exits_2_as_a_plain_check_does() -> None:
    status, out, err = simulate("-", stdin="MOVE TO p2 IN 2 S\n")
    assert status == 2
    assert out == ""
    assert err.startswith("<stdin>:1:9: error: unknown name 'p2'")


def test_the_verifier_reports_the_same_after_other_programs(verifier: Verifier) -> None:
    first = verifier.run(AVOIDING, "a.cos")
    verifier.run(GUARDED, "g.cos")
    again = verifier.run(AVOIDING, "a.cos")
    assert again == first
    assert first.status == 0 and first.line is None
    assert isinstance(first.lines[0], LineMargins)


def test_a_verifier_reports_a_compile_error_without_raising(verifier: Verifier) -> None:
    report = verifier.run("MOVE TO p2 IN 2 S\n", "bad.cos")
    assert isinstance(report, Report)
    assert (report.status, report.line, report.column) == (2, 1, 9)
    assert report.reason is not None and "unknown name 'p2'" in report.reason
    assert report.lines == []


def test_thresholds_defaults() -> None:
    assert Thresholds().max_torque == 0.9
    assert Thresholds().min_clearance == 0.01
    assert not math.isnan(Thresholds().min_joint_margin)


def test_plain_check_loads_no_verification(tmp_path: Path) -> None:
    code = ("import io, sys; from cosmos.cli import main; "
            f"main(['check', {str(PROGRAMS / 'tour.cos')!r}], stdout=io.StringIO()); "
            "print([m for m in ('numpy', 'cosmos.verify', 'cosmos.observers.margins') "
            "if m in sys.modules])")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
