"""The REPL: statements as they are typed, the arm servoing between them, Ctrl-C and Ctrl-D.

The session is tested in this process (its statements, errors, interruptions and what the
arm does between statements), and the whole command in a pseudo-terminal, keys and all.
"""

from __future__ import annotations

import argparse
import io
import os
import re
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosmos.interp.interpreter import Interpreter
from cosmos.lang import syntax as S
from cosmos.lang.compiler import Compiler
from cosmos.plan import plan as P
from cosmos.repl import Session, _catch_sigint, _completer, _history, entries, run_repl


@pytest.fixture
def session():
    out, err = io.StringIO(), io.StringIO()
    s = Session(stdout=out, stderr=err)
    yield s
    s.close()


def tool(session):
    return session.where().splitlines()[0]


def position(session):
    with session.runner.lock:
        return session.interpreter.here()[0]


def test_a_point_is_defined_and_moved_to(session):
    assert session.execute("POINT p = (0.55, 0.10, 0.50)")
    assert session.execute("MOVE TO p IN 0.5 S")
    assert np.linalg.norm(position(session) - [0.55, 0.10, 0.50]) < 1e-3
    assert session.execute('PRINT "at", p')
    assert session.stdout.getvalue().strip() == "at (0.5500, 0.1000, 0.5000)"


def test_a_typo_is_reported_like_check_and_the_session_goes_on(session):
    assert session.execute("POINT p = (0.55, 0.10, 0.50)")
    assert not session.execute("MOVE TOO p")
    assert session.stderr.getvalue().splitlines()[:3] == [
        "<repl>:2:6: error: expected TO, BY or JOINTS after MOVE, found 'TOO' (did you mean TO?)",
        "    MOVE TOO p",
        "         ^^^",
    ]
    assert not session.execute("MOVE TO q")  # a compile error: also at its line
    assert "<repl>:3:9: error: unknown name 'q' (defined so far: p)" in session.stderr.getvalue()
    assert session.execute("MOVE TO p IN 0.5 S")  # the definitions are still there
    assert np.linalg.norm(position(session) - [0.55, 0.10, 0.50]) < 1e-3


def test_an_entry_with_an_error_changes_nothing(session):
    assert not session.execute("REPEAT 2\n    POINT p = (0.5, 0, 0.5)\n    MOVE BY (0, 0, 9)\nEND")
    assert "p" not in session.names()


def test_blocks_are_entries_of_several_lines(session):
    typed = ["DEFINE nod", "  MOVE BY (0, 0, -0.02) IN 0.2 S", "  MOVE BY (0, 0, 0.02) IN 0.2 S",
             "END", "REPEAT 2", "  nod", "END", ":where"]
    grouped = list(entries(typed))
    assert grouped == ["\n".join(typed[:4]), "\n".join(typed[4:7]), ":where"]
    start = position(session)
    for entry in grouped[:2]:
        assert session.execute(entry)
    assert np.linalg.norm(position(session) - start) < 1e-3
    assert session.names() == ["nod"]


def test_ctrl_c_stops_a_long_move_and_the_arm_holds(session):
    start = position(session)
    threading.Timer(0.6, session.runner.interrupt).start()
    began = time.perf_counter()
    assert not session.execute("MOVE BY (0, 0.2, 0) IN 4 S")
    assert time.perf_counter() - began < 2.0
    assert "runtime error: interrupted at t = " in session.stderr.getvalue()
    assert "the arm holds where it is" in session.stderr.getvalue()
    time.sleep(0.3)
    held = position(session)
    time.sleep(0.5)
    assert np.linalg.norm(position(session) - held) < 5e-4  # holding still
    assert 0.002 < held[1] - start[1] < 0.15  # stopped part of the way
    assert session.execute("MOVE BY (0, 0, 0.03) IN 0.5 S")  # the next statement works
    assert position(session)[2] == pytest.approx(held[2] + 0.03, abs=1e-3)


def test_a_ctrl_c_between_statements_does_not_stop_the_next(session):
    """An interruption while the arm only holds is spent; it is not kept for the next move."""
    start = position(session)
    session.runner.interrupt()
    time.sleep(0.2)  # the hold servos on through it
    assert session.execute("MOVE BY (0, 0.03, 0) IN 0.4 S")
    assert position(session)[1] == pytest.approx(start[1] + 0.03, abs=1e-3)


