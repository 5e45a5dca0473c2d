"""``dataset apnet``: hover at calibrated viewpoints in front of turning rotors, record the detector's crop and
confidence every camera frame, find the confidence peaks and label each frame with the time to the next one.

How the peaks are found (documented in docs/detector.md):
the rotor's picture repeats every blade period ``T_b = 2 pi / (3 |omega|)`` (three identical blades), so the
detector's confidence, a function of the picture, repeats with it. Per viewpoint the confidence series is folded
onto the Mercedes phase ``phi = psi(t) mod 120 deg`` (``psi`` the rotor angle, from the simulator: labelling only),
averaged in 24 phase bins, circularly smoothed over 3 bins; the peak phase ``phi*`` is the maximum of that
profile, refined by a parabola through the three bins around it (:mod:`companion.perception.rotor_timing`). The
label of a frame at phase ``phi`` is ``dt1 = ((phi* - phi) mod 120 deg) / |omega|`` (seconds). The profile's
peak-to-trough tells whether the confidence varies with the rotor at all; ``min_peak_to_trough`` (config) marks viewpoints where it does not.
As a check, raw local maxima of the unfolded series (scipy ``find_peaks``) are counted and their mean spacing
compared with ``T_b``.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np
from scipy.signal import find_peaks
from tqdm import tqdm

from companion.perception.active_perception_net import crop_box
from companion.perception.detector.boxes import box_iou_np
from companion.perception.rotor_timing import fold_profile, peak_phase, time_to_peak
from training.scene_sampler import RANGES, _appearance, q_from_euler, turbine_dict

FPS = 12.5
N_PERIODS = 2.5


def sample_viewpoint(rng: np.random.Generator, name: str, world_set: str = "train") -> tuple[dict, np.ndarray, np.ndarray]:
    """A world with one turning turbine (6-20 rpm) and a calibrated hover pose in front of its rotor
    (60-250 m, within +-35 deg of the rotor axis, level, yaw at the hub). Returns (world dict, pos, q)."""
    from configs.world import Turbine

    r = RANGES[world_set]
    tip = float(rng.uniform(*r["tip_m"][0]))
    rpm = float(rng.uniform(6.0, 20.0))
    d = float(rng.uniform(60.0, 250.0))
    tb = float(rng.uniform(-70, 70))  # turbine bearing from home
    tn, te = 350.0 * math.cos(math.radians(tb)), 350.0 * math.sin(math.radians(tb))
    yaw_face = tb + 180.0 + float(rng.uniform(-35, 35))  # hub faces roughly back towards the camera side
    t = turbine_dict(rng, "wt0", tn, te, tip, r["turbine_grey"], yaw_face, rpm, float(rng.uniform(0, 360)))
    world = {"name": name, "seed": 0, "home": {"lat_deg": 47.4, "lon_deg": 8.5, "alt_amsl_m": 488.0}, "turbines": [t]}
    world.update(_appearance(rng, r))
    tt = Turbine.model_validate(t)
    hub = np.array(tt.hub_ned_m)
    ax = np.array(tt.axis_ned)
    ang = math.radians(float(rng.uniform(-35, 35)))
    dirv = np.array([ax[0] * math.cos(ang) - ax[1] * math.sin(ang), ax[0] * math.sin(ang) + ax[1] * math.cos(ang), 0.0])
    alt = float(rng.uniform(5.0, 40.0))
    pos = np.array([hub[0] + d * dirv[0], hub[1] + d * dirv[1], -alt])
    yaw = math.atan2(hub[1] - pos[1], hub[0] - pos[0])
    # pitch up so that the whole turbine sits in the frame (half-height of the turbine seen from pos)
    pitch = math.atan2(-(hub[2] - pos[2]) * 0.6, d)
    return world, pos, q_from_euler(0.0, pitch, yaw)


def best_turbine_detection(dets, truth_xyxy: np.ndarray | None):
    """The wind-turbine detection overlapping the truth box most (IoU > 0.3), else the most confident one."""
    tur = [d for d in dets if d.name == "wind_turbine"]
    if not tur:
        return None
    if truth_xyxy is None:
        return tur[0]
    ious = box_iou_np(np.array([d.xyxy() for d in tur]), truth_xyxy[None])[:, 0]
    k = int(np.argmax(ious))
    return tur[k] if ious[k] > 0.3 else None


def record_viewpoint(renderer, detector, world, pos, q, t0_s: float, n_frames: int, fps: float = FPS):
    """Render and detect ``n_frames`` at ``fps`` from ``t0_s``: crops (n, 32, 32, 3), confidences (n,),
    rotor phases (n,). A frame without a turbine detection has confidence 0 and the previous box's crop."""
    tur = world.turbines[0]
    crops, conf, phase = [], [], []
    last = (320.0, 240.0, 64.0, 64.0)
    for i in range(n_frames):
        t = t0_s + i / fps
        fr = renderer.render(pos, q, t, with_labels=False)  # the world holds one turbine: no truth box needed
        d = best_turbine_detection(detector.detect(fr.rgb), None)
        if d is not None:
            last = (d.u, d.v, d.w, d.h)
            crops.append(crop_box(fr.rgb, *last))
            conf.append(d.confidence)
        else:
            crops.append(crop_box(fr.rgb, *last))
            conf.append(0.0)
        phase.append(tur.rotor_angle_rad(t))
    return np.stack(crops), np.array(conf), np.array(phase)


