"""Faults the mission and its links must survive, tried many times; prints what was survived.

    .venv/bin/python bench/faults.py [--fuzz 100000] [--flights] [--seed 0]

- ``--fuzz N``: N fuzzed CRC-valid MAVLink 2 frames misaddressed and N addressed into an in-process SITL of each
  personality (``harness.mavlink_fuzz.fuzz_sitl``), and 2N into the bridge's state tracker per dialect
  (``fuzz_tracker``). Survived: no handler error, nothing changed by a misaddressed frame, disarmed on the ground,
  parameters in range, still answering (SITL); no refused message changing the state and no implausible state
  (bridge).
- ``--flights``: the tower mission (``python -m companion demo``, real time, about 2.5 min each) over a lossy MAVLink
  path (``harness/lossy_link.py``) for each personality: 20 % loss and 100 ms delay each way, then 5 % loss in 1 s
  bursts. Survived: the mission within its bounds (height 0.3 m, depth 3 %, closest approach at least the stand-off
  less 1 m), or, where the autopilot's own offboard-loss failsafe took the vehicle, the companion stopping without
  taking it back (it never fights a failsafe) and the vehicle holding (end motion under 0.5 m).

The table: each fault, how often tried, how often survived, the worst figure of each run (altitude reached by a
fuzzed SITL; a flight's closest approach and end motion), the flights' time to the safe state is not measured here.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.lossy_link import Impairment  # noqa: E402
from harness.mavlink_fuzz import fuzz_sitl, fuzz_tracker  # noqa: E402
from harness.mission_demo import DemoOptions, readable, run_demo  # noqa: E402
from mavlink_bridge.dialects import ArduPilotDialect, Px4Dialect  # noqa: E402

LINKS = {"20 % loss, 100 ms each way": Impairment(loss=0.2, delay_s=0.1),
         "5 % loss in 1 s bursts": Impairment(loss=0.05, burst_s=1.0)}


def fuzz_rows(n: int, seed: int) -> list[tuple[str, str, str, str, str]]:
    rows = []
    for p in ("px4", "ardupilot"):
        r = fuzz_sitl(p, n, seed)
        ok = (not r.changed_by_misaddressed and not r.handler_errors and not r.armed and abs(r.altitude_m) < 0.5
              and not r.params_out_of_range and r.answers)
        notes = "; ".join(x for x in (
            "a misaddressed frame changed the state" if r.changed_by_misaddressed else "",
            f"{len(r.handler_errors)} handler errors (first: {r.handler_errors[0]})" if r.handler_errors else "",
            "armed" if r.armed else "", f"params out of range: {r.params_out_of_range}" if r.params_out_of_range
            else "", "" if r.answers else "no answer afterwards") if x)
        rows.append((f"fuzzed frames into the SITL ({p})", f"{r.misaddressed + r.addressed}", "yes" if ok else "NO",
                     f"altitude {r.altitude_m:+.2f} m, {r.wall_s:.0f} s", notes or "-"))
    for name, d in (("px4", Px4Dialect()), ("ardupilot", ArduPilotDialect())):
        r = fuzz_tracker(d.mode_name, 2 * n, seed)
        rows.append((f"fuzzed telemetry into the bridge ({name})", f"{r.parsed}", "yes" if not r.bad else "NO",
                     f"{r.refused} refused, {r.changed} folded in", "; ".join(r.bad[:3]) or "-"))
    return rows


def flight_rows(seed: int) -> list[tuple[str, str, str, str, str]]:
    rows = []
    for label, link in LINKS.items():
        for p in ("px4", "ardupilot"):
            imp = Impairment(link.loss, link.delay_s, link.burst_s, link.jitter_s, seed)
            s = run_demo(DemoOptions(autopilot=p, link=imp, timeout_s=400.0))
            print(readable(s), file=sys.stderr, flush=True)
            within = (s.get("mission_success") and abs(s["height_error_m"]) <= 0.3
                      and abs(s["depth_error_m"]) <= 0.03 * s["depth_true_m"]
                      and s["closest_approach_m"] >= 19.0)
            stopped = (not s.get("mission_success") and s.get("companion_exit") is not None
                       and (s.get("end_motion_m") or 0.0) < 0.5
                       and any("left offboard control" in e or "offboard_lost" in e for e in s.get("events", [])))
            outcome = "mission within bounds" if within else ("failsafe, companion stopped" if stopped
                                                              else f"FAILED: {s.get('reason') or s.get('error')}")
            lk = s.get("link") or {}
            lost = {w: f"{lk['dropped'][w] / max(lk['received'][w], 1):.1%}" for w in ("down", "up")} if lk else {}
            ca, em = s.get("closest_approach_m"), s.get("end_motion_m")
            rows.append((f"{label} ({p})", "1", "yes" if within or stopped else "NO",
                         f"closest {ca:.1f} m, end motion {em:.2f} m" if ca is not None and em is not None else "-",
                         f"{outcome}; lost {lost}"))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fuzz", type=int, default=100_000, help="fuzzed frames per phase and personality (0: none)")
    ap.add_argument("--flights", action="store_true", help="also the lossy-link flights (about 10 min)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    t0 = time.monotonic()
    rows = fuzz_rows(a.fuzz, 1217 + a.seed) if a.fuzz > 0 else []
    if a.flights:
        rows += flight_rows(a.seed)
    print("| fault | tried | survived | worst | notes |")
    print("|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print(f"\n{time.monotonic() - t0:.0f} s")
    return 0 if all(r[2] == "yes" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
