"""Start-up: a command loads what it uses and nothing else (the figures are in bench/startup.py)."""

from __future__ import annotations

import gc
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cosmos.cli import main

SHORT = "MOVE TO (0.5, 0.1, 0.4) IN 1 S\nPRINT HERE\n"
AVOIDING = "AVOID SPHERE ball CENTER (0.3, 0.5, 0.3) RADIUS 0.05\n" + SHORT

# Runs a program through cosmos.cli.main in a new process, then reports its exit status, its
# output, which of the given modules it loaded, and which kernels numba holds compiled code of.
PROBE = """
import io, json, sys
from cosmos.cli import main
program, modules, extra = json.loads(sys.argv[1])
out = io.StringIO()
status = main(["run", "-", *extra], stdin=io.StringIO(program), stdout=out)
from numba.core.registry import CPUDispatcher
kernels = sorted(f"{name}.{attr}" for name, module in list(sys.modules.items())
                 if name.startswith("cosmos.")
                 for attr, value in vars(module).items()
                 if isinstance(value, CPUDispatcher) and value.signatures)
print(json.dumps([status, out.getvalue(), [m for m in modules if m in sys.modules], kernels]))
"""

# What a run without obstacles, trace, view or approximation has no use for. (numba imports
# scipy's package itself, 5 ms, to check its version; scipy.linalg took 0.3-0.7 s.)
UNUSED = ["scipy.linalg", "scipy.interpolate", "scipy.spatial", "matplotlib", "meshcat",
          "prompt_toolkit", "cosmos.eedp_report", "cosmos.observers.trace",
          "cosmos.observers.view", "cosmos.plot", "cosmos.repl"]


def probe(cwd: Path, program: str, modules: list[str], *extra: str
          ) -> tuple[int, str, list[str], list[str]]:
    """``PROBE``'s findings, run from ``cwd`` (not the checkout: the installed package)."""
    result = subprocess.run([sys.executable, "-c", PROBE, json.dumps([program, modules, extra])],
                            capture_output=True, text=True, timeout=600, cwd=cwd)
    assert result.returncode == 0, result.stderr
    status, output, loaded, kernels = json.loads(result.stdout)
    return status, output, loaded, kernels


def test_a_short_run_loads_neither_scipy_nor_what_it_does_not_use(tmp_path: Path) -> None:
    status, output, loaded, kernels = probe(tmp_path, SHORT, [*UNUSED, "pinocchio", "numba"])
    assert status == 0
    x, y, z = (float(v) for v in output.strip("()\n").split(", "))
    assert max(abs(x - 0.5), abs(y - 0.1), abs(z - 0.4)) <= 1e-3  # it ran, to its target
    assert loaded == ["pinocchio", "numba"]
    assert "cosmos.control._law._pose_tick6" in kernels  # the tick ran compiled
    assert not [k for k in kernels if "._avoid." in k or ".trace." in k or "geometry" in k]


@pytest.mark.parametrize(("program", "extra", "module", "kernel"), [
    (AVOIDING, (), None, "cosmos.control._avoid.obstacles6"),
    (SHORT, ("--trace", "TRACE"), "cosmos.observers.trace", "cosmos.observers.trace._record"),
])
def test_obstacles_and_trace_load_their_kernels_when_a_program_uses_them(
        tmp_path: Path, program: str, extra: tuple[str, ...], module: str | None,
        kernel: str) -> None:
    extra = tuple(str(tmp_path / "t.csv") if a == "TRACE" else a for a in extra)
    status, _, loaded, kernels = probe(tmp_path, program,
                                       [m for m in (module, "scipy.linalg") if m], *extra)
    assert status == 0
    assert loaded == ([module] if module else [])
    assert kernel in kernels


def test_kernels_compiled_later_still_find_scipy_for_blas(tmp_path: Path) -> None:
    # The BLAS check is left out while numba's array maths load (cosmos._compiled); np.dot
    # in a kernel compiled afterwards must still work, through scipy's BLAS.
    code = ("import sys, numpy as np; import cosmos._compiled as c; "
            "before = 'scipy.linalg' in sys.modules; "
            "dot = c.numba.njit(lambda a, b: np.dot(a, b)); "
            "a = np.arange(9.0).reshape(3, 3); "
            "error = float(np.abs(dot(a, a.T) - a @ a.T).max()); "
            "print(before, 'scipy.linalg.cython_blas' in sys.modules, error)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True, timeout=600, cwd=tmp_path)
    assert result.stdout.split() == ["False", "True", "0.0"]


@pytest.mark.parametrize("collecting", [True, False])
def test_a_run_in_process_leaves_the_collector_as_it_found_it(tmp_path: Path,
                                                               collecting: bool) -> None:
    # The start-up's pause of the cycle collector is undone, even when loading fails (here,
    # the approximation's file is missing: exit 2), and nothing is frozen outside the command's
    # own process.
    err = io.StringIO()
    if not collecting:
        gc.disable()
    try:
        status = main(["run", "-", "--eedp", "table", "--eedp-file", str(tmp_path / "no.npz")],
                      stdin=io.StringIO(SHORT), stdout=io.StringIO(), stderr=err)
        enabled = gc.isenabled()
    finally:
        gc.enable()
    assert status == 2
    assert "no fitted EEDPs at" in err.getvalue()
    assert enabled is collecting
    assert gc.get_freeze_count() == 0


@pytest.mark.parametrize(("threads", "expected"), [(None, "1"), ("3", "3")])
def test_the_command_s_process_freezes_its_start_up_and_starts_one_blas_thread(
        tmp_path: Path, threads: str | None, expected: str) -> None:
    program = tmp_path / "short.cos"
    program.write_text(SHORT)
    code = ("import atexit, gc, os, sys; "
            "atexit.register(lambda: print(gc.isenabled(), gc.get_freeze_count() > 10000, "
            "os.environ.get('OPENBLAS_NUM_THREADS'))); "
            f"sys.argv = ['cosmos', 'check', {str(program)!r}]; "
            "from cosmos.cli import entry; entry()")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if threads is not None:
        env["OPENBLAS_NUM_THREADS"] = threads
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            env=env, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].endswith("no errors (2 steps, about 1.0 s of motion)")
    assert lines[1].split() == ["True", "True", expected]


