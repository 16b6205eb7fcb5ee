"""Every file COSMOS reads is an input: the EEDP files of ``run --eedp-file`` and the traces of
``cosmos plot``. Each case of issue 12 is a regression test here (the words of the message and
the exit status of the command), and two bounded fuzz tests mutate a valid file of each kind,
its bytes and its arrays or cells, and find only clean errors or good images."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosmos.cli import main
from cosmos.control import approximation as A
from cosmos.errors import CosmosError
from cosmos.observers.trace import columns, read_trace
from cosmos.robot import puma560

PROGRAM = "MOVE BY (0, 0, 0.01) IN 0.2 S\n"
PNG = b"\x89PNG\r\n\x1a\n"


def cli(*args: str) -> tuple[int, str, str]:
    """``cosmos ARGS`` in this process: its exit status, standard output and error."""
    out, err = io.StringIO(), io.StringIO()
    status = main(list(args), stdout=out, stderr=err)
    return status, out.getvalue(), err.getvalue()


def refused(status: int, out: str, err: str, *words: str) -> None:
    """The command stopped with exit status 2 and one clean message holding ``words``."""
    assert status == 2, err
    assert err.startswith("cosmos: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for word in words:
        assert word in err, err
    assert out == ""


# -- the EEDP files --------------------------------------------------------------------------

def fitted_arrays(folder: Path) -> dict[str, dict[str, np.ndarray]]:
    """The arrays of a small fitted table and of small fitted polynomials (with gravity)."""
    robot = puma560()
    arrays = {}
    for kind, source in (("table", A.TableEEDP.fit(robot, 3)),
                         ("poly", A.PolynomialEEDP.fit(robot, 1, 2, samples=30,
                                                       gravity_order=2))):
        source.save(folder / f"{kind}.npz")
        with np.load(folder / f"{kind}.npz") as data:
            arrays[kind] = dict(data)
    return arrays


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict[str, dict[str, np.ndarray]]:
    return fitted_arrays(tmp_path_factory.mktemp("eedp"))


@pytest.fixture(scope="module")
def program(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("program") / "p.cos"
    path.write_text(PROGRAM)
    return path


def run_on(program: Path, file: Path, kind: str = "table") -> tuple[int, str, str]:
    return cli("run", str(program), "--eedp", kind, "--eedp-file", str(file))


def npz(path: Path, **arrays: np.ndarray) -> Path:
    np.savez(path, **arrays)
    return path


def npy(array: np.ndarray) -> bytes:
    out = io.BytesIO()
    np.save(out, array)
    return out.getvalue()


def test_a_fitted_file_runs(sources, program, tmp_path):
    """The control case: the files the fuzzing starts from are good ones."""
    for kind in ("table", "poly"):
        source = A.load(npz(tmp_path / f"{kind}.npz", **sources[kind]))
        assert source.kind == kind


def test_a_table_smaller_than_its_axes_is_refused_not_read_past(sources, program, tmp_path):
    """Read past its end by the compiled look-up before (NUMBA_BOUNDSCHECK=1 showed it)."""
    arrays = dict(sources["table"], table=sources["table"]["table"][:2, :2, :2, :2])
    refused(*run_on(program, npz(tmp_path / "small.npz", **arrays)),
            "cannot read the EEDP approximation", "its 'table': expected shape (3, 3, 3, 2, "
            "153) (the lengths of axis0..axis3, then the 153 EEDPs), got (2, 2, 2, 2, 153)")


def test_a_1d_table_is_refused(sources, program, tmp_path):
    """A numba typing error before."""
    arrays = dict(sources["table"], table=sources["table"]["table"].reshape(-1))
    refused(*run_on(program, npz(tmp_path / "flat.npz", **arrays)),
            "its 'table' has shape (8262,), expected 5 dimensions")


def test_a_zero_scale_is_refused(sources, program, tmp_path):
    """A ZeroDivisionError in the servo before."""
    arrays = dict(sources["poly"], scale=np.zeros(4))
    refused(*run_on(program, npz(tmp_path / "zero.npz", **arrays), "poly"),
            "its 'scale': expected r_lo < r_hi and z_lo < z_hi [m], at least 1 mm apart",
            "got [0., 0., 0., 0.]")


def test_an_order_of_a_million_is_refused_before_anything_is_allocated(sources, program,
                                                                      tmp_path):
    """A MemoryError after 40 s at 7.6 GB before."""
    arrays = dict(sources["poly"], order=np.array(10**6))
    file = npz(tmp_path / "order.npz", **arrays)
    assert peak_of_loading(file) < 1e6  # [bytes]
    refused(*run_on(program, file, "poly"), "its 'order': expected 0 to 16, got 1000000")


def peak_of_loading(file: Path) -> int:
    """The peak memory [bytes] that loading ``file`` takes, which must refuse it."""
    tracemalloc.start()
    try:
        with pytest.raises(CosmosError):
            A.load(file)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def bomb(path: Path, arrays: dict[str, np.ndarray], shape: tuple[int, ...],
         zeros: int) -> Path:
    """An archive whose ``table`` declares ``shape`` (float32) and holds ``zeros`` bytes,
    deflated (1 MB of zeros is 1 KB)."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f4", "fortran_order": False, "shape": shape})
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for key, value in arrays.items():
            if key != "table":
                archive.writestr(f"{key}.npy", npy(value))
        with archive.open("table.npy", "w", force_zip64=True) as member:
            member.write(header.getvalue())
            block = bytes(1 << 20)
            for _ in range(zeros >> 20):
                member.write(block)
    return path


