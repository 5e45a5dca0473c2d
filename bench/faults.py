"""Faults the mission and its links must survive, tried many times; prints what was survived.

    .venv/bin/python bench/faults.py [--fuzz 100000] [--flights] [--in-flight [--steps hover,approach]] [--load]
                                     [--seed 0]

- ``--fuzz N``: N fuzzed CRC-valid MAVLink 2 frames misaddressed and N addressed into an in-process SITL of each
  personality (``harness.mavlink_fuzz.fuzz_sitl``), and 2N into the bridge's state tracker per dialect
  (``fuzz_tracker``). Survived: no handler error, nothing changed by a misaddressed frame, disarmed on the ground,
  parameters in range, still answering (SITL); no refused message changing the state and no implausible state
  (bridge).
- ``--in-flight``: at every step of the tower mission, for each personality (one SITL each, the companion
  restarted and handed the hover back between steps; where the vehicle is near the tower, the pilot brings it home
  and a new companion takes off: ``harness/fault_flight.py``): the SITL frozen for 2 s and at
  once again for 10 s, then the companion killed (SIGKILL) and a new one started; on the next pass the pilot takes
  over at that step and a new companion is started. In the approach, before those, every camera fault of
  ``harness/camera_faults.py`` for 3 s each. The bounds are ``harness/fault_flight.py``'s
  (``*_problems``): the same as ``tests/flight/test_faults_in_flight.py``. Some 15-25 min per personality.
- ``--load``: the tower mission from start to end with both cores busy (``harness/cpu_hog.py``, one spinning
  process per core, ended by their ids), each personality: within its bounds, or the companion said it could not
  keep up (stale frames, no usable frame) and held.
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


STEPS = ("hover", "detect", "align", "approach", "measure", "climb", "final_approach", "standoff", "refine")


def _in_flight_personality(ap: str, steps: tuple[str, ...], tmp: Path) -> dict[str, list[dict]]:
    """Each fault at each step on one SITL; per fault a list of {step, at, result, problems}."""
    from harness.camera_faults import KINDS
    from harness.fault_flight import (FaultFlight, camera_fault, camera_problems, far_from_start, freeze,
                                      freeze_problems, hand_back, kill, kill_problems, record_tail, restart,
                                      restart_problems, start_over, takeover, takeover_problems)

    res: dict[str, list[dict]] = {k: [] for k in ("freeze 2 s", "freeze 10 s", "kill", "restart", "takeover",
                                                  "camera")}

    def note(kind: str, step: str, ff, r: dict, problems: list[str]) -> None:
        res[kind].append({"step": step, "at": ff.started_step(), "result": r, "problems": problems})
        print(f"{ap} {step:>14} {kind:<11} {'ok' if not problems else 'PROBLEMS: ' + '; '.join(problems)}",
              file=sys.stderr, flush=True)

    with FaultFlight(tmp / ap, ap, camera_faults=True) as ff:
        n_ev = ff.n_events()
        ff.start_companion(5.0, record=True)
        for step in steps:
            for phase in ("kill", "takeover"):
                try:
                    if ff.companion is not None and ff.companion.poll() is None and res["restart"]:
                        n_ev = ff.n_events()
                        if far_from_start(ff):  # near the tower: home, land, and a new take-off
                            start_over(ff, record=True)
                        else:
                            hand_back(ff)
                    ff.wait_started(step, 300.0, n_ev)
                    if phase == "kill":
                        if step == "approach":  # the longest step: every camera fault, 3 s each
                            for kind in KINDS:
                                c = camera_fault(ff, kind)
                                note("camera", f"{step} ({kind})", ff, c, camera_problems(c))
                        for secs in (2.0, 10.0):
                            fr = freeze(ff, secs, after_s=0.5)
                            note(f"freeze {secs:g} s", step, ff, fr, freeze_problems(fr))
                        kl = kill(ff)
                        rec = record_tail(ff.records[-1], kl["stamp_s"])
                        kl["record"] = rec
                        pr = kill_problems(kl, ap) + ([] if rec["readable"] and rec["lost_s"] < 2.0 else
                                                      [f"record: {rec}"])
                        note("kill", step, ff, kl, pr)
                    else:
                        tk = takeover(ff)
                        note("takeover", step, ff, tk, takeover_problems(tk))
                    rs = restart(ff, record=True)
                    note("restart", step, ff, rs, restart_problems(rs, ap))
                except (TimeoutError, RuntimeError) as exc:  # the chain is broken: the steps left are not tried
                    print(f"{ap} {step}: {exc}", file=sys.stderr, flush=True)
                    res.setdefault("not reached", []).append({"step": step, "phase": phase, "error": str(exc)})
                    return res
    return res


def in_flight_rows(steps: tuple[str, ...]) -> list[tuple[str, str, str, str, str]]:
    import math
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix="faults-in-flight-"))
    rows = []
    for ap in ("px4", "ardupilot"):
        res = _in_flight_personality(ap, steps, tmp)
        cams = res["camera"]
        if cams:
            rr = [r["result"] for r in cams]
            fa = max(x["fault_after_s"] for x in rr)
            ho = max((x["hold_after_s"] for x in rr if math.isfinite(x["hold_after_s"])), default=math.nan)
            bad = "; ".join(f"{r['step']}: {', '.join(r['problems'])}" for r in cams if r["problems"])
            rows.append((f"camera faults, 3 s each, in the approach ({ap})", str(len(cams)),
                         f"{sum(not r['problems'] for r in cams)}/{len(cams)}",
                         f"fault event after {fa:.2f} s, hold after {ho:.2f} s (worst)",
                         bad or ", ".join(x["kind"] for x in rr)))
        for kind in ("freeze 2 s", "freeze 10 s", "kill", "restart", "takeover"):
            runs = res[kind]
            if not runs:
                continue
            ok = [r for r in runs if not r["problems"]]
            rr = [r["result"] for r in runs]

            def worst(key: str) -> float:
                xs = [x[key] for x in rr if isinstance(x.get(key), (int, float)) and math.isfinite(x[key])]
                return max(xs) if xs else math.nan

            exc = worst("excursion_m") if kind != "takeover" and kind != "restart" else worst("motion_m")
            safe = {"freeze 2 s": ("hold_after_s", "hold after"), "freeze 10 s": ("hold_after_s", "hold after"),
                    "kill": ("safe_after_s", "safe state after"), "takeover": ("stop_s", "last setpoint after"),
                    "restart": (None, "")}[kind]
            fig = f"moved {exc:.2f} m" + (f", {safe[1]} {worst(safe[0]):.2f} s" if safe[0] else "")
            if kind == "kill":
                lost = max((x["record"]["lost_s"] for x in rr), default=math.nan)
                fig += f"; record readable {sum(x['record']['readable'] for x in rr)}/{len(rr)}, last message " \
                       f"{lost:.2f} s before the kill (worst)"
            bad = "; ".join(f"{r['step']}: {', '.join(r['problems'])}" for r in runs if r["problems"])
            label = {"freeze 2 s": "SITL frozen 2 s (link lost)", "freeze 10 s": "SITL frozen 10 s (link lost)",
                     "kill": "companion killed (SIGKILL)", "restart": "companion restarted (no take-back)",
                     "takeover": "pilot takeover"}[kind]
            rows.append((f"{label} ({ap}), at each step", str(len(runs)), f"{len(ok)}/{len(runs)}", fig,
                         bad or f"steps: {', '.join(dict.fromkeys(r['step'] for r in runs))}"))
        for r in res.get("not reached", []):
            rows.append((f"step {r['step']} ({ap})", "1", "NO", "-", f"not reached for the {r['phase']}: {r['error']}"))
    return rows


def load_rows(seed: int) -> list[tuple[str, str, str, str, str]]:
    """The tower mission with both cores busy (harness/cpu_hog.py: one spinning process per core) from start to
    end, each personality: within the mission's bounds, or the companion said it could not keep up and held."""
    from harness.cpu_hog import CpuHog

    rows = []
    for p in ("px4", "ardupilot"):
        t0 = time.monotonic()
        with CpuHog() as hog:
            s = run_demo(DemoOptions(autopilot=p, seed=seed, timeout_s=600.0), keep_statuses=True)
            pids = hog.pids
        wall = time.monotonic() - t0
        print(readable(s), file=sys.stderr, flush=True)
        within = (s.get("mission_success") and abs(s["height_error_m"]) <= 0.3
                  and abs(s["depth_error_m"]) <= 0.03 * s["depth_true_m"] and s["closest_approach_m"] >= 19.0)
        said = [e for e in s.get("events", []) if "stale" in e or "no camera frame" in e]
        sts = s.get("statuses") or []
        perc = [x["rates_hz"]["perception"] for x in sts if isinstance((x.get("rates_hz") or {}).get("perception"),
                                                                      (int, float))]
        lat = [x["latency_ms"]["frame_to_setpoint_median"] for x in sts
               if isinstance((x.get("latency_ms") or {}).get("frame_to_setpoint_median"), (int, float))]
        total = (s.get("times_s") or {}).get("total")
        fig = (f"height {s.get('height_error_m', float('nan')):+.2f} m, depth {s.get('depth_error_m', float('nan')):+.2f}"
               f" m, closest {s.get('closest_approach_m') or float('nan'):.1f} m; mission {total or float('nan'):.0f} s"
               f" of autopilot time in {wall:.0f} s")
        notes = (f"{'within bounds' if within else 'FAILED: ' + str(s.get('reason') or s.get('error'))}; "
                 f"perception {min(perc, default=float('nan')):.1f}-{max(perc, default=float('nan')):.1f} Hz, "
                 f"frame -> setpoint median {max(lat, default=float('nan')):.0f} ms (worst status); "
                 f"hog pids {pids}" + (f"; said: {said[0]}" if said else ""))
        rows.append((f"tower mission, both cores busy ({p})", "1", "yes" if within or (said and not
                                                                                     s.get("mission_success"))
                     else "NO", fig, notes))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fuzz", type=int, default=100_000, help="fuzzed frames per phase and personality (0: none)")
    ap.add_argument("--flights", action="store_true", help="also the lossy-link flights (about 10 min)")
    ap.add_argument("--in-flight", action="store_true",
                    help="also the faults at every mission step (about 40 min for both personalities)")
    ap.add_argument("--steps", default=",".join(STEPS), help="the steps for --in-flight (comma-separated)")
    ap.add_argument("--load", action="store_true", help="also the tower mission with both cores busy (about 10 min)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    t0 = time.monotonic()
    rows = fuzz_rows(a.fuzz, 1217 + a.seed) if a.fuzz > 0 else []
    if a.flights:
        rows += flight_rows(a.seed)
    if a.in_flight:
        rows += in_flight_rows(tuple(x for x in a.steps.split(",") if x))
    if a.load:
        rows += load_rows(a.seed)
    print("| fault | tried | survived | worst | notes |")
    print("|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print(f"\n{time.monotonic() - t0:.0f} s")
    def survived(r: tuple[str, ...]) -> bool:  # "yes", or "k/n" with every run survived
        k, _, n = r[2].partition("/")
        return r[2] == "yes" or (bool(n) and k == n)

    return 0 if all(survived(r) for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
