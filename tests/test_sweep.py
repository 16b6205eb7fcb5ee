"""cosmos sweep: the variants, the Dask run, the rows, the outputs, the plot, the command line."""

from __future__ import annotations

import csv
import io
import os
import sys
import time

import cloudpickle
import numpy as np
import pytest

from cosmos.cli import main
from cosmos.errors import ProgramErrors
from cosmos.sweep.results import Results, read_results
from cosmos.sweep.runner import ALLOWED_FAILURES, ERROR, local_cluster, run_sweep
from cosmos.sweep.variants import MAX_VARIANTS, Sweep, parse_setting

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # (the tasks below, to workers)

# A target on a 3 x 3 grid of (x, y): at (0.4, 0.4) it is inside the ball, at (0.8, 0.4) out
# of the arm's reach; `cosmos check` refuses both (exit 2) at line 4, the MOVE TO.
PROGRAM = """\
AVOID SPHERE ball CENTER (0.40, 0.40, 0.40) RADIUS 0.05 MARGIN 0.05
LET x = 0.5
LET y = 0.0
MOVE TO (x, y, 0.40) IN 1.5 S
WAIT 0.2 S
"""
GRID = ["--set", "x=0.4:0.8:3", "--set", "y=0.0:0.4:3"]
INSIDE, BEYOND = (0.4, 0.4), (0.8, 0.4)


@pytest.fixture(scope="module")
def client():
    from distributed import Client

    cluster = local_cluster(2)
    client = Client(cluster)
    yield client
    client.close()
    cluster.close()


@pytest.fixture
def program(tmp_path):
    path = tmp_path / "target.cos"
    path.write_text(PROGRAM)
    return path


def grid_sweep(source=PROGRAM):
    return Sweep(source, "target.cos", [parse_setting("x=0.4:0.8:3"),
                                        parse_setting("y=0.0:0.4:3")])


# ------------------------------------------------------------------ tasks run on the workers


def compile_task(source, file, servo_rate, thresholds):
    """The variant through the compiler alone: status 2 and the first error's line, or 0."""
    from cosmos.lang.compiler import compile_source

    try:
        plan = compile_source(source, file, servo_rate)
    except ProgramErrors as errors:
        first = errors.errors[0]
        return 2, first.line, str(first), {"steps": None, "motion_time": None}
    return 0, None, None, {"steps": plan.size, "motion_time": plan.motion_time}


def scrambled_task(source, file, servo_rate, thresholds):
    """compile_task, later for the earlier variants: they finish out of their order."""
    x = float(source.split("LET x = ")[1].split("\n")[0])
    time.sleep(0.3 * (0.8 - x))
    return compile_task(source, file, servo_rate, thresholds)


def faulty_task(source, file, servo_rate, thresholds):
    """Raises for the variant x = 0.6, y = 0.2; kills its worker for x = 0.8, y = 0.0."""
    if "LET x = 0.6\nLET y = 0.2" in source:
        raise RuntimeError("a bug in the check")
    if "LET x = 0.8\nLET y = 0.0" in source:
        os._exit(3)
    return compile_task(source, file, servo_rate, thresholds)


# ------------------------------------------------------------------ variants


def test_the_grid_is_the_cartesian_product_in_the_settings_order():
    sweep = grid_sweep()
    assert sweep.columns == ("x", "y")
    assert len(sweep) == 9
    assert sweep.values.tolist() == [[x, y] for x in (0.4, 0.6, 0.8) for y in (0.0, 0.2, 0.4)]


def test_a_variant_replaces_the_definitions_value_and_keeps_every_line():
    sweep = grid_sweep()
    text = sweep.variant(5)  # x = 0.6, y = 0.4
    assert text.split("\n") == [PROGRAM.split("\n")[0], "LET x = 0.6", "LET y = 0.4",
                                *PROGRAM.split("\n")[3:]]


def test_a_point_is_set_per_component_and_gets_three_columns():
    source = "POINT p = (450, 150, 400) MM   # the part\nMOVE TO p\n"
    sweep = Sweep(source, "p.cos", [parse_setting("p=0.4:0.6:3,0.1,0.3:0.5:2")])
    assert sweep.columns == ("p_x", "p_y", "p_z")
    assert len(sweep) == 6
    assert sweep.values[3].tolist() == [0.5, 0.1, 0.5]
    assert sweep.variant(3) == "POINT p = (0.5, 0.1, 0.5)   # the part\nMOVE TO p\n"