# What the compiler computes with: points and frames (RPY, QUAT, HERE), a tool, every kind of
# obstacle and a SHIFT, compliance and a push, procedures, loops, joint moves, PRINT.
EVERYTHING = """\
SPEED 0.2
POINT a = (0.5, 0.1, 0.4)
POINT b = a + (0, -50, 0) MM
FRAME down = a RPY (180, 0, 180)
FRAME turned = b QUAT (0, 0, 1, 0)
LET d = 0.25 * 2
AVOID SPHERE ball CENTER (-0.5, 0.5, 0.3) RADIUS 0.05
AVOID BOX crate CENTER (-0.5, -0.5, 0.3) SIZE (0.1, 0.1, 0.1) RPY (0, 0, 30)
AVOID CYLINDER post BASE (-0.7, 0, 0) AXIS (0, 0, 1) RADIUS 0.04 LENGTH 0.5
AVOID CONE horn APEX (-0.4, -0.7, 0.5) AXIS (0, 0, -1) ANGLE 20 LENGTH 0.2
AVOID PLANE floor THROUGH (0, 0, -0.3) NORMAL (0, 0, 1) MARGIN 0.05
DEFINE dip
    MOVE BY (0, 0, -20) MM IN 0.2 S
    MOVE BY (0, 0, 20) MM IN 0.2 S
END
MOVE TO down IN 1 S
TOOL (0, 0, 0.05)
REPEAT 2
    dip
END
MOVE TO turned IN d
SHIFT ball BY (0, 0.1, 0) IN 0.5 S
POINT p = HERE + (0, 0, 0.02)
MOVE TO p VIA b + (0, 0, 0.01) IN 0.5 S
COMPLY IN PLANE THROUGH HERE NORMAL (0, 0, 1)
PUSH (5, 0, 0) N FOR 0.1 S
STIFF
FORGET crate
MOVE JOINTS (0, 45, -180, 0, -45, 0) IN 1 S
PRINT down, 30 DEG
"""
HEAVY = ["numpy", "pinocchio", "numba", "matplotlib", "scipy"]

# Checks a program through cosmos.cli.main in a new process; reports the exit status, the
# output, the errors, and which of the given modules were loaded at the end.
CHECK_PROBE = """
import io, json, sys
from cosmos.cli import main
program, modules = json.loads(sys.argv[1])
out, err = io.StringIO(), io.StringIO()
status = main(["check", "-"], stdin=io.StringIO(program), stdout=out, stderr=err)
loaded = [m for m in modules if m in sys.modules]
print(json.dumps([status, out.getvalue(), err.getvalue(), loaded]))
"""


@pytest.mark.parametrize(("program", "status", "said"), [
    (EVERYTHING, 0, "<stdin>: no errors (21 steps, about 3.9 s of motion)\n"),
    (EVERYTHING + "MOVE TO (-0.5, 0.5, 0.25)\n", 2,  # (the ball, shifted, at y = 0.6)
     "<stdin>:31:1: error: target (-0.500, 0.500, 0.250) is 62 mm from obstacle 'ball'"),
    (EVERYTHING + "MOVE TO (5, 0, 0.5)\n", 2,
     "<stdin>:31:1: error: target (5.000, 0.000, 0.500) is out of reach"),
])
def test_check_loads_no_numpy_and_the_program_still_runs(tmp_path: Path, program: str,
                                                          status: int, said: str) -> None:
    result = subprocess.run([sys.executable, "-c", CHECK_PROBE, json.dumps([program, HEAVY])],
                            capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    checked, out, err, loaded = json.loads(result.stdout)
    assert checked == status
    assert (out if status == 0 else err).startswith(said)
    assert loaded == []  # the compiler's vectors are tuples; numpy waits for a run
    if status == 0:  # the same plan runs: its tuples become the interpreter's arrays
        ran, output, _, _ = probe(tmp_path, program, [])
        assert ran == 0
        assert output == "(0.5000, 0.1000, 0.4000) RPY (180.0000, 0.0000, 180.0000) 30\n"


class _Terminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def test_a_terminal_is_told_once_when_numba_starts_compiling() -> None:
    """A compilation (a kernel numba's cache does not hold: a new function here) says
    COMPILING on a terminal, once; after the listener is stopped, and on a stream that is
    not a terminal, nothing is said."""
    import numba

    from cosmos._compiled import COMPILING, announce_compiling

    def kernel(offset: float):
        @numba.njit
        def add(x):
            return x + offset
        return add

    terminal = _Terminal()
    stop = announce_compiling(terminal)
    try:
        assert kernel(1.0)(1.0) == 2.0 and kernel(2.0)(1.0) == 3.0  # (two compilations)
    finally:
        stop()
    assert terminal.getvalue() == f"\r\x1b[K{COMPILING}\n"
    assert kernel(3.0)(1.0) == 4.0  # (stopped: not heard)
    assert terminal.getvalue().count(COMPILING) == 1
    plain = io.StringIO()
    stop = announce_compiling(plain)
    try:
        assert kernel(4.0)(1.0) == 5.0
    finally:
        stop()
    assert plain.getvalue() == ""
