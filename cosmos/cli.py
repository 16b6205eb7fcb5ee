"""The ``cosmos`` command: run and check programs, the REPL, plots, the EEDP approximations.

Exit status (the language contract): 0 the program ran to its end; 1 a statement failed at
run time; 2 the program has a syntax or compile error (nothing moved), or the command line
was wrong. Errors go to standard error as ``file:line:col: error: message`` with the source
line and a caret, never as a Python traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TextIO

from cosmos import __version__
from cosmos.errors import (
    CosmosError,
    CosmosSyntaxError,
    ExecutionError,
    ProgramErrors,
    SourceError,
    SourceLocation,
)

OK, FAILED, BAD_PROGRAM = 0, 1, 2
#: The status of a command stopped by Ctrl-C before a program ran (128 + SIGINT).
INTERRUPTED = 128 + int(signal.SIGINT)
#: The output's reader went away (a closed pipe), as a shell reports a process SIGPIPE ended.
BROKEN_PIPE = 128 + int(signal.SIGPIPE)
#: Exit status of a run ended by SIGTERM: 128 + its number, as a shell reports it.
TERMINATED = 128 + int(signal.SIGTERM)

_OWN_PROCESS = False  # True when the process is the `cosmos` command's (see entry)


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors in the ``cosmos: error:`` form and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(BAD_PROGRAM, f"cosmos: error: {message}\n")


def _rate(text: str) -> float:
    try:
        rate = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a rate in Hz, got '{text}'") from None
    if not 1.0 <= rate <= 100_000.0:
        raise argparse.ArgumentTypeError(f"the servo rate must be 1 to 100000 Hz, got {text}")
    return rate


def _robot_arguments(parser: argparse.ArgumentParser) -> None:
    """``--robot`` and ``--tool-frame``, on every command that drives an arm."""
    parser.add_argument("--robot", metavar="ARM", default="puma560",
                        help="the arm: puma560 (default), panda, ur5, or the path of a .urdf "
                        "file")
    parser.add_argument("--tool-frame", metavar="NAME", default=None,
                        help="with --robot PATH.urdf, the URDF frame the flange is at "
                        "(default: the last frame of the file's last joint)")


def robot_choice(args: argparse.Namespace) -> tuple[str, str | None]:
    """The ``(robot, tool frame)`` the command line asks for, checked before anything loads."""
    robot, tool_frame = getattr(args, "robot", "puma560"), getattr(args, "tool_frame", None)
    if tool_frame is not None and not robot.lower().endswith(".urdf"):
        raise CosmosError(f"--tool-frame names a frame of a URDF file: give it with --robot "
                          f"PATH.urdf (the arm '{robot}' has its own flange)")
    return robot, tool_frame


def load_robot(args: argparse.Namespace, stderr: TextIO | None = None) -> Any:
    """The arm of ``--robot`` (a :class:`cosmos.robot.Robot`), or None for the PUMA 560.

    The PUMA is None so that a plain check of a PUMA program loads neither numpy nor
    Pinocchio (its compiler reads the parameter table); any other arm is loaded here, and a
    bad one (an unknown name, a file that cannot be used) is a ``cosmos: error:`` before
    anything moves. What of a file could not be read (meshes that did not load: the arm's
    ``notes``) is a ``cosmos: warning:`` on ``stderr`` (default: the process's).
    """
    robot, tool_frame = robot_choice(args)
    if robot == "puma560":
        return None
    from cosmos.robot import load

    loaded = load(robot, tool_frame)
    for note in getattr(loaded.spec, "notes", ()):
        (stderr or sys.stderr).write(f"cosmos: warning: {loaded.spec.path}: {note}\n")
    return loaded


def robot_kinematics(robot: Any) -> Any:
    """What the compiler reads of ``robot`` (None, the PUMA: the compiler's default)."""
    if robot is None:
        return None
    from cosmos.robot.kinematics import kinematics_of

    return kinematics_of(robot)


def build_parser() -> argparse.ArgumentParser:
    """The command line's grammar."""
    parser = _Parser(prog="cosmos", description="COSMOS: a task language for manipulators, "
                     "controlled in operational space.")
    parser.add_argument("--version", action="version", version=f"cosmos {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    run = commands.add_parser("run", help="run a program on a simulated arm (default: the "
                              "PUMA 560)")
    run.add_argument("program", help="the program file, or - for standard input")
    _robot_arguments(run)
    run.add_argument("--trace", metavar="OUT.csv", help="write one CSV row per servo tick")
    run.add_argument("--servo-rate", metavar="HZ", type=_rate, default=1000.0,
                     help="servo rate [Hz] (default 1000; the paper ran at 50)")
    run.add_argument("--realtime", action="store_true",
                     help="pace the simulation to the wall clock")
    run.add_argument("--stats", action="store_true",
                     help="at the end, print the simulated time, the wall time and their ratio")
    run.add_argument("--view", action="store_true",
                     help="show the run in a web 3D view (paced in real time)")
    run.add_argument("--record", metavar="OUT.html",
                     help="record the run as a 3D animation in one HTML file")
    run.add_argument("--host", default="127.0.0.1",
                     help="the address the view listens on (default 127.0.0.1, this machine)")
    run.add_argument("--port", type=int, default=None,
                     help="the view's port (default: the first free one from 7000)")
    run.add_argument("--view-wait", metavar="S", type=float, default=10.0,
                     help="with --view, wait up to S seconds for a browser to open the page "
                     "before the program starts (default 10; 0: start at once)")

    run.add_argument("--eedp", choices=("exact", "table", "poly"), default="exact",
                     help="where the end-effector dynamic parameters come from: computed "
                     "exactly (default), a look-up table or polynomials (sections 9-11; "
                     "made by `cosmos eedp fit`)")
    run.add_argument("--eedp-file", metavar="FILE.npz",
                     help="the fitted table or polynomials (default: those `cosmos eedp fit` "
                     "writes, in ~/.cache/cosmos)")

    check = commands.add_parser("check", help="parse and compile a program; report every error"
                                "; with --simulate, run it headless and report its margins")
    check.add_argument("program", help="the program file, or - for standard input")
    _robot_arguments(check)
    check.add_argument("--simulate", action="store_true",
                       help="run the program headless (as cosmos run) and print its margins "
                       "per line: torques, joint limits, clearances, contact, singularity, "
                       "tracking; exit 1 if a statement fails or a margin is outside its "
                       "threshold")
    check.add_argument("--json", action="store_true",
                       help="with --simulate, print the report as JSON")
    check.add_argument("--servo-rate", metavar="HZ", type=_rate, default=1000.0,
                       help="with --simulate, the servo rate [Hz] (default 1000)")
    for option, metavar, words in _THRESHOLDS:
        check.add_argument(option, metavar=metavar, type=_number(option), default=None,
                           help=f"with --simulate, {words}")

    repl = commands.add_parser("repl", help="type statements: the arm runs them as they come")
    repl.add_argument("--view", action="store_true", help="show the arm in a web 3D view")
    _robot_arguments(repl)
    repl.add_argument("--host", default="127.0.0.1",
                      help="the address the view listens on (default 127.0.0.1, this machine)")
    repl.add_argument("--servo-rate", metavar="HZ", type=_rate, default=1000.0,
                      help="servo rate [Hz] (default 1000)")
    repl.add_argument("--history", metavar="FILE",
                      help="where the typed lines are kept (default ~/.cosmos_history)")

    plot = commands.add_parser("plot", help="plot a trace: tool path, tracking error, torques, "
                               "clearance, forces; or a sweep's results: a pass/fail map")
    plot.add_argument("trace", help="a trace CSV written by cosmos run --trace, or the results "
                      "of cosmos sweep -o")
    _robot_arguments(plot)
    plot.add_argument("-o", "--output", metavar="OUT.png", help="the image, written at exactly "
                      "this path, its format from its suffix (default: the trace's name with "
                      ".png)")
    sweep = commands.add_parser("sweep", help="run variants of a program (LET and POINT values "
                                "set over ranges) on a Dask cluster; one row per variant")
    from cosmos.sweep.command import add_arguments as sweep_arguments

    sweep_arguments(sweep, _rate, _count)
    for option, metavar, words in _THRESHOLDS:
        sweep.add_argument(option, metavar=metavar, type=_number(option), default=None,
                           help=words)
    eedp = commands.add_parser("eedp", help="the EEDP approximations of sections 9-11: fit "
                               "them, compare them with the exact computation")
    eedp_commands = eedp.add_subparsers(dest="eedp_command", metavar="ACTION",
                                        parser_class=_Parser, required=True)
    fit = eedp_commands.add_parser("fit", help="fit a look-up table or polynomials, to a file")
    fit.add_argument("kind", choices=("table", "poly"))
    fit.add_argument("--levels", type=_count(2, 16), default=8,
                     help="table: values per coordinate (default 8, the paper's)")
    fit.add_argument("--order", type=_count(1, 8), default=3,
                     help="poly: the polynomials' order k (default 3, the paper's)")
    fit.add_argument("--gravity-order", type=_count(1, 10), default=None,
                     help="poly: the gravity EEDPs' order (default 6)")
    fit.add_argument("--nodes", type=_count(2, 24), default=8,
                     help="poly: nodes per coordinate of (q4, q5) (default 8)")
    fit.add_argument("-o", "--output", metavar="FILE.npz",
                     help="where (default ~/.cache/cosmos/eedp-KIND.npz)")
    report = eedp_commands.add_parser("report", help="memory, accuracy, arithmetic, time and "
                                      "closed-loop tracking of each source, beside the paper")
    report.add_argument("--samples", type=_count(10, 100_000), default=1000,
                        help="held-out configurations for the errors (default 1000)")
    report.add_argument("--quick", action="store_true", help="leave out the closed loop")
    study = eedp_commands.add_parser("study", help="the polynomials' and the table's error "
                                     "against the domain's distance from the elbow's and the "
                                     "wrist's singularities, for Lambda and its inverse")
    study.add_argument("--quick", action="store_true", help="two domains, k = 1..4, a few "
                       "hundred samples (seconds; the full study takes about a minute)")
    study.add_argument("--samples", type=_count(10, 20_000), default=None,
                       help="held-out configurations per domain (default 2000; 200 quick)")
    study.add_argument("--nodes", type=_count(2, 24), default=None,
                       help="the polynomials' nodes per coordinate of (q4, q5) (default 8; 4 "
                       "quick)")
    study.add_argument("--plot", metavar="FILE.png", help="write the plot (error against k, "
                       "a curve per domain) to exactly this path, its format from its suffix")
    study.add_argument("--json", action="store_true", help="print the errors as JSON")
    return parser


#: The thresholds of check --simulate: option, metavar, help (the defaults are those of
#: cosmos.verify.Thresholds, which is not imported here: a plain check does not load it).
_THRESHOLDS = (
    ("--max-torque", "SHARE", "the most torque of a joint, as a share of its limit "
     "(default 0.9)"),
    ("--min-clearance", "M", "the least clearance between the links and an obstacle [m] "
     "(default 0.01)"),
    ("--min-joint-margin", "RAD", "the least distance of a joint to an end of its range [rad] "
     "(default 0.01)"),
    ("--max-contact-force", "N", "the most force of a surface on the tool [N] (default 50)"),
    ("--min-surface-margin", "M", "the least distance of the tool point to a surface it does "
     "not touch [m] (default 0: not checked)"),
    ("--min-singular", "M", "the least singular value of the scaled Jacobian S J [m] "
     "(default 0: not checked)"),
    ("--max-tracking", "M", "the most distance of the tool point from its set-point [m] "
     "(default: not checked)"),
)


def _number(option: str):  # noqa: ANN202
    """An argparse type: a finite number, at least 0."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
        if not 0.0 <= value < float("inf"):
            raise argparse.ArgumentTypeError(f"{option} must be a finite number >= 0, got "
                                             f"{text}")
        return value
    return parse


def _count(low: int, high: int):  # noqa: ANN202
    """An argparse type: an integer from ``low`` to ``high``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got '{text}'") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be {low} to {high}, got {value}")
        return value
    return parse


def read_program(name: str, stdin: TextIO) -> tuple[str, str]:
    """``(source, file name)`` of a program; undecodable bytes are a syntax error there."""
    if name == "-":
        data = stdin.buffer.read() if hasattr(stdin, "buffer") else stdin.read().encode()
        label = "<stdin>"
    else:
        path = Path(name)
        try:
            data = path.read_bytes()
        except OSError as error:
            raise CosmosError(f"cannot read '{name}': {error.strerror or error}") from None
        label = name
    try:
        return data.decode("utf-8"), label
    except UnicodeDecodeError as error:
        before = data[:error.start]
        line = before.count(b"\n") + 1
        column = error.start - (before.rfind(b"\n") + 1) + 1
        text = data.split(b"\n")[line - 1].decode("utf-8", "replace")
        location = SourceLocation(label, line, column, column + 1, text)
        raise ProgramErrors([CosmosSyntaxError(
            f"the program is not UTF-8 text: byte 0x{data[error.start]:02x} cannot be read",
            location)]) from None


def _print_errors(errors: ProgramErrors, stderr: TextIO) -> None:
    for error in errors.errors:
        stderr.write(error.render() + "\n")
    summary = errors.summary()
    if summary:
        stderr.write(summary + "\n")


@contextlib.contextmanager
def _loading() -> Iterator[None]:
    """Import and load with Python's cycle collector paused, then keep it off what was loaded.

    The modules, classes and compiled kernels a command loads (some 118 000 objects for a
    run, most of them numba's) live as long as the process and none is garbage, yet the
    collector, which runs every 700 allocations, ran 269 times in a short run's start-up
    (twice through all of them) and through them all again at its exit: 0.3-0.5 s of the
    run's 1.5 s of processor time here. Paused while they are made, and in the command's own
    process frozen after them (:func:`gc.freeze`: left out of every later collection, still
    freed when unreferenced), they cost nothing; what the program makes later is collected
    as before.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if _OWN_PROCESS:
            gc.freeze()
        if enabled:
            gc.enable()


def _check(args: argparse.Namespace, stdin: TextIO, stdout: TextIO, stderr: TextIO) -> int:
    with _loading():
        from cosmos.lang.compiler import compile_source

    given = [option for option, _, _ in _THRESHOLDS
             if getattr(args, option[2:].replace("-", "_")) is not None]
    given += ["--json"] if args.json else []
    given += ["--servo-rate"] if args.servo_rate != 1000.0 else []
    if given and not args.simulate:
        raise CosmosError(f"{given[0]} is an option of check --simulate (give --simulate too)")
    robot_choice(args)
    source, file = read_program(args.program, stdin)
    if args.simulate:
        return _simulate(args, source, file, stdout, stderr)
    with _loading():  # (the tree and the plan of a long program: never collected, as loaded)
        kinematics = robot_kinematics(load_robot(args, stderr))
        plan = compile_source(source, file, robot=kinematics)
    stdout.write(f"{file}: no errors ({plan.size:,} steps, about "
                 f"{plan.motion_time:.1f} s of motion)\n")
    return OK


def _simulate(args: argparse.Namespace, source: str, file: str, stdout: TextIO,
              stderr: TextIO) -> int:
    """Check with --simulate: the program's margins per line, as a table or JSON, and a verdict.

    A compile error is reported as a plain check reports it (exit 2), before anything loads.
    """
    import json

    with _loading():
        from cosmos.lang.compiler import compile_source

        robot = load_robot(args, stderr)
        plan = compile_source(source, file, args.servo_rate, robot_kinematics(robot))
        announce_compiling(stderr)
        from cosmos.verify import Thresholds, Verifier, render

        names = [option[2:].replace("-", "_") for option, _, _ in _THRESHOLDS]
        thresholds = Thresholds(**{name: getattr(args, name) for name in names
                                   if getattr(args, name) is not None})
        verifier = Verifier(args.servo_rate, robot)
    report = verifier.run_plan(plan, file, source.count("\n") + 1, thresholds)
    if args.json:
        stdout.write(json.dumps(report.to_json(), indent=1) + "\n")
    else:
        stdout.write(render(report))
    return report.status


class _StopRequest:
    """SIGINT and SIGTERM during a run: the first stops the run after the tick under way.

    The handler only notes the signal; :meth:`check`, called after every tick, raises
    KeyboardInterrupt there, where the trace and the arm are between ticks (a signal raised
    wherever Python happens to be could land inside the trace's hand-over of a block). A
    second signal raises at once.
    """

    def __init__(self) -> None:
        self.signal: int | None = None
        self._previous: dict[int, Any] = {}

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():  # (signals: there only)
            for number in (signal.SIGINT, signal.SIGTERM):
                self._previous[number] = signal.signal(number, self._handle)

    def restore(self) -> None:
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        self._previous.clear()

    def _handle(self, number: int, frame: object) -> None:
        if self.signal is not None:
            raise KeyboardInterrupt  # asked twice: stop now
        self.signal = number

    def check(self) -> None:
        """After every tick: stop the run if a signal asked for it."""
        if self.signal is not None:
            raise KeyboardInterrupt


def _run(args: argparse.Namespace, stdin: TextIO, stdout: TextIO, stderr: TextIO) -> int:
    with _loading():
        from cosmos.lang.compiler import compile_source

    robot_choice(args)
    if args.robot != "puma560" and (args.eedp != "exact" or args.eedp_file):
        option = f"--eedp {args.eedp}" if args.eedp != "exact" else "--eedp-file"
        raise CosmosError(f"{option} is the PUMA 560's: its table and polynomials "
                          f"approximate that arm's dynamics, not those of '{args.robot}' "
                          "(leave --eedp out: the EEDPs are computed exactly)")
    source, file = read_program(args.program, stdin)
    with _loading():
        robot = load_robot(args, stderr)
    plan = compile_source(source, file, args.servo_rate, robot_kinematics(robot))
    announce_compiling(stderr)
    with _loading():
        eedp_source = None  # the exact EEDPs; an approximation's module only when asked for
        if args.eedp != "exact" or args.eedp_file:  # (load_source refuses a file for exact)
            from cosmos.eedp_report import load_source

            eedp_source = load_source(args.eedp, args.eedp_file)  # before anything moves

        from cosmos.interp.interpreter import Interpreter
        from cosmos.observers.progress import Progress, RealTimePacer
        from cosmos.session import simulated_loop

        loop = simulated_loop(args.servo_rate, robot)
    loop.controller.set_source(eedp_source)
    progress = Progress(stderr)
    trace = None
    if args.trace:
        from cosmos.observers.trace import Trace

        try:
            trace = Trace(args.trace, loop.arm.q.size, loop.controller.robot.torque_limit)
        except OSError as error:
            stderr.write(f"cosmos: error: cannot write '{args.trace}': "
                         f"{error.strerror or error}\n")
            return BAD_PROGRAM
        loop.observers.append(trace)
    view = None
    if args.view or args.record:
        from cosmos.observers.view import View, exposure_warning

        try:
            view = View(loop.controller.robot, serve=args.view, host=args.host, port=args.port,
                        record=args.record)
        except CosmosError:
            if trace:
                trace.close()
            raise
        if view.url:
            stderr.write(f"view: {view.url}\n")
            warning = exposure_warning(args.host, view.url, starts_run=args.view_wait > 0)
            if warning:
                stderr.write(warning + "\n")
            stderr.flush()
        loop.observers.append(view)
    if progress.enabled:  # (on a terminal only: off it, it would be called for nothing)
        loop.observers.append(progress)
    if args.realtime or args.view:
        loop.observers.append(RealTimePacer())
    stop = _StopRequest()
    interpreter = Interpreter(loop, stdout=progress.sharing(stdout), on_tick=stop.check)
    start = time.perf_counter()
    stop.install()
    try:
        if view is not None and view.url and args.view_wait > 0:
            stderr.write(f"view: the program starts when a browser opens the page, or in "
                         f"{args.view_wait:g} s\n")
            stderr.flush()
            view.wait_for_browser(args.view_wait)
            start = time.perf_counter()
        interpreter.run(plan)
        status = OK
    except ExecutionError as error:
        progress.close()
        if trace is not None and trace.error is not None:  # (the trace's disk is full, say)
            stderr.write(f"cosmos: error: {trace.error}; the run stopped at line "
                         f"{loop.line}, t = {loop.t:.3f} s\n")
        else:
            stderr.write(error.render() + "\n")
        status = FAILED
    except KeyboardInterrupt:
        progress.close()
        terminated = stop.signal == signal.SIGTERM
        what = "terminated (SIGTERM)" if terminated else "interrupted"
        stderr.write(f"{file}:{loop.line}: {what} at t = {loop.t:.3f} s; the arm holds where "
                     "it was\n")
        status = TERMINATED if terminated else FAILED
    finally:
        progress.close()
        try:
            if trace is not None and trace.error is None:
                loop.settle_observation()
                trace.on_tick(loop)  # the final state
                trace.close()
        except CosmosError as error:  # (a TraceError: the trace could not be written)
            stderr.write(f"cosmos: error: {error}\n")
            status = FAILED
        finally:
            if trace is not None:
                trace.close()
            if view is not None:
                view.close()
                if args.record:
                    stderr.write(f"view: the run is recorded in {args.record}\n")
            stop.restore()
    wall = time.perf_counter() - start
    if progress.enabled or args.stats:
        stderr.write(f"{file}: {loop.t:.3f} s simulated in {wall:.2f} s "
                     f"({loop.t / max(wall, 1e-9):.1f}x real time)\n")
    if eedp_source is not None and (progress.enabled or args.stats):
        stderr.write(f"{file}: {eedp_stats(args.eedp, loop.controller)}\n")
    return status


def eedp_stats(kind: str, controller: Any) -> str:
    """How many operational-space ticks ran on the ``kind`` approximation, and why others did not.

    Joint-space ticks (set-up postures) use no EEDPs and are not counted.
    """
    done, fallbacks = controller.approximated, controller.fallbacks
    ticks = done + fallbacks
    share = f"{100 * done / ticks:.0f} %" if ticks else "none"
    line = (f"EEDPs from the {kind} approximation at {share} of the {ticks} operational-space "
            f"ticks")
    if not fallbacks:
        return line + " (none on the exact EEDPs)"
    reasons = ", ".join(f"{count} {reason}" for reason, count in
                        controller.fallback_reasons.items() if count)
    return line + f"; {fallbacks} on the exact EEDPs: {reasons}"


def _repl(args: argparse.Namespace, stdin: TextIO, stdout: TextIO, stderr: TextIO) -> int:
    from cosmos.repl import run_repl

    return run_repl(args, stdin, stdout, stderr)


def _sweep(args: argparse.Namespace, stdin: TextIO, stdout: TextIO, stderr: TextIO) -> int:
    from cosmos.sweep.command import main as sweep

    return sweep(args, stdin, stdout, stderr)


def _eedp(args: argparse.Namespace, stdin: TextIO, stdout: TextIO, stderr: TextIO) -> int:
    from cosmos import eedp_report

    if args.eedp_command == "fit":
        return eedp_report.main_fit(args.kind, args.output, args.levels, args.order, args.nodes,
                                    args.gravity_order if args.gravity_order is not None
                                    else eedp_report.GRAVITY_ORDER, stdout)
    if args.eedp_command == "study":
        from cosmos import eedp_study

        return eedp_study.main(stdout, quick=args.quick, plot_path=args.plot,
                               as_json_output=args.json, held_out=args.samples,
                               nodes=args.nodes)
    eedp_report.report(stdout, samples=args.samples, quick=args.quick)
    return OK


def _plot(args: argparse.Namespace, stdin: TextIO, stdout: TextIO, stderr: TextIO) -> int:
    from cosmos.plot import default_output, plot_trace
    from cosmos.sweep.plot import is_results, plot_results

    output = args.output or default_output(args.trace)
    if is_results(args.trace):
        written = plot_results(args.trace, output)
    else:
        robot = load_robot(args, stderr)  # (the torque limits: a trace does not say which arm)
        written = plot_trace(args.trace, output) if robot is None else \
            plot_trace(args.trace, output, robot.torque_limit, robot.name)
    stdout.write(f"{written}\n")
    return OK


def main(argv: Sequence[str] | None = None, *, stdin: TextIO | None = None,
         stdout: TextIO | None = None, stderr: TextIO | None = None) -> int:
    """Run the command line; returns the exit status."""
    stdin = stdin if stdin is not None else sys.stdin
    stdout = stdout if stdout is not None else sys.stdout
    stderr = stderr if stderr is not None else sys.stderr
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(stderr)
        return BAD_PROGRAM
    if _OWN_PROCESS and args.command in ("run", "check") and "numpy" not in sys.modules:
        # numpy's OpenBLAS starts a thread per processor as it loads (0.06 s of processor
        # time here, with 2); the products of either command are of 3- and 6-vectors and
        # 3 x 3 to 6 x 6 matrices, which OpenBLAS does on one thread anyway (the servo's are
        # numba's, without BLAS). The user's own setting is kept.
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    handler = {"run": _run, "check": _check, "repl": _repl, "plot": _plot,
               "eedp": _eedp, "sweep": _sweep}[args.command]
    try:
        return handler(args, stdin, stdout, stderr)
    except ProgramErrors as errors:
        _print_errors(errors, stderr)
        return BAD_PROGRAM
    except SourceError as error:
        _print_errors(ProgramErrors([error]), stderr)
        return BAD_PROGRAM
    except KeyboardInterrupt:  # (a run stopped by Ctrl-C says so itself, with its line)
        stderr.write("cosmos: interrupted\n")
        return INTERRUPTED
    except CosmosError as error:
        stderr.write(f"cosmos: error: {error}\n")
        return BAD_PROGRAM
    finally:
        while _ANNOUNCING:
            _ANNOUNCING.pop()()


#: What stops each listener :func:`announce_compiling` started (the command's end calls it).
_ANNOUNCING: list[Callable[[], None]] = []


def announce_compiling(stderr: TextIO) -> None:
    """From here on, say on ``stderr`` if it is a terminal when numba starts compiling.

    Called where a command is about to load the servo's kernels, its program compiled (a
    program with a mistake is told so without numba being loaded): a first run's minute of
    compiling is then not taken for a hang (:func:`cosmos._compiled.announce_compiling`).
    """
    from cosmos._compiled import announce_compiling as listen

    _ANNOUNCING.append(listen(stderr))


def entry() -> None:
    """Console-script entry point: the process is the command's (see :func:`_loading`)."""
    global _OWN_PROCESS
    _OWN_PROCESS = True
    try:
        status = main()
        sys.stdout.flush()
    except BrokenPipeError:
        # Whoever read the output went away (``cosmos sweep ... | head``): the rest of it is
        # not wanted, and Python's own flush at exit would fail on it again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        status = BROKEN_PIPE
    gc.freeze()  # (what is left is freed at exit without the collector going through it)
    sys.exit(status)
