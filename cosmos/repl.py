"""The REPL: statements run as they are typed, while the simulated arm keeps servoing.

The servo loop runs in a thread of its own, in real time: between statements it holds the
arm (complying, avoiding moving obstacles, as the statements so far have set it up), and a
statement typed at the prompt is compiled with everything defined before it and handed to
that thread to run. Ctrl-C stops the running statement (the arm holds where it is) or clears
the line being typed; Ctrl-D leaves.

With standard input a terminal the prompt is prompt_toolkit's, with a history kept across
sessions and completion of keywords (from the grammar: Lark's interactive parser says what
may come next) and of the names defined so far. Otherwise statements are read line by line,
so a session can be scripted.
"""

from __future__ import annotations

import argparse
import os
import queue
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from cosmos.control import orientation as ori
from cosmos.errors import CosmosError, ExecutionError, Interrupted, ProgramErrors
from cosmos.interp.interpreter import Interpreter, format_value
from cosmos.lang import syntax as S
from cosmos.lang.compiler import Compiler
from cosmos.lang.parser import expected_after, open_blocks, parse_all
from cosmos.lang.units import UNITS
from cosmos.observers.progress import RealTimePacer
from cosmos.plan import plan as P
from cosmos.robot import puma560_spec
from cosmos.session import simulated_loop