def test_a_ctrl_c_for_a_statement_not_yet_started_is_not_lost(session):
    """Ctrl-C while the servo thread still holds between statements cancels the queued move."""
    start = position(session)
    results = []
    with session.runner.lock:  # the servo thread waits to hold (or to start the move)
        worker = threading.Thread(
            target=lambda: results.append(session.execute("MOVE BY (0, 0.1, 0) IN 0.5 S")))
        worker.start()
        time.sleep(0.2)  # the move is queued
        session.runner.interrupt()
    worker.join(timeout=10.0)
    assert results == [False]
    assert "interrupted before it started" in session.stderr.getvalue()
    assert np.linalg.norm(position(session) - start) < 1e-3  # it never moved
    assert session.execute("MOVE BY (0, 0.03, 0) IN 0.4 S")  # and the next one runs


def test_the_arm_keeps_servoing_between_statements(session):
    """A ball shifted through the holding arm pushes it aside while nothing is typed."""
    assert session.execute("MOVE TO (0.55, -0.10, 0.55) IN 1 S")
    assert session.execute("AVOID SPHERE ball CENTER (0.55, -0.45, 0.55) RADIUS 0.05 MARGIN 0.12")
    assert session.execute("SHIFT ball TO (0.55, 0.30, 0.55) IN 3 S")
    start, seen = session.loop.t, []
    deadline = time.monotonic() + 20.0  # (a loaded machine servos slower than the wall clock)
    while session.loop.t - start < 3.5 and time.monotonic() < deadline:  # nothing running
        seen.append(position(session))
        time.sleep(0.1)
    assert session.loop.t - start >= 3.5  # it did servo, through the whole shift
    moved = max(np.linalg.norm(p - [0.55, -0.10, 0.55]) for p in seen)
    assert moved > 0.01
    assert "least clearance" in session.where()


def test_where_shows_the_sensed_force_the_surface_touched_and_the_press(session):
    for line in ("TOOL (0, 0, 0.10)", "MOVE JOINTS (0, 45, -180, 0, -45, 0) IN 2 S",
                 "SURFACE table PLANE THROUGH (0, 0, 0.25) NORMAL (0, 0, 1)",
                 "MOVE TO (0.55, -0.05, 0.27)",
                 "MOVE BY (0, 0, -0.05) SPEED 0.02 UNTIL CONTACT",
                 "PRESS 12 N ALONG (0, 0, -1)"):
        assert session.execute(line), line
    where = session.where()
    force = next(line for line in where.splitlines() if line.startswith("force"))
    z = float(re.search(r"\(([-0-9.]+), ([-0-9.]+), ([-0-9.]+)\) N", force)[3])
    assert z == pytest.approx(12.0, rel=0.05)  # the table pushes up on the tool: +z
    assert "touching table" in force and "pressing 12 N along (0.0000, 0.0000, -1.0000)" in force


def test_meta_commands(session, tmp_path):
    program = tmp_path / "prog.cos"
    # (in 1 s: in 0.5 s joint 1 would pass its speed limit of 100 deg/s)
    program.write_text("POINT a = (0.5, 0.1, 0.5)\nMOVE TO a IN 1 S\n")
    assert session.meta(":load " + str(program))
    assert np.linalg.norm(position(session) - [0.5, 0.1, 0.5]) < 1e-3
    assert session.names() == ["a"]
    assert session.meta(":where")
    assert "defined   a" in session.stdout.getvalue()
    assert session.meta(":help") and ":reset" in session.stdout.getvalue()
    assert session.meta(":reset")
    assert session.names() == []
    assert np.linalg.norm(position(session) - [0.5963, -0.1501, 0.6575]) < 1e-3
    assert session.meta(":nonsense")
    assert "unknown meta-command ':nonsense'" in session.stderr.getvalue()
    assert session.meta(":load " + str(tmp_path / "missing.cos"))
    assert "cannot read" in session.stderr.getvalue()
    assert not session.meta(":quit")


