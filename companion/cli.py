"""Command line of the companion: ``python -m companion <command>``.

- ``run``: the companion process: camera and MAVLink in, the mission's setpoints out, status on Zenoh
  (:mod:`companion.runtime`).
- ``demo``: the SITL and ``run`` as two processes; the mission's report scored against the world's truth
  (:mod:`harness.mission_demo`).
- ``square``: start the SITL, fly a square in offboard through the bridge, print a JSON summary
  (:mod:`companion.square`).
- ``listen``: print the companion's messages from Zenoh, one line each (:mod:`companion.io.listen`).
- ``report``: PNG plots of a flight from its MCAP record (:mod:`companion.report`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path


def _add_square(p: argparse.ArgumentParser) -> None:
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


def _square(args: argparse.Namespace) -> int:
    from companion.square import FlightPlan, run_demo

    if not (0.5 <= args.altitude <= 100 and 1 <= args.side <= 200 and 0.1 <= args.speedup <= 20):
        print("square: --altitude 0.5..100, --side 1..200, --speedup 0.1..20", file=sys.stderr)
        return 2
    plan = FlightPlan(altitude_m=args.altitude, side_m=args.side, speedup=args.speedup,
                      attitude_hold_s=args.attitude_hold)
    summary = run_demo(args.world, args.autopilot, plan, tlog=args.tlog, sitl_log=args.sitl_log,
                       signing_key_hex=args.signing_key)
    print(json.dumps(_finite(summary), allow_nan=False))
    return 0 if summary["result"] == "ok" else 1


def _add_zenoh(p: argparse.ArgumentParser) -> None:
    """The Zenoh session's options (``configs.wire.zenoh_session.open_session``)."""
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on (repeatable)")
    p.add_argument("--no-zenoh-scouting", action="store_true",
                   help="no Zenoh multicast scouting (peers only through --zenoh-connect / --zenoh-listen)")
    p.add_argument("--zenoh-mode", choices=["peer", "client"], default="peer",
                   help="Zenoh mode: peer (default) or client (through a router: every process connected to it by endpoint)")


def _add_run(p: argparse.ArgumentParser) -> None:
    p.add_argument("--target", required=True, choices=["electric_tower", "wind_turbine"], help="what to measure")
    p.add_argument("--mavlink", default="udpin:0.0.0.0:14540",
                   help="autopilot link: udpin:HOST:PORT, udpout:, tcp:HOST:PORT or a serial device (/dev/ttyACM0)")
    p.add_argument("--baud", type=int, default=57600, help="serial baud rate")
    p.add_argument("--camera", default="zenoh",
                   help="'zenoh' (uav/<id>/camera/image, intrinsics from its header) or a cv2.VideoCapture source: "
                        "device index, /dev/videoN, RTSP/UDP URL, file")
    p.add_argument("--camera-calibration", default=None, metavar="FILE",
                   help="OpenCV calibration YAML (camera_matrix, distortion_coefficients) for a VideoCapture camera")
    p.add_argument("--vehicle-id", default="uav1", help="Zenoh key prefix uav/<id>/")
    p.add_argument("--config", default="default", help="mission config: configs/mission/NAME.yaml or a path")
    _add_zenoh(p)
    p.add_argument("--takeoff", type=float, default=None, metavar="ALT",
                   help="arm and take off to ALT m first (without it the companion never arms and waits for the "
                        "pilot to hand over a hover in OFFBOARD/GUIDED)")
    p.add_argument("--record", default=None, metavar="DIR", help="write the flight record (MCAP) into DIR")
    p.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                   help="Foxglove live view: a WebSocket server on PORT (default 8765) with the record's channels; "
                        "in Foxglove, open a Foxglove WebSocket connection to ws://HOST:PORT")
    p.add_argument("--foxglove-host", default="127.0.0.1", metavar="HOST",
                   help="address the live view listens on (0.0.0.0: every interface)")
    p.add_argument("--signing-key", default=None, metavar="HEX64",
                   help="MAVLink 2 signing with this 32-byte key: everything sent is signed, unsigned or wrongly "
                        "signed frames are refused (the autopilot needs the same key)")
    p.add_argument("--signing-key-file", default=None, metavar="PATH",
                   help="the signing key from a file (32 raw bytes or 64 hex digits; it stays out of the process "
                        "list)")
    p.add_argument("-v", "--verbose", action="store_true", help="log every event on stderr")


def _run(args: argparse.Namespace) -> int:
    import logging

    from companion.runtime import Runtime, RunOptions, SetupError

    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(levelname)s %(message)s")
    if args.takeoff is not None and not (1.0 <= args.takeoff <= 100.0):
        print("run: --takeoff must lie in [1, 100] m", file=sys.stderr)
        return 2
    from configs.bridge import read_signing_key

    try:
        key = read_signing_key(args.signing_key, args.signing_key_file)
    except ValueError as exc:
        print(f"run: {exc}", file=sys.stderr)
        return 2
    opts = RunOptions(target=args.target, mavlink=args.mavlink, baud=args.baud, camera=args.camera,
                      camera_calibration=args.camera_calibration, vehicle_id=args.vehicle_id, config=args.config,
                      zenoh_connect=args.zenoh_connect, zenoh_listen=args.zenoh_listen,
                      zenoh_scouting=not args.no_zenoh_scouting, zenoh_mode=args.zenoh_mode, takeoff_m=args.takeoff, record=args.record,
                      foxglove_port=args.foxglove, foxglove_host=args.foxglove_host,
                      signing_key_hex=key.hex() if key is not None else None)
    try:
        rt = Runtime(opts)
    except SetupError as exc:
        print(f"run: {exc}", file=sys.stderr)
        return 2
    rt.install_signals()
    return rt.run()