def test_a_definition_inside_a_block_is_found_and_only_the_first_is_replaced():
    source = "REPEAT 2\n    LET d = 0.01\n    MOVE BY (0, 0, d)\nEND\nLET d = 0.02\n"
    sweep = Sweep(source, "b.cos", [parse_setting("d=-0.03:-0.01:2")])
    assert sweep.lines() == {"d": 2}
    assert sweep.variant(0) == source.replace("LET d = 0.01", "LET d = -0.03")


def test_samples_are_the_same_for_the_same_seed_and_inside_the_ranges():
    settings = [parse_setting("x=0.4:0.8", sampled=True), parse_setting("y=0.1", sampled=True)]
    first = Sweep(PROGRAM, "t.cos", settings, samples=50, seed=7)
    again = Sweep(PROGRAM, "t.cos", settings, samples=50, seed=7)
    other = Sweep(PROGRAM, "t.cos", settings, samples=50, seed=8)
    assert np.array_equal(first.values, again.values)
    assert not np.array_equal(first.values, other.values)
    assert first.values[:, 0].min() >= 0.4 and first.values[:, 0].max() <= 0.8
    assert np.ptp(first.values[:, 0]) > 0.2  # (spread over the range, not one value)
    assert set(first.values[:, 1]) == {0.1}
    assert first.variant(3) == again.variant(3)


# ------------------------------------------------------------------ the command line's mistakes


@pytest.mark.parametrize(("options", "words"), [
    (["--set", "z=0:1:3"], "defines no LET or POINT named 'z'"),
    (["--set", "xx=0:1:3"], "(did you mean x?)"),
    (["--set", "ball=0:1:3"], "'ball' is an obstacle (line 1); --set replaces LET and"),
    (["--set", "x=0.8:0.4:3"], "runs backwards"),
    (["--set", "x=0.4:0.8:0"], "must be at least 1, found 0"),
    (["--set", "x=0.4:0.8:two"], "must be a whole number, found 'two'"),
    (["--set", "x=0.4:0.8"], "has no COUNT"),
    (["--set", "x=0.4:abc:3"], "'abc' is not a number"),
    (["--set", "x=nan"], "not a finite number"),
    (["--set", "x=1,2,3"], "'x' is a LET (line 2), a number: give one value"),
    (["--set", "x=1,2"], "expected one value (a LET) or three"),
    (["--set", "x=0:1:400", "--set", "y=0:1:400"], "would have 160,000 variants (400 x 400)"),
    (["--set", "x=0:1:3", "--set", "x=0:1:2"], "'x' is set twice"),
    (["--samples", "5", "--set", "x=0:1:3"], "--samples draws the values: give the range as LO:HI"),
    (["--seed", "3", "--set", "x=0:1:3"], "give --samples N too"),
    (["--set", "x=0:1:3", "-o", "out.txt"], "written as .parquet or .csv"),
    (["--set", "x=0:1:3", "-o", "/no/such/folder/out.csv"], "there is no folder"),
    ([], "needs at least one --set"),
])
def test_command_line_mistakes_exit_2_with_a_clear_message(program, capsys, options, words):
    status = main(["sweep", str(program), *options], stdin=io.StringIO())
    captured = capsys.readouterr()
    assert status == 2
    assert words in captured.err
    assert "Traceback" not in captured.err


def test_a_count_beyond_the_bound_is_refused(program, capsys):
    assert main(["sweep", str(program), "--set", f"x=0:1:{MAX_VARIANTS + 1}"]) == 2
    assert f"a sweep has at most {MAX_VARIANTS:,} variants" in capsys.readouterr().err


def test_a_program_with_a_syntax_error_exits_2_with_its_line(tmp_path, capsys):
    path = tmp_path / "bad.cos"
    path.write_text("LET x = 0.5\nMOVE TO (x, 0, 0.4\n")
    assert main(["sweep", str(path), "--set", "x=0.4:0.6:2"]) == 2
    assert f"{path}:2:" in capsys.readouterr().err


# ------------------------------------------------------------------ on the cluster


def test_the_local_scheduler_leaves_the_retries_of_a_killed_task_to_the_client(client):
    assert client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.allowed_failures) \
        == ALLOWED_FAILURES
    assert sorted(client.nthreads().values()) == [1, 1]
    profiling = client.run(lambda: __import__("dask").config.get(
        "distributed.worker.profile.enabled"))
    assert set(profiling.values()) == {False}


