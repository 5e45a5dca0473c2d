"""SITL camera speed: ms per 640x480 frame (RGB + metric depth + instance mask read back,
with and without labels) for the paper and wind-farm worlds, and the SITL's real-time factor with the camera
publishing at 12.5 Hz. Goals: median <= 15 ms per frame on two cores; real-time factor >= 3x.

    JSBSIM_DEBUG=0 .venv/bin/python bench/render_speed.py [--frames 200] [--sim-s 20] [--threads N]

The camera path sweeps yaw and wobbles roll/pitch at 20-40 m. The real-time
factor is simulator seconds per wall second with the simulation stepping as fast as it can (``run_for``) and
the camera publisher rendering every 80 ms of simulator time (blocking: no frame dropped), on a Zenoh session
bound to 127.0.0.1 with scouting off.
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

from configs.camera import load_camera  # noqa: E402
from configs.world import load_world  # noqa: E402
from harness.ports import free_tcp_port  # noqa: E402
from sitl.camera.renderer import Renderer  # noqa: E402
from sitl.dynamics.rotation import quat_from_euler  # noqa: E402


def path_pose(k: int) -> tuple[np.ndarray, np.ndarray, float]:
    t = 0.08 * k
    pos = np.array([10.0 * math.sin(0.1 * t), 5.0 * math.cos(0.13 * t), -(30.0 + 10.0 * math.sin(0.2 * t))])
    q = quat_from_euler(0.1 * math.sin(1.3 * t), math.radians(8.0) + 0.05 * math.sin(0.7 * t),
                        math.radians(40.0) * math.sin(0.15 * t))
    return pos, q, t


def time_renders(world_name: str, frames: int, labels: bool, threads: int | None) -> dict:
    world, cam = load_world(world_name), load_camera("default")
    with Renderer(world, cam, threads=threads) as r:
        for k in range(5):
            r.render(*path_pose(k), with_labels=labels)
        wall: list[float] = []
        c0 = time.process_time()
        for k in range(frames):
            t0 = time.perf_counter()
            r.render(*path_pose(k), with_labels=labels)
            wall.append((time.perf_counter() - t0) * 1e3)
        cpu_ms = (time.process_time() - c0) * 1e3 / frames
        tris = r.scene.n_triangles
    w = np.array(wall)
    return {"world": world_name, "labels": labels, "tris": tris, "median": float(np.median(w)),
            "p90": float(np.percentile(w, 90)), "cpu": cpu_ms}


def realtime_factor(world_name: str, sim_s: float, camera: bool) -> dict:
    from configs.sensors import load_sensors
    from configs.wire.zenoh_session import open_session
    from sitl.camera.publisher import CameraPublisher
    from sitl.sim import Simulation

    world = load_world(world_name)
    sim = Simulation(world, sensors=load_sensors("default"), seed=0)
    pub = session = None
    if camera:
        session = open_session(listen=[f"tcp/127.0.0.1:{free_tcp_port()}"], multicast_scouting=False)
        pub = CameraPublisher(world, load_camera("default"), "bench", 12.5, session=session, blocking=True)
        sim.add_step_hook(pub.on_step)
    sim.run_for(1.0)  # warm-up
    c0, t0, s0 = time.process_time(), time.perf_counter(), sim.t_s
    sim.run_for(sim_s)
    if pub is not None:
        pub.wait_idle(10.0)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    out = {"world": world_name, "camera": camera, "sim_s": sim.t_s - s0, "wall_s": wall,
           "rtf": (sim.t_s - s0) / wall, "cpu_per_sim_s": cpu / (sim.t_s - s0),
           "frames": pub.frames_published if pub else 0,
           "render_ms": float(np.median(pub.render_ms)) if pub and pub.render_ms else float("nan")}
    if pub is not None:
        pub.close()
        session.close()
    sim.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--sim-s", type=float, default=20.0)
    ap.add_argument("--threads", type=int, default=None, help="LP_NUM_THREADS for llvmpipe (default: nproc)")
    ap.add_argument("--skip-sitl", action="store_true")
    a = ap.parse_args()
    lp = a.threads if a.threads is not None else os.environ.get("LP_NUM_THREADS", "default")
    print(f"cores: {os.cpu_count()}, load average {os.getloadavg()[0]:.1f}, LP_NUM_THREADS={lp}")
    print("\nRender, 640x480, RGB + depth + instance read back (ms per frame)")
    print(f"{'world':<12} {'labels':<7} {'triangles':>9} {'median':>8} {'p90':>8} {'CPU':>8}")
    for name in ("paper", "wind_farm", "power_line"):
        for labels in (False, True):
            r = time_renders(name, a.frames, labels, a.threads)
            print(f"{r['world']:<12} {str(r['labels']):<7} {r['tris']:>9d} {r['median']:>8.1f} {r['p90']:>8.1f} "
                  f"{r['cpu']:>8.1f}")
    if not a.skip_sitl:
        print(f"(load average now {os.getloadavg()[0]:.1f})")
        print(f"\nSITL real-time factor over {a.sim_s:g} s of simulator time (400 Hz physics, run as fast as possible)")
        print(f"{'world':<12} {'camera':<12} {'RTF':>6} {'frames':>7} {'render ms':>10} {'CPU s/sim s':>12}")
        for cam_on in (False, True):
            r = realtime_factor("paper", a.sim_s, cam_on)
            print(f"{r['world']:<12} {('12.5 Hz' if cam_on else 'off'):<12} {r['rtf']:>6.2f} {r['frames']:>7d} "
                  f"{r['render_ms']:>10.1f} {r['cpu_per_sim_s']:>12.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
