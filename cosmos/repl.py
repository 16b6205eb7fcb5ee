"""The REPL: statements run as they are typed, while the simulated arm keeps servoing.

The servo loop runs in a thread of its own, in real time: between statements it holds the
arm (complying, avoiding moving obstacles, as the statements so far have set it up), and a
statement typed at the prompt is compiled with everything defined before it and handed to
that thread to run. Ctrl-C stops the running statement (the arm holds where it is), stops
the compilation of an entry, or clears the line being typed; Ctrl-D leaves.

Nothing an entry does ends the session: an exception that nothing expected, in the compiler
or in the servo thread, is reported as an internal error on one line, at its line, and the
arm holds where it is (the servo thread itself never ends on one).

With standard input a terminal the prompt is prompt_toolkit's, with a history kept across
sessions and completion of keywords (from the grammar: Lark's interactive parser says what
may come next) and of the names defined so far. Otherwise statements are read line by line,
so a session can be scripted; it exits with status 1 if any entry failed.
"""

from __future__ import annotations

import argparse
import copy
import os
import queue
import re
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from cosmos.errors import (
    CosmosError,
    CosmosSyntaxError,
    ExecutionError,
    Interrupted,
    ProgramErrors,
    SourceLocation,
)
from cosmos.interp.interpreter import Interpreter, format_value, rpy_degrees
from cosmos.lang import syntax as S
from cosmos.lang.compiler import Compiler
from cosmos.lang.parser import expected_after, open_blocks, parse_all
from cosmos.lang.units import UNITS
from cosmos.observers.progress import RealTimePacer
from cosmos.plan import plan as P
from cosmos.robot import Robot, puma560_spec
from cosmos.robot.kinematics import kinematics_of
from cosmos.session import simulated_loop

FILE = "<repl>"
MAX_LOAD = 16 << 20  # [bytes] the largest program file :load reads (not /dev/zero to its end)
META = {
    ":help": "this help",
    ":where": "the tool's pose, the joint angles, the sensed force, what the arm is doing",
    ":reset": "start over: the arm at home and at rest, nothing defined",
    ":load FILE": "run a program file here (its definitions are kept)",
    ":quit": "leave (Ctrl-D does too)",
}
HELP = """\
Type COSMOS statements; each runs when it is complete (a REPEAT or DEFINE block when its END
is typed). The arm keeps servoing between them. Ctrl-C stops a running statement (the arm
holds where it is) or clears the line; Ctrl-D leaves. The language: docs/language.md.
Meta-commands:
""" + "".join(f"  {command:<12} {what}\n" for command, what in META.items())


def describe(error: BaseException) -> str:
    """An unexpected exception as ``Type: message``, on one line of at most 200 characters."""
    try:
        message = " ".join(str(error).split())
    except Exception:  # noqa: BLE001 (an exception whose text cannot be made)
        message = ""
    if len(message) > 200:
        message = message[:197] + "..."
    name = type(error).__name__
    return f"{name}: {message}" if message else name


class InternalError(ExecutionError):
    """A fault of COSMOS met while an entry ran (an exception none of its parts expected)."""

    kind = "internal error"


@dataclass
class _Job:
    plan: P.Plan
    done: threading.Event = field(default_factory=threading.Event)
    error: CosmosError | None = None


