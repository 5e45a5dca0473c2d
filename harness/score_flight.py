"""Score a flight flown by processes this one did not start (the containers of scripts/container-test.sh, a fleet):
listen on Zenoh for the companion's report and the SITL's truth, then score it as ``python -m companion demo``
does (harness.mission_demo: height and depth errors, EKF, closest approach, end motion).

    python -m harness.score_flight --zenoh-connect tcp/127.0.0.1:7447 [--world paper] [--target electric_tower]
                                   [--autopilot px4] [--vehicle-id uav1] [--timeout 600] [--json]

Exit 0 when the flight is a success within the demo's bounds, 1 when not, 2 when nothing came within the timeout.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from configs.wire.zenoh_session import open_session
from configs.world import load_world
from harness.mission_demo import DemoOptions, Listener, finish_flight, readable


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m harness.score_flight", description=__doc__.splitlines()[0])
    ap.add_argument("--zenoh-connect", action="append", required=True, metavar="ENDPOINT")
    ap.add_argument("--world", default="paper")
    ap.add_argument("--target", default="electric_tower")
    ap.add_argument("--autopilot", default="px4")
    ap.add_argument("--vehicle-id", default="uav1")
    ap.add_argument("--timeout", type=float, default=600.0, help="wall seconds to wait for the report")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    world = load_world(a.world)
    opts = DemoOptions(world=a.world, target=a.target, autopilot=a.autopilot)
    session = open_session("client", connect=a.zenoh_connect, multicast_scouting=False)  # through a router
    try:
        lst = Listener(session, a.vehicle_id)
        t_end = time.monotonic() + a.timeout
        while not lst.got_report.wait(1.0):
            if time.monotonic() > t_end:
                with lst._lock:
                    n_truth, n_status = len(lst.truth), len(lst.statuses)
                print(f"score_flight: no report within {a.timeout:.0f} s ({n_truth} truth samples, {n_status} "
                      f"statuses heard)", file=sys.stderr)
                return 2
        summary = finish_flight(world, opts, lst)
    finally:
        session.close()
    print(json.dumps(summary, default=str) if a.json else readable(summary), flush=True)
    return 0 if summary.get("success") else 1


if __name__ == "__main__":
    sys.exit(main())
