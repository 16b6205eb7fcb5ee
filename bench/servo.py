"""Servo benchmark: the cost of one operational-space tick and the closed loop's speed.

Prints, for the PUMA 560 at a non-singular configuration:
  (a) the median time of one full servo tick (EEDPs, control law, Gamma),
  (b) the median time of pinocchio.computeAllTerms measured in the same run, and the ratio,
  (c) the real-time factor (simulated s per wall s) of a closed loop at 1000 Hz, trace on
      and off, for the default integration step and for one step per servo period, in rounds
      interleaved with computeAllTerms (each round runs 3/rounds of the seconds below, so
      (c) simulates three times the seconds in all), and the closed-loop tick as a multiple of
      it,
  (d) the tick with three obstacles active near the arm (every link checked against each)
      against the tick without, measured in the same run, in five interleaved pairs,
  (e) the closed-loop tick (controller and simulator, ServoLoop.tick) with one surface the
      tool is held into (a set-point under it), with PRESS 15 N on it (force control), and
      with one surface 5 cm away (not touching), against the same loop without a surface, in
      nine interleaved rounds; and the servo tick alone (the controller's command) of the loop
      with PRESS against that of the loop without a surface,
  (f) the servo tick on the EEDP approximations (docs/eedp.md, "The approximated tick"): the
      polynomials (k = 3, gravity k = 6, blended) and the look-up table, for a pose task and
      a position task, against the exact tick at the same configuration (inside the
      approximations' domain): in five rounds, each the least time of a batch of each tick
      over batches taken in turn (another process only adds to a batch's time), the median of
      the rounds' ratios.
  (g) for the Franka Panda (7 joints, cosmos.robot.load("panda")): its servo tick (a full pose,
      m = 6, the null space holding POSTURE; and a position, m = 3) and its closed-loop tick
      (ServoLoop.tick with the simulator's step) as multiples of its own computeAllTerms,
      measured in the same run, interleaved (the issue's target: the servo tick <= 4 x).

Medians over repeated batches; the ratio is the figure to compare across machines, since both
sides are measured in the same run on the same (shared, noisy) machine.

    python bench/servo.py [--quick] [--panda]     (--panda: section (g) alone)
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

from cosmos.control import OperationalSpaceController, TaskMode, shapes
from cosmos.control import approximation as A
from cosmos.control import orientation as ori
from cosmos.control.setpoint import SetPoint
from cosmos.eedp_report import GRAVITY_ORDER, load_source, median_us
from cosmos.errors import CosmosError
from cosmos.observers.trace import Trace
from cosmos.plan.trajectory import CartesianLine
from cosmos.robot import Robot, puma560
from cosmos.servo import ServoLoop
from cosmos.session import simulated_loop
from cosmos.sim import Simulator


def closed_loop_rtf(dt: float, seconds: float, trace_dir: Path | None) -> float:
    """Real-time factor of the servo loop running back-and-forth moves for ``seconds``."""
    loop = simulated_loop(1000.0, max_step=dt)
    robot, arm = loop.controller.robot, loop.arm
    pose = arm.tool_pose()
    p0, q0 = pose.translation.copy(), ori.quat_from_matrix(pose.rotation)
    there = CartesianLine(p0, q0, p0 + [0.0, 0.2, -0.1], q0, 1.0).samples(1000.0)
    back = CartesianLine(p0 + [0.0, 0.2, -0.1], q0, p0, q0, 1.0).samples(1000.0)
    rows = np.vstack([there, back])
    trace = Trace(trace_dir / "bench.csv", robot.nv, robot.torque_limit) if trace_dir else None
    if trace:
        loop.observers.append(trace)
    cartesian = loop.setpoint.cartesian
    loop.mode = TaskMode.POSE
    cartesian[:] = rows[0]
    loop.tick()  # warm up (JIT caches load on first call)
    ticks = int(seconds * 1000)
    start = time.perf_counter()
    for k in range(ticks):
        cartesian[:] = rows[k % len(rows)]
        loop.tick()
    if trace:
        trace.close()
    wall = time.perf_counter() - start
    return ticks * 1e-3 / wall


def contact_loop(gap: float | None, press: bool = False) -> ServoLoop:
    """A loop holding the tool (10 cm out, pointing down) with a table ``gap`` [m] below it.

    A negative ``gap`` puts the table above the tool point, the set-point ``2 |gap|`` under
    the table: the tool presses on it (settled for a second before it is timed). None: no
    table. ``press``: the controller presses with 15 N down (PRESS) instead.
    """
    robot = puma560()
    controller, arm = OperationalSpaceController(robot), Simulator(robot)
    for part in (controller, arm):
        part.set_tool((0.0, 0.0, 0.10))
    arm.reset(np.radians([0.0, 45.0, -180.0, 0.0, -45.0, 0.0]))
    loop = ServoLoop(controller, arm)
    pose = arm.tool_pose()
    loop.setpoint.hold(pose.translation, ori.quat_from_matrix(pose.rotation))
    if gap is not None:
        z_table = pose.translation[2] - gap
        arm.add_surface("table", "plane", (0.0, 0.0, z_table))
        if gap < 0.0:
            loop.setpoint.cartesian[2] = z_table + 2.0 * gap
        if press:
            controller.set_press((0.0, 0.0, -1.0), 15.0, 50_000.0, touched=True)
    for _ in range(1000):
        loop.tick()
    if gap is not None and gap < 0.0:
        assert arm.touching() == ["table"], "the bench's tool is not pressing on its table"
    return loop


def loop_command(loop: ServoLoop) -> Callable[[], object]:
    """The servo tick alone of a loop: its controller's command at the arm's state, sensor in."""
    arm, controller, setpoint, mode = loop.arm, loop.controller, loop.setpoint, loop.mode

    def command() -> object:
        return controller.command(arm.q, arm.dq, setpoint, mode, arm.t, arm.force_sensed)

    return command


def approximations(robot: Robot) -> list[tuple[str, A.Approximation]]:
    """The fitted sources of `cosmos eedp fit` if there are, else quick fits of the same kinds.

    A tick's cost depends on the kind, the orders and the blending, not on the nodes or the
    levels: the quick fits (3 x 3 nodes, 3 levels) cost what the defaults do.
    """
    flange = robot.copy()
    flange.set_tool((0.0, 0.0, 0.0))
    out = []
    for kind in ("poly", "table"):
        try:
            source = load_source(kind)
            name = f"{kind} (fitted)"
        except CosmosError:
            source = (A.PolynomialEEDP.fit(flange, 3, 3, gravity_order=GRAVITY_ORDER)
                      if kind == "poly" else A.TableEEDP.fit(flange, 3))
            name = f"{kind} (quick fit)"
        assert source is not None
        out.append((name, source))
    return out


def least_us(calls: dict[str, Callable[[], object]], repeats: int, batch: int
             ) -> dict[str, float]:
    """The least time [us] of one call of each, over ``repeats`` batches of each in turn.

    On a shared machine another process only ever adds to a batch's time, so the least batch
    is the call's own cost; the batches of the calls alternate, so that they are compared
    over the same minutes.
    """
    least = dict.fromkeys(calls, float("inf"))
    for _ in range(repeats):
        for name, call in calls.items():
            start = time.perf_counter()
            for _ in range(batch):
                call()
            least[name] = min(least[name], (time.perf_counter() - start) / batch * 1e6)
    return least


def approximated_ticks(robot: Robot, batch: int, repeats: int) -> None:
    """(f): the tick on each approximation against the exact tick, in interleaved rounds."""
    q = np.radians([10.0, 30.0, -160.0, 20.0, 50.0, 30.0])  # inside the domain
    dq = np.full(robot.nv, 0.1)
    sources = approximations(robot)
    for mode, words in ((TaskMode.POSE, "pose"), (TaskMode.POSITION, "position")):
        exact = OperationalSpaceController(robot)
        placement = robot.tool_placement(q)
        setpoint = SetPoint(robot.nv)
        setpoint.hold(placement.translation + [0.01, 0.0, 0.0],
                      ori.quat_from_matrix(placement.rotation))
        ticks: dict[str, Callable[[], object]] = {
            "exact": lambda c=exact, m=mode, s=setpoint: c.command(q, dq, s, m)}
        for name, source in sources:
            controller = OperationalSpaceController(robot)
            controller.set_source(source)
            ticks[name] = lambda c=controller, m=mode, s=setpoint: c.command(q, dq, s, m)
        for tick in ticks.values():
            tick()
            tick()
        times: dict[str, list[float]] = {name: [] for name in ticks}
        ratios: dict[str, list[float]] = {name: [] for name, _ in sources}
        for _ in range(5):
            least = least_us(ticks, 4 * repeats, batch // 4)
            for name in ticks:
                times[name].append(least[name])
            for name in ratios:
                ratios[name].append(times[name][-1] / times["exact"][-1])
        exact_us = statistics.median(times["exact"])
        print(f"  (f) servo tick on the EEDP approximations, {words} task (m = "
              f"{6 if mode is TaskMode.POSE else 3}), exact {exact_us:.2f} us:")
        for name, _ in sources:
            r = ratios[name]
            print(f"      {name:18s} {statistics.median(times[name]):8.2f} us   ratio  "
                  f"{statistics.median(r):5.2f} x the exact tick (median of 5 rounds' ratios, "
                  f"{min(r):.2f}-{max(r):.2f})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    parser.add_argument("--panda", action="store_true", help="the Panda's section (g) alone")
    args = parser.parse_args(argv)
    batch, repeats, seconds = (500, 5, 2.0) if args.quick else (2000, 15, 10.0)
    if args.panda:
        return panda_tick(batch, repeats)

    robot = puma560()
    controller = OperationalSpaceController(robot)
    arm = Simulator(robot)
    loop = ServoLoop(controller, arm)
    pose = arm.tool_pose()
    loop.setpoint.hold(pose.translation + [0.01, 0.0, 0.0], ori.quat_from_matrix(pose.rotation))
    q = robot.posture("home") + 0.05
    dq = np.full(robot.nv, 0.1)
    model, data = controller.eedp.model, controller.eedp.data
    setpoint = loop.setpoint

    def tick() -> None:
        controller.command(q, dq, setpoint, TaskMode.POSE)

    def position_tick() -> None:
        controller.command(q, dq, setpoint, TaskMode.POSITION)

    def all_terms() -> None:
        pin.computeAllTerms(model, data, q, dq)

    tick()
    position_tick()
    # Interleave the measurements so that machine noise hits both alike.
    t_all, t_tick, t_pos = [], [], []
    for _ in range(3):
        t_all.append(median_us(all_terms, repeats=repeats, batch=batch))
        t_tick.append(median_us(tick, repeats=repeats, batch=batch))
        t_pos.append(median_us(position_tick, repeats=repeats, batch=batch))
    cat, full, pos = statistics.median(t_all), statistics.median(t_tick), statistics.median(t_pos)
    print("PUMA 560, one servo tick (EEDPs Lambda, mu, p; F_m; F = Lambda F_m + mu - p; Gamma)")
    print(f"  (b) pinocchio.computeAllTerms      {cat:8.2f} us")
    print(f"  (a) servo tick, full pose (m = 6)  {full:8.2f} us   ratio {full / cat:5.2f} x")
    print(f"      servo tick, position (m = 3)   {pos:8.2f} us   ratio {pos / cat:5.2f} x")
    approximated_ticks(robot, batch, repeats)
    avoiding = OperationalSpaceController(robot)
    for name, row in [  # about the arm near home: the hand, the forearm, the elbow
        ("ball", shapes.obstacle_row("sphere", (0.66, -0.12, 0.58), radius=0.05)),
        ("post", shapes.obstacle_row("cylinder", (0.45, -0.30, 0.0), radius=0.04, length=1.2)),
        ("crate", shapes.obstacle_row("box", (0.25, -0.05, 1.12), size=(0.1, 0.1, 0.1))),
    ]:
        avoiding.obstacles.add(name, row)

    def avoiding_tick() -> None:
        avoiding.command(q, dq, setpoint, TaskMode.POSE)

    avoiding_tick()
    near = int(np.sum(avoiding.clearances[:, :3] < 0.10))
    # In pairs, the ratio taken in each (a slow minute slows both sides of a pair alike).
    t_plain, t_avoid, pair_ratios = [], [], []
    for _ in range(5):
        t_plain.append(median_us(tick, repeats=repeats, batch=batch))
        t_avoid.append(median_us(avoiding_tick, repeats=repeats, batch=batch))
        pair_ratios.append(t_avoid[-1] / t_plain[-1])
    plain, avoid = statistics.median(t_plain), statistics.median(t_avoid)
    print(f"  (d) servo tick, three obstacles      {avoid:8.2f} us   ratio  "
          f"{statistics.median(pair_ratios):5.2f} x the tick without ({plain:.2f} us; median of "
          f"5 pairs' ratios, {min(pair_ratios):.2f}-{max(pair_ratios):.2f}); {near} of the "
          f"{avoiding.clearances.shape[0] * 3} link-obstacle pairs within the margin")
    loops = {name: contact_loop(gap, press) for name, gap, press in
             (("plain", None, False), ("contact", -0.002, False), ("apart", 0.05, False),
              ("press", -0.002, True))}
    assert abs(loops["press"].arm.contact_force[2] - 15.0) < 0.5, "PRESS did not settle"
    times: dict[str, list[float]] = {name: [] for name in loops}
    contact_ratios: dict[str, list[float]] = {"contact": [], "apart": [], "press": []}
    commands = {name: loop_command(loops[name]) for name in ("plain", "press")}
    t_command: dict[str, list[float]] = {name: [] for name in commands}
    press_ratios: list[float] = []
    rounds_e = 9
    for _ in range(rounds_e):
        for name, each in loops.items():
            times[name].append(median_us(each.tick, repeats=repeats, batch=batch))
        for name in contact_ratios:
            contact_ratios[name].append(times[name][-1] / times["plain"][-1])
        for name, command in commands.items():
            t_command[name].append(median_us(command, repeats=repeats, batch=batch))
        press_ratios.append(t_command["press"][-1] / t_command["plain"][-1])
    plain_loop = statistics.median(times["plain"])
    print(f"  (e) closed-loop tick (ServoLoop.tick: controller and simulator), "
          f"{plain_loop:.2f} us without a surface:")
    for name, words in (("contact", "one surface, in contact (held in) "),
                        ("press", "one surface, PRESS 15 N on it    "),
                        ("apart", "one surface, not touching (5 cm)  ")):
        ratios_e = contact_ratios[name]
        print(f"      {words} {statistics.median(times[name]):8.2f} us   ratio  "
              f"{statistics.median(ratios_e):5.2f} x (median of {rounds_e} rounds' ratios, "
              f"{min(ratios_e):.2f}-{max(ratios_e):.2f})")
    print(f"      the servo tick alone (controller.command), PRESS 15 N on it "
          f"{statistics.median(t_command['press']):6.2f} us   ratio  "
          f"{statistics.median(press_ratios):5.2f} x the same loop's without a surface "
          f"({statistics.median(t_command['plain']):.2f} us; {min(press_ratios):.2f}-"
          f"{max(press_ratios):.2f})")
    # The closed loops in rounds, each beside a measurement of computeAllTerms, so that a
    # slow minute slows both sides of each round's ratio alike.
    rounds = 3 if args.quick else 7
    configs = [(dt, traced) for dt in (5e-4, 1e-3) for traced in (False, True)]
    factors: dict[tuple[float, bool], list[float]] = {c: [] for c in configs}
    ratios: dict[tuple[float, bool], list[float]] = {c: [] for c in configs}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(rounds):
            base = median_us(all_terms, repeats=repeats, batch=batch)
            for dt, traced in configs:
                rtf = closed_loop_rtf(dt, seconds / rounds * 3, Path(tmp) if traced else None)
                factors[dt, traced].append(rtf)
                ratios[dt, traced].append(1e3 / rtf / base)
    print(f"  (c) closed loop at 1000 Hz, real-time factor (simulated s / wall s), median of "
          f"{rounds} rounds; the closed-loop tick as a multiple of computeAllTerms in its round:")
    for dt in (5e-4, 1e-3):
        plain, traced = (statistics.median(factors[dt, t]) for t in (False, True))
        ratio, ratio_traced = (statistics.median(ratios[dt, t]) for t in (False, True))
        print(f"      integration step {dt * 1e3:.1f} ms ({round(1e-3 / dt)} per tick): "
              f"{plain:6.1f} x ({ratio:4.1f} x computeAllTerms)   with trace {traced:6.1f} x "
              f"({ratio_traced:4.1f} x)")
    print(f"      40 x real time is a 25 us closed-loop tick: {25.0 / cat:4.1f} x computeAllTerms "
          f"at this run's {cat:.2f} us; at the issue's reference speed (6 x computeAllTerms "
          f"'about 15 us', so 2.5 us) it is 10.0 x")
    return panda_tick(batch, repeats)


def panda_tick(batch: int, repeats: int) -> int:
    """(g) The Panda's servo and closed-loop ticks as multiples of its own computeAllTerms."""
    from cosmos.robot import load

    robot = load("panda")
    controller = OperationalSpaceController(robot)
    home = robot.posture("home")
    arm = Simulator(robot, q0=home)
    loop = ServoLoop(controller, arm)
    pose = arm.tool_pose()
    loop.setpoint.hold(pose.translation + [0.01, 0.0, 0.0], ori.quat_from_matrix(pose.rotation))
    controller.set_posture(home)
    q = home + 0.05
    dq = np.full(robot.nv, 0.1)
    model, data = controller.eedp.model, controller.eedp.data
    setpoint = loop.setpoint

    def tick() -> None:
        controller.command(q, dq, setpoint, TaskMode.POSE)

    def position_tick() -> None:
        controller.command(q, dq, setpoint, TaskMode.POSITION)

    def all_terms() -> None:
        pin.computeAllTerms(model, data, q, dq)

    for fn in (tick, position_tick, loop.tick):
        fn()
    times: dict[str, list[float]] = {"all": [], "pose": [], "position": [], "loop": []}
    ratios: dict[str, list[float]] = {"pose": [], "position": [], "loop": []}
    rounds = 5
    for _ in range(rounds):  # interleaved, the ratio taken in each round
        for name, fn in (("all", all_terms), ("pose", tick), ("position", position_tick),
                         ("loop", loop.tick)):
            times[name].append(median_us(fn, repeats=repeats, batch=batch))
        for name in ratios:
            ratios[name].append(times[name][-1] / times["all"][-1])
    cat = statistics.median(times["all"])
    print(f"  (g) Franka Panda (n = 7), median of {rounds} interleaved rounds' ratios:")
    print(f"      pinocchio.computeAllTerms (n = 7)            {cat:8.2f} us")
    for name, words in (("pose", "servo tick, full pose (m = 6, null space)"),
                        ("position", "servo tick, position (m = 3, null space)"),
                        ("loop", "closed-loop tick (ServoLoop.tick, simulator)")):
        each = ratios[name]
        print(f"      {words:44s} {statistics.median(times[name]):8.2f} us   ratio "
              f"{statistics.median(each):5.2f} x ({min(each):.2f}-{max(each):.2f})")
    print("      (the issue's target: the servo tick <= 4 x computeAllTerms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