class Runner:
    """The servo loop in a thread of its own, paced to the wall clock.

    It runs the plans it is given, one at a time, and holds the arm between them. No
    exception ends the thread: a statement that raises one fails (its error says so) and the
    arm holds where it is.

    Args:
        interpreter: the interpreter (and through it the servo loop) the thread drives.
    """

    def __init__(self, interpreter: Interpreter) -> None:
        self.interpreter = interpreter
        self.loop = interpreter.loop
        self._jobs: queue.Queue[_Job | None] = queue.Queue()
        self._interrupt = threading.Event()
        self._stop = threading.Event()
        self.lock = threading.Lock()  # held while the thread steps the arm
        self.loop.observers.append(RealTimePacer())
        self._running = False  # a statement is running (not the hold between them)
        interpreter.on_tick = self._on_tick
        self.thread = threading.Thread(target=self._serve, name="servo", daemon=True)
        self.thread.start()

    def run(self, plan: P.Plan) -> None:
        """Run ``plan`` in the servo thread and wait for it; Ctrl-C stops it.

        A Ctrl-C that came before (:meth:`interrupt`, since :meth:`clear_interrupt`) stops
        it before it starts.

        Raises:
            ExecutionError: the plan failed, or was interrupted; the arm holds its pose.
        """
        job = _Job(plan)
        self._jobs.put(job)
        while not job.done.is_set():
            try:
                job.done.wait(0.05)
            except KeyboardInterrupt:  # (without the REPL's own Ctrl-C handler)
                self._interrupt.set()  # the statement stops at its next tick: wait for it
            if not self.thread.is_alive() and not job.done.is_set():
                raise InternalError("the servo thread has stopped; :reset starts over",
                                    self._location())
        if job.error is not None:
            raise job.error

    def interrupt(self) -> None:
        """Stop the running statement, or the next one to start (as Ctrl-C does)."""
        self._interrupt.set()

    def clear_interrupt(self) -> None:
        """Forget a Ctrl-C of before (typed while nothing ran)."""
        self._interrupt.clear()

    def stop(self) -> None:
        """Stop the thread (the arm is left where it is)."""
        self._stop.set()
        self._jobs.put(None)
        self.thread.join(timeout=5.0)

    def _on_tick(self) -> None:
        """After every tick: stop the statement if asked."""
        if self._running and self._interrupt.is_set():
            self._interrupt.clear()
            raise Interrupted("interrupted")

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                job = self._jobs.get(timeout=0.0)
            except queue.Empty:
                with self.lock:
                    held = self._hold()
                # The lock is not fair: taken again at once, a thread waiting for it (a query,
                # the prompt's status line) could wait for seconds on a loaded machine.
                time.sleep(0 if held else 0.01)  # (an arm that cannot be held: not a spin)
                continue
            if job is None:
                break
            with self.lock:
                try:
                    self._execute(job)
                finally:
                    job.done.set()

    def _execute(self, job: _Job) -> None:
        if self._interrupt.is_set():  # Ctrl-C before it could start
            self._interrupt.clear()
            job.error = ExecutionError("interrupted before it started; the arm holds "
                                       "where it is", self._location())
            return
        self._running = True
        try:
            self.interpreter.run(job.plan)
        except ExecutionError as error:  # (an interruption is one too)
            job.error = error
        except CosmosError as error:  # a broken state: say so, keep the session
            self._hold_where_it_is()
            job.error = ExecutionError(str(error), self._location())
        except Exception as error:  # noqa: BLE001 (a fault of ours: the session goes on)
            self._hold_where_it_is()
            job.error = InternalError(f"{describe(error)}; the arm holds where it is",
                                      self._location())
        finally:
            self._running = False

    def _hold(self) -> bool:
        """Servo the hold for a few ticks (a Ctrl-C stops only a running statement).

        Returns False if the arm could not be held (then it holds where it is now).
        """
        try:
            self.interpreter.hold_for(10 / self.loop.rate)
        except Exception:  # noqa: BLE001 (the thread must go on holding)
            self._hold_where_it_is()
            return False
        return True

    def _hold_where_it_is(self) -> None:
        try:
            self.interpreter.hold_where_it_is()
        except Exception:  # noqa: BLE001 (nothing better to do: the next hold tries again)
            pass

    def _location(self) -> SourceLocation:
        return SourceLocation(FILE, max(self.loop.line, 1), 1)


