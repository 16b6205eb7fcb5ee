"""View benchmark: what streaming the 3D view costs the servo.

The same closed-loop run (a program of 10 s: a move past a post while a ball is shifted
overhead, compliance in a plane, two pushes, two moves) is run through the interpreter at
1000 Hz, as ``cosmos run`` runs it, in these set-ups:

  headless         no view
  view             the View serving (30 frames per simulated second), no browser connected
  view + browser   the same, with a headless Chromium showing the page (SwiftShader WebGL:
                   the browser renders in software, on the same 2 cores)
  record           the View recording only (30 frames per simulated second, no server)

(a) pacing off: the servo throughput [ticks per wall second] and the servo thread's CPU time
    per tick [us] (which leaves out what the server, the browser and the machine's other
    load take from it while the servo waits for a core), with their ratios to headless;
    and the share of each tick spent in View.on_tick, timed in separate runs;
(b) in real time (``--realtime``, which ``--view`` implies): the servo thread's CPU time per
    tick [us] (the pacer's sleeps take none), with its ratio to headless.

Medians over runs, interleaved round by round since the machine is noisy. The target: within
20 % of headless. Also prints the size of the recording.

    python bench/view.py [--quick] [--no-browser]
"""

from __future__ import annotations

import argparse
import io
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from cosmos.interp.interpreter import Interpreter
from cosmos.lang.compiler import compile_source
from cosmos.observers.progress import RealTimePacer
from cosmos.observers.view import View
from cosmos.session import simulated_loop

PROGRAM = """\
AVOID CYLINDER post BASE (0.55, 0, 0) AXIS (0, 0, 1) RADIUS 0.04 LENGTH 0.8
AVOID SPHERE ball CENTER (0.10, -0.60, 1.30) RADIUS 0.05 MARGIN 0.10
SHIFT ball TO (0.10, 0.60, 1.30) IN 9 S
MOVE TO (0.45, 0.25, 0.45) IN 2 S
COMPLY IN PLANE THROUGH HERE NORMAL (0, 0, 1)
PUSH (10, 0, 0) N FOR 1.5 S
PUSH (0, -10, 0) N FOR 1.5 S
STIFF
MOVE TO (0.45, 0.25, 0.55) IN 2 S
WAIT 1 S
MOVE TO (0.45, 0.30, 0.45) IN 2 S
"""
CHROMIUM_ARGS = ["--headless=new", "--no-sandbox", "--use-angle=swiftshader",
                 "--enable-unsafe-swiftshader", "--disable-background-networking",
                 "--disable-component-update", "--no-first-run", "--disable-sync"]


class Timed:
    """An observer that times another one (thread CPU time)."""

    def __init__(self, inner: View) -> None:
        self.inner = inner
        self.seconds = 0.0

    def on_tick(self, loop) -> None:
        start = time.thread_time()
        self.inner.on_tick(loop)
        self.seconds += time.thread_time() - start


def run_once(plan, mode: str, tmp: Path, *, browser=None, realtime: bool = False,
             timed: bool = False) -> dict[str, float]:
    """One run of ``plan``: its rate, its servo CPU time per tick, the view's share, the size."""
    loop = simulated_loop(1000.0)
    view = page = timer = None
    if mode != "headless":
        record = tmp / "bench.html" if mode == "record" else None
        view = View(loop.controller.robot, serve=mode != "record", record=record)
        timer = Timed(view) if timed else None
        loop.observers.append(timer or view)
        if mode == "view + browser":
            page = browser.new_page(viewport={"width": 960, "height": 640})
            page.goto(view.url)
            if not view.wait_for_browser(20.0):
                raise RuntimeError("the browser did not open the view's page")
    if realtime:
        loop.observers.append(RealTimePacer())
    interpreter = Interpreter(loop, stdout=io.StringIO())
    wall, cpu = time.perf_counter(), time.thread_time()
    interpreter.run(plan)
    wall, cpu = time.perf_counter() - wall, time.thread_time() - cpu
    result = {"rate": loop.ticks / wall, "cpu": cpu / loop.ticks * 1e6,
              "share": timer.seconds / cpu if timer else 0.0, "size": 0.0}
    if view is not None:
        view.close()
        if view.record is not None:
            result["size"] = view.record.stat().st_size
    if page is not None:
        page.close()
    return result


def medians(samples: dict[str, list[dict[str, float]]], key: str) -> dict[str, float]:
    return {mode: statistics.median(s[key] for s in runs) for mode, runs in samples.items()
            if runs}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer runs (a smoke run)")
    parser.add_argument("--no-browser", action="store_true", help="leave out the browser runs")
    args = parser.parse_args(argv)
    rounds, realtime_rounds = (2, 1) if args.quick else (9, 3)
    plan = compile_source(PROGRAM, "bench_view.cos")
    modes = ["headless", "view", "record"]
    playwright = browser = None
    chromium = shutil.which("chromium")
    if not args.no_browser and chromium:
        from playwright.sync_api import sync_playwright

        playwright = sync_playwright().start()
        browser = playwright.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        modes.insert(2, "view + browser")
    elif not args.no_browser:
        print("(no chromium on this machine: the runs with a browser are left out)")
    unpaced: dict[str, list[dict[str, float]]] = {m: [] for m in modes}
    shares: dict[str, list[dict[str, float]]] = {m: [] for m in modes if m != "headless"}
    paced: dict[str, list[dict[str, float]]] = {m: [] for m in modes if m != "record"}
    try:
        with tempfile.TemporaryDirectory() as folder:
            tmp = Path(folder)
            run_once(plan, "view", tmp)  # warm up: compiled kernels, caches
            for _ in range(rounds):
                for mode in modes:
                    unpaced[mode].append(run_once(plan, mode, tmp, browser=browser))
            for _ in range(max(1, rounds // 3)):
                for mode in shares:
                    shares[mode].append(run_once(plan, mode, tmp, browser=browser, timed=True))
            for _ in range(realtime_rounds):
                for mode in paced:
                    paced[mode].append(run_once(plan, mode, tmp, browser=browser,
                                                realtime=True))
    finally:
        if browser is not None:
            browser.close()
        if playwright is not None:
            playwright.stop()
    ticks = round(plan.motion_time * 1000)
    rate, cpu = medians(unpaced, "rate"), medians(unpaced, "cpu")
    share = medians(shares, "share")
    print(f"View streaming cost: closed loop at 1000 Hz, {ticks} ticks ({plan.motion_time:.0f} s "
          f"simulated), medians of {rounds} interleaved runs")
    print("  (a) pacing off    ticks / wall s  ratio   servo CPU / tick  ratio   in View.on_tick")
    for mode in modes:
        in_view = f"{share[mode]:6.1%}" if mode in share else "     -"
        print(f"      {mode:<16s} {rate[mode]:9,.0f}  {rate[mode] / rate['headless']:6.2f}"
              f"   {cpu[mode]:10.1f} us  {cpu[mode] / cpu['headless']:6.2f}   {in_view}")
    cpu = medians(paced, "cpu")
    print(f"  (b) real time (median of {realtime_rounds})        servo CPU / tick  ratio")
    for mode in paced:
        print(f"      {mode:<16s}                  {cpu[mode]:10.1f} us  "
              f"{cpu[mode] / cpu['headless']:6.2f}")
    size = max(s["size"] for s in unpaced["record"])
    print(f"  recording of the run: {size / 1e6:.2f} MB for {plan.motion_time:.0f} s simulated "
          f"(30 frames per simulated second)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
