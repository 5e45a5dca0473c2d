"""Real-time factor of the SITL loop: physics + autopilot alone (goal >= 50x) and with the
MAVLink endpoint streaming its default PX4 profiles (goal >= 10x).

    JSBSIM_DEBUG=0 .venv/bin/python bench/sitl_speed.py [--sim-s 10] [--repeats 3]

Each row flies the same hover (armed, taken off to MIS_TAKEOFF_ALT, then measured for ``--sim-s`` simulated
seconds, best of ``--repeats``), unpaced. Real-time factor = simulated seconds / seconds spent, given for the
process's CPU time (the figure the goals are judged on: on a shared machine wall time also counts other
processes' load) and for wall time. The SITL's real-time factor with the camera publishing at 12.5 Hz is printed
by ``bench/render_speed.py`` (one place for renderer figures).
"""

from __future__ import annotations

import argparse
import os
import socket
import time

os.environ.setdefault("JSBSIM_DEBUG", "0")

import numpy as np  # noqa: E402

from configs.world import load_world  # noqa: E402
from sitl.mavlink.link import LinkSpec  # noqa: E402
from sitl.sim import Simulation  # noqa: E402


def airborne(outs: list[LinkSpec] | None, autopilot_hz: float) -> Simulation:
    sim = Simulation(load_world("empty"), outs=outs, autopilot_hz=autopilot_hz)
    sim.run_for(1.0)
    sim.commander.arm(sim.t_s)
    sim.commander.takeoff(sim.t_s)
    sim.run_for(5.0)
    return sim


def time_sim(sim: Simulation, sim_s: float) -> tuple[float, float]:
    """(CPU, wall) real-time factors of ``sim_s`` simulated seconds."""
    c0, t0 = time.process_time(), time.perf_counter()
    sim.run_for(sim_s)
    return sim_s / (time.process_time() - c0), sim_s / (time.perf_counter() - t0)


def breakdown(sim_s: float) -> dict[str, float]:
    """Mean CPU microseconds per physics step spent in each stage (timing wrappers around the real calls, their
    own cost, ~0.3 us a call, subtracted)."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sim = airborne([LinkSpec("127.0.0.1", sink.getsockname()[1], "onboard")], 400.0)
    spent: dict[str, float] = {}
    clock = time.thread_time
    c0 = clock()
    for _ in range(10000):
        clock()
    overhead = (clock() - c0) / 10000

    def wrap(obj: object, attr: str, label: str) -> None:
        fn = getattr(obj, attr)

        def timed(*args, **kwargs):
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[label] = spent.get(label, 0.0) + clock() - t0 - overhead

        setattr(obj, attr, timed)

    stages = ((sim.dynamics, "step", "JSBSim dynamics (QuadDynamics.step)"),
              (sim.sensors, "sample", "sensors (SensorSuite.sample)"),
              (sim.estimator, "update", "estimator (Estimator.update)"),
              (sim.commander, "update", "commander + navigator (Commander.update)"),
              (sim.controller, "update", "controller + mixer (MulticopterController.update)"),
              (sim.controller, "_position_loop", "  of which position/velocity loop"),
              (sim, "poll_mavlink", "MAVLink endpoint (poll, onboard profile)"))
    for obj, attr, label in stages:
        wrap(obj, attr, label)
    steps0 = sim.steps
    t0 = clock()
    sim.run_for(sim_s)
    total = clock() - t0
    n = sim.steps - steps0
    sim.close()
    sink.close()
    out = {label: 1e6 * spent.get(label, 0.0) / n for _, _, label in stages}
    out["total per step (timing wrappers included)"] = 1e6 * total / n
    return out


def physics_only(sim_s: float) -> tuple[float, float]:
    sim = Simulation(load_world("empty"))
    dyn = sim.dynamics
    dyn.set_hold_down(False)
    cmd = np.full(4, 0.6)
    n = int(sim_s / sim.dt_s)
    c0, t0 = time.process_time(), time.perf_counter()
    for _ in range(n):
        dyn.step(cmd)
    return sim_s / (time.process_time() - c0), sim_s / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    sinks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    for s in sinks:
        s.bind(("127.0.0.1", 0))  # bound, never read: the kernel drops what overflows, the sender pays the cost
    outs = [LinkSpec("127.0.0.1", sinks[0].getsockname()[1], "onboard"),
            LinkSpec("127.0.0.1", sinks[1].getsockname()[1], "normal")]
    rows = []

    def best(fn) -> tuple[float, float]:
        runs = [fn() for _ in range(a.repeats)]
        return max(r[0] for r in runs), max(r[1] for r in runs)

    rows.append(("JSBSim physics only (400 Hz)", best(lambda: physics_only(a.sim_s)), None))
    for hz in (400.0, 250.0):
        rows.append((f"physics + sensors + autopilot {hz:.0f} Hz", best(lambda: time_sim(airborne(None, hz), a.sim_s)),
                     50.0))
    for hz in (400.0, 250.0):
        def with_mav() -> tuple[float, float]:
            sim = airborne(outs, hz)
            try:
                return time_sim(sim, a.sim_s)
            finally:
                sim.close()
        rows.append((f"  + MAVLink onboard+normal streams, ap {hz:.0f} Hz", best(with_mav), 10.0))
    for s in sinks:
        s.close()
    print(f"\nSITL real-time factor, {a.sim_s:g} s simulated, best of {a.repeats} (hovering at MIS_TAKEOFF_ALT)\n")
    print(f"| {'configuration':<50} | {'x real time (CPU)':>17} | {'CPU us / step':>13} | {'x real time (wall)':>18} "
          f"| {'goal':>7} |")
    print(f"|{'-' * 52}|{'-' * 19}|{'-' * 15}|{'-' * 20}|{'-' * 9}|")
    for name, (rtf, rtf_wall), goal in rows:
        us = 1e6 / (rtf * 400.0)
        g = f">= {goal:g}x" if goal else ""
        print(f"| {name:<50} | {rtf:>17.1f} | {us:>13.1f} | {rtf_wall:>18.1f} | {g:>7} |")
    print(f"\nload average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs. With the camera publishing at 12.5 Hz "
          "(goal >= 3x): bench/render_speed.py prints that real-time factor.")
    print(f"\nWhere a step's CPU time goes (autopilot 400 Hz, one onboard MAVLink link, {a.sim_s:g} s simulated)\n")
    print(f"| {'stage':<50} | {'us / step':>9} |")
    print(f"|{'-' * 52}|{'-' * 11}|")
    for name, us in breakdown(a.sim_s).items():
        print(f"| {name:<50} | {us:>9.1f} |")


if __name__ == "__main__":
    main()