class Session:
    """A REPL session: the arm, its servo thread, and what has been defined so far.

    Every entry (a statement, a block, a meta-command) is run under a guard: whatever it
    raises, the session goes on. An error of the program is reported in the form of
    ``cosmos check``; an exception nothing expected (a fault of COSMOS) as an internal error,
    on one line, at the line (and column) of the entry it was met on. Line numbers count
    every line given to the session, blank lines and comments too, so that in a scripted
    session ``<repl>:LINE:COL`` is the line of the input.

    Args:
        rate: servo rate [Hz].
        stdout: where PRINT and the meta-commands write.
        stderr: where errors go.
        observers: more observers of the servo loop (the 3D view).
        robot: the arm (:func:`cosmos.robot.load`; default: the PUMA 560). Each restart of
            the session drives a fresh copy of it.

    Attributes:
        failures: how many entries have failed so far.
        interrupted: a Ctrl-C came (:meth:`on_sigint`, or one met by an entry).
        scripted: the input is not a terminal: a Ctrl-C at any time ends the session.
    """

    def __init__(self, rate: float = 1000.0, *, stdout: TextIO, stderr: TextIO,
                 observers: Iterable[Any] = (), robot: Robot | None = None) -> None:
        self.rate = rate
        self.robot = robot
        self.stdout, self.stderr = stdout, stderr
        self._observers = list(observers)
        self.lines: list[str] = []  # everything typed, for line numbers and carets
        self.failures = 0
        self.interrupted = False
        self.scripted = False
        self.closing = False
        self._phase: str | None = None  # "compile" or "run" while an entry is in hand
        self._names_before: dict[str, Any] = {}  # the names before the entry that runs
        self._start()

    def _start(self) -> None:
        robot = self.robot.copy() if self.robot is not None else None
        self.loop = simulated_loop(self.rate, robot)
        self.loop.observers.extend(self._observers)
        self.interpreter = Interpreter(self.loop, stdout=self.stdout)
        arm = puma560_spec() if robot is None else kinematics_of(robot)
        self.compiler = Compiler(S.Program((), "", FILE), arm, self.rate)
        self.runner = Runner(self.interpreter)

    def close(self) -> None:
        """Stop the servo thread."""
        self.runner.stop()

    def enter(self, entry: str) -> bool:
        """Run one entry, a meta-command or statements; False if it asks to leave."""
        if entry.strip().startswith(":"):
            return self.meta(entry)
        self.execute(entry)
        return True

    def on_sigint(self) -> None:
        """Ctrl-C (SIGINT): stop the running statement, or the compilation of an entry.

        Raises:
            KeyboardInterrupt: while an entry compiles, and, in a scripted session, while
                nothing runs (the session then ends).
        """
        if self.closing:
            return
        self.interrupted = True
        if self._phase == "run":
            self.runner.interrupt()
        elif self._phase == "compile" or (self.scripted and self._phase is None):
            raise KeyboardInterrupt

    # -- statements --------------------------------------------------------------------
    def execute(self, text: str) -> bool:
        """Compile and run one entry (a line, or a whole block); False if it had an error.

        Errors are written to ``stderr`` in the form of ``cosmos check``, and the session
        goes on: an entry with a compile error (or interrupted while it compiles) changes
        nothing.
        """
        first = len(self.lines) + 1
        self.lines.extend(S.source_lines(text))
        if not text.strip():
            return True  # blank lines: counted, nothing to run
        return self._guarded(first, len(self.lines), lambda: self._execute(text, first - 1))

    def _execute(self, text: str, offset: int) -> bool:
        self._phase = "compile"  # (from here a Ctrl-C interrupts it)
        unreadable = _unreadable(text, offset)
        if unreadable is not None:
            self._errors([unreadable])
            return False
        source = "\n".join(self.lines) + "\n"
        program, errors = parse_all("\n" * offset + text, FILE)
        if errors or program is None:
            self._errors(errors)
            return False
        plan = self._compile(S.Program(program.statements, source, FILE))
        return plan is not None and self._run(plan)

    def load(self, path: str) -> bool:
        """Run the program file at ``path`` here; its definitions are kept."""
        self._phase = "compile"  # (a Ctrl-C stops the reading too: a FIFO, a slow disk)
        try:
            with open(path, "rb") as file:
                data = file.read(MAX_LOAD + 1)
        except OSError as error:
            self.say(f"cannot read '{path}': {error.strerror or error}")
            return False
        if len(data) > MAX_LOAD:
            self.say(f"cannot load '{path}': it is larger than {MAX_LOAD >> 20} MB")
            return False
        source = data.decode("utf-8", "surrogateescape")
        unreadable = _unreadable(source, 0, path)
        if unreadable is not None:
            self._errors([unreadable])
            return False
        program, errors = parse_all(source, path)
        if errors or program is None:
            self._errors(errors)
            return False
        plan = self._compile(program)
        return plan is not None and self._run(plan)

    def _compile(self, program: S.Program) -> P.Plan | None:
        """The plan of ``program`` compiled after the entries so far; None if it has errors.

        An entry that does not compile changes nothing, also when the compilation stops on
        an exception (a Ctrl-C, an internal error): the compiler is then put back as it was.
        """
        saved = _snapshot(self.compiler)
        try:
            plan = self.compiler.compile_more(program)
            self._phase = "run"  # (from here a Ctrl-C stops the statement that runs)
        except ProgramErrors as failed:
            self._errors(failed.errors)  # (compile_more has put itself back)
            return None
        except BaseException:
            self._phase = "restoring"  # (a Ctrl-C now must not leave it half put back)
            _restore(self.compiler, saved)
            raise
        self._names_before = saved.get("names", {})
        return plan

    def _run(self, plan: P.Plan) -> bool:
        if not plan.steps:  # (definitions of constants: nothing for the servo thread to do)
            self._phase = None
            return True
        try:
            self.runner.run(plan)
        except ExecutionError as error:
            self.say(error.render())
            self.compiler.forget_pose()
            self.compiler.complying = self.interpreter.constraint is not None
            self._undefine_unbound()
            return False
        finally:
            self._phase = None
        return True

    def _undefine_unbound(self) -> None:
        """After a run-time failure: names the entry defined and never gave a value are undone.

        (Their statements did not run.) Each takes its meaning of before, or none.
        """
        before, names = self._names_before, self.compiler.names
        unbound = [name for name, binding in names.items()
                   if before.get(name) is not binding
                   and _unbound(getattr(binding, "value", None), self.interpreter.slots)]
        for name in unbound:
            if name in before:
                names[name] = before[name]
            else:
                del names[name]
        if unbound:
            self.say("note: not defined, as the statements defining them did not run: "
                     + ", ".join(sorted(unbound)))

    def _guarded(self, first: int, last: int, action: Callable[[], bool]) -> bool:
        """Run ``action``, the entry of lines ``first`` to ``last``: the session survives it.

        Returns False (and counts a failure) if the entry failed.
        """
        self.runner.clear_interrupt()  # (a Ctrl-C of before is not this entry's)
        ok = False
        try:
            ok = action()
        except KeyboardInterrupt:
            self.interrupted = True
            self.say(f"{FILE}:{first}:1: error: interrupted while it compiled: nothing of it "
                      "ran; the arm holds where it is")
        except CosmosError as error:  # (one with no place of its own: at the entry's)
            self.say(f"{FILE}:{first}:1: error: {error}")
        except Exception as error:  # noqa: BLE001 (a fault of ours: the session goes on)
            line, column = _place(error, first, last)
            ran = "" if self._phase == "run" else "nothing of the entry ran; "
            self.say(f"{FILE}:{line}:{column}: internal error: {describe(error)}; {ran}"
                      "the arm holds where it is")
        finally:
            self._phase = None
        if not ok:
            self.failures += 1
        return ok

    def say(self, text: str) -> None:
        """Write a line to ``stderr`` (if it cannot be written, there is no one to tell)."""
        try:
            self.stderr.write(text + "\n")
            self.stderr.flush()
        except (OSError, ValueError):
            pass

    def _write(self, text: str) -> None:
        """Write to ``stdout``; a failure is a CosmosError that says why."""
        try:
            self.stdout.write(text)
            self.stdout.flush()
        except OSError as error:
            raise CosmosError(f"cannot write to standard output: "
                              f"{error.strerror or error}") from None

    def _errors(self, errors: Iterable[CosmosError]) -> None:
        for error in errors:
            render = getattr(error, "render", None)
            self.say(render() if render else str(error))

    # -- meta-commands -----------------------------------------------------------------
    def meta(self, line: str) -> bool:
        """Run a meta-command (``:where``...); False to leave the session."""
        self.lines.append(line)  # (so that the line numbers are those typed)
        command, _, argument = line.strip().partition(" ")
        command = command.lower()
        if command in (":quit", ":q", ":exit"):
            return False
        number = len(self.lines)  # (and no lines of the session's in it: a :load's are its file's)
        self._guarded(number, 0, lambda: self._meta(command, argument.strip()))
        return True

    def _meta(self, command: str, argument: str) -> bool:
        ok = True
        if command in (":help", ":h", ":?"):
            self._write(HELP)
        elif command == ":where":
            self._write(self.where() + "\n")
        elif command == ":reset":
            self.close()
            self._start()
            self._write("reset: the arm is at home, at rest; nothing is defined\n")
        elif command == ":load":
            if not argument:
                self.say(":load needs a file: :load FILE")
                ok = False
            else:
                ok = self.load(argument)
        else:
            known = ", ".join(c.split()[0] for c in META)
            self.say(f"unknown meta-command '{command}' (there are {known})")
            ok = False
        return ok

    def where(self) -> str:
        """The tool's pose, the joint angles and what the arm is doing, as text."""
        with self.runner.lock:
            position, orientation = self.interpreter.here()
            q = self.loop.arm.q.copy()
            speed = float(np.linalg.norm(self.loop.controller.tool_velocity[:3]))
            t = self.loop.t
            complying = self.interpreter.constraint is not None
            obstacles = list(self.loop.controller.obstacles.names)
            clearance = self.loop.controller.clearance
            sensed = self.interpreter.force()
            touching = self.interpreter.touching()
            pressing = self.interpreter.pressing
        lines = [
            f"tool      {format_value(position)} m, RPY "
            f"{format_value(rpy_degrees(orientation))} deg",
            f"joints    {format_value(np.degrees(q))} deg",
            f"moving    {speed * 1e3:.1f} mm/s at t = {t:.3f} s"
            + ("; complying" if complying else ""),
        ]
        force = f"force     {format_value(sensed)} N ({float(np.linalg.norm(sensed)):.2f} N)"
        if touching:
            force += f", touching {', '.join(touching)}"
        if pressing is not None:
            force += (f"; pressing {pressing.force:g} N along "
                      f"{format_value(pressing.direction)}")
        lines.append(force)
        if obstacles:
            lines.append(f"avoiding  {', '.join(obstacles)} (least clearance "
                         f"{clearance * 1e3:.1f} mm)")
        names = sorted(self.compiler.names)
        if names:
            lines.append("defined   " + ", ".join(names))
        return "\n".join(lines)

    def names(self) -> list[str]:
        """The names defined so far."""
        return sorted(self.compiler.names)