def test_the_corners_fail_with_their_status_and_line_and_rows_keep_the_variants_order(client):
    sweep = grid_sweep()
    arrived: list[int] = []
    run = run_sweep(sweep, client, thresholds=(), task=scrambled_task,
                    on_outcome=lambda index, outcome: arrived.append(index))
    assert sorted(arrived) == list(range(9))
    assert arrived != list(range(9))  # (finished out of order) ...
    results = Results.of(sweep, run)
    assert [(row["x"], row["y"]) for row in results.rows] == [tuple(v) for v in sweep.values]
    failed = {(row["x"], row["y"]): row for row in results.rows if row["status"] != 0}
    assert set(failed) == {INSIDE, BEYOND}
    assert failed[INSIDE]["status"] == failed[BEYOND]["status"] == 2
    assert failed[INSIDE]["line"] == failed[BEYOND]["line"] == 4
    assert "inside obstacle 'ball'" in failed[INSIDE]["reason"]
    assert "out of reach" in failed[BEYOND]["reason"]
    assert results.columns == ["x", "y", "status", "line", "reason", "steps", "motion_time"]
    assert all(row["steps"] > 0 for row in results.rows if row["status"] == 0)


def test_a_variant_that_raises_or_kills_its_worker_is_an_error_row_and_the_rest_go_on(client):
    sweep = grid_sweep()
    run = run_sweep(sweep, client, thresholds=(), task=faulty_task)
    assert not run.interrupted
    rows = {(row["x"], row["y"]): row for row in Results.of(sweep, run).rows}
    assert len(rows) == 9
    assert rows[(0.6, 0.2)]["status"] == ERROR
    assert rows[(0.6, 0.2)]["reason"] == "the check raised RuntimeError: a bug in the check"
    assert rows[(0.8, 0.0)]["status"] == ERROR
    assert rows[(0.8, 0.0)]["reason"] == \
        "the variant's worker died while it ran (2 workers, one after the other)"
    assert rows[(0.6, 0.2)]["line"] is None and rows[(0.6, 0.2)]["steps"] is None
    statuses = {point: row["status"] for point, row in rows.items()
                if point not in ((0.6, 0.2), (0.8, 0.0))}
    assert statuses == {point: 2 if point in (INSIDE, BEYOND) else 0 for point in statuses}
    client.wait_for_workers(2, timeout=30)  # (the nanny brought the killed worker back)


def test_ctrl_c_keeps_the_rows_that_finished_and_cancels_the_rest(client):
    sweep = grid_sweep()
    seen: list[int] = []

    def interrupt_after_three(index, outcome):
        seen.append(index)
        if len(seen) == 3:
            raise KeyboardInterrupt

    run = run_sweep(sweep, client, thresholds=(), task=scrambled_task,
                    on_outcome=interrupt_after_three)
    assert run.interrupted
    assert sorted(run.outcomes) == sorted(seen)
    assert len(Results.of(sweep, run).rows) == 3
    deadline = time.monotonic() + 10  # (the cancelled tasks leave the scheduler)
    while time.monotonic() < deadline and client.run_on_scheduler(
            lambda dask_scheduler: [key for key in dask_scheduler.tasks
                                    if str(key).startswith("cosmos-variant-")]):
        time.sleep(0.05)
    assert not client.run_on_scheduler(lambda dask_scheduler: [
        key for key in dask_scheduler.tasks if str(key).startswith("cosmos-variant-")])


# ------------------------------------------------------------------ outputs and the plot


def grid_results(client):
    sweep = grid_sweep()
    return Results.of(sweep, run_sweep(sweep, client, thresholds=(), task=compile_task))


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_the_results_read_back_as_written(client, tmp_path, suffix):
    results = grid_results(client)
    path = tmp_path / f"results{suffix}"
    results.write(path)
    back = read_results(path)
    assert back.columns == results.columns
    assert back.rows == results.rows
    if suffix == ".csv":
        with path.open() as file:
            header = next(csv.reader(file))
        assert header == ["x", "y", "status", "line", "reason", "steps", "motion_time"]
    else:
        import pyarrow.parquet as pq

        schema = pq.read_schema(path)
        assert [str(schema.field(name).type) for name in ("x", "status", "line", "reason",
                                                           "steps")] == \
            ["double", "int64", "int64", "string", "int64"]