def completions(session, text):
    from prompt_toolkit.document import Document

    return [c.text for c in _completer(session).get_completions(Document(text), None)]


def test_completion_follows_the_grammar_and_the_names(session):
    assert completions(session, "MO") == ["MOVE"]
    assert completions(session, "MOVE ") == ["BY", "JOINTS", "TO"]
    assert completions(session, "move t") == ["TO"]
    assert session.execute("POINT pick = (0.55, 0.1, 0.5)")
    assert session.execute("POINT place = (0.45, 0.2, 0.4)")
    assert completions(session, "MOVE TO p") == ["pick", "place"]
    assert completions(session, "MOVE TO pick ") == ["IN", "ORIENT", "SPEED", "UNTIL", "VIA"]
    assert "MM" in completions(session, "MOVE BY (0, 0, 5) M")
    assert completions(session, ":wh") == [":where"]
    assert completions(session, "MOVE BY (0, 0, -0.1) UNTIL ") == ["CONTACT", "FORCE"]
    assert completions(session, "SURF") == ["SURFACE"]
    assert completions(session, "PRE") == ["PRESS"]


# -- the command in a pseudo-terminal -----------------------------------------------------

ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]|\x1b[>=]|\r")


class Terminal:
    """``cosmos repl`` in a pseudo-terminal: type keys, read the screen."""

    def __init__(self, tmp_path: Path) -> None:
        import pty

        self.pid, self.fd = pty.fork()
        if self.pid == 0:  # the child: the REPL, with the terminal as its own
            os.environ["TERM"] = "xterm"
            os.environ["PROMPT_TOOLKIT_NO_CPR"] = "1"  # nobody answers cursor queries here
            os.environ["COLUMNS"], os.environ["LINES"] = "120", "40"
            os.chdir(tmp_path)
            os.execv(sys.executable, [sys.executable, "-m", "cosmos", "repl", "--history",
                                      str(tmp_path / "history")])
        self.seen = ""

    def read(self, until: str, timeout: float = 20.0) -> str:
        end = time.monotonic() + timeout
        while until not in ANSI.sub("", self.seen):
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no {until!r} on the screen: {ANSI.sub('', self.seen)!r}")
            ready, _, _ = select.select([self.fd], [], [], left)
            if ready:
                try:
                    self.seen += os.read(self.fd, 65536).decode(errors="replace")
                except OSError:
                    break
        screen = ANSI.sub("", self.seen)
        self.seen = ""
        return screen

    def type(self, keys: str) -> None:
        os.write(self.fd, keys.encode())

    def close(self) -> int:
        for _ in range(100):
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                return os.waitstatus_to_exitcode(status)
            time.sleep(0.1)
        os.kill(self.pid, 9)
        os.waitpid(self.pid, 0)
        raise AssertionError("the REPL did not leave")


def test_a_session_at_the_terminal(tmp_path):
    term = Terminal(tmp_path)
    try:
        term.read("\ncosmos>", timeout=60)
        term.type("POINT p = (0.55, 0.10, 0.50)\r")
        term.read("\ncosmos>")
        term.type("MOVE TO p IN 0.5 S\r")
        term.read("\ncosmos>")
        term.type("MOVE TOO p\r")  # a typo: the error, and the session goes on
        screen = term.read("\ncosmos>")
        assert "<repl>:3:6: error: expected TO, BY or JOINTS after MOVE" in screen
        term.type("MOVE TO (0.1, 0")  # Ctrl-C at the prompt: the line is dropped
        time.sleep(0.3)
        term.type("\x03")
        screen = term.read("\ncosmos>")
        assert "error" not in screen
        term.type("\r")  # a blank line: it counts
        term.read("\ncosmos>")
        term.type("MOVE TO q\r")
        screen = term.read("\ncosmos>")
        assert "<repl>:5:9: error: unknown name 'q' (defined so far: p)" in screen
        term.type("PRI\t")  # Tab completes PRINT (given the time to: completion is async)
        time.sleep(1.0)
        term.type(' "here", HERE\r')
        screen = term.read("\ncosmos>")
        assert "PRINT" in screen and "here (0.5500, 0.1000, 0.5000)" in screen
        term.type("REPEAT 2\r")  # a block over several lines waits for its END
        term.read("\n   ...>")
        term.type("MOVE BY (0, 0.02, 0) IN 0.2 S\r")
        term.read("\n   ...>")
        term.type("END\r")
        term.read("\ncosmos>")
        term.type("MOVE BY (0, -0.2, 0) IN 6 S\r")  # a long move, interrupted
        time.sleep(2.5)  # (well after it started, even on a slow machine)
        term.type("\x03")
        screen = term.read("\ncosmos>")
        assert "interrupted at t = " in screen and "the arm holds where it is" in screen
        term.type(":where\r")
        screen = term.read("\ncosmos>")
        y = float(re.search(r"tool\s+\(0\.\d+, (-?0\.\d+), ", screen).group(1))
        assert 0.0 < y < 0.14  # stopped part of the way
        term.type("MOVE BY (0, 0, 0.02) IN 0.3 S\r")  # the next statement works
        term.read("\ncosmos>")
        term.type("\x04")  # Ctrl-D leaves
        assert term.close() == 0
    finally:
        try:
            os.close(term.fd)
        except OSError:
            pass
    assert "MOVE TO p IN 0.5 S" in (tmp_path / "history").read_text()  # kept for next time