def _add_demo(p: argparse.ArgumentParser) -> None:
    p.add_argument("--world", default="configs/worlds/paper.yaml", help="world file for the SITL")
    p.add_argument("--target", default="electric_tower", choices=["electric_tower", "wind_turbine"])
    p.add_argument("--autopilot", default="px4", choices=["px4", "ardupilot"], help="SITL personality")
    p.add_argument("--speedup", type=float, default=1.0, help="SITL speed-up factor")
    p.add_argument("--seed", type=int, default=None, help="sensor noise seed of the SITL")
    p.add_argument("--record", default=None, metavar="DIR", help="the companion's flight record (MCAP) into DIR")
    p.add_argument("--config", default=None, help="the companion's mission config")
    p.add_argument("--logs", default=None, metavar="DIR", help="where the two processes' logs go")
    p.add_argument("--handover", action="store_true",
                   help="a ground-station pilot takes off and hands the hover over (the companion runs without "
                        "--takeoff)")
    p.add_argument("--link-loss", type=float, default=0.0, metavar="P",
                   help="the MAVLink path through a lossy relay: loss probability per datagram each way (0..1)")
    p.add_argument("--link-delay-ms", type=float, default=0.0, help="the relay's one-way delay (ms)")
    p.add_argument("--link-burst-s", type=float, default=0.0,
                   help="the relay loses whole windows of this length (s), each with probability --link-loss")
    p.add_argument("--link-seed", type=int, default=0, help="the relay's seed (the way back uses seed + 1)")
    p.add_argument("--signing-key", default=None, metavar="HEX64",
                   help="MAVLink 2 signing: the SITL requires it, the companion (and the pilot) sign with this key")
    p.add_argument("--intruder", action="store_true",
                   help="a third MAVLink client without the key commands a landing and a disarm every 2 s")
    p.add_argument("--json", action="store_true", help="the last line of stdout is the summary as one JSON object")


def _demo(args: argparse.Namespace) -> int:
    from harness.mission_demo import DemoOptions, readable, run_demo

    if not (0.1 <= args.speedup <= 10):
        print("demo: --speedup 0.1..10", file=sys.stderr)
        return 2
    link = None
    if args.link_loss > 0.0 or args.link_delay_ms > 0.0:
        from harness.lossy_link import Impairment

        try:
            link = Impairment(args.link_loss, args.link_delay_ms / 1000.0, args.link_burst_s, seed=args.link_seed)
        except ValueError as exc:
            print(f"demo: --link-*: {exc}", file=sys.stderr)
            return 2
    s = run_demo(DemoOptions(world=args.world, target=args.target, autopilot=args.autopilot, speedup=args.speedup,
                             seed=args.seed, record=args.record, config=args.config, log_dir=args.logs,
                             handover=args.handover, link=link, signing_key_hex=args.signing_key,
                             intruder=args.intruder))
    print(readable(s), flush=True)
    if args.json:
        print(json.dumps(_finite(s), allow_nan=False, default=str))
    return 0 if s.get("success") else 1


def _finite(x: object) -> object:
    """NaN/inf (a figure not measured) -> null, so the summary is strict JSON."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def _add_listen(p: argparse.ArgumentParser) -> None:
    p.add_argument("--vehicle-id", default="uav1", help="Zenoh key prefix uav/<id>/companion/**")
    p.add_argument("--json", action="store_true", help="print each payload's JSON instead of a readable line")
    _add_zenoh(p)
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")


def _listen(args: argparse.Namespace) -> int:
    from companion.io.listen import listen
    from configs.wire.zenoh_session import ZenohUnavailable, open_session

    if args.duration is not None and args.duration <= 0:
        print("listen: --duration must be > 0", file=sys.stderr)
        return 2
    try:
        session = open_session(args.zenoh_mode, connect=args.zenoh_connect, listen=args.zenoh_listen,
                               multicast_scouting=not args.no_zenoh_scouting)
    except ZenohUnavailable as exc:
        print(f"listen: {exc}", file=sys.stderr)
        return 2
    try:
        listen(session, args.vehicle_id, args.json, duration_s=args.duration)
    finally:
        session.close()
    return 0


def _add_report(p: argparse.ArgumentParser) -> None:
    p.add_argument("record", metavar="DIR", help="flight record: a .mcap file or a directory (its newest .mcap)")
    p.add_argument("--out", default=None, metavar="DIR", help="where the PNGs go (default: the record's directory)")
    p.add_argument("--truth", default=None, metavar="JSON",
                   help="JSON file with target_base_ned_m, target_height_m, longitudinal_m and/or rotor to plot too "
                        "(the demo writes truth.json beside the record)")


def _report(args: argparse.Namespace) -> int:
    from companion.report import make_report

    try:
        truth = json.loads(Path(args.truth).read_text()) if args.truth else None
        paths = make_report(args.record, args.out, truth)
    except (OSError, ValueError) as exc:
        print(f"report: {exc}", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    return 0


COMMANDS = {"run": (_add_run, _run, "the companion: fly the mission with a camera and a MAVLink autopilot"),
            "demo": (_add_demo, _demo, "the SITL and the companion as two processes; the report scored against truth"),
            "square": (_add_square, _square, "fly a square in the SITL and print a JSON summary"),
            "listen": (_add_listen, _listen, "print the companion's Zenoh messages, one line each"),
            "report": (_add_report, _report, "PNG plots of a flight from its MCAP record")}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m companion", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (add, _, help_text) in COMMANDS.items():
        add(sub.add_parser(name, help=help_text))
    args = parser.parse_args(argv)
    return int(COMMANDS[args.command][1](args) or 0)