def test_the_plot_of_results_is_a_map_in_both_colours(client, tmp_path, capsys):
    from matplotlib.image import imread

    path = tmp_path / "results.parquet"
    grid_results(client).write(path)
    assert main(["plot", str(path)]) == 0
    image = tmp_path / "results.png"
    assert capsys.readouterr().out.strip() == str(image)
    pixels = imread(image)[:, :, :3]
    green = np.all(np.abs(pixels - np.array([0x2c, 0xa0, 0x2c]) / 255) < 0.02, axis=2)
    red = np.all(np.abs(pixels - np.array([0xd6, 0x27, 0x28]) / 255) < 0.02, axis=2)
    assert green.sum() > 2 * red.sum()  # seven green cells, two red
    assert red.sum() > 200
    # The grid's cells fill the plane between them (out to halfway to their neighbours).
    assert green.sum() + red.sum() > 0.5 * green.size
    assert 3.0 < green.sum() / red.sum() < 4.0  # (7 / 2, less the cells' white edges)


def test_plot_of_a_file_that_is_neither_is_a_clear_error(tmp_path, capsys):
    path = tmp_path / "r.parquet"
    path.write_text("not parquet")
    assert main(["plot", str(path)]) == 2
    assert "is not a Parquet file" in capsys.readouterr().err


def test_the_summary_counts_names_the_worst_margins_and_the_lines_that_fail_most():
    from cosmos.sweep.results import summary
    from cosmos.sweep.runner import SweepRun

    sweep = grid_sweep()
    run = SweepRun(wall=2.0, threads=2)
    for index, (x, y) in enumerate(sweep.values):
        if (x, y) in (INSIDE, BEYOND):
            run.outcomes[index] = (2, 4, f"target.cos:4:1: error: at ({x}, {y})", {})
        elif (x, y) == (0.6, 0.4):
            run.outcomes[index] = (ERROR, None, "the check raised RuntimeError: bug", {})
        else:
            run.outcomes[index] = (0, None, None, {
                "peak_torque": 0.5 + x / 10, "peak_torque_line": 4, "least_clearance": y + x,
                "least_clearance_line": 5, "capped_ticks": 0, "ticks": 1700, "duration": 1.7})
    out = io.StringIO()
    summary(Results.of(sweep, run), sweep, run, "2 local workers", None, out)
    text = out.getvalue()
    assert text.startswith("target.cos: 9 variants in 2.0 s on 2 local workers (4.50 variants/s):"
                           " 6 passed, 2 failed, 1 errors\n")
    assert "  status  2: 2 (compile error)\n" in text
    lines = text.splitlines()
    clearance = next(line for line in lines if "least_clearance" in line).split()
    assert clearance == ["least_clearance", "0.4", "line", "5", "x=0.4,", "y=0"]
    torque = next(line for line in lines if "peak_torque" in line).split()
    assert torque[:2] == ["peak_torque", "0.58"] and torque[-2:] == ["x=0.8,", "y=0"]  # (first)
    assert next(line for line in lines if "capped_ticks" in line).split() == \
        ["capped_ticks", "0", "(every", "variant", "that", "ran)"]
    assert not any(" ticks" in line or "duration" in line for line in lines)
    assert "    line 4: 2 variants   MOVE TO (x, y, 0.40) IN 1.5 S" in lines
    assert "  errors: the check raised RuntimeError: bug (x=0.6, y=0.4)" in lines


# ------------------------------------------------------------------ the real check, end to end


def test_the_sweep_of_the_grid_fails_exactly_the_two_corners_with_status_2_at_line_4(
        client, program, tmp_path, capsys):
    output = tmp_path / "grid.parquet"
    status = main(["sweep", str(program), *GRID, "--scheduler", client.scheduler.address,
                   "-o", str(output)])
    captured = capsys.readouterr()
    assert status == 1  # (a variant failed)
    results = read_results(output)
    rows = {(row["x"], row["y"]): row for row in results.rows}
    assert list(rows) == [(x, y) for x in (0.4, 0.6, 0.8) for y in (0.0, 0.2, 0.4)]
    assert {point for point, row in rows.items() if row["status"] != 0} == {INSIDE, BEYOND}
    assert (rows[INSIDE]["status"], rows[INSIDE]["line"]) == (2, 4)
    assert (rows[BEYOND]["status"], rows[BEYOND]["line"]) == (2, 4)
    assert "is inside obstacle 'ball'" in rows[INSIDE]["reason"]
    assert "out of reach" in rows[BEYOND]["reason"]
    assert results.columns[:5] == ["x", "y", "status", "line", "reason"]
    assert {"peak_torque", "least_clearance", "least_joint_margin", "ticks"} <= \
        set(results.margins)
    passed = [row for row in results.rows if row["status"] == 0]
    assert all(row["line"] is None and row["reason"] is None for row in passed)
    assert all(0.0 < row["peak_torque"] < 0.9 and row["least_clearance"] > 0.01
               for row in passed)
    assert rows[INSIDE]["peak_torque"] is None  # (nothing ran)
    assert "9 variants" in captured.out and "7 passed, 2 failed, 0 errors" in captured.out
    assert "line 4: 2 variants   MOVE TO (x, y, 0.40) IN 1.5 S" in captured.out
    # Each worker built one Verifier and kept it for every variant it ran.
    built = client.run(lambda dask_worker: len(getattr(dask_worker, "cosmos_verifiers", {})))
    assert max(built.values()) == 1