def test_a_zip_bomb_is_refused_from_its_header(sources, program, tmp_path):
    """A 24 MB file made a 23 GiB allocation before; a header declaring 23 GiB is enough."""
    shape = (96, 96, 96, 96, 73)
    file = bomb(tmp_path / "bomb.npz", sources["table"], shape, 4 << 20)
    assert file.stat().st_size < 100_000
    assert peak_of_loading(file) < 1e6  # [bytes]
    refused(*run_on(program, file), f"its 'table' declares {96**4 * 73 * 4:,} bytes (shape "
            f"{shape} of float32), more than an approximation may hold (134,217,728 bytes in "
            "all)")


def test_an_archive_of_many_members_is_refused_before_its_directory_is_read(
        sources, program, tmp_path):
    file = tmp_path / "many.npz"
    with zipfile.ZipFile(file, "w") as archive:
        for i in range(5000):
            archive.writestr(f"m{i}.npy", b"")
    refused(*run_on(program, file), "it is an archive of 5000 members",
            "an approximation's has at most 64")


@pytest.mark.parametrize(("content", "words"), [
    (b"", "(not a NumPy archive)"),
    (b"not numpy at all\n", "(not a NumPy archive)"),
    (npy(np.zeros((3, 3))), "(not a NumPy archive)"),  # a .npy, not a .npz
    (b"PK\x03\x04" + bytes(100), "(not a NumPy archive)"),  # a zip's start, no more
])
def test_what_is_not_an_npz_is_refused(program, tmp_path, content, words):
    file = tmp_path / "bad.npz"
    file.write_bytes(content)
    refused(*run_on(program, file), f"cannot read the EEDP approximation '{file}': it is not "
            "a file written by `cosmos eedp fit`", words)


def test_an_npz_member_that_is_not_an_array_is_refused(program, tmp_path):
    file = tmp_path / "text.npz"
    with zipfile.ZipFile(file, "w") as archive:
        archive.writestr("kind.npy", b"table")
    refused(*run_on(program, file), "(not a NumPy archive)")


def test_pickled_objects_are_not_loaded(sources, program, tmp_path):
    arrays = dict(sources["table"], kind=np.array(["table"], dtype=object))
    refused(*run_on(program, npz(tmp_path / "pickle.npz", **arrays)),
            "its 'kind' holds Python objects (a pickle), which are not loaded")


