"""``python -m harness.fleet``: several vehicles in one world, each a SITL and a companion of its own, every process
connected by endpoint to one Zenoh router (scouting off), each flight scored as ``python -m companion demo`` scores
one (:mod:`harness.mission_demo`).

    python -m harness.fleet [--world fleet] [--vehicle uav1:1:0,0:px4 --vehicle uav2:2:0,200:ardupilot ...]
                            [--speedup 1] [--logs DIR] [--json]

A vehicle is ``ID:SYSID:NORTH_M,EAST_M[,YAW_DEG][:AUTOPILOT]``: its Zenoh keys ``uav/ID/``, its MAVLink system
id, where it stands in the world (``python -m sitl run --spawn``) and its autopilot. Each SITL sends MAVLink to
its own port, where its companion listens. The router is ``python -m configs.wire.zenoh_router`` on loopback; on a
real network each machine's processes connect to their site's router instead (docs/companion_output.md).

Besides each flight's score, the run checks that no vehicle crossed into another's keys: every companion message
under ``uav/ID/`` names ``ID``; each SITL's truth names its vehicle and its home; a companion's telemetry (its
autopilot's local position, about its home) put in the world's frame follows its own vehicle's true position, and
its report measures the tower in front of its own vehicle.

Exit 0 when every flight is a success and the keys are clean, 1 when not.
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from configs.world import load_world
from harness.mission_demo import DemoOptions, Listener, companion_command, finish_flight, readable, start_companion
from harness.ports import free_tcp_port, free_udp_port
from harness.sitl_process import REPO, start_sitl, stop_process


@dataclass(frozen=True)
class FleetVehicle:
    """One vehicle of the fleet: Zenoh id, MAVLink system id, spawn ``"N,E[,YAW]"`` (m, deg) and autopilot."""

    vehicle_id: str
    sysid: int
    spawn: str = "0,0"
    autopilot: str = "px4"

    @staticmethod
    def parse(text: str) -> "FleetVehicle":
        """``ID:SYSID:N,E[,YAW][:AUTOPILOT]``; ValueError with the reason otherwise."""
        parts = text.split(":")
        if len(parts) not in (3, 4) or not parts[0]:
            raise ValueError(f"--vehicle {text!r}: expected ID:SYSID:NORTH_M,EAST_M[,YAW_DEG][:AUTOPILOT]")
        try:
            sysid = int(parts[1])
        except ValueError:
            raise ValueError(f"--vehicle {text!r}: the system id is not an integer") from None
        autopilot = parts[3] if len(parts) == 4 else "px4"
        if autopilot not in ("px4", "ardupilot"):
            raise ValueError(f"--vehicle {text!r}: the autopilot is px4 or ardupilot")
        return FleetVehicle(parts[0], sysid, parts[2], autopilot)


@dataclass
class FleetOptions:
    world: str = "configs/worlds/fleet.yaml"
    vehicles: list[FleetVehicle] = field(default_factory=lambda: [FleetVehicle("uav1", 1, "0,0", "px4"),
                                                                  FleetVehicle("uav2", 2, "0,200", "ardupilot")])
    target: str = "electric_tower"
    speedup: float = 1.0
    timeout_s: float = 600.0  # of simulated time
    takeoff_m: float = 5.0
    log_dir: str | None = None
    height_tolerance_m: float = 0.3
    depth_tolerance: float = 0.03
    track_tolerance_m: float = 3.0  # the companion's telemetry in the world's frame against its own truth


class KeyCensus:
    """Every sample under ``uav/**``: messages per key, and companion messages whose ``vehicle_id`` is not their
    key's (a crossing)."""

    def __init__(self, session) -> None:
        self.counts: dict[str, int] = {}
        self.crossed: list[str] = []
        self.truth_ids: dict[str, set[str]] = {}
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber("uav/**", self._on_sample)

    def _on_sample(self, sample) -> None:
        key = str(sample.key_expr)
        parts = key.split("/")
        named = None
        if len(parts) >= 4 and parts[2] in ("companion", "sim"):
            try:
                named = json.loads(sample.payload.to_bytes()).get("vehicle_id")
            except (ValueError, AttributeError):
                named = "<not JSON>"
        with self._lock:
            self.counts[key] = self.counts.get(key, 0) + 1
            if named is not None and named != parts[1] and len(self.crossed) < 20:
                self.crossed.append(f"{key}: vehicle_id {named!r}")

    def summary(self) -> dict[str, Any]:
        with self._lock:
            return {"counts": dict(self.counts), "crossed": list(self.crossed)}


def tracking_error_m(lst: Listener) -> float | None:
    """The largest distance between the companion's telemetry position put in the world's frame and its vehicle's
    true position at the nearest truth stamp (each vehicle's clock is its own SITL's)."""
    with lst._lock:
        tel = [(float(m["stamp"]), m["pos_ned_m"]) for m in lst.telemetry if m.get("pos_ned_m") is not None]
    errs = []
    for stamp, p in tel[::10]:
        tp = lst.truth_at(stamp)
        if tp is not None:
            errs.append(float(np.linalg.norm(lst.in_world(p) - tp[0])))
    return max(errs) if errs else None


def min_separation_m(listeners: dict[str, Listener]) -> float | None:
    """The least true distance between any two vehicles at the same simulator time (their truth, 1 s apart)."""
    ids = list(listeners)
    best = None
    for i, a in enumerate(ids):
        with listeners[a]._lock:
            samples = list(listeners[a].truth)
        for b in ids[i + 1:]:
            for stamp, pa, _ in samples[::12]:
                tp = listeners[b].truth_at(stamp)
                if tp is not None:
                    d = float(np.linalg.norm(pa - tp[0]))
                    best = d if best is None else min(best, d)
    return best


def _wait_port(port: int, proc: subprocess.Popen, timeout_s: float) -> None:
    """Until something listens on 127.0.0.1:port (the router), at most ``timeout_s``; raises if it exits first."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if proc.poll() is not None:
            raise RuntimeError(f"the Zenoh router exited with {proc.returncode}")
        with socket.socket() as s:
            s.settimeout(0.5)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise RuntimeError(f"the Zenoh router did not listen on {port} within {timeout_s:.0f} s")


def run_fleet(opts: FleetOptions, log=lambda s: print(s, file=sys.stderr, flush=True)) -> dict[str, Any]:
    """Start the router, the SITLs and the companions, wait for every report, score each flight, check the keys;
    always stops what it started."""
    from configs.wire.zenoh_session import open_session

    ids = [v.vehicle_id for v in opts.vehicles]
    if len(set(ids)) != len(ids) or len({v.sysid for v in opts.vehicles}) != len(ids):
        raise ValueError(f"the fleet's vehicle ids and system ids must differ: {opts.vehicles}")
    world = load_world(opts.world)
    demos = {v.vehicle_id: DemoOptions(world=opts.world, target=opts.target, autopilot=v.autopilot,
                                       takeoff_m=opts.takeoff_m, height_tolerance_m=opts.height_tolerance_m,
                                       depth_tolerance=opts.depth_tolerance) for v in opts.vehicles}
    logs = Path(opts.log_dir or tempfile.mkdtemp(prefix="fleet-"))
    logs.mkdir(parents=True, exist_ok=True)
    rp = free_tcp_port()
    router_ep = f"tcp/127.0.0.1:{rp}"
    procs: list[tuple[str, subprocess.Popen]] = []
    comps: dict[str, subprocess.Popen] = {}
    session = None
    out: dict[str, Any] = {"world": world.name, "vehicles": {}, "success": False, "error": ""}
    try:
        with open(logs / "router.log", "wb") as rl:
            router = subprocess.Popen([sys.executable, "-m", "configs.wire.zenoh_router", "--listen", router_ep],
                                      cwd=REPO, stdout=rl, stderr=subprocess.STDOUT, start_new_session=True)
        procs.append(("router", router))
        _wait_port(rp, router, 20.0)
        session = open_session("client", connect=[router_ep], multicast_scouting=False)
        census = KeyCensus(session)
        listeners = {v.vehicle_id: Listener(session, v.vehicle_id) for v in opts.vehicles}
        ports = {}
        for v in opts.vehicles:
            ports[v.vehicle_id] = port = free_udp_port()
            sitl = start_sitl(port, opts.world, v.autopilot, opts.speedup,
                              ["--sysid", str(v.sysid), "--spawn", v.spawn, "--zenoh-mode", "client"],
                              logs / f"sitl-{v.vehicle_id}.log", camera=True, vehicle_id=v.vehicle_id,
                              zenoh_connect=router_ep)
            procs.append((f"sitl {v.vehicle_id}", sitl))
        for v in opts.vehicles:
            cmd = companion_command(ports[v.vehicle_id], demos[v.vehicle_id], [router_ep], v.vehicle_id,
                                    zenoh_mode="client")
            comps[v.vehicle_id] = start_companion(cmd, logs / f"companion-{v.vehicle_id}.log")
        log(f"fleet: {len(ids)} vehicles through the router at {router_ep}, logs in {logs}")
        wall_limit = opts.timeout_s / max(opts.speedup, 0.1) + 90.0  # simulated bound, plus start-up
        t_end = time.monotonic() + wall_limit
        while time.monotonic() < t_end and not all(lst.got_report.is_set() for lst in listeners.values()):
            dead = [name for name, p in procs if p.poll() is not None]
            dead += [f"companion {vid}" for vid, p in comps.items()
                     if p.poll() is not None and not listeners[vid].got_report.is_set()]
            if dead:
                out["error"] = f"{', '.join(dead)} exited before the reports (see {logs})"
                break
            time.sleep(0.2)
        else:
            if not all(lst.got_report.is_set() for lst in listeners.values()):
                out["error"] = f"not every report within {wall_limit:.0f} s"
        for v in opts.vehicles:
            lst = listeners[v.vehicle_id]
            if not lst.got_report.is_set():
                out["vehicles"][v.vehicle_id] = {"success": False, "error": "no report"}
                continue
            s = finish_flight(world, demos[v.vehicle_id], lst)
            s["sysid"], s["spawn"] = v.sysid, v.spawn
            s["home_ned_m"] = lst.home_ned_m.tolist()
            s["tracking_error_m"] = tracking_error_m(lst)
            s["truth_samples"] = len(lst.truth)
            out["vehicles"][v.vehicle_id] = s
        out["keys"] = census.summary()
        out["min_separation_m"] = min_separation_m(listeners)
        for vid, p in comps.items():
            try:
                p.wait(timeout=15.0)  # each commands its end action and exits
            except subprocess.TimeoutExpired:
                pass
        tracked = all((s.get("tracking_error_m") is not None and s["tracking_error_m"] <= opts.track_tolerance_m)
                      for s in out["vehicles"].values())
        out["success"] = (not out["error"] and not out["keys"]["crossed"] and tracked
                          and all(s.get("success") for s in out["vehicles"].values()))
    finally:
        for vid, p in comps.items():
            stop_process(p, 10.0)
            if vid in out["vehicles"]:
                out["vehicles"][vid]["companion_exit"] = p.returncode
        for name, p in reversed(procs):
            code = stop_process(p)
            if name.startswith("sitl "):
                out.setdefault("sitl_exit", {})[name[5:]] = code
        if session is not None:
            session.close()
        out["logs"] = str(logs)
    return out


def readable_fleet(out: dict[str, Any]) -> str:
    """The fleet's report for a person: each flight as the demo prints it, then the keys."""
    lines = [f"fleet in {out.get('world')}: {'SUCCESS' if out.get('success') else 'FAILED'}"
             + (f" ({out['error']})" if out.get("error") else "")]
    for vid, s in out.get("vehicles", {}).items():
        lines.append(f"{vid} (sysid {s.get('sysid')}, spawn {s.get('spawn')}): tracking error "
                     f"{s.get('tracking_error_m')} m")
        lines.append("  " + readable(s).replace("\n", "\n  "))
    keys = out.get("keys") or {}
    prefixes: dict[str, int] = {}
    for k, n in (keys.get("counts") or {}).items():
        prefixes[k.split("/")[1]] = prefixes.get(k.split("/")[1], 0) + n
    lines.append(f"keys: {prefixes} messages per vehicle, crossed {keys.get('crossed')}; least separation "
                 f"{out.get('min_separation_m')} m")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m harness.fleet", description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="configs/worlds/fleet.yaml")
    ap.add_argument("--vehicle", action="append", default=None, metavar="ID:SYSID:N,E[,YAW][:AUTOPILOT]")
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--timeout", type=float, default=600.0, help="simulated seconds to wait for the reports")
    ap.add_argument("--logs", default=None, metavar="DIR")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        opts = FleetOptions(world=a.world, speedup=a.speedup, timeout_s=a.timeout, log_dir=a.logs)
        if a.vehicle:
            opts.vehicles = [FleetVehicle.parse(t) for t in a.vehicle]
        out = run_fleet(opts)
    except (ValueError, RuntimeError) as exc:
        print(f"fleet: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(out, default=str) if a.json else readable_fleet(out), flush=True)
    return 0 if out["success"] else 1


if __name__ == "__main__":
    sys.exit(main())
