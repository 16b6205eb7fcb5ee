"""``cosmos plot``: the image of a real run's trace, and the errors for what is not a trace.

(The malformed files and the output paths of issue 12 are in test_loaders.py.)
"""

from __future__ import annotations

import io
import re
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from cosmos.cli import main
from cosmos.errors import CosmosError
from cosmos.observers.trace import _format_rows, columns, read_trace
from cosmos.plot import BUCKETS, envelope, plot_trace

PLAIN = "MOVE BY (0, 0.05, 0) IN 0.5 S\nWAIT 0.2 S\n"
AVOID = "AVOID SPHERE ball CENTER (0.55, 0.1, 0.45) RADIUS 0.03\n" + PLAIN
PUSHED = PLAIN + "PUSH (0, 0, -8) N FOR 0.2 S\nWAIT 0.1 S\n"

# The colours of each panel's data (matplotlib's tab palette), RGB in [0, 1].
BLUE, PURPLE, RED, BROWN = (0.122, 0.467, 0.706), (0.580, 0.404, 0.741), \
    (0.839, 0.153, 0.157), (0.549, 0.337, 0.294)
GREEN = (0.173, 0.627, 0.173)
GREY_TEXT = (0.4, 0.4, 0.4)  # the "no obstacles" note


def cosmos(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosmos", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture(scope="module")
def traces(tmp_path_factory) -> dict[str, Path]:
    """Traces of tiny programs, without and with an obstacle or a push, run through the CLI."""
    folder = tmp_path_factory.mktemp("plot")
    paths = {}
    for name, source in (("plain", PLAIN), ("avoid", AVOID), ("pushed", PUSHED)):
        (folder / f"{name}.cos").write_text(source)
        result = cosmos("run", f"{name}.cos", "--trace", f"{name}.csv", cwd=folder)
        assert result.returncode == 0, result.stderr
        paths[name] = folder / f"{name}.csv"
    return paths


def panels(png: Path) -> list[np.ndarray]:
    """The image's five horizontal bands, one per panel, inside the plotting columns (RGB)."""
    image = imread(png)
    height, width = image.shape[:2]
    edges = np.linspace(0.04 * height, 0.97 * height, 6).astype(int)
    return [image[top:bottom, int(0.08 * width):int(0.85 * width), :3]
            for top, bottom in zip(edges[:-1], edges[1:], strict=True)]


def pixels_of(band: np.ndarray, colour: tuple[float, float, float]) -> int:
    return int(np.sum(np.all(np.abs(band - colour) < 0.04, axis=-1)))


def colours(band: np.ndarray) -> int:
    """How many distinct colours ``band`` (RGB in [0, 1]) holds, each packed into one integer."""
    rgb = np.rint(band * 255).astype(np.uint32).reshape(-1, 3)
    return np.unique((rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]).size


def check_image(png: Path) -> list[np.ndarray]:
    image = imread(png)
    assert image.ndim == 3 and image.shape[2] in (3, 4)
    height, width = image.shape[:2]
    assert 1000 <= width <= 2400 and 800 <= height <= 1800
    bands = panels(png)
    for band in bands:
        ink = np.any(band < 0.9, axis=-1).mean()
        assert 0.005 < ink < 0.5  # something drawn, not a filled block
        assert colours(band) > 20
    return bands


def test_plot_of_a_run_draws_five_panels(traces, tmp_path):
    png = tmp_path / "plain.png"
    result = cosmos("plot", str(traces["plain"]), "-o", str(png), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    path, error, torque, clearance, force = check_image(png)
    assert pixels_of(path, BLUE) > 200  # x and xd
    assert pixels_of(error, PURPLE) > 200
    assert pixels_of(torque, RED) > 200  # the limit lines at +-1
    assert pixels_of(clearance, BROWN) == 0  # no clearance curve...
    assert pixels_of(clearance, GREY_TEXT) > 20  # ...but the "no obstacles" note
    assert pixels_of(force, GREEN) == 0  # no force curve...
    assert pixels_of(force, GREY_TEXT) > 20  # ...but the "no PUSH" note


def test_the_title_names_the_trace_and_the_arm(traces, tmp_path, monkeypatch):
    from cosmos import plot

    titles = []
    monkeypatch.setattr(plot, "_write", lambda figure, *_: titles.append(figure.get_suptitle()))
    plot.plot_trace(traces["plain"], tmp_path / "puma.png")
    plot.plot_trace(traces["plain"], tmp_path / "other.png", [100.0] * 6, "my six-joint arm")
    assert re.fullmatch(r"plain\.csv, PUMA 560: \d+\.\d{3} s simulated, \d+ ticks", titles[0])
    assert titles[1] == titles[0].replace("PUMA 560", "my six-joint arm")


def test_the_force_panel_draws_the_push(traces, tmp_path):
    data = read_trace(traces["pushed"])
    assert data["fz"].min() == pytest.approx(-8.0)
    png = plot_trace(traces["pushed"], tmp_path / "pushed.png")
    *_, force = check_image(png)
    assert pixels_of(force, GREEN) > 200  # fz, the push along -z


def with_contact(data: dict[str, np.ndarray], path: Path) -> Path:
    """``data`` written as a trace with the contact columns of LANGUAGE.md v1 (cfz = 12 N)."""
    names = columns(6)
    data = dict(data, cfx=np.zeros_like(data["t"]), cfy=np.zeros_like(data["t"]),
                cfz=np.where(data["t"] > 0.3, 12.0, 0.0))
    np.savetxt(path, np.column_stack([data[n] for n in names]), delimiter=",",
               header=",".join(names), comments="", fmt="%.6f")
    return path


def test_a_trace_with_contact_forces_is_read_and_drawn_dashed(traces, tmp_path):
    trace = with_contact(read_trace(traces["plain"]), tmp_path / "contact.csv")
    data = read_trace(trace)
    assert list(data)[-7:] == ["clearance", "cfx", "cfy", "cfz", "pfx", "pfy", "pfz"]
    assert np.all(data["cfz"][data["t"] > 0.3] == 12.0)
    *_, force = check_image(plot_trace(trace, tmp_path / "contact.png"))
    assert pixels_of(force, GREEN) > 100  # cfz, dashed


def test_plot_with_an_obstacle_draws_the_clearance_and_names_the_image_after_the_trace(traces):
    trace = traces["avoid"]
    assert np.all(np.isfinite(read_trace(trace)["clearance"]))
    result = cosmos("plot", trace.name, cwd=trace.parent)  # no -o: the trace's name, .png
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "avoid.png"
    *_, clearance, _ = check_image(trace.parent / "avoid.png")
    assert pixels_of(clearance, BROWN) > 200
    assert pixels_of(clearance, RED) > 200  # the contact line at 0


def test_plot_trace_returns_the_image_s_path_and_marks_many_lines(traces, tmp_path):
    data = read_trace(traces["plain"])
    data["line"] = 1 + np.arange(len(data["t"])) // 10  # a new line every 10 ticks: 70 changes
    names = list(data)
    synthetic = tmp_path / "many.csv"
    np.savetxt(synthetic, np.column_stack([data[n] for n in names]), delimiter=",",
               header=",".join(names), comments="", fmt="%.6f")
    out = plot_trace(synthetic, tmp_path / "many.png")
    assert out == tmp_path / "many.png"
    check_image(out)


def test_missing_trace_is_an_error_not_a_traceback(tmp_path):
    result = cosmos("plot", "nowhere.csv", cwd=tmp_path)
    assert result.returncode == 2
    assert "cosmos: error: cannot read 'nowhere.csv'" in result.stderr
    assert "No such file" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "nowhere.png").exists()


@pytest.mark.parametrize(("content", "words"), [
    ("a,b,c\n1,2,3\n", "is not a COSMOS trace: its header is 'a,b,c'"),
    ("", "is not a COSMOS trace: its first line is empty"),
    (",".join(columns(6)) + "\n", "is an empty trace: it has a header and no rows"),
    (",".join(columns(6)) + "\n\n", "is an empty trace"),
    (",".join(columns(6)) + "\n" + ",".join(["0"] * 40) + "\n1,2,3\n",
     "is not a COSMOS trace: line 3 has 3 columns where the header has 40"),
    (",".join(columns(6)) + "\n1,2,3\n",
     "is not a COSMOS trace: its rows do not have the 40 columns of its header"),
])
def test_what_is_not_a_trace_exits_2_naming_the_file(tmp_path, content, words):
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    stdout, stderr = io.StringIO(), io.StringIO()
    assert main(["plot", str(bad), "-o", str(tmp_path / "bad.png")], stdout=stdout,
                stderr=stderr) == 2
    assert stderr.getvalue().startswith(f"cosmos: error: '{bad}' {words}")
    assert stdout.getvalue() == ""
    assert not (tmp_path / "bad.png").exists()
    with pytest.raises(CosmosError, match="bad.csv"):
        plot_trace(bad, tmp_path / "bad.png")


def test_an_image_that_cannot_be_written_is_an_error(traces, tmp_path):
    with pytest.raises(CosmosError, match=r"cannot write '.*missing.*plain\.png'"):
        plot_trace(traces["plain"], tmp_path / "missing" / "plain.png")


def test_the_envelope_keeps_every_peak_of_a_long_curve():
    rng = np.random.default_rng(5)
    n = 1_000_003
    t = np.arange(n) * 1e-3
    y = np.cumsum(rng.normal(size=n))
    y[[17, 500_000, n - 1]] = [1e6, -1e6, 5e5]  # single-tick spikes
    y[1000:1010] = np.nan
    y[2000] = np.inf
    times, values, bad = envelope(t, y)
    assert bad == 11
    assert len(times) == len(values) == 2 * BUCKETS
    assert np.all(np.diff(times) >= 0.0)  # in time order
    assert np.nanmax(values) == 1e6 and np.nanmin(values) == -1e6
    assert 5e5 in values
    drawn = np.searchsorted(t, times)  # each point drawn is one of the curve's, at its time
    np.testing.assert_array_equal(values[np.isfinite(values)],
                                  y[drawn][np.isfinite(values)])
    short_t, short_y, _ = envelope(t[:100], y[:100])
    np.testing.assert_array_equal(short_y, y[:100])  # a short curve is drawn as it is


def long_trace(source: Path, path: Path, rows: int) -> Path:
    """A trace of ``rows`` ticks: ``source``'s rows over and over, written as the writer does."""
    data = read_trace(source)
    names = columns(6)
    block = np.column_stack([data[n] for n in names])
    table = np.tile(block, (rows // len(block) + 1, 1))[:rows]
    table[:, 0] = np.arange(rows) * 1e-3
    decimals = np.array([6, 0] + [6] * 16 + [5] * 6 + [4] * 6 + [3] * 3 + [6] + [3] * 6,
                        dtype=np.int64)
    text = np.zeros(table.size * 24, dtype=np.uint8)
    size = _format_rows(table, decimals, text)
    with path.open("wb") as f:
        f.write((",".join(names) + "\n").encode())
        f.write(text[:size].tobytes())
    return path


def test_plotting_takes_at_most_three_times_the_columns_it_draws(traces, tmp_path):
    """The reader keeps only the 24 columns drawn, the figure the curves' envelopes."""
    rows = 60_000
    trace = long_trace(traces["avoid"], tmp_path / "long.csv", rows)
    plot_trace(traces["avoid"], tmp_path / "warm.png")  # matplotlib's caches, fonts
    drawn = 2 + 6 + 6 + 1 + 9  # t, line; the path; the torques; the clearance; the forces
    tracemalloc.start()
    try:
        plot_trace(trace, tmp_path / "long.png")
        peak = tracemalloc.get_traced_memory()[1]  # [bytes], the figure's included
    finally:
        tracemalloc.stop()
    columns_bytes = rows * drawn * 8
    assert trace.stat().st_size > columns_bytes  # (the text alone would be over a third)
    assert peak <= 3 * columns_bytes
    assert imread(tmp_path / "long.png").shape[:2] == (1500, 1600)