@pytest.mark.parametrize(("kind", "change", "words"), [
    ("table", {"axis1": np.array([0.1, 0.0, 0.2])},
     "its 'axis1': expected angles [rad] in increasing order"),
    ("table", {"axis0": np.array([0.0, np.nan, 1.0])},
     "its 'axis0': expected finite numbers (finite), got 1 that are not"),
    ("table", {"table": "nan"}, "its 'table': expected finite numbers (within float32's "
     "range), got 1 that are not"),
    ("table", {"table": "1e300"}, "within float32's range"),
    ("table", {"axis2": np.zeros(0)}, "its 'axis2': expected 1 to 64 values (an axis), got 0"),
    ("table", {"bounds": np.zeros((3, 2))}, "its 'bounds': expected shape (4, 2)"),
    ("table", {"bounds": np.array([[1.0, 0.0]] * 4)}, "its 'bounds': expected (lo, hi) of q2"),
    ("table", {"kind": np.array("other")}, "unknown kind 'other' (there are table and poly)"),
    ("table", {"axis3": np.array(["a", "b"])}, "its 'axis3' is of type <U1, expected numbers"),
    ("table", {"table": "complex"}, "expected floating-point numbers"),
    ("poly", {"q4": np.array([0.3])}, "its 'q4': expected 2 to 64 values (an axis), got 1"),
    ("poly", {"order": np.array(2)}, "its 'coefficients': expected shape (2, 2, 6, 153)"),
    ("poly", {"order": np.array(1.5)}, "its 'order' is of type float64, expected whole numbers"),
    ("poly", {"gravity_order": np.array(3)}, "its 'gravity': expected shape (2, 2, 10, 6)"),
    ("poly", {"blend": np.array(7)}, "its 'blend': expected True or False, got 7"),
    ("poly", {"scale": np.array([0.1, 0.9, 0.5, 0.5])}, "at least 1 mm apart"),
    ("poly", {"gravity": None}, "(no 'gravity' in it)"),
    ("table", {"axis2": None}, "(no 'axis2' in it)"),
])
def test_an_unsound_approximation_is_refused_naming_the_array(sources, program, tmp_path,
                                                              kind, change, words):
    arrays = dict(sources[kind])
    for key, value in change.items():
        if value is None:
            del arrays[key]
        elif isinstance(value, str) and value == "complex":
            arrays["table"] = arrays["table"].astype(complex)
        elif isinstance(value, str):  # one value of the table
            table = arrays["table"].astype(float)
            table[1, 1, 1, 1, 7] = float(value)
            arrays["table"] = table
        else:
            arrays[key] = value
    refused(*run_on(program, npz(tmp_path / "bad.npz", **arrays), kind), words)


def test_a_folder_or_a_device_is_not_an_approximation(program, tmp_path):
    refused(*run_on(program, tmp_path), "it is a folder")
    refused(*run_on(program, Path("/dev/zero")), "it is not a regular file")


def test_an_eedp_file_for_the_exact_eedps_is_an_error(sources, program, tmp_path):
    file = npz(tmp_path / "table.npz", **sources["table"])
    refused(*cli("run", str(program), "--eedp-file", str(file)),
            f"--eedp-file '{file}' is for an approximation: add --eedp table or --eedp poly")


def test_a_table_file_for_the_polynomials_is_an_error(sources, program, tmp_path):
    file = npz(tmp_path / "table.npz", **sources["table"])
    refused(*run_on(program, file, "poly"), "holds a table approximation, not a poly")


# -- the traces ------------------------------------------------------------------------------

HEADER = ",".join(columns(6))


@pytest.fixture(scope="module")
def trace_text(tmp_path_factory) -> str:
    """A real run's trace, cut to its header and 40 rows, a PUSH in it."""
    folder = tmp_path_factory.mktemp("trace")
    (folder / "p.cos").write_text("PUSH (5, 0, 0) N FOR 0.02 S\nWAIT 0.02 S\n")
    status, _, err = cli("run", str(folder / "p.cos"), "--trace", str(folder / "t.csv"))
    assert status == 0, err
    lines = (folder / "t.csv").read_text().splitlines()
    assert lines[0] == HEADER
    return "\n".join(lines[:41]) + "\n"


def plot(trace: Path, *options: str) -> tuple[int, str, str]:
    return cli("plot", str(trace), *options)


def write(tmp_path: Path, content: str | bytes, name: str = "t.csv") -> Path:
    path = tmp_path / name
    path.write_bytes(content.encode() if isinstance(content, str) else content)
    return path


def test_a_10_mb_one_line_csv_is_refused_at_once(tmp_path):
    """87 s and 4 GB before: the 10 MB line was split and read as cells."""
    trace = write(tmp_path, HEADER + "\n" + "0," * (5 << 20) + "0\n")
    refused(*plot(trace, "-o", str(tmp_path / "t.png")),
            "is not a COSMOS trace: line 2 is longer than 64 KiB, which no row of its header's "
            "40 columns is")
    assert not (tmp_path / "t.png").exists()


def test_a_10_mb_first_line_is_not_a_header(tmp_path):
    trace = write(tmp_path, "t," * (5 << 20))
    refused(*plot(trace), "is not a COSMOS trace: its first line is longer than 64 KiB")


