"""``python -m sitl run``: the SITL until SIGINT/SIGTERM (exits within 2 s), one log line per state change.

    python -m sitl run --world configs/worlds/empty.yaml [--speedup X] [--autopilot px4] [--no-camera]
        [--camera NAME] [--seed N] [--mavlink-out udp:HOST:PORT[:onboard|normal] ...] [--sysid N]
        [--param NAME=VALUE ...] [--signing-key HEX64 | --signing-key-file PATH [--require-signing]]
        [--sensors NAME] [--zenoh-connect ENDPOINT ...] [--zenoh-listen ENDPOINT ...] [--no-zenoh-scouting]
        [--spawn NORTH_M,EAST_M[,YAW_DEG]] [--vehicle-id NAME]

Default links are PX4 SITL's: API/companion link to udp:127.0.0.1:14540 (onboard profile) and ground station to
udp:127.0.0.1:14550 (normal profile). Any ``--mavlink-out`` replaces both.

Camera frames and truth go out on Zenoh (peer mode; multicast scouting unless ``--no-zenoh-scouting``;
``--zenoh-connect`` / ``--zenoh-listen`` take endpoints such as ``tcp/127.0.0.1:7447``). Several vehicles in one
world are several of these processes, each with its own ``--sysid``, ``--vehicle-id``, MAVLink port and
``--spawn`` (where it stands in the world, its home: :mod:`sitl.spawn`). A camera that cannot
start (no EGL, a bad camera config, a Zenoh session that cannot open) stops the command before flight with exit
code 2 and the reason; ``--no-camera`` flies without one.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

from sitl.stop_signal import install

log = logging.getLogger("sitl")

DEFAULT_OUTS = ["udp:127.0.0.1:14540:onboard", "udp:127.0.0.1:14550:normal"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--world", default="empty", help="world file (configs/worlds/NAME.yaml or a path)")
    p.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second (default 1)")
    p.add_argument("--autopilot", default="px4", help="autopilot personality: px4 or ardupilot")
    p.add_argument("--no-camera", action="store_true", help="do not start the camera publisher")
    p.add_argument("--camera", default="default", help="camera config (configs/camera/NAME.yaml or a path)")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to (a router or peer, e.g. tcp/127.0.0.1:7447), repeatable")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on (e.g. tcp/0.0.0.0:7447), repeatable")
    p.add_argument("--no-zenoh-scouting", action="store_true",
                   help="no Zenoh multicast scouting (peers only through --zenoh-connect / --zenoh-listen)")
    p.add_argument("--zenoh-mode", choices=["peer", "client"], default="peer",
                   help="Zenoh mode: peer (default) or client (through a router: every process connected to it by endpoint)")
    p.add_argument("--seed", type=int, default=None, help="sensor noise seed (default: the world's seed)")
    p.add_argument("--mavlink-out", action="append", default=None, metavar="udp:HOST:PORT",
                   help="MAVLink link target, repeatable (default 14540 onboard + 14550 normal)")
    p.add_argument("--sysid", type=int, default=1, help="MAVLink system id (default 1)")
    p.add_argument("--vehicle-id", default="uav1", help="vehicle name in Zenoh keys (default uav1)")
    p.add_argument("--spawn", default=None, metavar="NORTH_M,EAST_M[,YAW_DEG]",
                   help="start there in the world (metres from its home, heading in degrees): the vehicle's home")
    p.add_argument("--sensors", default="default", help="sensor config (configs/sensors/NAME.yaml)")
    p.add_argument("--vehicle", default="quadx", help="vehicle config (configs/vehicle/NAME.yaml)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set an autopilot parameter at boot, repeatable")
    p.add_argument("--signing-key", default=None, metavar="HEX64", help="MAVLink 2 signing key (32 bytes as hex)")
    p.add_argument("--signing-key-file", default=None, metavar="PATH",
                   help="file holding the signing key: 32 raw bytes or 64 hex digits")
    p.add_argument("--require-signing", action="store_true", help="with --signing-key: refuse unsigned frames")
    p.add_argument("--autopilot-hz", type=float, default=400.0, choices=[400.0, 250.0])


def _parse_params(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for it in items:
        name, sep, value = it.partition("=")
        if not sep:
            raise ValueError(f"--param {it!r}: expected NAME=VALUE")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--param {it!r}: value is not a number") from None
    return out


def _start_camera(args: argparse.Namespace, world, world_frame):
    """The Zenoh session (from the --zenoh-* options) and the camera publisher on it; raises if either fails."""
    from configs.camera import load_camera
    from configs.wire.zenoh_session import open_session
    from sitl.camera.publisher import CameraPublisher

    cam_cfg = load_camera(args.camera)
    session = open_session(args.zenoh_mode, connect=args.zenoh_connect, listen=args.zenoh_listen,
                           multicast_scouting=not args.no_zenoh_scouting)
    try:
        return CameraPublisher(world, cam_cfg, args.vehicle_id, None, session=session,
                               world_frame=world_frame), session
    except BaseException:
        session.close()
        raise


def _close_camera(camera, session) -> None:
    for what, obj in (("camera", camera), ("zenoh session", session)):
        if obj is not None:
            try:
                obj.close()
            except Exception as exc:
                log.error("%s close: %s", what, exc)


def main(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", stream=sys.stderr)
    stop = install()  # already done by ``python -m sitl``; here for callers of main() (see sitl.stop_signal)
    if stop.is_set():
        log.info("signal %d during start-up: stopping", stop.signum)
        return 0
    import os

    os.environ.setdefault("JSBSIM_DEBUG", "0")
    from configs.bridge import read_signing_key
    from configs.loader import ConfigError
    from configs.sensors import load_sensors
    from configs.vehicle import load_vehicle
    from configs.world import load_world
    from sitl.mavlink.link import parse_link_url
    from sitl.sim import Simulation
    from sitl.spawn import Spawn, WorldFrame, parse_spawn, vehicle_home

    try:
        world = load_world(args.world)
        vehicle = load_vehicle(args.vehicle)
        sensors = load_sensors(args.sensors)
        outs = [parse_link_url(u) for u in (args.mavlink_out or DEFAULT_OUTS)]
        params = _parse_params(args.param)
        key = read_signing_key(args.signing_key, args.signing_key_file)
        home = vehicle_home(world.home, parse_spawn(args.spawn) if args.spawn else Spawn())
        if not 0.01 <= args.speedup <= 1000.0:
            raise ValueError("--speedup must be within 0.01..1000")
        if not 1 <= args.sysid <= 250:
            raise ValueError("--sysid must be within 1..250")
    except (ConfigError, ValueError, OSError) as exc:
        log.error("%s", exc)
        return 2
    seed = world.seed if args.seed is None else args.seed
    stop.starting = False  # from here on resources are opened: a signal sets the flag and the run loop stops
    camera = session = None
    if not args.no_camera:  # before flight: a camera that cannot start is an error, not a silent flight
        try:
            camera, session = _start_camera(args, world, WorldFrame(world.home, home))
        except Exception as exc:
            log.error("camera cannot start: %s: %s (use --no-camera to fly without frames)",
                      type(exc).__name__, exc)
            return 2
        log.info("camera publishing on uav/%s/camera/image", args.vehicle_id)
    try:
        sim = Simulation(world, vehicle, sensors, personality=args.autopilot, seed=seed, outs=outs,
                         sysid=args.sysid, autopilot_hz=args.autopilot_hz, signing_key=key,
                         accept_unsigned=not args.require_signing, param_overrides=params, on_log=log.info,
                         home=home)
    except Exception as exc:  # a model or parameter that cannot be used: a clear error, not a traceback
        log.error("cannot start the simulation: %s: %s", type(exc).__name__, exc)
        _close_camera(camera, session)
        return 2
    if camera is not None:
        sim.add_step_hook(camera.on_step)
    if stop.is_set():  # a signal while the simulation was being built: the loop below returns at once
        log.info("signal %d during start-up: stopping", stop.signum)
    ports = sim.endpoint.local_ports if sim.endpoint else []
    log.info("world %s, autopilot %s, sysid %d, speedup %g, links %s (local ports %s)", world.name,
             args.autopilot, args.sysid, args.speedup, ", ".join(str(o) for o in outs), ports)
    if args.spawn:
        log.info("vehicle %s spawned at %s (home %.7f, %.7f, heading %.1f deg)", args.vehicle_id, args.spawn,
                 home.lat_deg, home.lon_deg, home.yaw_deg)
    if key is not None:
        log.info("MAVLink 2 signing on; unsigned frames %s", "refused" if args.require_signing else "accepted")
    t0 = time.monotonic()
    try:
        rtf = sim.run(stop, speedup=args.speedup)
    except Exception as exc:
        log.exception("simulation stopped by an error: %s", exc)
        return 1
    finally:
        _close_camera(camera, session)
        sim.close()
    log.info("stopped at t=%.2f s sim after %.1f s wall (real-time factor %.2f)", sim.t_s,
             time.monotonic() - t0, rtf)
    return 0
