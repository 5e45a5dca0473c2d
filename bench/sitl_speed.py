"""Real-time factor of the SITL loop (issue 2 item 10): physics + autopilot alone (goal >= 50x) and with the
MAVLink endpoint streaming its default PX4 profiles (goal >= 10x).

    JSBSIM_DEBUG=0 .venv/bin/python bench/sitl_speed.py [--sim-s 10] [--repeats 3]

Each row flies the same hover (armed, taken off to MIS_TAKEOFF_ALT, then measured for ``--sim-s`` simulated
seconds, best of ``--repeats``). Real-time factor = simulated seconds / wall seconds, unpaced.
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


def time_sim(sim: Simulation, sim_s: float) -> float:
    t0 = time.perf_counter()
    sim.run_for(sim_s)
    return sim_s / (time.perf_counter() - t0)


def breakdown(sim_s: float) -> dict[str, float]:
    """Mean microseconds per physics step spent in each stage (timing wrappers around the real calls)."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sim = airborne([LinkSpec("127.0.0.1", sink.getsockname()[1], "onboard")], 400.0)
    spent: dict[str, float] = {}

    def wrap(obj: object, attr: str, label: str) -> None:
        fn = getattr(obj, attr)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[label] = spent.get(label, 0.0) + time.perf_counter() - t0

        setattr(obj, attr, timed)

    for obj, attr, label in ((sim.dynamics, "step", "JSBSim dynamics (QuadDynamics.step)"),
                             (sim.sensors, "sample", "sensors (SensorSuite.sample)"),
                             (sim.estimator, "update", "estimator (Estimator.update)"),
                             (sim.commander, "update", "commander + navigator (Commander.update)"),
                             (sim.controller, "update", "controller + mixer (MulticopterController.update)"),
                             (sim, "poll_mavlink", "MAVLink endpoint (poll, onboard profile)")):
        wrap(obj, attr, label)
    steps0 = sim.steps
    t0 = time.perf_counter()
    sim.run_for(sim_s)
    total = time.perf_counter() - t0
    n = sim.steps - steps0
    sim.close()
    sink.close()
    out = {k: 1e6 * v / n for k, v in spent.items()}
    out["total per step"] = 1e6 * total / n
    return out


def physics_only(sim_s: float) -> float:
    sim = Simulation(load_world("empty"))
    dyn = sim.dynamics
    dyn.set_hold_down(False)
    cmd = np.full(4, 0.6)
    n = int(sim_s / sim.dt_s)
    t0 = time.perf_counter()
    for _ in range(n):
        dyn.step(cmd)
    return sim_s / (time.perf_counter() - t0)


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

    def best(fn) -> float:
        return max(fn() for _ in range(a.repeats))

    rows.append(("JSBSim physics only (400 Hz)", best(lambda: physics_only(a.sim_s)), None))
    for hz in (400.0, 250.0):
        rows.append((f"physics + sensors + autopilot {hz:.0f} Hz", best(lambda: time_sim(airborne(None, hz), a.sim_s)),
                     50.0))
    for hz in (400.0, 250.0):
        def with_mav() -> float:
            sim = airborne(outs, hz)
            try:
                return time_sim(sim, a.sim_s)
            finally:
                sim.close()
        rows.append((f"  + MAVLink onboard+normal streams, ap {hz:.0f} Hz", best(with_mav), 10.0))
    for s in sinks:
        s.close()
    print(f"\nSITL real-time factor, {a.sim_s:g} s simulated, best of {a.repeats} (hovering at MIS_TAKEOFF_ALT)\n")
    print(f"| {'configuration':<50} | {'x real time':>11} | {'us / step':>9} | {'goal':>6} |")
    print(f"|{'-' * 52}|{'-' * 13}|{'-' * 11}|{'-' * 8}|")
    for name, rtf, goal in rows:
        us = 1e6 / (rtf * 400.0)
        g = f">= {goal:g}x" if goal else ""
        print(f"| {name:<50} | {rtf:>11.1f} | {us:>9.1f} | {g:>6} |")
    print(f"\nWhere a step's time goes (autopilot 400 Hz, one onboard MAVLink link, {a.sim_s:g} s simulated)\n")
    print(f"| {'stage':<50} | {'us / step':>9} |")
    print(f"|{'-' * 52}|{'-' * 11}|")
    for name, us in breakdown(a.sim_s).items():
        print(f"| {name:<50} | {us:>9.1f} |")


if __name__ == "__main__":
    main()
