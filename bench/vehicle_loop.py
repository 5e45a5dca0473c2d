"""Vehicle core figures: per-stage speed of one 400 Hz step and closed-loop step responses.

    JSBSIM_DEBUG=0 .venv/bin/python bench/vehicle_loop.py [--steps 8000] [--repeats 3] [--no-response]

Speed: the stack of :class:`harness.vehicle_loop.Loop` (QuadDynamics + SensorSuite + Estimator +
MulticopterController, zero-noise sensors, hovering), timed per stage with CPU time (the shared 2-core machine
makes wall time swing) and wall time, best of ``--repeats``. Response: takeoff to 3 m, then each step from hover,
measured on the simulator's truth.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("JSBSIM_DEBUG", "0")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from harness.vehicle_loop import DT, EATT, EPOS, HOVER_Z, PITCH, ROLL, TILT, YAW, T, X, Z, Loop, hold  # noqa: E402
from sitl.autopilot.types import AttitudeSetpoint  # noqa: E402
from sitl.dynamics.rotation import quat_from_euler  # noqa: E402


def speed(steps: int, repeats: int) -> None:
    best: dict[str, float] = {}
    wall_best = math.inf
    for _ in range(repeats):
        loop = Loop()
        loop.take_off(duration_s=3.0)
        d, ss, est, ctl, e, sp = loop.dyn, loop.sensors, loop.est, loop.ctl, loop.e, hold()
        acc = dict(dyn=0.0, sens=0.0, est=0.0, ctl=0.0)
        w0 = time.perf_counter()
        for _ in range(steps):
            a = time.process_time()
            out = ctl.update(e, sp, DT)
            b = time.process_time()
            s = d.step(out.motor_cmd_norm)
            c = time.process_time()
            f = ss.sample(s)
            g = time.process_time()
            e = est.update(f, s.t_s)
            h = time.process_time()
            acc["ctl"] += b - a
            acc["dyn"] += c - b
            acc["sens"] += g - c
            acc["est"] += h - g
        wall_best = min(wall_best, time.perf_counter() - w0)
        for k, v in acc.items():
            best[k] = min(best.get(k, math.inf), v)
    print(f"speed, {steps} steps at 400 Hz, best of {repeats} (CPU time per step)")
    print(f"{'stage':34s} {'us/step':>8s} {'steps/s':>9s} {'x realtime':>10s}")
    rows = [("QuadDynamics.step", best["dyn"]), ("SensorSuite.sample", best["sens"]),
            ("Estimator.update", best["est"]), ("MulticopterController.update", best["ctl"])]
    total = 0.0
    for name, v in rows:
        total += v
        us = v / steps * 1e6
        print(f"{name:34s} {us:8.1f} {1e6 / us:9.0f} {1e6 / us / 400:10.1f}")
    us = total / steps * 1e6
    print(f"{'all four (CPU)':34s} {us:8.1f} {1e6 / us:9.0f} {1e6 / us / 400:10.1f}")
    us = wall_best / steps * 1e6
    print(f"{'all four (wall, incl. timers)':34s} {us:8.1f} {1e6 / us:9.0f} {1e6 / us / 400:10.1f}")


def response() -> None:
    print("\nclosed-loop responses (zero-noise sensors, truth)")
    print(f"{'case':28s} {'figure':52s}")
    loop = Loop()
    log = loop.take_off()
    print(f"{'takeoff to 3 m':28s} z at 8 s {log[-1, Z]:.3f} m, max tilt {math.degrees(log[:, TILT].max()):.2f} deg")
    log = loop.run(hold(), 10.0)
    print(f"{'hover 10 s':28s} max |z err| {np.abs(log[:, Z] - HOVER_Z).max() * 1000:.1f} mm")
    log = loop.run(hold(z=HOVER_Z - 1.0), 6.0)
    t = log[:, T] - log[0, T]
    err = np.abs(log[:, Z] - (HOVER_Z - 1.0))
    settle = t[np.where(err > 0.05)[0][-1]] if np.any(err > 0.05) else 0.0
    over = max(0.0, (HOVER_Z - 1.0) - log[:, Z].min())
    print(f"{'altitude step 1 m':28s} overshoot {over * 100:.1f} %, settled to 5 cm at {settle:.2f} s")
    loop = Loop()
    loop.take_off()
    log = loop.run(hold(x=5.0), 8.0)
    t = log[:, T] - log[0, T]
    err = np.abs(log[:, X] - 5.0)
    settle = t[np.where(err > 0.25)[0][-1]]
    print(f"{'position step 5 m':28s} overshoot {(log[:, X].max() - 5) / 5 * 100:.1f} %, 5 % band at {settle:.2f} s,"
          f" max tilt {math.degrees(log[:, TILT].max()):.1f} deg")
    print(f"{'estimator in that step':28s} max position error {log[:, EPOS].max() * 1000:.2f} mm, max attitude error "
          f"{math.degrees(log[:, EATT].max()):.4f} deg")
    loop = Loop()
    loop.take_off()
    log = loop.run(hold(x=30.0, y=40.0), 20.0)
    print(f"{'position step 50 m':28s} max speed {np.hypot(log[:, 4], log[:, 5]).max():.2f} m/s "
          f"(MPC_XY_VEL_MAX {loop.params.get('MPC_XY_VEL_MAX'):g}), final error "
          f"{math.hypot(log[-1, X] - 30, log[-1, 2] - 40):.3f} m")
    loop = Loop()
    loop.take_off()
    log = loop.run(hold(yaw=math.pi / 2), 6.0)
    t = log[:, T] - log[0, T]
    err = np.abs(log[:, YAW] - math.pi / 2)
    print(f"{'yaw step 90 deg':28s} overshoot {(log[:, YAW].max() - math.pi / 2) / (math.pi / 2) * 100:.1f} %,"
          f" within 2 deg from {t[np.where(err > math.radians(2.0))[0][-1]]:.2f} s")
    loop = Loop(sensors="default", seed=4)
    loop.take_off(duration_s=10.0)
    log = loop.run(hold(), 20.0)
    print(f"{'hover 20 s, default noise':28s} tilt mean {math.degrees(log[:, TILT].mean()):.2f} / max "
          f"{math.degrees(log[:, TILT].max()):.2f} deg, |xy| max {np.hypot(log[:, X], log[:, 2]).max():.3f} m, "
          f"|z err| max {np.abs(log[:, Z] - HOVER_Z).max():.3f} m, estimator max {log[:, EPOS].max():.3f} m / "
          f"{math.degrees(log[:, EATT].max()):.2f} deg")
    loop = Loop()
    loop.take_off()
    r = math.radians(10.0)
    log = loop.run(AttitudeSetpoint(q_wxyz=quat_from_euler(r, 0, 0), thrust_norm=loop.ctl.hover_thrust / math.cos(r)),
                   1.0)
    t = log[:, T] - log[0, T]
    i = int(np.argmax(np.abs(log[:, ROLL] - r) < math.radians(1.0)))
    print(f"{'attitude step 10 deg roll':28s} within 1 deg at {t[i]:.3f} s, peak {math.degrees(log[:, ROLL].max()):.2f}"
          f" deg, max |pitch| {math.degrees(np.abs(log[:, PITCH]).max()):.2f} deg")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=8000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-response", action="store_true")
    a = ap.parse_args()
    speed(a.steps, a.repeats)
    if not a.no_response:
        response()


if __name__ == "__main__":
    main()