def test_rows_of_the_wrong_width_are_refused_at_their_line(trace_text, tmp_path):
    lines = trace_text.splitlines()
    lines[5] = lines[5] + ",1.0"
    refused(*plot(write(tmp_path, "\n".join(lines))),
            "is not a COSMOS trace: line 6 has 41 columns where the header has 40")
    lines = [HEADER] + ["1,2,3"] * 3
    refused(*plot(write(tmp_path, "\n".join(lines))),
            "its rows do not have the 40 columns of its header (line 2 has 3)")


@pytest.mark.parametrize(("cell", "words"), [
    ("abc", "its x column has cells that are not numbers: 'abc' at line 4"),
    ("1_000", "its x column has cells that are not numbers: '1_000' at line 4"),
    ("0x1F", "its x column has cells that are not numbers: '0x1F' at line 4"),
    ("1" * 100, None),  # a long number is still a number
])
def test_a_cell_that_is_not_a_number_is_refused_at_its_line_and_column(
        trace_text, tmp_path, cell, words):
    lines = trace_text.splitlines()
    cells = lines[3].split(",")
    cells[2] = cell
    lines[3] = ",".join(cells)
    result = plot(write(tmp_path, "\n".join(lines)), "-o", str(tmp_path / "t.png"))
    if words is None:
        assert result[0] == 0, result[2]
    else:
        refused(*result, words)


def test_1e308_inf_and_nan_are_drawn_as_gaps(trace_text, tmp_path):
    """1e308 was a traceback in matplotlib before; it reads as inf (the writer's own rule)."""
    lines = trace_text.splitlines()
    for row, value in ((3, "1e308"), (4, "-inf"), (5, "nan"), (6, "")):
        cells = lines[row].split(",")
        cells[2] = cells[25] = value  # x and tau2
        lines[row] = ",".join(cells)
    trace = write(tmp_path, "\n".join(lines))
    data = read_trace(trace)
    assert data["x"][2] == np.inf and data["x"][3] == -np.inf
    assert np.isnan(data["x"][4]) and np.isnan(data["x"][5])
    status, out, err = plot(trace, "-o", str(tmp_path / "gaps.png"))
    assert status == 0, err
    assert out == f"{tmp_path / 'gaps.png'}\n"
    assert (tmp_path / "gaps.png").read_bytes()[:8] == PNG


def test_a_time_that_is_not_finite_is_refused(trace_text, tmp_path):
    lines = trace_text.splitlines()
    lines[7] = "inf" + lines[7][lines[7].index(","):]
    refused(*plot(write(tmp_path, "\n".join(lines))),
            "its t column has cells that are not finite times: 'inf' at line 8")


@pytest.mark.parametrize(("content", "words"), [
    (b"", "is not a COSMOS trace: its first line is empty"),
    (HEADER.encode() + b"\n", "is an empty trace: it has a header and no rows"),
    (HEADER.encode() + b"\n\n\n", "is an empty trace"),
    (bytes(range(256)) * 40, "is not a COSMOS trace: its first line is not text"),
    (HEADER.encode() + b"\n" + bytes(range(128, 256)) * 40,
     "is not a COSMOS trace: line 2 holds bytes that are not ASCII text"),
    (HEADER.encode() + b"\n" + b"\x00\x01," * 33 + b"\x00\n",
     "is not a COSMOS trace: line 2 holds characters that are not printable"),
])
def test_junk_and_empty_files_are_refused(tmp_path, content, words):
    trace = write(tmp_path, content)
    refused(*plot(trace, "-o", str(tmp_path / "t.png")), f"'{trace}' {words}")
    assert not (tmp_path / "t.png").exists()


def test_plot_writes_exactly_the_path_given(trace_text, tmp_path):
    """``-o noext`` wrote noext.png and printed noext before."""
    trace = write(tmp_path, trace_text)
    status, out, err = plot(trace, "-o", str(tmp_path / "noext"))
    assert status == 0, err
    assert out == f"{tmp_path / 'noext'}\n"
    assert (tmp_path / "noext").read_bytes()[:8] == PNG
    assert not (tmp_path / "noext.png").exists()
    status, out, err = plot(trace, "-o", str(tmp_path / "vector.svg"))
    assert status == 0 and b"<svg" in (tmp_path / "vector.svg").read_bytes()[:500]


@pytest.mark.skipif(not Path("/dev/full").exists(),
                    reason="the full-disk case needs Linux's /dev/full, a device every write "
                    "to fails on")