def test_a_waiting_thread_gets_the_servo_lock_between_two_holds(session):
    """The servo thread holds the arm in turns of ten ticks and lets a waiting query in.

    (Taking its lock again at once, it kept a query waiting for up to hundreds of turns.)
    """
    runner = session.runner
    turns = [0]
    hold = runner._hold

    def counted() -> None:
        turns[0] += 1
        hold()

    runner._hold = counted  # (the servo thread calls it through the instance)
    worst = 0
    for _ in range(20):
        time.sleep(0.02)
        before = turns[0]
        with runner.lock:
            worst = max(worst, turns[0] - before)
    assert worst <= 5


# -- a session survives every entry ---------------------------------------------------------


def scripted(data: str | bytes) -> tuple[int, str, str]:
    """``cosmos repl`` with ``data`` as its (non-terminal) standard input, in this process."""
    out, err = io.StringIO(), io.StringIO()
    stdin = io.TextIOWrapper(io.BytesIO(data if isinstance(data, bytes) else data.encode()))
    args = argparse.Namespace(view=False, host="127.0.0.1", servo_rate=1000.0, history=None)
    status = run_repl(args, stdin, out, err)
    return status, out.getvalue(), err.getvalue()


def test_an_unexpected_exception_while_compiling_is_an_internal_error_at_its_line(
        session, monkeypatch):
    def fault(compiler, statement):
        raise OverflowError("math range error")

    monkeypatch.setitem(Compiler._handlers, S.Print, fault)
    assert session.execute("POINT p = (0.55, 0.10, 0.50)")
    assert not session.execute('PRINT "x"')
    assert not session.execute("REPEAT 2\n  POINT q = (0.5, 0, 0.5)\n  PRINT q\nEND")
    assert session.stderr.getvalue().splitlines() == [
        "<repl>:2:1: internal error: OverflowError: math range error; nothing of the entry "
        "ran; the arm holds where it is",
        "<repl>:5:3: internal error: OverflowError: math range error; nothing of the entry "
        "ran; the arm holds where it is",
    ]
    assert session.names() == ["p"]  # the block's POINT q did not take effect
    assert session.failures == 2
    monkeypatch.undo()
    assert session.execute("MOVE TO p IN 0.5 S")  # the session goes on
    assert np.linalg.norm(position(session) - [0.55, 0.10, 0.50]) < 1e-3


def test_an_unexpected_exception_while_running_is_an_internal_error_and_the_arm_holds(
        session, monkeypatch):
    def fault(interpreter, step):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setitem(Interpreter._handlers, P.Print, fault)
    start = position(session)
    assert not session.execute('MOVE BY (0, 0.03, 0) IN 0.3 S\nPRINT "x"'.replace("\n", "\n\n"))
    assert session.stderr.getvalue() == (
        "<repl>:3:1: internal error: ZeroDivisionError: float division by zero; the arm holds "
        "where it is\n")
    assert session.runner.thread.is_alive()
    held = position(session)
    assert held[1] == pytest.approx(start[1] + 0.03, abs=1e-3)  # the MOVE before it ran
    time.sleep(0.3)
    assert np.linalg.norm(position(session) - held) < 5e-4  # holding
    monkeypatch.undo()
    assert session.execute("MOVE BY (0, 0, 0.02) IN 0.3 S")
    assert position(session)[2] == pytest.approx(held[2] + 0.02, abs=1e-3)


