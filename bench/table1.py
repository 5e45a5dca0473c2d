"""The paper's Table I from flights through the SITL: randomised start, heading, rotor phase and sensor seed.

    .venv/bin/python bench/table1.py --target electric_tower --runs 10 [--autopilot px4] [--seed 0] [--record DIR]
    .venv/bin/python bench/table1.py --target wind_turbine --runs 10

Each run is ``python -m companion demo`` (two processes, real time) on ``configs/worlds/paper.yaml`` with, drawn
from ``--seed``: the target moved by up to 15 m north and east (the start relative to the target, the world's truth
height unchanged), the calibrated hover heading off the target's bearing by up to 35 deg (it stays in the field of
view), for the turbine the rotor's phase, and the SITL's sensor-noise seed. Prints each run and the row beside the
paper's (AirSim): tower 31.88 m, estimate 30.98 +- 0.01 m, RMSE 0.89 m (goal 0.10 m); turbine 77.48 m, 77.52 +-
0.04 m, RMSE 0.06 m (goal 0.05 m). For the turbine also each run's lambda and servoing times, and the hover's
standard confidence against the active one, and for both the EKF's longitudinal error at the start and the end of
each approach. About 2.5 min per tower run, 4 min per turbine run.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.mission_demo import DemoOptions, readable, run_demo  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
PAPER = {"electric_tower": (31.88, 30.98, 0.01, 0.89), "wind_turbine": (77.48, 77.52, 0.04, 0.06)}
GOAL_RMSE_M = {"electric_tower": 0.10, "wind_turbine": 0.05}


def variant(rng: np.random.Generator, tmp: Path, i: int, target: str = "electric_tower") -> tuple[str, str, dict]:
    """A world with the target moved (a turbine's rotor at another phase) and a mission config with another hover
    heading; returns their paths."""
    w = yaml.safe_load((REPO / "configs/worlds/paper.yaml").read_text())
    et = w["electric_towers" if target == "electric_tower" else "turbines"][0]
    dn, de = rng.uniform(-15.0, 15.0, 2)
    n, e = et["position_ned_m"][0] + dn, et["position_ned_m"][1] + de
    et["position_ned_m"] = [float(n), float(e)]
    if target == "wind_turbine":
        et["rotor_phase_deg"] = float(rng.uniform(0.0, 360.0))
    bearing = math.degrees(math.atan2(e, n))
    heading = bearing + float(rng.uniform(-35.0, 35.0))
    wp, mp = tmp / f"world-{i}.yaml", tmp / f"mission-{i}.yaml"
    wp.write_text(yaml.safe_dump(w))
    m = yaml.safe_load((REPO / "configs/mission/default.yaml").read_text())
    m["hover"]["heading_deg"] = heading
    mp.write_text(yaml.safe_dump(m))
    return str(wp), str(mp), {"target_ned_m": [round(float(n), 1), round(float(e), 1)], "heading_deg": round(heading, 1)}


def _approach(s: dict) -> str:
    """The EKF's longitudinal error at the start and the end of each approach step: ``+1.20 -> +0.10 (final)``."""
    parts = []
    for step, a in (s.get("ekf_approach_errors_m") or {}).items():
        st, en = a.get("start"), a.get("end")
        if isinstance(st, (int, float)) and isinstance(en, (int, float)):
            parts.append(f"{st:+.2f} -> {en:+.2f}" + (" (final)" if step == "final_approach" else ""))
    return "; ".join(parts) or "-"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", default="electric_tower", choices=sorted(PAPER))
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--autopilot", default="px4", choices=["px4", "ardupilot"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", help="also write each run's demo summary (JSON lines) to this file")
    ap.add_argument("--record", help="write each run's flight record (MCAP and truth.json) to DIR/run-N")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = []
    with tempfile.TemporaryDirectory() as td:
        for i in range(args.runs):
            wp, mp, what = variant(rng, Path(td), i, args.target)
            rec = str(Path(args.record) / f"run-{i + 1}") if args.record else None
            s = run_demo(DemoOptions(world=wp, target=args.target, autopilot=args.autopilot, config=mp,
                                     seed=int(rng.integers(1, 1_000_000)), record=rec))
            rows.append((what, s))
            if args.out:
                with open(args.out, "a") as f:
                    f.write(json.dumps({"run": i + 1, **what, **s}) + "\n")
            print(f"run {i + 1}: {what}\n" + readable(s), flush=True)
    print(f"\nTable I, {args.target}, {args.autopilot}, {args.runs} runs (seed {args.seed})")
    print("| run | target (n, e) m | heading deg | mission | height (m) | error (m) | depth error (%) | EKF error (m) "
          "| EKF longitudinal error (%) | EKF along the approach, start -> end (m) | time (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for i, (what, s) in enumerate(rows):
        h, e, de = s.get("height_est_m"), s.get("height_error_m"), s.get("depth_error_m")
        dt = s.get("depth_true_m")
        pct = f"{100 * de / dt:+.2f}" if de is not None and dt else "-"
        le, lt = s.get("ekf_longitudinal_error_m"), s.get("ekf_longitudinal_true_m")
        lpct = f"{100 * le / lt:+.2f}" if le is not None and lt else "-"
        fmt = (lambda x, f="{:.3f}": f.format(x) if isinstance(x, (int, float)) else "-")
        print(f"| {i + 1} | {what['target_ned_m']} | {what['heading_deg']} | "
              f"{'ok' if s.get('mission_success') else 'failed'} | {fmt(h, '{:.2f}')} | {fmt(e, '{:+.3f}')} | {pct} | "
              f"{fmt(s.get('ekf_error_m'), '{:.2f}')} | {lpct} | {_approach(s)} | "
              f"{fmt((s.get('times_s') or {}).get('total'), '{:.1f}')} |")
    if args.target == "wind_turbine":
        print("\n| run | lambda time (s) | lambda steps | servoing time (s) | residual (px) | standard confidence "
              "(mean, least-most) | active confidence |")
        print("|---|---|---|---|---|---|---|")
        for i, (_, s) in enumerate(rows):
            tb = s.get("turbine") or {}
            lam, sv, ai = tb.get("lambda") or {}, tb.get("servo") or {}, tb.get("active_inference") or {}
            f = (lambda d, k, fm="{:.1f}": fm.format(d[k]) if isinstance(d.get(k), (int, float)) else "-")
            print(f"| {i + 1} | {f(lam, 'time_s')} | {lam.get('steps', '-')} | {f(sv, 'time_s')} | "
                  f"{f(sv, 'residual_px', '{:+.2f}')} | {f(ai, 'standard_confidence_mean', '{:.3f}')} "
                  f"({f(ai, 'standard_confidence_min', '{:.3f}')}-{f(ai, 'standard_confidence_max', '{:.3f}')}) | "
                  f"{f(ai, 'active_confidence', '{:.3f}')} |")
    hs = np.array([s["height_est_m"] for _, s in rows if s.get("height_error_m") is not None])
    es = np.array([s["height_error_m"] for _, s in rows if s.get("height_error_m") is not None])
    ts = np.array([(s.get("times_s") or {}).get("total", np.nan) for _, s in rows if s.get("mission_success")])
    truth, p_est, p_std, p_rmse = PAPER[args.target]
    print("\n| | truth (m) | estimate (m) | RMSE (m) | mission time (s) | runs measured |")
    print("|---|---|---|---|---|---|")
    print(f"| paper (AirSim) | {truth:.2f} | {p_est:.2f} +- {p_std:.2f} | {p_rmse:.2f} | - | 10 |")
    if len(hs):
        print(f"| this SITL | {truth:.2f} | {hs.mean():.2f} +- {hs.std(ddof=1) if len(hs) > 1 else 0.0:.2f} | "
              f"{math.sqrt(float(np.mean(es ** 2))):.3f} | {np.nanmean(ts):.1f} | {len(hs)} of {len(rows)} |")
    else:
        print(f"| this SITL | {truth:.2f} | - | - | - | 0 of {len(rows)} |")
    print(f"goal: RMSE <= {GOAL_RMSE_M[args.target]:.2f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