def test_plot_to_dev_full_is_a_write_error(trace_text, tmp_path):
    """It wrote /dev/full.png before."""
    listing = set(os.listdir("/dev"))
    refused(*plot(write(tmp_path, trace_text), "-o", "/dev/full"),
            "cannot write '/dev/full': No space left on device")
    assert set(os.listdir("/dev")) == listing  # no /dev/full.png


def test_plot_never_overwrites_its_trace(trace_text, tmp_path):
    """``cosmos plot x.png`` overwrote its input before."""
    trace = write(tmp_path, trace_text, "x.png")
    refused(*plot(trace), f"the image '{trace}' would overwrite the trace it is drawn from: "
            "name another with -o")
    assert trace.read_text() == trace_text
    refused(*plot(trace, "-o", str(trace)), "would overwrite the trace")
    link = tmp_path / "link.png"
    link.symlink_to(trace)
    refused(*plot(trace, "-o", str(link)), "would overwrite the trace")
    assert trace.read_text() == trace_text


@pytest.mark.parametrize(("output", "words"), [
    ("missing/t.png", "there is no folder"),
    (".", "it is a folder"),
    ("t.csv", "'.csv' is not an image format (the suffix chooses one of"),
])
def test_an_unwritable_output_is_refused_before_the_trace_is_read(trace_text, tmp_path,
                                                                  output, words):
    trace = write(tmp_path, trace_text, "in.csv")
    target = tmp_path / output
    refused(*plot(trace, "-o", str(target)), f"cannot write '{target}': {words}")


def test_a_fifo_or_a_device_is_not_read_as_a_trace(tmp_path):
    """Through the real command with a timeout: opening a FIFO would block."""
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    for source in (fifo, Path("/dev/zero"), tmp_path):
        result = subprocess.run([sys.executable, "-m", "cosmos", "plot", str(source), "-o",
                                 str(tmp_path / "t.png")], capture_output=True, text=True,
                                timeout=60)
        what = "a folder" if source == tmp_path else "not a regular file"
        refused(result.returncode, result.stdout, result.stderr,
                f"cannot read '{source}': it is {what}")


# -- fuzzing ---------------------------------------------------------------------------------

EXTREMES = ["", " ", "1e308", "-1e308", "1e309", "inf", "-inf", "nan", "x", "1_0", "0x1F",
            "9" * 400, "\x00", "é", "1e-320", "--1", "1..2", "+5", "1e", "NaN", "∞"]


@st.composite
def mutated_arrays(draw, sources) -> dict[str, np.ndarray]:
    """A fitted file's arrays with one to three replaced, dropped or added."""
    kind = draw(st.sampled_from(["table", "poly"]))
    arrays = dict(sources[kind])
    for _ in range(draw(st.integers(1, 3))):
        key = draw(st.sampled_from(sorted(arrays) + ["gravity", "gravity_order", "extra"]))
        action = draw(st.sampled_from(["drop", "shape", "dtype", "value", "scalar"]))
        old = arrays.get(key, np.zeros(2))
        if action == "drop":
            arrays.pop(key, None)
        elif action == "shape":
            shape = draw(st.lists(st.integers(0, 5), max_size=5))
            arrays[key] = np.resize(old.astype(float) if old.dtype.kind in "fiub" else old,
                                    shape)
        elif action == "dtype":
            dtype = draw(st.sampled_from([np.float16, np.float32, np.int8, np.uint64, bool,
                                          complex, "U3", object, ">f8"]))
            try:
                with np.errstate(invalid="ignore", over="ignore"):
                    arrays[key] = old.astype(dtype)
            except (ValueError, TypeError, OverflowError):
                arrays[key] = np.zeros(1, dtype=dtype)
        elif action == "value" and old.size and old.dtype.kind in "fiu":
            changed = old.astype(float).copy()
            changed.flat[draw(st.integers(0, old.size - 1))] = draw(st.sampled_from(
                [np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0, 1e-300, 4.0]))
            arrays[key] = changed
        else:
            arrays[key] = np.array(draw(st.one_of(
                st.integers(-2**62, 2**62), st.floats(allow_nan=True), st.booleans(),
                st.text(max_size=8))))
    return arrays


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_mutated_eedp_files_load_or_are_refused_cleanly(sources, tmp_path, data):
    """Mutated arrays, then mutated bytes: a clean error, or a source whose look-ups stay in
    their arrays (checked by the kernels' Python versions, which numpy bounds-checks)."""
    arrays = data.draw(mutated_arrays(sources))
    file = tmp_path / "fuzz.npz"
    if data.draw(st.booleans()):
        np.savez(file, **arrays)
    else:
        np.savez_compressed(file, **arrays)
    content = bytearray(file.read_bytes())
    for _ in range(data.draw(st.integers(0, 3))):
        at = data.draw(st.integers(0, len(content)))
        action = data.draw(st.sampled_from(["flip", "cut", "insert"]))
        if action == "flip" and at < len(content):
            content[at] ^= data.draw(st.integers(1, 255))
        elif action == "cut":
            del content[at:at + data.draw(st.integers(1, 64))]
        else:
            content[at:at] = data.draw(st.binary(min_size=1, max_size=32))
    file.write_bytes(bytes(content))
    try:
        source = A.load(file)
    except CosmosError as error:
        assert str(error).startswith(f"cannot read the EEDP approximation '{file}': ")
        return
    rng = np.random.default_rng(0)
    for q in [*A.Domain().sample(3, rng), rng.uniform(-4.0, 4.0, 6)]:
        r0z0 = rng.uniform(-1.0, 1.0, 2)
        if isinstance(source, A.TableEEDP):
            values = A._table_lookup.py_func(q, *source.axes, source.table)
        else:
            values = A._polynomial.py_func(q, r0z0, source.q4, source.q5, source.coefficients,
                                           source.scale, source.exponents, source.blend)
            if source.gravity is not None:
                gravity = A._polynomial.py_func(q, r0z0, source.q4, source.q5, source.gravity,
                                                source.scale, source._gravity_exponents,
                                                source.blend)
                assert gravity.shape == (A.N_P,)
        assert values.shape == (A.N_EEDP,)


