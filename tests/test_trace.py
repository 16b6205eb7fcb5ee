"""The trace: the contract's columns, one row per tick, values to their stated precision."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from cosmos.errors import CosmosError
from cosmos.observers.trace import Trace, _format_rows, columns, read_trace
from cosmos.session import simulated_loop


def test_columns_are_the_contract_s():
    names = columns(6)
    assert names[:12] == ["t", "line", "x", "y", "z", "xd", "yd", "zd", "qw", "qx", "qy", "qz"]
    assert names[12:18] == [f"q{i}" for i in range(1, 7)]
    assert names[-4:] == ["fx", "fy", "fz", "clearance"]
    assert len(names) == 12 + 18 + 4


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
        "narrow.csv": (header + "\n" + "1," * 10 + "1\n", "do not have the 34 columns"),
        "ragged.csv": (header + "\n" + ",".join(["1"] * 34) + "\n1,2\n",
                       "line 3 has 2 columns where the header has 34"),
        "times.csv": (header + "\n" + ",".join(["x"] + ["1"] * 33) + "\n",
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