def test_a_variants_row_holds_the_margins_of_the_same_program_checked_alone(client, program,
                                                                             tmp_path):
    from cosmos.verify import Thresholds, Verifier

    output = tmp_path / "one.csv"
    assert main(["sweep", str(program), "--set", "x=0.6", "--set", "y=0.2", "--scheduler",
                 client.scheduler.address, "-o", str(output)]) == 0
    (row,) = read_results(output).rows
    alone = Verifier().run(PROGRAM.replace("LET x = 0.5", "LET x = 0.6")
                           .replace("LET y = 0.0", "LET y = 0.2"), str(program), Thresholds())
    assert alone.status == row["status"] == 0
    margins = alone.margins()
    assert margins["least_clearance"] > 0.01 and margins["least_surface_margin"] is None
    for name, value in margins.items():
        assert row[name] == (None if value is None else pytest.approx(value, rel=1e-12)), name


def test_with_another_arm_each_variant_is_checked_on_that_arm(client, tmp_path):
    """--robot ur5: a variant's row holds the margins of the program checked alone on the UR5
    (not on the PUMA, whose margins for it differ)."""
    from cosmos.verify import Thresholds, Verifier

    source = "LET d = 0.05\nMOVE BY (d, 0, -d) IN 1 S\nWAIT 0.2 S\n"
    program = tmp_path / "by.cos"
    program.write_text(source)
    output = tmp_path / "ur5.csv"
    assert main(["sweep", str(program), "--set", "d=0.08", "--robot", "ur5", "--scheduler",
                 client.scheduler.address, "-o", str(output)]) == 0
    (row,) = read_results(output).rows
    variant = source.replace("LET d = 0.05", "LET d = 0.08")
    on_ur5 = Verifier(robot="ur5").run(variant, str(program), Thresholds())
    on_puma = Verifier().run(variant, str(program), Thresholds())
    assert on_ur5.status == row["status"] == 0
    for name, value in on_ur5.margins().items():
        assert row[name] == (None if value is None else pytest.approx(value, rel=1e-12)), name
    assert on_puma.margins()["peak_torque"] != pytest.approx(row["peak_torque"], rel=1e-3)


def test_a_urdf_whose_meshes_do_not_load_is_swept_with_its_warnings(client, tmp_path, capsys):
    from test_robots import urdf_missing_a_mesh

    path = urdf_missing_a_mesh(tmp_path)
    program = tmp_path / "j.cos"
    program.write_text("LET a = 10\nMOVE JOINTS (a, 10) DEG IN 0.5 S\n")
    assert main(["sweep", str(program), "--set", "a=5:15:2", "--robot", str(path),
                 "--scheduler", client.scheduler.address, "-o", str(tmp_path / "j.csv")]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines()
                if line.startswith("cosmos: warning: ")]
    assert len(warnings) == 2
    assert warnings[0].startswith(f"cosmos: warning: {path}: its collision geometry could not "
                                  "be loaded (") and "nowhere/x.stl" in warnings[0]
    assert warnings[1].startswith(f"cosmos: warning: {path}: the capsules of link1, link2 ")
    assert [row["status"] for row in read_results(tmp_path / "j.csv").rows] == [0, 0]


def test_a_threshold_outside_which_a_margin_falls_fails_the_variant_with_status_1(
        client, program, tmp_path):
    output = tmp_path / "strict.csv"
    assert main(["sweep", str(program), "--set", "x=0.6", "--set", "y=0.2", "--scheduler",
                 client.scheduler.address, "--max-torque", "0.01", "-o", str(output)]) == 1
    (row,) = read_results(output).rows
    assert row["status"] == 1
    assert row["line"] == row["peak_torque_line"]
    assert "torque" in row["reason"]