@st.composite
def mutated_traces(draw, text: str) -> bytes:
    """A real trace with cells, lines, the header or bytes changed."""
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        action = draw(st.sampled_from(["cell", "cell", "line", "header", "bytes"]))
        row = draw(st.integers(1, len(lines) - 1)) if len(lines) > 1 else 0
        if action == "cell":
            cells = lines[row].split(",")
            cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(EXTREMES))
            lines[row] = ",".join(cells)
        elif action == "line":
            change = draw(st.sampled_from(["drop", "twice", "blank", "comma", "long", "cut"]))
            if change == "drop":
                del lines[row]
            elif change == "twice":
                lines.insert(row, lines[row])
            elif change == "blank":
                lines.insert(row, "")
            elif change == "comma":
                lines[row] += ","
            elif change == "long":
                lines[row] = ",".join([lines[row]] * draw(st.integers(2, 300)))
            else:
                lines[row] = lines[row][:draw(st.integers(0, len(lines[row])))]
        elif action == "header":
            names = lines[0].split(",")
            change = draw(st.sampled_from(["contact", "extra", "drop", "rename"]))
            if change == "contact":
                lines = [lines[0] + ",cfx,cfy,cfz"] + [line + ",1.5,0,-2" for line in lines[1:]]
            elif change == "extra":
                lines[0] += "," + draw(st.sampled_from(["note", "9x", "t", ""]))
            elif change == "drop":
                del names[draw(st.integers(0, len(names) - 1))]
                lines[0] = ",".join(names)
            else:
                names[draw(st.integers(0, len(names) - 1))] = draw(st.sampled_from(EXTREMES))
                lines[0] = ",".join(names)
    content = bytearray("\n".join(lines).encode("utf-8") + b"\n")
    if draw(st.booleans()):
        at = draw(st.integers(0, len(content)))
        content[at:at + draw(st.integers(0, 8))] = draw(st.binary(max_size=16))
    return bytes(content)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_mutated_traces_plot_or_are_refused_cleanly(trace_text, tmp_path, data):
    """``cosmos plot`` of a mutated trace: exit 0 and an image, or exit 2 and one message."""
    trace = write(tmp_path, data.draw(mutated_traces(trace_text)), "fuzz.csv")
    image = tmp_path / "fuzz.png"
    image.unlink(missing_ok=True)
    status, out, err = plot(trace, "-o", str(image))
    if status == 0:
        assert out == f"{image}\n" and image.read_bytes()[:8] == PNG
    else:
        refused(status, out, err)
        assert not image.exists()
