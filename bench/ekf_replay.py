"""Replay the target EKF of recorded tower flights, offline, and score its longitudinal distance against the truth.

    .venv/bin/python bench/ekf_replay.py RECORD [RECORD ...] [--set KEY=VALUE ...]

A RECORD is a flight record directory of ``python -m companion demo --record DIR`` (or ``bench/table1.py
--record DIR``): its MCAP file and the demo's ``truth.json``. Each track message carries the tracked top pixel and
the pose its frame was matched to, so the EKF sees here exactly what it saw in flight: from the first final-approach
frame with a top (initialised where the mission initialised it, with the climb's depth std; tops farther than
``final.top_gate_px`` from the measured top's projection left out, as the mission does), through the stand-off and
the refinement, to the stand-off depth fused at the end (from the report's two refinement sightings).

Prints per record the recorded EKF's final longitudinal error (% of the true distance), the replay with the shipped
configuration (``configs/perception/default.yaml``: it should match the recorded one where the configuration is
the one flown), and the replay with ``--set`` applied to the ``ekf`` section (e.g. ``--set velocity_sigma_mps=0.1
--set depth_row_sigma_px=2``); then the rms and the largest error over the records. The error at the stand-off's
first frame is in brackets: what the final approach left.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.estimation.camera_model import PinholeCamera  # noqa: E402
from companion.estimation.ekf import TargetEKF  # noqa: E402
from companion.estimation.geometry import (camera_from_world, depth_sigma_from_two_rows,  # noqa: E402
                                           height_and_depth_from_two_rows, longitudinal_of_point_ahead)
from companion.frames import matrix_from_quaternion  # noqa: E402
from companion.io.record import read_record  # noqa: E402
from configs.mission import load_mission  # noqa: E402
from configs.perception import EkfConfig, load_perception  # noqa: E402

STEPS = ("final_approach", "standoff", "refine")


def load(record: Path) -> dict:
    """The record's final-step track messages (with poses), its estimates, report, camera, the mission's heading
    (rad: the last setpoint's yaw of the final steps; setpoints are published along the final approach's trajectory,
    whose end heading the stand-off and the refinement keep) and the truth."""
    truth = json.loads((record / "truth.json").read_text())
    tracks, estimates, report, cam, heading = [], [], None, None, math.nan
    for topic, m, _ in read_record(record):
        name = topic.rsplit("/", 1)[1]
        if name == "track" and m["step"] in STEPS:
            tracks.append(m)
        elif name == "estimate" and m["step"] in STEPS and m["ekf"]["initialised"]:
            estimates.append(m)
        elif name == "setpoint" and m["step"] in STEPS and m.get("yaw_rad") is not None:
            heading = float(m["yaw_rad"])
        elif name == "report":
            report = m
        elif name == "calibration" and cam is None:
            K = m["K"]
            cam = PinholeCamera(K[0], K[4], K[2], K[5], m["width"], m["height"])
    if report is None or cam is None or not estimates:
        raise ValueError(f"{record}: no report, camera calibration or initialised EKF in the record")
    if not any(t.get("pose") for t in tracks):
        raise ValueError(f"{record}: its track messages carry no pose (recorded before they did)")
    return {"truth": np.asarray(truth["longitudinal_m"], dtype=float), "tracks": tracks, "estimates": estimates,
            "report": report, "cam": cam, "heading_rad": heading}


def _measurement(report: dict, step: str) -> dict | None:
    return next((m for m in report.get("measurements") or [] if m["step"] == step), None)


def replay(d: dict, cfg: EkfConfig) -> tuple[float, float]:
    """The EKF over the record with ``cfg``: (final longitudinal error, error at the stand-off's first frame), both
    in % of the true distance."""
    cam, truth = d["cam"], d["truth"]
    init = d["estimates"][0]
    climb = _measurement(d["report"], "climb")
    s0, s1 = climb["sightings"]
    sigma0 = depth_sigma_from_two_rows(climb["depth_m"], s1["alt_m"] - s0["alt_m"], cam.fy, cfg.depth_row_sigma_px)
    # the measured top (the climb's), against which the mission gates the tracked top (final.top_gate_px)
    top_measured = np.array([*d["report"]["target_ned_m"][:2], -climb["height_m"]])
    gate_px = load_mission().final.top_gate_px
    ekf = TargetEKF(cam, cfg)
    last_s, pose, standoff = math.nan, None, math.nan

    def true_x(t: float) -> float:
        return float(truth[min(int(np.searchsorted(truth[:, 0], t)), len(truth) - 1), 1])

    for m in d["tracks"]:
        t, p = m["frame_stamp"], m.get("pose")
        if p is None or t < init["stamp"] - 0.5:
            continue
        pos, vel, q, w = (np.asarray(p[k], dtype=float) for k in ("pos_ned_m", "vel_ned_mps", "q_wxyz",
                                                                    "rates_frd_radps"))
        R = matrix_from_quaternion(q)
        pose = (pos, R)
        uv = np.asarray(m["top_uv"]) if m["top_uv"] is not None and m["status"] == "tracking" else None
        if uv is not None:
            (pu, pv), in_front = cam.project(camera_from_world(top_measured, pos, R))
            if not in_front or math.hypot(uv[0] - pu, uv[1] - pv) > gate_px:
                uv = None
        if not ekf.initialised:
            if uv is not None and ekf.initialise(uv, float(camera_from_world(np.asarray(init["ekf"]["pos_ned_m"]),
                                                                             pos, R)[0]), sigma0):
                last_s = t
            continue
        ekf.step(t - last_s, w, vel, R, uv)
        last_s = t
        if m["step"] == "standoff" and not math.isfinite(standoff) and ekf.initialised:
            standoff = 100.0 * (ekf.x_c_m[0] - true_x(t)) / true_x(t)
    refine = _measurement(d["report"], "refine")
    if refine is not None and pose is not None and ekf.initialised:
        a, b = refine["sightings"]
        H, x = height_and_depth_from_two_rows(a["alt_m"], a["row_px"], b["alt_m"], b["row_px"], cam.fx)
        if math.isfinite(H) and math.isfinite(x) and math.isfinite(d["heading_rad"]):
            pos, R = pose
            ekf.update_longitudinal(longitudinal_of_point_ahead(pos, R, d["heading_rad"], x, H),
                                    depth_sigma_from_two_rows(x, b["alt_m"] - a["alt_m"], cam.fy,
                                                              cfg.depth_row_sigma_px))
    if not ekf.initialised:
        return math.nan, standoff
    x_true = true_x(last_s)
    return 100.0 * (ekf.x_c_m[0] - x_true) / x_true, standoff


def recorded(d: dict) -> float:
    """The flown EKF's final longitudinal error (% of the true distance), from the report."""
    x = d["report"].get("ekf_longitudinal_m")
    t = d["truth"]
    x_true = float(t[min(int(np.searchsorted(t[:, 0], d["report"]["stamp"])), len(t) - 1), 1])
    return 100.0 * (x - x_true) / x_true if x is not None else math.nan


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("records", nargs="+", type=Path)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an ekf setting for the variant column (repeatable)")
    args = ap.parse_args()
    shipped = load_perception().ekf
    updates = {}
    for kv in args.set:
        k, _, v = kv.partition("=")
        updates[k] = float(v)
    variant = EkfConfig.model_validate({**shipped.model_dump(), **updates}) if updates else None
    cols = ["recorded", "replay (shipped)"] + ([f"replay ({', '.join(args.set)})"] if variant else [])
    print("| record | " + " | ".join(cols) + " |")
    print("|---" * (len(cols) + 1) + "|")
    results: list[list[float]] = [[] for _ in cols]
    for rec in args.records:
        d = load(rec)
        vals = [(recorded(d), math.nan), replay(d, shipped)] + ([replay(d, variant)] if variant else [])
        for r, v in zip(results, vals):
            r.append(v[0])
        cells = [f"{vals[0][0]:+.2f} %"] + [f"{e:+.2f} % ({s:+.2f} %)" for e, s in vals[1:]]
        print(f"| {rec} | " + " | ".join(cells) + " |")
    for label, f in (("rms", lambda a: math.sqrt(float(np.nanmean(a ** 2)))),
                     ("largest", lambda a: float(np.nanmax(np.abs(a))))):
        print(f"| {label} | " + " | ".join(f"{f(np.asarray(r)):.2f} %" for r in results) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