def test_the_servo_thread_survives_a_hold_that_raises(session, monkeypatch):
    hold, faults = session.interpreter.hold_for, []

    def failing(duration):
        if len(faults) < 3:
            faults.append(duration)
            raise MemoryError("no room")
        hold(duration)

    monkeypatch.setattr(session.interpreter, "hold_for", failing)
    deadline = time.monotonic() + 10.0
    while len(faults) < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(faults) == 3 and session.runner.thread.is_alive()
    start = position(session)
    assert session.execute("MOVE BY (0, 0.02, 0) IN 0.3 S")
    assert position(session)[1] == pytest.approx(start[1] + 0.02, abs=1e-3)


def test_ctrl_c_while_an_entry_compiles_returns_with_nothing_defined(session, monkeypatch):
    compile_more = session.compiler.compile_more

    def interrupted(program):
        compile_more(program)  # it got as far as the end: still, nothing of it stays
        raise KeyboardInterrupt

    monkeypatch.setattr(session.compiler, "compile_more", interrupted)
    assert not session.execute("POINT a = (0.5, 0.1, 0.5)\n\nLET n = 3".replace("\n\n", "\n"))
    assert session.stderr.getvalue() == (
        "<repl>:1:1: error: interrupted while it compiled: nothing of it ran; the arm holds "
        "where it is\n")
    assert session.names() == []
    monkeypatch.undo()
    assert session.execute("POINT a = (0.5, 0.1, 0.5)")
    assert session.execute("MOVE TO a IN 1 S")  # (a runs: no Ctrl-C left over)
    assert np.linalg.norm(position(session) - [0.5, 0.1, 0.5]) < 1e-3


def test_a_sigint_during_a_long_compilation_comes_back_to_the_prompt(session, monkeypatch):
    """The REPL's own Ctrl-C handler interrupts a compilation (here one that would take 60 s)."""
    finished = []

    def slow(program):
        time.sleep(60.0)
        finished.append(program)

    monkeypatch.setattr(session.compiler, "compile_more", slow)
    restore = _catch_sigint(session)
    try:
        threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT)).start()
        assert not session.execute("POINT a = (0.5, 0.1, 0.5)")
    finally:
        restore()
    assert finished == []
    assert "<repl>:1:1: error: interrupted while it compiled" in session.stderr.getvalue()
    monkeypatch.undo()
    assert session.execute('PRINT "back"')
    assert session.stdout.getvalue() == "back\n"


def test_names_whose_statements_did_not_run_are_undefined_again(session):
    threading.Timer(0.5, session.runner.interrupt).start()
    assert session.execute("POINT a = (0.5, 0.1, 0.5)")
    assert not session.execute("REPEAT 1\n  MOVE BY (0, 0.1, 0) IN 4 S\n  POINT a = HERE\n"
                               "  FRAME f = HERE\nEND")
    assert ("note: not defined, as the statements defining them did not run: a, f"
            in session.stderr.getvalue())
    assert session.names() == ["a"]  # a has its meaning of before
    assert session.execute('PRINT "a", a')
    assert session.stdout.getvalue() == "a (0.5000, 0.1000, 0.5000)\n"
    assert not session.execute("PRINT f")
    assert "<repl>:8:7: error: unknown name 'f' (defined so far: a)" in session.stderr.getvalue()


def test_every_input_line_counts_blank_and_comment_lines_too(session):
    for entry in entries(["PRINT 1", "", "# a comment", "", ":where", "REPEAT 1", "  ", "END"]):
        session.enter(entry)
    assert session.meta(":reset")
    assert not session.execute("MOVE TOO p")
    assert session.stderr.getvalue().startswith("<repl>:10:6: error: expected TO, BY or JOINTS")


