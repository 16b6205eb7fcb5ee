"""The trace: the contract's columns, one row per tick, values to their stated precision."""

from __future__ import annotations

import errno
import io
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosmos.cli import main
from cosmos.errors import CosmosError
from cosmos.observers.trace import Trace, TraceError, _format_rows, columns, read_trace
from cosmos.session import simulated_loop


def test_columns_are_the_contract_s():
    names = columns(6)
    assert names[:12] == ["t", "line", "x", "y", "z", "xd", "yd", "zd", "qw", "qx", "qy", "qz"]
    assert names[12:18] == [f"q{i}" for i in range(1, 7)]
    assert names[-10:] == ["fx", "fy", "fz", "clearance", "cfx", "cfy", "cfz",
                           "pfx", "pfy", "pfz"]
    assert len(names) == 12 + 18 + 10


def test_fixed_point_formatting_matches_python_s():
    rng = np.random.default_rng(0)
    values = np.concatenate([rng.normal(scale=10.0 ** rng.integers(-6, 4, 500)),
                             [0.0, -0.0, 1.0, -1.0, 999.9999996, -1e-9]])
    decimals = rng.integers(0, 7, values.size)
    out = np.zeros(values.size * 32, dtype=np.uint8)
    size = _format_rows(values[None, :], decimals, out)
    text = out[:size].tobytes().decode().rstrip("\n").split(",")
    for value, places, written in zip(values, decimals, text, strict=True):
        assert float(written) == pytest.approx(round(value, int(places)), abs=10.0 ** -places)
        assert written == f"{value:.{places}f}".replace("-0", "0", 1) or \
            float(written) == float(f"{value:.{places}f}")


def test_a_run_s_rows_come_back_from_the_file(tmp_path):
    loop = simulated_loop()
    trace = Trace(tmp_path / "t.csv", 6, loop.controller.robot.torque_limit, block=100)
    loop.observers.append(trace)
    pose = loop.controller.eedp
    loop.settle_observation()
    target = pose.position + [0.0, 0.01, 0.0]  # (pose.position is a live view)
    loop.setpoint.hold(target, [0.7071068, 0.0, 0.7071068, 0.0])
    loop.line = 7
    recorded = []
    for _ in range(350):  # several blocks, and a partial one at the end
        q_before = loop.arm.q.copy()
        tau = loop.tick()
        recorded.append((q_before, np.clip(tau, -loop.arm.robot.torque_limit,
                                            loop.arm.robot.torque_limit)))
    trace.close()
    data = read_trace(tmp_path / "t.csv")
    assert len(data["t"]) == 350 and trace.rows_written == 350
    assert np.allclose(data["t"], np.arange(350) * 1e-3)
    assert np.all(data["line"] == 7)
    q = np.column_stack([data[f"q{i}"] for i in range(1, 7)])
    tau = np.column_stack([data[f"tau{i}"] for i in range(1, 7)])
    assert np.allclose(q, [r[0] for r in recorded], atol=5e-7)
    assert np.allclose(tau, [r[1] for r in recorded], atol=5e-5)
    assert np.all(np.isnan(data["clearance"]))  # no obstacle: the cells are empty
    assert np.allclose(data["yd"], target[1], atol=1e-6)
    assert data["y"][-1] > data["y"][0] + 0.005  # the arm moved toward it


def test_read_trace_refuses_what_is_not_a_trace(tmp_path: Path) -> None:
    header = ",".join(columns(6))
    cases = {
        "other.csv": ("a,b\n1,2\n", "its header is 'a,b'"),
        "narrow.csv": (header + "\n" + "1," * 10 + "1\n", "do not have the 40 columns"),
        "ragged.csv": (header + "\n" + ",".join(["1"] * 40) + "\n1,2\n",
                       "line 3 has 2 columns where the header has 40"),
        "times.csv": (header + "\n" + ",".join(["x"] + ["1"] * 39) + "\n",
                      "its t column has cells that are not numbers"),
    }
    for name, (text, words) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(CosmosError, match=re.escape(words)):
            read_trace(tmp_path / name)
    with pytest.raises(CosmosError, match="cannot read"):
        read_trace(tmp_path / "missing.csv")
    (tmp_path / "empty.csv").write_text(header + "\n")
    assert read_trace(tmp_path / "empty.csv")["t"].shape == (0,)


# -- a trace that cannot be written: one clear error, never a traceback ---------------------


class _FillingFile(io.BytesIO):
    """A file whose disk fills after ``room`` bytes (the writes past it fail, as on a disk)."""

    def __init__(self, room: int) -> None:
        super().__init__()
        self.room = room

    def write(self, data) -> int:  # type: ignore[override]
        if self.tell() + len(data) > self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(data)


def test_a_disk_that_fills_ends_the_trace_with_one_error(tmp_path):
    loop = simulated_loop()
    trace = Trace(tmp_path / "t.csv", 6, loop.controller.robot.torque_limit, block=100)
    trace._file.close()
    trace._file = _FillingFile(room=150 * 250)  # (a row is about 250 bytes: a block fits)
    loop.observers.append(trace)
    loop.settle_observation()
    loop.setpoint.hold(loop.controller.eedp.position.copy(), [0.7071068, 0.0, 0.7071068, 0.0])
    raised = []
    for _ in range(500):
        try:
            loop.tick()
        except TraceError as error:
            raised.append((loop.ticks, error))
    # The second block fails in the writer; the hand-over of the third reports it, once.
    assert [ticks for ticks, _ in raised] == [299]
    error = raised[0][1]
    assert str(error) == f"cannot write the trace '{tmp_path / 't.csv'}': No space left on device"
    assert isinstance(error, CosmosError) and error.rows_written == 100
    assert trace.error is error
    trace.on_tick(loop)  # (recording after the failure does nothing)
    trace.close()  # and closing raises nothing more


def test_trace_on_a_full_disk_is_refused_before_anything_moves(tmp_path):
    program = tmp_path / "prog.cos"
    program.write_text("MOVE BY (0, 0.05, 0) IN 0.5 S\n")
    err = io.StringIO()
    status = main(["run", str(program), "--trace", "/dev/full"], stdout=io.StringIO(),
                  stderr=err)
    assert status == 2
    assert err.getvalue() == "cosmos: error: cannot write '/dev/full': No space left on device\n"


def _file_size_limit() -> None:
    """In the child: a 300 kB file size limit, past which writes fail (SIGXFSZ ignored)."""
    import resource

    resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def test_a_trace_that_fills_its_disk_mid_run_stops_the_run_with_one_error(tmp_path):
    program = tmp_path / "prog.cos"
    program.write_text("MOVE BY (0, 0.05, 0) IN 0.5 S\nWAIT 20 S\nPRINT \"never\"\n")
    trace = tmp_path / "t.csv"
    result = subprocess.run([sys.executable, "-m", "cosmos", "run", str(program), "--trace",
                             str(trace)], capture_output=True, text=True, cwd=tmp_path,
                            timeout=300, preexec_fn=_file_size_limit)
    assert result.returncode == 1
    assert result.stdout == ""
    # The first block (4096 rows) fails in the writer; the hand-over of the second says so.
    assert result.stderr == (f"cosmos: error: cannot write the trace '{trace}': File too large; "
                             "the run stopped at line 2, t = 8.191 s\n")
    assert trace.stat().st_size == 300_000