def test_the_same_seed_gives_the_same_rows_in_the_same_order(client, program, tmp_path):
    texts = []
    for name in ("first.csv", "again.csv"):
        output = tmp_path / name
        assert main(["sweep", str(program), "--set", "x=0.45:0.75", "--set", "y=0.0:0.3",
                     "--samples", "4", "--seed", "11", "--scheduler",
                     client.scheduler.address, "-o", str(output)]) in (0, 1)
        texts.append(output.read_text())
    assert texts[0] == texts[1]
    drawn = Sweep(PROGRAM, "t.cos", [parse_setting("x=0.45:0.75", sampled=True),
                                     parse_setting("y=0.0:0.3", sampled=True)],
                  samples=4, seed=11).values
    rows = read_results(tmp_path / "first.csv").rows
    assert [[row["x"], row["y"]] for row in rows] == drawn.tolist()


def test_the_default_is_a_local_cluster_of_workers_processes(program, tmp_path, capsys):
    output = tmp_path / "local.csv"
    assert main(["sweep", str(program), "--set", "x=0.5", "--set", "y=0.1", "--workers", "1",
                 "-o", str(output)]) == 0
    out = capsys.readouterr().out
    assert ": 1 variant in " in out and " on 1 local worker (" in out
    (row,) = read_results(output).rows
    assert (row["x"], row["y"], row["status"]) == (0.5, 0.1, 0)


@pytest.mark.skipif(not os.path.exists("/dev/full"),
                    reason="the full-disk case needs Linux's /dev/full, a device every write "
                    "to fails on")
def test_results_that_cannot_be_written_still_get_their_summary_and_exit_1(
        client, program, tmp_path, capsys):
    full = tmp_path / "full.csv"
    full.symlink_to("/dev/full")
    assert main(["sweep", str(program), "--set", "x=0.6", "--set", "y=0.2", "--scheduler",
                 client.scheduler.address, "-o", str(full)]) == 1
    captured = capsys.readouterr()
    assert "1 variant in" in captured.out and "1 passed" in captured.out
    assert f"cannot write '{full}': No space left on device; the rows are lost" in captured.err


def test_plot_of_a_missing_results_file_or_a_fifo_says_so_without_blocking(tmp_path, capsys):
    assert main(["plot", str(tmp_path / "none.parquet")]) == 2
    assert "there is no such file" in capsys.readouterr().err
    fifo = tmp_path / "pipe.parquet"
    os.mkfifo(fifo)
    assert main(["plot", str(fifo), "-o", str(tmp_path / "map.png")]) == 2
    assert f"cannot read '{fifo}': it is not a regular file" in capsys.readouterr().err


def test_ctrl_c_at_the_terminal_stops_the_sweep_and_writes_the_rows_that_finished(program,
                                                                                  tmp_path):
    """A real Ctrl-C: SIGINT to the terminal's whole process group, the workers in it."""
    import pty
    import select
    import signal
    import subprocess

    output = tmp_path / "stopped.parquet"
    command = [os.path.join(os.path.dirname(sys.executable), "cosmos"), "sweep", str(program),
               "--set", "x=0.45:0.65:20", "--set", "y=0:0.1:10", "--workers", "1",
               "-o", str(output)]
    leader, follower = pty.openpty()
    process = subprocess.Popen(command, stdin=follower, stdout=follower, stderr=follower,
                               start_new_session=True, close_fds=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    os.close(follower)
    seen, sent = b"", False
    while True:
        ready, _, _ = select.select([leader], [], [], 60)
        if not ready:
            break
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # (the terminal closed: every process left it)
            break
        if not chunk:
            break
        seen += chunk
        if not sent and b"1/200 variants" in seen:  # (the progress line: a row finished)
            os.killpg(process.pid, signal.SIGINT)
            sent = True
    status = process.wait(timeout=60)
    os.close(leader)
    text = seen.decode(errors="replace")
    assert sent, text
    assert status == 130, text
    assert "Traceback" not in text and "KeyboardInterrupt" not in text
    assert "interrupted: the" in text
    rows = read_results(output).rows
    assert 1 <= len(rows) < 200
    assert "of 200 variants" in text and f"results: {output} ({len(rows)} rows)" in text
    assert [(row["x"], row["y"]) for row in rows] == \
        sorted((row["x"], row["y"]) for row in rows)  # (in the variants' order)