def test_a_scripted_session_exits_1_when_an_entry_failed_and_goes_on_to_the_end():
    status, out, err = scripted('PRINT "a"\n\n# comment\n\nMOVE TOO p\n\n\nPRINT "end"\n')
    assert status == 1
    assert out == "a\nend\n"
    assert err.startswith("<repl>:5:6: error: expected TO, BY or JOINTS after MOVE")
    status, out, err = scripted('LET n = 2\nPRINT "n", n\nREPEAT n\n  WAIT 0.01\nEND\n')
    assert (status, out, err) == (0, "n 2\n", "")
    status, out, err = scripted('POINT h = HERE\n\nMOVE TO h + (5, 0, 0)\nPRINT "end"\n')
    assert status == 1 and out == "end\n"
    assert err.startswith("<repl>:3:1: runtime error: target (5.5963, -0.1501, 0.6575) is out "
                          "of reach")
    status, _, err = scripted(":bogus\n")
    assert status == 1 and "unknown meta-command ':bogus'" in err


def test_bytes_that_are_not_utf8_are_an_error_at_their_line_and_column():
    status, out, err = scripted(b'PRINT "a"\n\nPRINT "caf\xe9"\r\nPRINT "end"\r\n')
    assert status == 1
    assert out == "a\nend\n"
    assert err.splitlines() == [
        "<repl>:3:11: error: the input is not UTF-8 text: byte 0xe9 cannot be read",
        '    PRINT "caf\ufffd"',
        "              ^",
    ]


def test_the_issue_s_statements_are_reported_at_their_lines_and_the_session_goes_on():
    """Each of these ended the session once (a traceback); now each is an error at its line."""
    lines = ["MOVE TO (1e155, 0, 0.5)", "", "MOVE TO (0.55, 0, 0.5) ORIENT RPY (1e308*10, 0, 0)",
             "COMPLY ON SPHERE CENTER HERE RADIUS 1e200", "STIFF", "PRINT " + "-" * 500 + "1",
             "PRINT " + "+".join(["1"] * 500), "POINT q = (1, 2)", "MOVE TO q", 'PRINT "end"']
    status, out, err = scripted("\n".join(lines) + "\n")
    assert status == 1
    assert "Traceback" not in err
    assert out.splitlines() == ["1", "500", "end"]  # a long sum is long, not deep
    reported = {int(found) for found in re.findall(r"^<repl>:(\d+):\d+: ", err, re.MULTILINE)}
    assert {1, 3, 4, 8, 9} <= reported
    assert not reported & {2, 5, 6, 7, 10}


def test_a_scripted_session_ends_on_ctrl_c_with_status_1(tmp_path):
    repl = subprocess.Popen([sys.executable, "-m", "cosmos", "repl"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)
    try:
        repl.stdin.write('PRINT "go"\nMOVE BY (0, 0.1, 0) IN 20 S\n')
        repl.stdin.flush()
        assert repl.stdout.readline() == "go\n"
        time.sleep(1.0)  # (the move has begun)
        repl.send_signal(signal.SIGINT)
        out, err = repl.communicate('PRINT "after"\n', timeout=60)
    finally:
        if repl.poll() is None:
            repl.kill()
    assert repl.returncode == 1
    assert out == ""
    assert "<repl>:2:1: runtime error: interrupted at t = " in err
    assert err.endswith("interrupted: the rest of the input is not run\n")
    assert "Traceback" not in err


def _no_meta(text: str) -> bool:
    return not any(line.lstrip().startswith(":") for line in text.split("\n"))


@st.composite
def _entries(draw):
    """Entries that are each quick to run: valid ones, garbage, huge numbers, deep nesting."""
    small = st.floats(-1.0, 1.0).map(lambda x: f"{x:.3f}")
    huge = st.sampled_from(["1e308*10", "-1e308*10", "1e155", "1e-320", "1e300", "-1e200",
                            "1e308*10 - 1e308*10", "0/0", "1/0"])
    number = st.one_of(small, huge, st.sampled_from(["0", "-0"]))
    vector = st.tuples(number, number, number).map(lambda v: f"({', '.join(v)})")
    far = st.tuples(huge, number, number).map(lambda v: f"({', '.join(v)})")
    depth = st.integers(1, 400)
    entry = st.one_of(
        st.just("MOVE BY (0, 0, 0.002) IN 0.05 S"), st.just("MOVE BY (0, 0, -0.002) IN 0.05 S"),
        st.just("POINT p = (0.55, 0.1, 0.5)"), st.just("FRAME f = HERE"), st.just("PRINT f"),
        st.just("STIFF"), st.just(":where"), st.just(""), st.just("# a comment"),
        number.map(lambda x: f"LET n = {x}"), number.map(lambda x: f"PRINT {x}, n"),
        vector.map(lambda v: f"PRINT {v}"), vector.map(lambda v: f"POINT p = {v}"),
        far.map(lambda v: f"MOVE TO {v} IN 0.1 S"),
        far.map(lambda v: f"MOVE TO (0.5963, -0.1501, 0.6575) ORIENT RPY {v} IN 0.1 S"),
        huge.map(lambda x: f"COMPLY ON SPHERE CENTER HERE RADIUS {x}"),
        depth.map(lambda k: "PRINT " + "-" * k + "1"),
        depth.map(lambda k: "PRINT " + "(" * k + "1" + ")" * k),
        depth.map(lambda k: "PRINT " + "+".join(["1"] * k)),
        st.integers(1, 120).map(lambda k: "REPEAT 1\n" * k + "PRINT 1\n" + "END\n" * k),
        st.text(st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=30)
        .filter(_no_meta),
        st.text("MOVE TO()=,.0123456789e-+*/ SPEEDINRPY\"#\t", max_size=40),
    )
    return draw(st.lists(entry, min_size=1, max_size=6))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_entries())
