"""``eval active``: the paper's Fig. 9 on held-out viewpoints (the test split of an ``apnet`` dataset).

Per test viewpoint, first the calibration the paper's calibrated pose stands for: hover ``calib_window_s`` before
the recorded span, record the detector's crops and confidences, measure the rotor's timing from them
(:func:`calibrate_timing`: no simulator truth) and fine-tune a copy of the shipped network on the recorded crops
(:func:`calibrate_apnet`). Then per trial, at an arbitrary time ``t0`` (uniform over the recorded span, after the
calibration):
- standard inference: render at ``t0``, detect: confidence ``c_std``;
- active inference: the calibrated ActivePerceptionNet predicts ``dt1`` from the crop of that detection; render
  at ``t0 + dt1``, detect again: ``c_act``; the same with the uncalibrated network (``c_act_uncal``) and with the
  timing alone, ``dt1`` from the clock (``c_clock``);
- oracle: the same at ``t0 + dt1_true`` (simulator rotor angle: the best this detector can give at that phase).
Each is divided by the viewpoint's peak (the maximum of its recorded confidence series). Reports mean and std of
each, the ratios, the MAE of ``dt1``, the measured blade period against the truth; writes a Fig. 9-like PNG
(confidence vs time, standard frames and the calibrated active picks).
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import cv2
import numpy as np

from companion.perception.active_perception_net import ActivePerception, crop_box
from companion.perception.apnet_calibration import calibrate_apnet
from companion.perception.rotor_timing import calibrate_timing, time_to_peak
from training.apnet_data import best_turbine_detection, record_viewpoint


def _detect(renderer, det, pos, q, t):
    fr = renderer.render(pos, q, t, with_labels=False)  # one turbine per viewpoint world
    return fr, best_turbine_detection(det.detect(fr.rgb), None)


def _conf(renderer, det, pos, q, t) -> float:
    d = _detect(renderer, det, pos, q, t)[1]
    return d.confidence if d is not None else 0.0


def eval_active(data: str | Path, apnet_weights: str | Path | None = None, detector: str | Path | None = None, cfg=None,
                trials_per_view: int = 10, seed: int = 0, png: str | Path | None = None) -> dict:
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    from companion.perception.detector.infer import Detector
    from configs.camera import load_camera
    from configs.detector import load_detector_config
    from configs.world import World
    from sitl.camera.renderer import Renderer

    ac = (cfg or load_detector_config()).apnet
    data = Path(data)
    views = [v for v in json.loads((data / "views.json").read_text())["views"] if v["split"] == "test"]
    if not views:
        raise ValueError(f"{data / 'views.json'}: no test viewpoints")
    det = Detector.load(detector)
    ap = ActivePerception.load(apnet_weights)
    cam = load_camera()
    rng = np.random.default_rng(seed)
    renderer = None
    rows, calib = [], []
    fig_view = None
    for v in views:
        world = World.model_validate(v["world"])
        if renderer is None:
            renderer = Renderer(world, cam)
        else:
            renderer.set_world(world)
        pos, q = np.array(v["pos_ned_m"]), np.array(v["q_wxyz"])
        tur = world.turbines[0]
        fps = v["fps"]
        n_cal = int(round(ac.calib_window_s * fps))
        t_cal = v["t0_s"] - ac.calib_window_s + np.arange(n_cal) / fps
        crops, conf, _ = record_viewpoint(renderer, det, world, pos, q, float(t_cal[0]), n_cal, fps)
        tc = time.perf_counter()
        timing = calibrate_timing(t_cal, crops, conf, ac.min_period_s, ac.max_period_s)
        cal = calibrate_apnet(ap.net, crops, timing.dt1_s(t_cal), timing.period_s, ac.calib_steps, ac.calib_lr,
                              ac.calib_batch, seed)
        true_period = 2 * math.pi / 3 / abs(v["omega_radps"])
        calib.append({"view": v["view"], "period_s": timing.period_s, "true_period_s": true_period,
                      "contrast": timing.contrast, "fit_s": time.perf_counter() - tc})
        span = (v["n_frames"] - 1) / fps
        peak = float(max(v["conf"]))
        for _ in range(trials_per_view):
            t0 = v["t0_s"] + float(rng.uniform(0, span))
            fr, d0 = _detect(renderer, det, pos, q, t0)
            dt_true = float(time_to_peak(np.array([tur.rotor_angle_rad(t0)]), v["phi_star_rad"], v["omega_radps"])[0])
            if d0 is None:
                rows.append({"view": v["view"], "t0": t0, "c_std": 0.0, "c_act": float("nan"), "dt_act": float("nan"),
                             "peak": peak})
                continue
            crop = crop_box(fr.rgb, d0.u, d0.v, d0.w, d0.h)[None]
            dts = {"act": float(cal.predict_crops(crop)[0]), "act_uncal": float(ap.predict_crops(crop)[0]),
                   "clock": float(timing.dt1_s(t0)), "oracle": dt_true}
            row = {"view": v["view"], "t0": t0, "c_std": d0.confidence, "peak": peak, "dt_true": dt_true,
                   "true_period_s": true_period}
            for k, dt in dts.items():
                row[f"dt_{k}"] = dt
                row[f"c_{k}"] = _conf(renderer, det, pos, q, t0 + dt)
            rows.append(row)
        if fig_view is None:
            fig_view = (v, [r for r in rows if r["view"] == v["view"]])
    if renderer is not None:
        renderer.close()
    ok = [r for r in rows if not math.isnan(r["c_act"])]
    pk = np.array([r["peak"] for r in ok])
    col = {k: np.array([r[f"c_{k}"] for r in ok]) for k in ("std", "act", "act_uncal", "clock", "oracle")}
    err = {k: np.abs(np.array([r[f"dt_{k}"] - r["dt_true"] for r in ok])) for k in ("act", "act_uncal", "clock")}
    tp = np.array([r["true_period_s"] for r in ok])
    werr = {k: np.minimum(np.mod(e, tp), tp - np.mod(e, tp)) for k, e in err.items()}  # a whole period later: same phase
    perr = np.abs(np.array([c["period_s"] - c["true_period_s"] for c in calib]))
    p2t = np.array([v["peak_to_trough"] for v in views])
    rep = {
        "views": len(views), "trials": len(rows), "trials_without_first_detection": len(rows) - len(ok),
        "standard_conf_mean": float(col["std"].mean()), "standard_conf_std": float(col["std"].std()),
        "active_conf_mean": float(col["act"].mean()), "active_conf_std": float(col["act"].std()),
        "oracle_conf_mean": float(col["oracle"].mean()),
        "standard_ratio_to_peak_mean": float(np.mean(col["std"] / pk)),
        "active_ratio_to_peak_mean": float(np.mean(col["act"] / pk)),
        "active_ratio_to_peak_min": float(np.min(col["act"] / pk)),
        "active_uncalibrated_ratio_to_peak_mean": float(np.mean(col["act_uncal"] / pk)),
        "clock_ratio_to_peak_mean": float(np.mean(col["clock"] / pk)),
        "oracle_ratio_to_peak_mean": float(np.mean(col["oracle"] / pk)),
        "dt1_mae_s": float(err["act"].mean()), "dt1_median_abs_err_s": float(np.median(err["act"])),
        "dt1_mae_uncalibrated_s": float(err["act_uncal"].mean()), "dt1_mae_clock_s": float(err["clock"].mean()),
        "dt1_mae_mod_period_s": float(werr["act"].mean()), "dt1_mae_mod_period_uncalibrated_s": float(werr["act_uncal"].mean()),
        "dt1_mae_mod_period_clock_s": float(werr["clock"].mean()),
        "calib_window_s": ac.calib_window_s, "calib_steps": ac.calib_steps,
        "period_abs_err_s_median": float(np.median(perr)), "period_abs_err_s_max": float(perr.max()),
        "calib_fit_s_median": float(np.median([c["fit_s"] for c in calib])),
        "peak_to_trough_median": float(np.median(p2t)), "peak_to_trough_min": float(p2t.min()), "peak_to_trough_max": float(p2t.max()),
        "per_view": [{**c, "active_ratio_to_peak_mean": float(np.mean([r["c_act"] / r["peak"] for r in ok if r["view"] == c["view"]]))}
                     for c in calib],
    }
    if fig_view is not None:
        png = Path(png) if png else data / "fig9_active_vs_standard.png"
        rep["png"] = str(fig9_png(fig_view[0], fig_view[1], png))
    return rep


def fig9_png(view: dict, trials: list[dict], path: Path) -> Path:
    """Confidence vs time of one viewpoint (grey: every frame = standard inference), with the active picks
    (red: at t0 + dt1 of the calibrated network) and where each started (blue: t0)."""
    W, H, m = 760, 320, 50
    trials = [r for r in trials if not math.isnan(r["dt_act"])]
    img = np.full((H, W, 3), 255, np.uint8)
    conf = np.array(view["conf"])
    t = view["t0_s"] + np.arange(len(conf)) / view["fps"]
    lo = min([float(conf.min())] + [r["c_std"] for r in trials]) - 0.01
    hi = max([float(conf.max())] + [r["c_act"] for r in trials]) + 0.01
    t_hi = max([float(t[-1])] + [r["t0"] + r["dt_act"] for r in trials])

    def px(tt, cc):
        return int(m + (tt - t[0]) / (t_hi - t[0]) * (W - 2 * m)), int(H - m - (cc - lo) / (hi - lo) * (H - 2 * m))

    cv2.rectangle(img, (m, m), (W - m, H - m), (0, 0, 0), 1)
    pts = np.array([px(a, b) for a, b in zip(t, conf)], np.int32)
    cv2.polylines(img, [pts], False, (150, 150, 150), 1)
    for p in pts:
        cv2.circle(img, tuple(int(v) for v in p), 2, (120, 120, 120), -1)
    for r in trials:
        a, b = px(r["t0"], r["c_std"]), px(r["t0"] + r["dt_act"], r["c_act"])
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