def analyse_series(conf: np.ndarray, phase: np.ndarray, omega: float, fps: float = FPS) -> dict:
    """Profile, peak phase, peak-to-trough, and the raw-peak check of one viewpoint's series."""
    prof = fold_profile(phase, conf)
    phi = peak_phase(prof)
    tb = 2 * math.pi / 3 / abs(omega)
    raw, _ = find_peaks(conf, distance=max(1, int(0.6 * tb * fps)))
    spacing = float(np.mean(np.diff(raw)) / fps) if len(raw) > 1 else float("nan")
    return {"profile": prof.tolist(), "phi_star_rad": phi, "peak": float(prof.max()), "trough": float(prof.min()),
            "peak_to_trough": float(prof.max() - prof.min()), "blade_period_s": tb, "raw_peaks": int(len(raw)),
            "raw_peak_spacing_s": spacing, "series_max": float(conf.max()), "series_min": float(conf.min())}


def generate_apnet_dataset(out: str | Path, n_views: int, seed: int, cfg, detector: str | Path | None = None,
                           world_set: str = "train", camera: str = "default") -> dict:
    """Record ``n_views`` viewpoints into ``out/apnet.npz`` + ``out/views.json``; split 70/15/15 by viewpoint."""
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    from companion.perception.detector.infer import Detector
    from configs.camera import load_camera
    from configs.world import World
    from sitl.camera.renderer import Renderer

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cam = load_camera(camera)
    det = Detector.load(detector)
    shares = np.cumsum(cfg.dataset.split)
    renderer = None
    views, C, D, CF, PH, V = [], [], [], [], [], []
    t_start = time.time()
    for j in tqdm(range(n_views), desc="viewpoints", mininterval=5.0):
        rng = np.random.default_rng([seed, j])
        wd, pos, q = sample_viewpoint(rng, f"apnet_{seed}_{j}", world_set)
        world = World.model_validate(wd)
        if renderer is None:
            renderer = Renderer(world, cam)
        else:
            renderer.set_world(world)
        omega = world.turbines[0].omega_radps
        tb = 2 * math.pi / 3 / abs(omega)
        n_frames = int(math.ceil(N_PERIODS * tb * FPS)) + 1
        t0 = float(rng.uniform(0, 100))
        crops, conf, phase = record_viewpoint(renderer, det, world, pos, q, t0, n_frames)
        info = analyse_series(conf, phase, omega)
        dt = time_to_peak(phase, info["phi_star_rad"], omega)
        n_tr = int(round(shares[0] * n_views))
        n_va = max(1, int(round((shares[1] - shares[0]) * n_views)))
        split = "train" if j < n_tr else ("val" if j < n_tr + n_va else "test")
        views.append({"view": j, "split": split, "world": wd, "pos_ned_m": pos.tolist(), "q_wxyz": q.tolist(), "t0_s": t0,
                      "fps": FPS, "omega_radps": omega, "n_frames": n_frames, "conf": conf.tolist(), **info,
                      "periodic": info["peak_to_trough"] >= cfg.apnet.min_peak_to_trough})
        C.append(crops)
        D.append(dt)
        CF.append(conf)
        PH.append(phase)
        V.append(np.full(len(dt), j))
    if renderer is not None:
        renderer.close()
    split_of = np.array([v["split"] for v in views])
    view_idx = np.concatenate(V)
    np.savez_compressed(out / "apnet.npz", crops=np.concatenate(C), dt_s=np.concatenate(D), conf=np.concatenate(CF),
                        phase_rad=np.concatenate(PH), view=view_idx, split=split_of[view_idx])
    (out / "views.json").write_text(json.dumps({"seed": seed, "world_set": world_set, "detector": str(detector or "shipped"),
                                                 "views": views}))
    p2t = np.array([v["peak_to_trough"] for v in views])
    summary = {"out": str(out), "views": n_views, "frames": int(len(view_idx)), "wall_s": round(time.time() - t_start, 1),
               "peak_to_trough_median": float(np.median(p2t)), "peak_to_trough_min": float(p2t.min()),
               "peak_to_trough_max": float(p2t.max()), "periodic_views": int(sum(v["periodic"] for v in views)),
               "conf_mean": float(np.mean(np.concatenate(CF))), "frames_without_detection": int((np.concatenate(CF) == 0).sum())}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary
