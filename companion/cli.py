"""Command line of the companion: ``python -m companion <command>``.

- ``demo``: start the SITL, fly a square in offboard through the bridge, print a JSON summary (:mod:`companion.demo`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys


def _add_demo(p: argparse.ArgumentParser) -> None:
    p.add_argument("--world", default="configs/worlds/empty.yaml", help="world file for the SITL")
    p.add_argument("--autopilot", default="px4", choices=["px4", "ardupilot"], help="SITL personality")
    p.add_argument("--altitude", type=float, default=5.0, help="flight altitude above home (m)")
    p.add_argument("--side", type=float, default=10.0, help="side of the square (m)")
    p.add_argument("--speedup", type=float, default=1.0, help="SITL speed-up factor")
    p.add_argument("--attitude-hold", type=float, default=0.0, metavar="S",
                   help="after the square, hold a level attitude with hover thrust for S seconds")
    p.add_argument("--tlog", default=None, help="record every MAVLink frame to this .tlog")
    p.add_argument("--sitl-log", default=None, help="SITL output file (default: a temporary file)")
    p.add_argument("--signing-key", default=None, metavar="HEX64", help="sign the link with this key")


def _demo(args: argparse.Namespace) -> int:
    from companion.demo import FlightPlan, run_demo

    if not (0.5 <= args.altitude <= 100 and 1 <= args.side <= 200 and 0.1 <= args.speedup <= 20):
        print("demo: --altitude 0.5..100, --side 1..200, --speedup 0.1..20", file=sys.stderr)
        return 2
    plan = FlightPlan(altitude_m=args.altitude, side_m=args.side, speedup=args.speedup,
                      attitude_hold_s=args.attitude_hold)
    summary = run_demo(args.world, args.autopilot, plan, tlog=args.tlog, sitl_log=args.sitl_log,
                       signing_key_hex=args.signing_key)
    print(json.dumps(_finite(summary), allow_nan=False))
    return 0 if summary["result"] == "ok" else 1


def _finite(x: object) -> object:
    """NaN/inf (a figure not measured) -> null, so the summary is strict JSON."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


COMMANDS = {"demo": (_add_demo, _demo, "fly the demo square in the SITL and print a JSON summary")}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m companion", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (add, _, help_text) in COMMANDS.items():
        add(sub.add_parser(name, help=help_text))
    args = parser.parse_args(argv)
    return int(COMMANDS[args.command][1](args) or 0)
