"""Language benchmark: parse and compile speed, `cosmos check` latency, `cosmos run` speed.

Prints
  (a) parse + compile throughput [program lines / s] on a generated 10 000-line program,
      and Lark's own throughput on the same text and grammar, measured in the same run; the
      same two on the example programs of programs/,
  (b) the wall time of `cosmos check` on a small program, a new process each time (Python
      start-up and imports included),
  (c) the real-time factor of a headless `cosmos run` of a program with 20 s of motion at
      1000 Hz, trace on: simulated seconds over the wall time of the run (from the program
      compiled to the trace closed), and over the whole process,
  (d) the wall time of `cosmos check` of programs of 100 000 lines (short lines, the
      generated program's lines, loops and procedures that once hung the compiler, and a
      line of errors each), a new process each time, beside Lark alone on the same text in
      the same run.

    python bench/language.py [--quick]
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from lark import Lark, LarkError

from cosmos.eedp_report import median_us
from cosmos.lang.compiler import compile_program
from cosmos.lang.parser import _grammar_text, parse_all

HERE = Path(__file__).resolve().parent
SMALL = HERE.parent / "programs" / "tour.cos"
TWENTY = HERE / "programs" / "twenty_seconds.cos"

BLOCK = """\
POINT a{i} = (0.55, {y:.3f}, 0.45)
FRAME f{i} = a{i} + (0, 0, -0.05) RPY (180, 0, 180)
LET d{i} = 0.5 * 2 S
MOVE TO a{i} IN d{i}
MOVE BY (0, 10, 0) MM SPEED 0.1
WAIT 0.1 S
REPEAT 2
    MOVE BY (0, 0, -20) MM IN 0.2 S   # down
    MOVE BY (0, 0, 20) MM IN 0.2 S    # and up
END
PRINT "at", a{i}
"""


def generated_program(lines: int) -> str:
    """A valid program of about ``lines`` lines of typical statements."""
    parts = ["MOVE JOINTS (0, 45, -180, 0, -45, 0) IN 2 S"]
    i = 0
    while sum(p.count("\n") + 1 for p in parts) < lines:
        parts.append(BLOCK.format(i=i, y=-0.2 + 0.4 * ((i * 37) % 100) / 100).rstrip("\n"))
        i += 1
    return "\n".join(parts) + "\n"


def parse_and_compile(source: str) -> None:
    program, errors = parse_all(source, "bench.cos")
    assert not errors and program is not None, errors[:3]
    compile_program(program)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 7

    source = generated_program(10_000)
    lines = source.count("\n")
    parse_and_compile(source)  # warm up
    best = median_us(lambda: parse_and_compile(source), repeats=repeats, batch=1) * 1e-6
    print(f"  (a) parse + compile: {lines} lines in {best * 1e3:.0f} ms: "
          f"{lines / best:,.0f} lines/s (median of {repeats})")
    # The baseline in the same run: Lark alone on the same text, LALR with the contextual
    # lexer and the same grammar, building its own tree (no syntax tree, no compiler).
    bare = Lark(_grammar_text(), parser="lalr", lexer="contextual")
    bare.parse(source)
    alone = median_us(lambda: bare.parse(source), repeats=repeats, batch=1) * 1e-6
    print(f"      Lark alone on the same text (its own tree): {lines / alone:,.0f} lines/s; "
          f"parse + compile take {best / alone:.2f} x its time")

    # The same on the example programs as they are written (comments, blank lines, long
    # statements), each parsed and compiled as its own program: the PUMA's (a program for
    # another arm says so, "--robot ARM", in its comments, and is compiled for that arm).
    examples = [text for text in (path.read_text() for path in sorted(SMALL.parent.glob("*.cos")))
                if "--robot" not in text]
    example_lines = sum(text.count("\n") for text in examples)
    ours = median_us(lambda: [parse_and_compile(text) for text in examples], repeats=repeats,
                     batch=1)
    theirs = median_us(lambda: [bare.parse(text) for text in examples], repeats=repeats,
                       batch=1)
    print(f"      the {len(examples)} example programs ({example_lines} lines): parse + compile "
          f"{example_lines / ours * 1e6:,.0f} lines/s, Lark alone "
          f"{example_lines / theirs * 1e6:,.0f} lines/s")

    command = [sys.executable, "-m", "cosmos"]
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([*command, "check", str(SMALL)], check=True, capture_output=True)
        walls.append(time.perf_counter() - start)
    print(f"  (b) cosmos check {SMALL.name}: {statistics.median(walls):.3f} s wall "
          f"(median of {repeats}, process start and imports included)")

    with tempfile.TemporaryDirectory() as tmp:
        trace = Path(tmp) / "trace.csv"
        factors, whole = [], []
        for _ in range(max(2, repeats // 2)):
            start = time.perf_counter()
            result = subprocess.run([*command, "run", str(TWENTY), "--trace", str(trace),
                                     "--stats"], check=True, capture_output=True, text=True)
            wall = time.perf_counter() - start
            found = re.search(r"([0-9.]+) s simulated in ([0-9.]+) s", result.stderr)
            assert found, result.stderr
            simulated, run_wall = float(found[1]), float(found[2])
            factors.append(simulated / run_wall)
            whole.append(simulated / wall)
        print(f"  (c) cosmos run {TWENTY.name} ({simulated:.1f} s of motion, trace on, "
              f"1000 Hz): {statistics.median(factors):.1f}x real time in the run, "
              f"{statistics.median(whole):.1f}x over the whole process")

        print("  (d) cosmos check of 100 000 lines, wall (median of "
              f"{max(2, repeats // 2)}, a new process each; Lark alone on the same text):")
        for name, text in large_programs().items():
            path = Path(tmp) / "large.cos"
            path.write_text(text)
            walls, lark = [], []
            for _ in range(max(2, repeats // 2)):
                start = time.perf_counter()
                subprocess.run([*command, "check", str(path)], capture_output=True)
                walls.append(time.perf_counter() - start)
                start = time.perf_counter()
                try:
                    bare.parse(text)
                except LarkError:
                    pass
                lark.append(time.perf_counter() - start)
            print(f"      {name:<38} {statistics.median(walls):6.2f} s   (Lark alone "
                  f"{statistics.median(lark):5.2f} s)")
    return 0


def large_programs() -> dict[str, str]:
    """Programs of 100 000 lines each, of the kinds that once made `cosmos check` slow."""
    procedures = ["DEFINE p0\n    MOVE BY (0, 0, 0.001)\n    MOVE BY (0, 0, -0.001)\nEND\n"]
    procedures += [f"DEFINE p{k}\n    p{k - 1}\n    p{k - 1}\nEND\n" for k in range(1, 19)]
    head = "".join(procedures) + "p18\nREPEAT 1e15\nEND\nREPEAT 1e5\n    MOVE BY (0, 0.1, 0)\n" \
        "    MOVE BY (0, -0.1, 0)\nEND\n"
    return {
        "WAIT 0, 100 000 times": "WAIT 0\n" * 100_000,
        "the generated program (9 tokens a line)": generated_program(100_000),
        "loops, procedures, then HOME": head + "HOME\n" * (100_000 - head.count("\n")),
        "an unknown name on every line": "MOVE TO nowhere\n" * 100_000,
    }


if __name__ == "__main__":
    sys.exit(main())
