"""Planning and control timing: the QP for 10 segments (goal p99 <= 2 ms) and one controller step (goal <= 50 us).

    .venv/bin/python bench/control_speed.py [--runs 500] [--steps 20000]

Prints one table (milliseconds for the planner, microseconds for the controllers): wall-clock p50, p99 and max
over the runs, and the same calls' thread CPU time p50 and p99 (CPU time leaves out the time other processes held
the core, so on a shared machine it is the figure closest to an idle machine's wall time). Inputs: 16 random 10-segment paths (segments of 2-8 m) with the segment times the planner's timing law chose
(default config), velocity and acceleration bounds at the sample points as configured (inactive there, as the
timing law intends), and the same with the horizontal acceleration limit at 95 % of each unbounded plan's peak
(bounds active); the controller steps along the sampled S-curve reference
with a perturbed state. The machine's load shows in p99/max: run it on an idle machine for figures to quote.
"""

from __future__ import annotations

import argparse
import gc
import os
import platform
import time
from dataclasses import replace

import numpy as np

from companion.control.config import load_control_config
from companion.control.geometric import GeometricController
from companion.control.hover_thrust import make_hover_thrust_estimator
from companion.control.pid import HoverPid
from companion.planning.planner import plan_trajectory, segment_peaks
from companion.planning.faults import PlanningError
from companion.planning.qp import solve_min_accel
from companion.planning.reference import sample


def _stats(samples: tuple[np.ndarray, np.ndarray], scale: float) -> list[float]:
    wall, cpu = (np.asarray(a) * scale for a in samples)
    return [float(np.percentile(wall, 50)), float(np.percentile(wall, 99)), float(wall.max()),
            float(np.percentile(cpu, 50)), float(np.percentile(cpu, 99))]


def _time(fn, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Wall time (perf_counter) and this thread's CPU time (thread_time: excludes time preempted by others)."""
    wall, cpu = np.empty(n), np.empty(n)
    for i in range(n):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        fn(i)
        wall[i] = time.perf_counter() - t0
        cpu[i] = time.thread_time() - c0
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=500, help="QP solves per row")
    ap.add_argument("--steps", type=int, default=20000, help="controller steps per row")
    args = ap.parse_args()
    cfg = load_control_config()
    params = cfg.planning.to_params()
    rng = np.random.default_rng(0)
    cases = []
    for _ in range(16):
        d = rng.uniform(2.0, 8.0, size=10)
        dirs = rng.normal(size=(10, 3)) * [1.0, 1.0, 0.3]
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        pts = np.vstack([np.zeros(3), np.cumsum(dirs * d[:, None], axis=0)]) + [0, 0, -10.0]
        cases.append((pts, plan_trajectory(pts, params).trajectory.segment_times_s))
    rows = []
    gc.disable()
    try:
        # a case where bounds act: horizontal acceleration limit just under the unbounded plan's peak (the first of
        # 95, 97, 99 % that both variants solve with these segment times; cases with none are left out)
        tight = []
        for pts, times in cases:
            peak = segment_peaks(solve_min_accel(pts, times, osqp=params.osqp))[2].max()
            for f in (0.95, 0.97, 0.99):
                b = replace(params.bounds, a_max_xy_mps2=f * float(peak))
                try:
                    solve_min_accel(pts, times, bounds=b, osqp=params.osqp)
                    solve_min_accel(pts, times, bounds=b, osqp=params.osqp, lazy_bounds=False)
                    tight.append((pts, times, b))
                    break
                except PlanningError:
                    continue
        variants = (
            ("QP 10 segments, bounds, lazy rows (default)", lambda i: dict(bounds=params.bounds)),
            ("QP 10 segments, bounds, all rows at once", lambda i: dict(bounds=params.bounds, lazy_bounds=False)),
            ("QP 10 segments, bounds active, lazy rows", None),
            ("QP 10 segments, bounds active, all rows", None),
            ("QP 10 segments, no bounds", lambda i: dict(bounds=None)),
        )
        for name, kw in variants:
            if kw is None:  # the bounds-active cases
                lazy = "lazy" in name

                def run(i, lazy=lazy):
                    pts, times, b = tight[i % len(tight)]
                    solve_min_accel(pts, times, bounds=b, osqp=params.osqp, lazy_bounds=lazy)

                name = f"{name} ({len(tight)} cases)"
            else:
                def run(i, kw=kw):
                    solve_min_accel(*cases[i % 16], osqp=params.osqp, **kw(i))

            _time(run, 20)  # warm-up
            rows.append((name, "ms", _stats(_time(run, args.runs), 1e3), "p99 <= 2 ms"))
        t = _time(lambda i: plan_trajectory(cases[i % 16][0], params), max(args.runs // 5, 20))
        rows.append(("plan_trajectory 10 segments (timing law + QP)", "ms", _stats(t, 1e3), "-"))

        x = np.linspace(0.0, 20.0, 6)
        curve = np.stack([x, 3.0 * np.sin(2 * np.pi * x / 20.0), np.full(6, -5.0)], axis=1)
        traj = plan_trajectory(curve, params).trajectory
        tt = np.linspace(0.0, traj.duration_s, 256)
        refs = [sample(traj, t) for t in tt]
        states = [(r.pos_ned_m + rng.normal(size=3) * 0.05, r.vel_ned_mps + rng.normal(size=3) * 0.05,
                   np.array([0.999, 0.01, -0.02, 0.03]) / np.linalg.norm([0.999, 0.01, -0.02, 0.03])) for r in refs]
        for output in ("attitude", "position"):
            ctrl = GeometricController(cfg.control.model_copy(update={"output": output}),
                                       make_hover_thrust_estimator(cfg))

            def step(i, ctrl=ctrl):
                p, v, q = states[i % 256]
                ctrl.step(p, v, q, refs[i % 256], 0.0, 0.02, 0.0, -9.8)

            _time(step, 500)  # warm-up
            rows.append((f"geometric step, {output} output", "us", _stats(_time(step, args.steps), 1e6), "<= 50 us"))
        pid = HoverPid(cfg.hover_pid, cfg.control, make_hover_thrust_estimator(cfg))

        def pid_step(i):
            p, v, q = states[i % 256]
            pid.step(p, v, q, curve[0], 0.0, 0.02, -9.8)

        _time(pid_step, 500)
        rows.append(("hover PID step, attitude output", "us", _stats(_time(pid_step, args.steps), 1e6), "-"))
        t = _time(lambda i: sample(traj, tt[i % 256]), args.steps)
        rows.append(("reference sample()", "us", _stats(t, 1e6), "-"))
    finally:
        gc.enable()

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"# control_speed: python {platform.python_version()}, {os.cpu_count()} CPUs, load average {load:.2f}")
    print(f"{'what':<58} {'unit':>4} {'wall p50':>9} {'wall p99':>9} {'wall max':>9} {'cpu p50':>9} {'cpu p99':>9}"
          "  goal")
    for name, unit, (p50, p99, mx, c50, c99), goal in rows:
        print(f"{name:<58} {unit:>4} {p50:9.3f} {p99:9.3f} {mx:9.3f} {c50:9.3f} {c99:9.3f}  {goal}")


if __name__ == "__main__":
    main()
