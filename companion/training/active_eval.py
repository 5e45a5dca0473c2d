"""``eval active``: the paper's Fig. 9 on held-out viewpoints (the test split of an ``apnet`` dataset).

Per test viewpoint and per trial, at an arbitrary time ``t0`` (uniform over the recorded span):
- standard inference: render at ``t0``, detect: confidence ``c_std``;
- active inference: ActivePerceptionNet predicts ``dt1`` from the crop of that detection; render at
  ``t0 + dt1``, detect again: ``c_act``;
- oracle: the same at ``t0 + dt1_true`` (the best this detector can give at that phase).
Each is divided by the viewpoint's peak (the maximum of its recorded confidence series). Reports mean and std of
each, the ratios, and the MAE of ``dt1``; writes a Fig. 9-like PNG (confidence vs time, standard frames and the
active picks).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import cv2
import numpy as np

from companion.perception.active_perception_net import ActivePerception, crop_box
from companion.training.apnet_data import best_turbine_detection, time_to_peak


def _detect(renderer, det, pos, q, t):
    fr = renderer.render(pos, q, t, with_labels=False)  # one turbine per viewpoint world
    return fr, best_turbine_detection(det.detect(fr.rgb), None)


def eval_active(data: str | Path, apnet_weights: str | Path | None = None, detector: str | Path | None = None, cfg=None,
                trials_per_view: int = 6, seed: int = 0, png: str | Path | None = None) -> dict:
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    from companion.perception.detector.infer import Detector
    from configs.camera import load_camera
    from configs.world import World
    from sitl.camera.renderer import Renderer

    data = Path(data)
    views = [v for v in json.loads((data / "views.json").read_text())["views"] if v["split"] == "test"]
    if not views:
        raise ValueError(f"{data / 'views.json'}: no test viewpoints")
    det = Detector.load(detector)
    ap = ActivePerception.load(apnet_weights)
    cam = load_camera()
    rng = np.random.default_rng(seed)
    renderer = None
    rows = []
    fig_view = None
    for v in views:
        world = World.model_validate(v["world"])
        if renderer is None:
            renderer = Renderer(world, cam)
        else:
            renderer.set_world(world)
        pos, q = np.array(v["pos_ned_m"]), np.array(v["q_wxyz"])
        tur = world.turbines[0]
        span = (v["n_frames"] - 1) / v["fps"]
        peak = float(max(v["conf"]))
        for _ in range(trials_per_view):
            t0 = v["t0_s"] + float(rng.uniform(0, span))
            fr, d0 = _detect(renderer, det, pos, q, t0)
            if d0 is None:
                rows.append({"view": v["view"], "t0": t0, "c_std": 0.0, "c_act": float("nan"), "c_oracle": float("nan"),
                             "dt_pred": float("nan"), "dt_true": float("nan"), "peak": peak})
                continue
            dt_pred = ap.predict_dt(fr.rgb, d0.u, d0.v, d0.w, d0.h)
            dt_true = float(time_to_peak(np.array([tur.rotor_angle_rad(t0)]), v["phi_star_rad"], v["omega_radps"])[0])
            _, d1 = _detect(renderer, det, pos, q, t0 + dt_pred)
            _, d2 = _detect(renderer, det, pos, q, t0 + dt_true)
            rows.append({"view": v["view"], "t0": t0, "c_std": d0.confidence, "c_act": d1.confidence if d1 else 0.0,
                         "c_oracle": d2.confidence if d2 else 0.0, "dt_pred": dt_pred, "dt_true": dt_true, "peak": peak})
        if fig_view is None:
            fig_view = (v, [r for r in rows if r["view"] == v["view"]])
    if renderer is not None:
        renderer.close()
    ok = [r for r in rows if not math.isnan(r["c_act"])]
    c_std = np.array([r["c_std"] for r in ok])
    c_act = np.array([r["c_act"] for r in ok])
    c_or = np.array([r["c_oracle"] for r in ok])
    pk = np.array([r["peak"] for r in ok])
    err = np.abs(np.array([r["dt_pred"] - r["dt_true"] for r in ok]))
    p2t = np.array([v["peak_to_trough"] for v in views])
    rep = {
        "views": len(views), "trials": len(rows), "trials_without_first_detection": len(rows) - len(ok),
        "standard_conf_mean": float(c_std.mean()), "standard_conf_std": float(c_std.std()),
        "active_conf_mean": float(c_act.mean()), "active_conf_std": float(c_act.std()),
        "oracle_conf_mean": float(c_or.mean()),
        "standard_ratio_to_peak_mean": float(np.mean(c_std / pk)), "active_ratio_to_peak_mean": float(np.mean(c_act / pk)),
        "oracle_ratio_to_peak_mean": float(np.mean(c_or / pk)), "active_ratio_to_peak_min": float(np.min(c_act / pk)),
        "dt1_mae_s": float(err.mean()), "dt1_median_abs_err_s": float(np.median(err)),
        "peak_to_trough_median": float(np.median(p2t)), "peak_to_trough_min": float(p2t.min()), "peak_to_trough_max": float(p2t.max()),
    }
    if fig_view is not None:
        png = Path(png) if png else data / "fig9_active_vs_standard.png"
        rep["png"] = str(fig9_png(fig_view[0], fig_view[1], png))
    return rep


def fig9_png(view: dict, trials: list[dict], path: Path) -> Path:
    """Confidence vs time of one viewpoint (grey: every frame = standard inference), with the active picks
    (red: at t0 + dt1) and where each started (blue: t0)."""
    W, H, m = 760, 320, 50
    img = np.full((H, W, 3), 255, np.uint8)
    conf = np.array(view["conf"])
    t = view["t0_s"] + np.arange(len(conf)) / view["fps"]
    lo, hi = min(conf.min(), *(r["c_std"] for r in trials)) - 0.01, max(conf.max(), *(r["c_act"] for r in trials)) + 0.01
    t_hi = max(t[-1], *(r["t0"] + r["dt_pred"] for r in trials if not math.isnan(r["dt_pred"])))

    def px(tt, cc):
        return int(m + (tt - t[0]) / (t_hi - t[0]) * (W - 2 * m)), int(H - m - (cc - lo) / (hi - lo) * (H - 2 * m))

    cv2.rectangle(img, (m, m), (W - m, H - m), (0, 0, 0), 1)
    pts = np.array([px(a, b) for a, b in zip(t, conf)], np.int32)
    cv2.polylines(img, [pts], False, (150, 150, 150), 1)
    for p in pts:
        cv2.circle(img, tuple(int(v) for v in p), 2, (120, 120, 120), -1)
    for r in trials:
        if math.isnan(r["dt_pred"]):
            continue
        a, b = px(r["t0"], r["c_std"]), px(r["t0"] + r["dt_pred"], r["c_act"])
        cv2.circle(img, a, 4, (200, 60, 0), -1)
        cv2.arrowedLine(img, a, b, (0, 0, 200), 1, tipLength=0.05)
        cv2.circle(img, b, 5, (0, 0, 230), -1)
    for frac in (0.0, 0.5, 1.0):
        cc = lo + frac * (hi - lo)
        cv2.putText(img, f"{cc:.3f}", (2, px(t[0], cc)[1] + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1)
    cv2.putText(img, f"view {view['view']}: confidence vs time (s); grey = every frame (standard), blue = t0, red = active pick (t0 + dt1)",
                (m, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    cv2.putText(img, f"{t[0]:.1f} s", (m - 10, H - m + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    cv2.putText(img, f"{t_hi:.1f} s", (W - m - 30, H - m + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), img)
    return path