def _snapshot(compiler: Compiler) -> dict[str, Any]:
    """The compiler's state, its containers copied (one level), to put back with _restore."""
    return {name: copy.copy(value) if isinstance(value, (list, dict, set, np.ndarray))
            else value for name, value in vars(compiler).items()}


def _restore(compiler: Compiler, saved: dict[str, Any]) -> None:
    state = vars(compiler)
    state.clear()
    state.update(saved)


class _Unbound(Exception):
    """A run-time slot read before its value was set."""


class _Probe:
    """A run-time context that says whether a deferred value reads an unset slot."""

    def __init__(self, slots: list[object]) -> None:
        self._slots = slots

    def here(self) -> tuple[np.ndarray, np.ndarray]:
        raise LookupError("not while probing")

    def slot(self, index: int) -> object:
        if index >= len(self._slots) or self._slots[index] is None:
            raise _Unbound
        return self._slots[index]


def _unbound(value: Any, slots: list[object]) -> bool:
    """Whether a compiled value (a name's) reads a run-time slot that was never set."""
    evaluate = getattr(value, "deferred", None)
    if isinstance(value, P.Deferred):
        evaluate = value.evaluate
    if not callable(evaluate):
        return False
    try:
        evaluate(_Probe(slots))
    except _Unbound:
        return True
    except Exception:  # noqa: BLE001 (it reads something else: it has its value when used)
        return False
    return False


def _place(error: BaseException, first: int, last: int) -> tuple[int, int]:
    """``(line, column)`` of an unexpected exception in an entry of lines ``first..last``.

    The innermost syntax node that the code it went through was working on (a statement or
    an expression of the entry: a local variable with a ``pos``), else the entry's start.
    """
    place = (first, 1)
    trace = error.__traceback__
    while trace is not None:
        for value in list(trace.tb_frame.f_locals.values()):
            try:
                pos = getattr(value, "pos", None)
            except Exception:  # noqa: BLE001 (any object can be met there)
                continue
            if isinstance(pos, S.Pos) and first <= pos.line <= last:
                place = (pos.line, pos.column)
        trace = trace.tb_next
    return place


_UNDECODED = re.compile("[\udc80-\udcff]")  # the bytes that were not UTF-8 (surrogateescape)


def _unreadable(text: str, offset: int, file: str = FILE) -> CosmosSyntaxError | None:
    """The error for the first byte of ``text`` that was not UTF-8 (read as a surrogate)."""
    if not _UNDECODED.search(text):
        return None
    for index, line in enumerate(S.source_lines(text)):
        found = _UNDECODED.search(line)
        if found:
            column = found.start() + 1
            location = SourceLocation(file, offset + index + 1, column, column + 1,
                                      _UNDECODED.sub("\ufffd", line))
            what = "input" if file == FILE else "file"
            return CosmosSyntaxError(f"the {what} is not UTF-8 text: byte "
                                     f"0x{ord(found.group()) - 0xDC00:02x} cannot be read",
                                     location)
    return None


# -- reading entries ---------------------------------------------------------------------

class _Entries:
    """Groups lines into entries: a line, a meta-command, or a REPEAT/DEFINE block to its END."""

    def __init__(self) -> None:
        self.pending: list[str] = []
        self._depth = 0

    def add(self, line: str) -> str | None:
        """Take one more line; returns the entry it completes, or None."""
        if not self.pending and line.strip().startswith(":"):
            return line
        self.pending.append(line)
        self._depth += open_blocks(line)
        if self._depth > 0:
            return None
        return self.rest()

    def rest(self) -> str | None:
        """The lines taken and not yet returned, as one entry (None if there are none)."""
        if not self.pending:
            return None
        entry = "\n".join(self.pending)
        self.pending, self._depth = [], 0
        return entry


def entries(lines: Iterable[str]) -> Iterator[str]:
    """Group lines into entries: a line, or a whole REPEAT/DEFINE block up to its END."""
    grouped = _Entries()
    for line in lines:
        entry = grouped.add(line.rstrip("\n"))
        if entry is not None:
            yield entry
    rest = grouped.rest()
    if rest is not None:
        yield rest  # an unfinished block: its error says so


def _input_lines(stdin: TextIO) -> Iterator[str]:
    """The lines of a scripted session's input, without their line ends.

    Only a newline ends a line (as for ``cosmos run``); bytes that are not UTF-8 are kept as
    surrogates, and reported at their line and column when their entry comes.
    """
    if stdin is None:  # (closed: cosmos repl <&-)
        return
    binary = getattr(stdin, "buffer", None)
    if binary is None:  # (a text stream of Python's own)
        for line in iter(stdin.readline, ""):
            yield line.removesuffix("\n")
        return
    for data in iter(binary.readline, b""):
        yield data.removesuffix(b"\n").removesuffix(b"\r").decode("utf-8", "surrogateescape")


def _scripted(session: Session, stdin: TextIO) -> None:
    """Run the entries of a file or a pipe to its end (or to :quit, or a Ctrl-C)."""
    grouped = _Entries()
    try:
        for line in _input_lines(stdin):
            entry = grouped.add(line)
            if entry is not None and not session.enter(entry):
                return
            if session.interrupted:
                break
        else:
            rest = grouped.rest()
            if rest is not None:
                session.enter(rest)  # an unfinished block: its error says so
    except KeyboardInterrupt:
        session.interrupted = True
    if session.interrupted:
        session.say("interrupted: the rest of the input is not run")


def _completer(session: Session) -> Any:
    from prompt_toolkit.completion import Completer, Completion

    units = sorted(UNITS)

    def words(text: str) -> Iterator[Completion]:
        if text.lstrip().startswith(":"):
            for command in META:
                word = command.split()[0]
                if word.startswith(text.strip()):
                    yield Completion(word, start_position=-len(text.strip()))
            return
        word = ""
        while len(word) < len(text) and (text[-len(word) - 1].isalnum()
                                         or text[-len(word) - 1] in "_/"):
            word = text[-len(word) - 1] + word
        expected = expected_after(text[:len(text) - len(word)])
        if expected is None:
            return
        for keyword in expected.keywords:
            if keyword.startswith(word.upper()):
                yield Completion(keyword, start_position=-len(word))
        if expected.name:
            for name in session.names():
                if name.startswith(word) and name.upper() not in expected.keywords:
                    yield Completion(name, start_position=-len(word))
        if expected.unit:
            for unit in units:
                if word and unit.startswith(word.upper()):
                    yield Completion(unit, start_position=-len(word))

    class Words(Completer):
        """Keywords the grammar accepts next, the names defined so far, and units."""

        def get_completions(self, document: Any, complete_event: Any) -> Iterable[Any]:
            try:
                yield from words(document.current_line_before_cursor)
            except Exception:  # noqa: BLE001 (a completion only helps: it never ends a session)
                return

    return Words()


