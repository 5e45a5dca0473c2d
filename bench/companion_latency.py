"""Companion latency, as CI flies: the SITL (camera rendered on the CPU) and ``python -m companion run`` sharing the
machine's cores, the tower mission in ``configs/worlds/paper.yaml`` at real-time speed.

    .venv/bin/python bench/companion_latency.py [--runs 1] [--threads 1 2] [--autopilot px4] [--world ...]

Figures come from the companion's own ``status`` messages on Zenoh (2 Hz, each over its last 500 frames / 200
perception runs / the bridge's recent setpoint sends), collected by the demo harness:
- frame -> setpoint: from a frame's stamp (the autopilot's clock of the exposure) to the first setpoint the mission
  computed with that frame's perception (the companion maps its clock onto the autopilot's; valid at speed-up 1);
- perception per frame: the detector, target choice, top point and tracker on one frame (ms), and as a share of
  one core (median ms x frames per second processed);
- the setpoint stream's p99 lateness, max(0, interval - 20 ms), while perception runs (a new setpoint goes out at
  once, between the ticks, so shorter intervals are normal).
``--threads``: the detector's torch threads (the mission config's ``perception_threads``), one row per value.
Goals: frame -> setpoint median at most 50 ms; stream p99 jitter at most 5 ms. Prints one table.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.mission_demo import DemoOptions, run_demo  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def _stat(statuses: list[dict], key: str, fn) -> float:
    xs = [s["latency_ms"].get(key) for s in statuses if s.get("latency_ms")]
    xs = [x for x in xs if isinstance(x, (int, float))]
    return float(fn(xs)) if xs else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--autopilot", default="px4", choices=["px4", "ardupilot"])
    ap.add_argument("--world", default="configs/worlds/paper.yaml")
    ap.add_argument("--threads", type=int, nargs="+", default=[1])
    args = ap.parse_args()
    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="latency-"))
    for threads, i in [(n, i) for n in args.threads for i in range(args.runs)]:
        m = yaml.safe_load((REPO / "configs/mission/default.yaml").read_text())
        m["perception_threads"] = threads
        cfg = tmp / f"mission-{threads}.yaml"
        cfg.write_text(yaml.safe_dump(m))
        s = run_demo(DemoOptions(world=args.world, autopilot=args.autopilot, seed=100 + i, config=str(cfg)),
                     keep_statuses=True)
        st = [m for m in s.get("statuses", []) if m.get("state") not in ("startup", "launch", "hover")]
        rate = [m["rates_hz"]["perception"] for m in st if isinstance(m["rates_hz"].get("perception"), (int, float))]
        frames = [m["rates_hz"]["frames"] for m in st if isinstance(m["rates_hz"].get("frames"), (int, float))]
        last = st[-1] if st else {}
        rows.append({
            "run": f"{i + 1} ({threads} thread{'s' if threads > 1 else ''})", "threads": threads, "ok": s.get("mission_success"),
            "lat_med": _stat(st, "frame_to_setpoint_median", np.median),
            "lat_p99": _stat(st, "frame_to_setpoint_p99", np.max),
            "perc_med": _stat(st, "perception_median", np.median),
            "jit_p99": _stat(st, "setpoint_interval_dev_p99", np.max),
            "jit_p99_med": _stat(st, "setpoint_interval_dev_p99", np.median),
            "perc_hz": float(np.median(rate)) if rate else float("nan"),
            "frame_hz": float(np.median(frames)) if frames else float("nan"),
            "dropped": last.get("frames_dropped"), "received": last.get("frames_received"),
            "backend": (last.get("detector") or {}).get("backend", "?")})
    print(f"\ncompanion latency, {args.autopilot}, {args.world}, speed-up 1, SITL and companion on this machine "
          f"({len(rows)} run(s))")
    print("| run | detector | mission | frame->setpoint median (ms) | p99, worst window (ms) | perception median (ms) "
          "| perception (Hz) | perception, share of one core | frames (Hz) | dropped / received | stream p99 jitter, median / worst window (ms) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['run']} | {r['backend']}, {r['threads']} thread{'s' if r['threads'] > 1 else ''} | "
              f"{'ok' if r['ok'] else 'failed'} | {r['lat_med']:.1f} | {r['lat_p99']:.1f} | "
              f"{r['perc_med']:.1f} | {r['perc_hz']:.1f} | {r['perc_med'] * r['perc_hz'] / 10.0:.0f} % | {r['frame_hz']:.1f} | {r['dropped']} / {r['received']} | "
              f"{r['jit_p99_med']:.2f} / {r['jit_p99']:.2f} |")
    print("goals: median frame->setpoint <= 50 ms, stream p99 jitter <= 5 ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