FILE = "<repl>"
META = {
    ":help": "this help",
    ":where": "the tool's pose, the joint angles, what the arm is doing",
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


@dataclass
class _Job:
    plan: P.Plan
    done: threading.Event = field(default_factory=threading.Event)
    error: CosmosError | None = None


class Runner:
    """The servo loop in a thread of its own, paced to the wall clock.

    It runs the plans it is given, one at a time, and holds the arm between them.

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

        Raises:
            ExecutionError: the plan failed, or was interrupted; the arm holds its pose.
        """
        job = _Job(plan)
        self._interrupt.clear()  # (a Ctrl-C of before is not this statement's)
        self._jobs.put(job)
        try:
            while not job.done.wait(0.05):
                pass
        except KeyboardInterrupt:
            self._interrupt.set()
            job.done.wait()
        if job.error is not None:
            raise job.error

    def interrupt(self) -> None:
        """Stop the running statement (as Ctrl-C does)."""
        self._interrupt.set()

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
                    self._hold()
                # The lock is not fair: taken again at once, a thread waiting for it (a query,
                # the prompt's status line) could wait for seconds on a loaded machine.
                time.sleep(0)
                continue
            if job is None:
                break
            with self.lock:
                if self._interrupt.is_set():  # Ctrl-C before it could start
                    self._interrupt.clear()
                    job.error = ExecutionError("interrupted before it started; the arm holds "
                                               "where it is", self._location())
                    job.done.set()
                    continue
                self._running = True
                try:
                    self.interpreter.run(job.plan)
                except ExecutionError as error:  # (an interruption is one too)
                    job.error = error
                except CosmosError as error:  # a broken state: say so, keep the session
                    self.interpreter.hold_where_it_is()
                    job.error = ExecutionError(str(error), self._location())
                finally:
                    self._running = False
                    job.done.set()

    def _hold(self) -> None:
        """Servo the hold for a few ticks (a Ctrl-C stops only a running statement)."""
        try:
            self.interpreter.hold_for(10 / self.loop.rate)
        except CosmosError:
            self.interpreter.hold_where_it_is()

    def _location(self) -> Any:
        from cosmos.errors import SourceLocation

        return SourceLocation(FILE, max(self.loop.line, 1), 1)


class Session:
    """A REPL session: the arm, its servo thread, and what has been defined so far.

    Args:
        rate: servo rate [Hz].
        stdout: where PRINT and the meta-commands write.
        stderr: where errors go.
        observers: more observers of the servo loop (the 3D view).
    """

    def __init__(self, rate: float = 1000.0, *, stdout: TextIO, stderr: TextIO,
                 observers: Iterable[Any] = ()) -> None:
        self.rate = rate
        self.stdout, self.stderr = stdout, stderr
        self._observers = list(observers)
        self._start()

    def _start(self) -> None:
        self.loop = simulated_loop(self.rate)
        self.loop.observers.extend(self._observers)
        self.interpreter = Interpreter(self.loop, stdout=self.stdout)
        self.compiler = Compiler(S.Program((), "", FILE), puma560_spec(), self.rate)
        self.lines: list[str] = []  # everything typed, for line numbers and carets
        self.runner = Runner(self.interpreter)

    def close(self) -> None:
        """Stop the servo thread."""
        self.runner.stop()

    # -- statements --------------------------------------------------------------------
    def execute(self, text: str) -> bool:
        """Compile and run one entry (a line, or a whole block); False if it had an error.

        Errors are written to ``stderr`` in the form of ``cosmos check``, and the session
        goes on: an entry with a compile error changes nothing.
        """
        offset = len(self.lines)
        self.lines.extend(S.source_lines(text))
        source = "\n".join(self.lines) + "\n"
        program, errors = parse_all("\n" * offset + text, FILE)
        if errors or program is None:
            self._errors(errors)
            return False
        try:
            plan = self.compiler.compile_more(S.Program(program.statements, source, FILE))
        except ProgramErrors as failed:
            self._errors(failed.errors)
            return False
        return self._run(plan)

    def load(self, path: str) -> bool:
        """Run the program file at ``path`` here; its definitions are kept."""
        try:
            source = Path(path).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as error:
            self.stderr.write(f"cannot read '{path}': {getattr(error, 'strerror', error)}\n")
            return False
        program, errors = parse_all(source, path)
        if errors or program is None:
            self._errors(errors)
            return False
        try:
            plan = self.compiler.compile_more(program)
        except ProgramErrors as failed:
            self._errors(failed.errors)
            return False
        return self._run(plan)

    def _run(self, plan: P.Plan) -> bool:
        try:
            self.runner.run(plan)
        except ExecutionError as error:
            self.stderr.write(error.render() + "\n")
            self.stderr.flush()
            self.compiler.forget_pose()
            return False
        return True

    def _errors(self, errors: Iterable[CosmosError]) -> None:
        for error in errors:
            render = getattr(error, "render", None)
            self.stderr.write((render() if render else str(error)) + "\n")
        self.stderr.flush()

    # -- meta-commands -----------------------------------------------------------------
    def meta(self, line: str) -> bool:
        """Run a meta-command (``:where``...); False to leave the session."""
        self.lines.append(line)  # (so that the line numbers are those typed)
        command, _, argument = line.strip().partition(" ")
        command = command.lower()
        if command in (":quit", ":q", ":exit"):
            return False
        if command in (":help", ":h", ":?"):
            self.stdout.write(HELP)
        elif command == ":where":
            self.stdout.write(self.where() + "\n")
        elif command == ":reset":
            self.close()
            self._start()
            self.stdout.write("reset: the arm is at home, at rest; nothing is defined\n")
        elif command == ":load":
            if not argument.strip():
                self.stderr.write(":load needs a file: :load FILE\n")
            else:
                self.load(argument.strip())
        else:
            known = ", ".join(c.split()[0] for c in META)
            self.stderr.write(f"unknown meta-command '{command}' (there are {known})\n")
        self.stdout.flush()
        self.stderr.flush()
        return True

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
        rpy = np.degrees(ori.rpy_from_quat(orientation))
        lines = [
            f"tool      {format_value(position)} m, RPY {format_value(rpy)} deg",
            f"joints    {format_value(np.degrees(q))} deg",
            f"moving    {speed * 1e3:.1f} mm/s at t = {t:.3f} s"
            + ("; complying" if complying else ""),
        ]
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


# -- reading entries ---------------------------------------------------------------------

def entries(lines: Iterable[str]) -> Iterable[str]:
    """Group lines into entries: a line, or a whole REPEAT/DEFINE block up to its END."""
    pending: list[str] = []
    for line in lines:
        line = line.rstrip("\n")
        if not pending and line.strip().startswith(":"):
            yield line
            continue
        pending.append(line)
        if open_blocks("\n".join(pending)) <= 0:
            yield "\n".join(pending)
            pending = []
    if pending:
        yield "\n".join(pending)  # an unfinished block: its error says so


def _completer(session: Session) -> Any:
    from prompt_toolkit.completion import Completer, Completion

    units = sorted(UNITS)

    class Words(Completer):
        """Keywords the grammar accepts next, the names defined so far, and units."""

        def get_completions(self, document: Any, complete_event: Any) -> Iterable[Any]:
            text = document.current_line_before_cursor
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

    return Words()


def _interactive(session: Session, history: Path) -> None:
    """The terminal's prompt: history, completion, blocks over several lines."""
    from prompt_toolkit import PromptSession
    from prompt_toolkit.history import FileHistory

    prompt: PromptSession[str] = PromptSession(
        history=FileHistory(str(history)), completer=_completer(session),
        complete_while_typing=False)
    session.stdout.write("COSMOS: type statements, :help for help, Ctrl-D to leave.\n")
    while True:
        pending: list[str] = []
        try:
            while True:
                line = prompt.prompt("cosmos> " if not pending else "   ...> ")
                if not pending and line.strip().startswith(":"):
                    break
                pending.append(line)
                if open_blocks("\n".join(pending)) <= 0:
                    break
        except KeyboardInterrupt:
            continue  # the line (or the unfinished block) is dropped
        except EOFError:
            return
        if not pending:
            if not session.meta(line):
                return
            continue
        text = "\n".join(pending)
        if text.strip():
            try:
                session.execute(text)
            except KeyboardInterrupt:  # while it compiled: it did not run
                session.stderr.write("interrupted before it ran; the arm holds where it is\n")
                session.stderr.flush()


def run_repl(args: argparse.Namespace, stdin: TextIO, stdout: TextIO, stderr: TextIO) -> int:
    """``cosmos repl``: returns the exit status (0)."""
    observers: list[Any] = []
    view = None
    if getattr(args, "view", False):
        from cosmos.observers.view import View
        from cosmos.robot import puma560

        view = View(puma560(), serve=True, host=args.host)
        if view.url:
            stderr.write(f"view: {view.url}\n")
            stderr.flush()
        observers.append(view)
    session = Session(args.servo_rate, stdout=stdout, stderr=stderr, observers=observers)
    try:
        if stdin.isatty() and stdout.isatty():
            history = Path(args.history) if args.history else \
                Path(os.path.expanduser("~")) / ".cosmos_history"
            _interactive(session, history)
        else:
            for entry in entries(stdin):
                if entry.strip().startswith(":"):
                    if not session.meta(entry):
                        break
                elif entry.strip():
                    try:
                        session.execute(entry)
                    except KeyboardInterrupt:
                        break
    finally:
        session.close()
        if view is not None:
            view.close()
    return 0