def _history(path: Path, stderr: TextIO) -> Any:
    """The typed lines, kept in ``path``; if it cannot be read or written, a warning, once."""
    from prompt_toolkit.history import FileHistory

    class History(FileHistory):
        warned = False

        def load_history_strings(self) -> Iterable[str]:
            try:
                return list(super().load_history_strings())
            except OSError as error:
                self._warn(error)
                return []

        def store_string(self, string: str) -> None:
            try:
                super().store_string(string)
            except OSError as error:
                self._warn(error)

        def _warn(self, error: OSError) -> None:
            if not self.warned:
                self.warned = True
                stderr.write(f"cosmos: warning: cannot keep the history in '{path}': "
                             f"{error.strerror or error}; this session's lines are not kept\n")
                stderr.flush()

    return History(str(path))


def _interactive(session: Session, history: Path) -> None:
    """The terminal's prompt: history, completion, blocks over several lines.

    Ctrl-C at the prompt drops the line (or the unfinished block); Ctrl-D leaves.
    """
    from prompt_toolkit import PromptSession

    prompt: PromptSession[str] = PromptSession(
        history=_history(history, session.stderr), completer=_completer(session),
        complete_while_typing=False)
    session.stdout.write("COSMOS: type statements, :help for help, Ctrl-D to leave.\n")
    failing = 0
    while True:
        grouped = _Entries()
        entry = None
        try:
            while entry is None:
                entry = grouped.add(prompt.prompt("   ...> " if grouped.pending else "cosmos> "))
        except KeyboardInterrupt:
            continue  # the line (or the unfinished block) is dropped
        except EOFError:
            return
        except Exception as error:  # noqa: BLE001 (the terminal failed: try again, then leave)
            failing += 1
            session.say(f"cosmos: internal error: the prompt failed: {describe(error)}")
            if failing == 3:
                return
            continue
        failing = 0
        if not session.enter(entry):
            return


def _terminal(stream: TextIO | None) -> bool:
    """Whether ``stream`` is a terminal (not when closed, or missing)."""
    try:
        return stream is not None and stream.isatty()
    except (AttributeError, ValueError, OSError):
        return False


def _catch_sigint(session: Session) -> Callable[[], None]:
    """Send Ctrl-C (SIGINT) to the session; returns what puts the handler of before back."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = signal.signal(signal.SIGINT, lambda number, frame: session.on_sigint())

    def restore() -> None:
        signal.signal(signal.SIGINT, previous)

    return restore


def run_repl(args: argparse.Namespace, stdin: TextIO, stdout: TextIO, stderr: TextIO) -> int:
    """``cosmos repl``: returns the exit status.

    0, or, for a scripted session (standard input not a terminal), 1 when an entry failed or
    the session was interrupted.
    """
    observers: list[Any] = []
    view = session = None
    restore: Callable[[], None] = lambda: None  # noqa: E731
    from cosmos.cli import announce_compiling, load_robot

    robot = load_robot(args, stderr)  # (a bad arm: the command's error, exit 2, before anything)
    try:
        if getattr(args, "view", False):
            from cosmos.observers.view import View, exposure_warning
            from cosmos.robot import puma560

            view = View(robot.copy() if robot is not None else puma560(), serve=True,
                        host=args.host)
            if view.url:
                stderr.write(f"view: {view.url}\n")
                warning = exposure_warning(args.host, view.url, starts_run=False)
                if warning:
                    stderr.write(warning + "\n")
                stderr.flush()
            observers.append(view)
        announce_compiling(stderr)  # (the session's loop loads the kernels)
        session = Session(args.servo_rate, stdout=stdout, stderr=stderr, observers=observers,
                          robot=robot)
        session.scripted = not (_terminal(stdin) and _terminal(stdout))
        restore = _catch_sigint(session)
        if session.scripted:
            _scripted(session, stdin)
        else:
            history = Path(args.history) if args.history else \
                Path(os.path.expanduser("~")) / ".cosmos_history"
            _interactive(session, history)
    except KeyboardInterrupt:  # (while the session started)
        stderr.write("cosmos: interrupted\n")
        return 1
    finally:
        if session is not None:
            session.closing = True  # (a Ctrl-C from here on is not the session's)
            session.close()
        if view is not None:
            view.close()
        restore()
    return 1 if session.scripted and (session.failures or session.interrupted) else 0
