"""Perception and localisation speed and EKF accuracy.

    JSBSIM_DEBUG=0 .venv/bin/python bench/perception_speed.py [--frames 126] [--ekf-steps 5000] [--seeds 50]

Timing goals (640x480 frames): Canny + LK + Kalman <= 3 ms per frame; one EKF step (predict + update) <= 0.2 ms.
Frames are rendered first by the SITL camera (paper.yaml: a 10 s approach to the electric tower at 12.5 Hz, the
same as tests/unit/test_tracking_rendered.py); only the perception is timed. Rows:
- ``masked Canny``: edges + external contours + thinned points inside the tower's box, every frame;
- ``tracker step``: LK forward + backward, similarity RANSAC, box, Kalman predict + update (as run: it re-seeds
  with Canny on its own when fewer than refresh_fraction of the points survive, included);
- ``Canny + LK + Kalman``: masked Canny (points only, as the tracker seeds) followed by a tracker step on every
  frame (the worst case: a re-seed every frame);
- ``motion (eq. 7)`` per box, ``blade fit (eq. 8)`` once over one revolution of masks (paper.yaml wt1 hover);
- ``EKF step`` on the synthetic approach of tests/unit/test_ekf.py.
``budget %``: the mean per frame as a share of one core's 80 ms frame period at 12.5 Hz (the whole per-frame path,
detector included, is in bench/companion_latency.py, measured in flight).
EKF accuracy: the synthetic approach (50 m ahead, 10 m right, 7.5 m up, 2.5 m/s, pixels +-1 px, gyro
+-0.5 mrad/s, GPS velocity +-0.03 m/s, start 10 % long) over many seeds: |longitudinal error| / range at 15 s.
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

from companion.estimation.camera_model import PinholeCamera  # noqa: E402
from companion.estimation.ekf import TargetEKF  # noqa: E402
from companion.estimation.geometry import camera_from_world  # noqa: E402
from companion.frames import matrix_from_euler_zyx  # noqa: E402
from companion.perception.blades import BladeFitter  # noqa: E402
from companion.perception.edges import masked_canny, to_gray  # noqa: E402
from companion.perception.motion import MotionDetector  # noqa: E402
from companion.perception.tracker import Tracker  # noqa: E402
from configs.camera import load_camera  # noqa: E402
from configs.perception import load_perception  # noqa: E402
from configs.world import load_world  # noqa: E402

CFG = load_perception()
CAM_CFG = load_camera()
CAM = PinholeCamera.from_config(CAM_CFG)
DT = 1.0 / 12.5


def _stats(ms: list[float]) -> tuple[float, float, float]:
    a = np.asarray(ms)
    return float(np.median(a)), float(np.percentile(a, 90)), float(a.mean())


def _row(name: str, ms: list[float], goal: str = "") -> None:
    """One table row; ``budget %``: the mean's share of one frame period at 12.5 Hz (80 ms) of one core."""
    med, p90, mean = _stats(ms)
    print(f"| {name:<28} | {med:8.3f} | {p90:8.3f} | {mean:8.3f} | {100.0 * mean / (1e3 * DT):8.2f} | {len(ms):6d} "
          f"| {goal:<8} |")


def render_sequences(n_frames: int):
    from sitl.camera.renderer import Renderer
    from sitl.dynamics.rotation import quat_from_euler

    tower, rotor = [], []
    with Renderer(load_world("paper"), CAM_CFG) as r:
        for k in range(n_frames):
            t = k * DT
            pos = np.array([60.0 + 3.0 * t, 41.0 + 0.3 * t, -16.0 - 0.2 * t])
            q = quat_from_euler(0.02 * math.sin(1.3 * t), -0.05 + 0.02 * math.sin(0.9 * t), 0.03 * math.sin(0.5 * t))
            f = r.render(pos, q, t)
            tower.append((to_gray(f.rgb), next(lab for lab in f.labels if lab.name == "et1").box_cxcywh_px, t))
        for k in range(56):
            t = k * DT
            f = r.render(np.array([60.0, -35.0, -50.0]), quat_from_euler(0.0, 0.0, 0.0), t)
            rotor.append((f.rgb, next(lab for lab in f.labels if lab.name == "wt1").box_cxcywh_px, t))
    return tower, rotor