def test_a_scripted_session_reaches_the_end_of_any_input(drawn):
    status, out, err = scripted("\n".join(drawn) + '\nPRINT "end"\n')
    assert "Traceback" not in err
    assert out.splitlines()[-1] == "end"
    assert status == (1 if re.search(r"^<repl>:\d+:\d+: |^unknown meta", err, re.MULTILINE)
                      else 0)


def test_a_history_file_that_cannot_be_kept_is_a_warning_once(tmp_path):
    err = io.StringIO()
    history = _history(tmp_path / "no" / "such" / "folder" / "history", err)
    history.store_string("MOVE TO p")
    history.store_string("MOVE TO q")
    assert err.getvalue() == (
        f"cosmos: warning: cannot keep the history in '{tmp_path}/no/such/folder/history': No "
        "such file or directory; this session's lines are not kept\n")
    err = io.StringIO()
    assert list(_history(tmp_path, err).load_history_strings()) == []  # a folder
    assert "cannot keep the history" in err.getvalue()


def test_load_reads_a_bounded_amount_and_says_where_a_file_is_not_utf8(session, tmp_path):
    program = tmp_path / "bad.cos"
    program.write_bytes(b'PRINT "a"\nPRINT "caf\xe9"\n')
    assert session.meta(":load /dev/zero")  # (it would never end, or fill the memory)
    assert session.meta(f":load {program}")
    assert session.stderr.getvalue().splitlines() == [
        "cannot load '/dev/zero': it is larger than 16 MB",
        f"{program}:2:11: error: the file is not UTF-8 text: byte 0xe9 cannot be read",
        '    PRINT "caf\ufffd"',
        "              ^",
    ]
    assert session.stdout.getvalue() == ""  # nothing of the file ran
    assert session.failures == 2


def test_a_compliance_the_controller_let_go_of_is_over_after_the_failure(session):
    assert session.execute("COMPLY IN PLANE THROUGH HERE NORMAL (0, 0, 1)")
    with session.runner.lock:  # as the controller does when it cannot hold the constraint
        session.interpreter.controller.set_compliance(None)
    assert not session.execute("MOVE TO HERE + (5, 0, 0)")  # fails: the arm holds
    assert session.interpreter.constraint is None and not session.compiler.complying
    # No longer complying: a VIA move compiles (it is refused while complying) and runs.
    assert session.execute("MOVE TO (0.5, 0, 0.5) VIA (0.5, 0.1, 0.5) IN 3 S")
    assert np.linalg.norm(position(session) - [0.5, 0.0, 0.5]) < 1e-3