def bench_perception(tower, rotor) -> None:
    canny, step, both, motion = [], [], [], []
    for g, box, _ in tower:
        t0 = time.perf_counter()
        masked_canny(g, box, CFG.edges)
        canny.append(1e3 * (time.perf_counter() - t0))
    tr = Tracker(CFG.tracker, CFG.edges)
    for k, (g, box, t) in enumerate(tower):
        t0 = time.perf_counter()
        tr.start(g, box, t) if k == 0 else tr.update(g, t)
        if k:
            step.append(1e3 * (time.perf_counter() - t0))
    tr = Tracker(CFG.tracker, CFG.edges)
    for k, (g, box, t) in enumerate(tower):
        t0 = time.perf_counter()
        if k == 0:
            tr.start(g, box, t)
        else:
            masked_canny(g, tr.kalman.box, CFG.edges, with_contours=False)
            tr.update(g, t)
            both.append(1e3 * (time.perf_counter() - t0))
    det, fitter = MotionDetector(CFG.motion), BladeFitter(CFG.blades)
    for rgb, box, t in rotor:
        g = to_gray(rgb)
        t0 = time.perf_counter()
        res = det.update(g, box, t)
        if res.valid:
            motion.append(1e3 * (time.perf_counter() - t0))
            fitter.add(res.t0_s, res.t1_s, res.raw_mask)
    t0 = time.perf_counter()
    model = fitter.fit()
    fit_ms = 1e3 * (time.perf_counter() - t0)
    _row("masked Canny", canny)
    _row("tracker step (LK+KF)", step, "<= 3 ms")
    _row("Canny + LK + Kalman", both, "<= 3 ms")
    _row("motion (eq. 7), one box", motion)
    _row("blade fit (eq. 8), once", [fit_ms])
    if model is None:
        print("blade fit: no model")


def _approach_ekf(seed: int, cfg, timed: list[float] | None = None) -> float:
    rng = np.random.default_rng(seed)
    target = np.array([50.0, 10.0, -27.5])
    pos = np.array([0.0, 0.0, -20.0])
    v = np.array([2.5, 0.0, 0.0])

    def att(t):
        return 0.03 * math.sin(0.7 * t), 0.02 * math.sin(0.5 * t), 0.1 * math.sin(0.3 * t)

    R = matrix_from_euler_zyx(*att(0.0))
    ekf = TargetEKF(CAM, cfg)
    x_true = camera_from_world(target, pos, R)
    ekf.initialise(CAM.project(x_true)[0] + rng.normal(0, 1.0, 2), 1.1 * x_true[0])
    for k in range(1, int(round(15.0 / DT)) + 1):
        R_prev = R
        pos = pos + v * DT
        R = matrix_from_euler_zyx(*att(k * DT))
        dR = R_prev.T @ R
        angle = math.acos(max(-1.0, min(1.0, (np.trace(dR) - 1) / 2)))
        axis = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
        omega = axis / (2 * math.sin(angle)) * angle / DT if angle > 1e-12 else np.zeros(3)
        x_true = camera_from_world(target, pos, R)
        uv = CAM.project(x_true)[0] + rng.normal(0, 1.0, 2)
        w_m, v_m = omega + rng.normal(0, 5e-4, 3), v + rng.normal(0, 0.03, 3)
        t0 = time.perf_counter()
        ekf.step(DT, w_m, v_m, R, uv)
        if timed is not None:
            timed.append(1e3 * (time.perf_counter() - t0))
    return (ekf.x_c_m[0] - x_true[0]) / x_true[0]


def bench_ekf(n_steps: int, seeds: int) -> None:
    cfg = CFG.ekf.model_copy(update={"pixel_sigma_px": 1.0})
    timed: list[float] = []
    while len(timed) < n_steps:
        _approach_ekf(1000 + len(timed), cfg, timed)
    _row("EKF step (predict+update)", timed[:n_steps], "<= 0.2 ms")
    print()
    print(f"EKF accuracy over {seeds} seeds, |longitudinal error| / range at t = 15 s (start 10 %):")
    # tuned to this simulation's noise (0.03 m/s velocity, no attitude error), and as shipped (its velocity sigma
    # also covers the attitude estimate's error in flight)
    for label, c in ((f"velocity_sigma {0.05} m/s (the simulation's noise)", cfg.model_copy(
            update={"velocity_sigma_mps": 0.05})), (f"velocity_sigma {cfg.velocity_sigma_mps} m/s (shipped)", cfg)):
        errs = np.array([_approach_ekf(s, c) for s in range(seeds)])
        print(f"  {label}: RMS {100 * math.sqrt(np.mean(errs ** 2)):.2f} %, median "
              f"{100 * np.median(np.abs(errs)):.2f} %, max {100 * np.abs(errs).max():.2f} %, share <= 1 %: "
              f"{100 * np.mean(np.abs(errs) <= 0.01):.0f} %")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=126)
    ap.add_argument("--ekf-steps", type=int, default=5000)
    ap.add_argument("--seeds", type=int, default=50)
    a = ap.parse_args()
    import cv2

    print(f"cv2 {cv2.__version__}, threads {cv2.getNumThreads()}, {os.cpu_count()} CPUs")
    tower, rotor = render_sequences(a.frames)
    print()
    print(f"| {'stage':<28} | {'med ms':>8} | {'p90 ms':>8} | {'mean ms':>8} | {'budget %':>8} | {'n':>6} "
          f"| {'goal':<8} |")
    print(f"|{'-' * 30}|{'-' * 10}|{'-' * 10}|{'-' * 10}|{'-' * 10}|{'-' * 8}|{'-' * 10}|")
    bench_perception(tower, rotor)
    bench_ekf(a.ekf_steps, a.seeds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
