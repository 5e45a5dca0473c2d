"""``python -m companion demo``: the SITL and ``python -m companion run`` as two processes, the report scored
against the truth of the world file.

The demo is the scorer, so it may read what the companion never does: the world file (target heights and
positions) and the SITL's ``uav/{id}/sim/truth`` (the vehicle's true pose with every frame). The companion is the
same process that flies a real drone; it gets only the MAVLink URL and the Zenoh endpoint of the camera.

Scores (all from truth):
- ``height_error_m``: the reported height less the true height of the target the report describes (the world's
  target of the configured class whose axis lies nearest the reported ``target_ned_m``);
- ``depth_error_m``: the reported depth less the true horizontal distance from the vehicle's true position at the
  moment of the height report to the target's axis;
- ``ekf_error_m``: the EKF's final top point less the true top (3D), and ``ekf_longitudinal_error_m``: its
  longitudinal distance ``x_c`` less the true one (camera axis, from the true pose at the end);
  ``ekf_approach_errors_m``: that longitudinal error at the start and the end of each approach step;
- ``closest_approach_m``: the least distance from the true vehicle position to any target's structure (its axis less
  its half-width at that height; trees and buildings by their footprint).
``success``: the mission reported success, the height error is within ``height_tolerance_m``, the depth error
within ``depth_tolerance`` of the depth, and the closest approach at least the stand-off less 1 m.

Positions the companion reports are about its own home; the SITL's truth gives that home in the world's frame (a
vehicle spawned away from the world's home, as in a fleet: :mod:`harness.fleet`).
"""

from __future__ import annotations

import bisect
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from configs.world import ElectricTower, Turbine, World, load_world
from harness.foxglove_client import start_client
from harness.intruder import start_intruder
from harness.lossy_link import Impairment, LossyRelay
from harness.ports import free_tcp_port, free_udp_port
from harness.sitl_process import REPO, start_sitl, stop_process


@dataclass
class DemoOptions:
    world: str = "configs/worlds/paper.yaml"
    target: str = "electric_tower"
    autopilot: str = "px4"
    speedup: float = 1.0
    seed: int | None = None
    record: str | None = None
    takeoff_m: float = 5.0
    handover: bool = False  # a ground-station pilot takes off to takeoff_m and hands over (harness.pilot)
    config: str | None = None
    timeout_s: float = 600.0  # of simulated time
    height_tolerance_m: float = 0.3
    depth_tolerance: float = 0.03
    extra_sitl: list[str] = field(default_factory=list)
    log_dir: str | None = None
    link: Impairment | None = None  # the MAVLink path SITL <-> companion through a lossy relay (each way)
    signing_key_hex: str | None = None  # MAVLink 2 signing, required by the SITL; the companion and pilot sign
    intruder: bool = False  # a third client without the key commands a landing and a disarm (harness.intruder)
    foxglove: bool = False  # the companion serves its live view (--foxglove) and a client counts what it gets


def half_width_m(t: ElectricTower | Turbine, h_m: float) -> float:
    """Half the target's horizontal extent about its axis at height ``h_m`` above its base (m)."""
    if isinstance(t, Turbine):  # the tower, and the nacelle with the hub above it; the blades: rotor_disc_distance_m
        if h_m > t.tower_height_m:
            return t.rotor_overhang_m + t.hub_radius_m if h_m < t.hub_height_m + 2.0 * t.hub_radius_m else 0.0
        f = max(0.0, h_m) / t.tower_height_m
        return t.tower_base_radius_m + (t.tower_top_radius_m - t.tower_base_radius_m) * f
    if h_m > t.height_m:
        return 0.0
    waist = t.waist_fraction * t.height_m
    arms = max((a.half_length_m for a in t.cross_arms if abs(a.height_m - h_m) < 2.5), default=0.0)
    w = 0.5 * (t.base_width_m + (t.top_width_m - t.base_width_m) * h_m / waist) if h_m < waist else 0.5 * t.top_width_m
    return max(w * math.sqrt(2.0), arms)  # the square's corner, or a cross-arm near this height


def clearance_m(world: World, p_ned_m: np.ndarray) -> float:
    """Least distance from ``p_ned_m`` to any object of the world (targets by axis less half-width; a turbine's
    blades by the disc they sweep)."""
    best = math.inf
    alt = -float(p_ned_m[2])
    for t in world.targets:
        base = np.asarray(t.base_ned_m, dtype=float)
        d = math.hypot(p_ned_m[0] - base[0], p_ned_m[1] - base[1]) - half_width_m(t, alt - (-base[2]))
        top = t.height_m if isinstance(t, ElectricTower) else t.hub_height_m + t.blade_length_m
        if alt - (-base[2]) > top:
            d = math.hypot(max(d, 0.0), alt - (-base[2]) - top)
        if isinstance(t, Turbine):
            d = min(d, rotor_disc_distance_m(t, p_ned_m))
        best = min(best, d)
    return best


def rotor_disc_distance_m(t: Turbine, p_ned_m: np.ndarray) -> float:
    """Least distance from ``p_ned_m`` to the disc the blades sweep (centre the hub, radius the blade length, in the
    vertical plane facing the nacelle's heading)."""
    c = np.asarray(t.hub_ned_m, dtype=float)
    yaw = math.radians(t.nacelle_yaw_deg)
    n = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    d = np.asarray(p_ned_m, dtype=float) - c
    along = float(d @ n)
    r = float(np.linalg.norm(d - along * n))
    return abs(along) if r <= t.blade_length_m else math.hypot(along, r - t.blade_length_m)


def true_target(world: World, cls: str, est_ned_m) -> ElectricTower | Turbine | None:
    """The world's target of class ``cls`` nearest the estimated position (None without one)."""
    cands = [t for t in world.targets if (isinstance(t, ElectricTower) and cls == "electric_tower")
             or (isinstance(t, Turbine) and cls == "wind_turbine")]
    if not cands:
        return None
    if est_ned_m is None:
        return cands[0] if len(cands) == 1 else None
    e = np.asarray(est_ned_m, dtype=float)
    return min(cands, key=lambda t: math.hypot(t.base_ned_m[0] - e[0], t.base_ned_m[1] - e[1]))


def true_height_m(t: ElectricTower | Turbine) -> float:
    return t.height_m if isinstance(t, ElectricTower) else t.hub_height_m + t.blade_length_m


def measured_point(t: ElectricTower | Turbine) -> np.ndarray:
    """The point whose height the mission measures (world NED): a tower's top; a turbine's upper blade tip at
    'Mercedes', above the hub in the rotor's plane (in front of the tower's axis by the rotor's overhang)."""
    xy = t.hub_ned_m[:2] if isinstance(t, Turbine) else t.base_ned_m[:2]
    return np.array([float(xy[0]), float(xy[1]), -true_height_m(t)])


class Listener:
    """The demo's Zenoh subscriptions: the companion's report and events, the SITL's truth (vehicle pose)."""

    def __init__(self, session, vehicle_id: str, sim_id: str | None = None) -> None:
        from configs.wire.companion import decode, key

        self._decode = decode
        self.report: dict | None = None
        self.events: list[dict] = []
        self.truth: list[tuple[float, np.ndarray, np.ndarray]] = []  # (stamp, pos, q)
        self._truth_stamps: list[float] = []
        self.estimates: list[dict] = []
        self.statuses: list[dict] = []
        self.telemetry: list[dict] = []
        self.home_ned_m = np.zeros(3)  # the vehicle's home in the world's frame (its truth says; sitl.spawn)
        self._lock = threading.Lock()
        self.got_report = threading.Event()
        self._subs = [session.declare_subscriber(key(vehicle_id, "report"), self._on_report),
                      session.declare_subscriber(key(vehicle_id, "event"), self._on_event),
                      session.declare_subscriber(key(vehicle_id, "estimate"), self._on_estimate),
                      session.declare_subscriber(key(vehicle_id, "status"), self._on_status),
                      session.declare_subscriber(key(vehicle_id, "telemetry"), self._on_telemetry),
                      session.declare_subscriber(f"uav/{sim_id or vehicle_id}/sim/truth", self._on_truth)]

    def _on_report(self, sample) -> None:
        self.report = self._decode(sample.payload.to_bytes())
        self.got_report.set()

    def _on_event(self, sample) -> None:
        with self._lock:
            self.events.append(self._decode(sample.payload.to_bytes()))

    def _on_estimate(self, sample) -> None:
        with self._lock:
            self.estimates.append(self._decode(sample.payload.to_bytes()))

    def _on_status(self, sample) -> None:
        with self._lock:
            self.statuses.append(self._decode(sample.payload.to_bytes()))

    def _on_telemetry(self, sample) -> None:
        with self._lock:
            self.telemetry.append(self._decode(sample.payload.to_bytes()))

    def _on_truth(self, sample) -> None:
        m = json.loads(sample.payload.to_bytes())
        v = m.get("vehicle") or {}
        with self._lock:
            if "home_ned_m" in v:
                self.home_ned_m = np.asarray(v["home_ned_m"], float)
            self.truth.append((float(m["stamp"]), np.asarray(v["pos_ned_m"], float), np.asarray(v["q_wxyz"], float)))
            self._truth_stamps.append(float(m["stamp"]))

    def in_world(self, p_ned_m) -> np.ndarray | None:
        """A point of the vehicle's local NED (the companion's frame, about its home) in the world's frame."""
        return None if p_ned_m is None else np.asarray(p_ned_m, float) + self.home_ned_m

    def truth_at(self, stamp: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The true (position, quaternion) nearest ``stamp`` (the SITL's truth arrives in stamp order)."""
        with self._lock:
            ts = self._truth_stamps
            if not ts:
                return None
            i = bisect.bisect_left(ts, stamp)
            i = min(range(max(0, i - 1), min(len(ts), i + 1)), key=lambda k: abs(ts[k] - stamp))
            return self.truth[i][1], self.truth[i][2]


def ekf_approach_errors(lst: Listener, top_ned_m: np.ndarray,
                        steps: tuple[str, ...] = ("approach", "final_approach")) -> dict[str, dict[str, float]]:
    """The EKF's longitudinal distance error (``x_c[0]`` estimate - truth, m) at the first and the last estimate of
    each approach step, the truth from the true camera pose at the estimate's stamp: ``{step: {"start", "end",
    "start_true_m", "end_true_m"}}`` for the steps the flight had with an initialised EKF."""
    from companion.estimation.geometry import camera_from_world
    from companion.frames import matrix_from_quaternion

    out: dict[str, dict[str, float]] = {}
    for step in steps:
        ests = [e for e in lst.estimates if e.get("step") == step and isinstance(e.get("ekf"), dict)
                and e["ekf"].get("initialised") and e["ekf"].get("x_c_m") is not None]
        got: dict[str, float] = {}
        for name, e in (("start", ests[0]), ("end", ests[-1])) if ests else ():
            tp = lst.truth_at(float(e["stamp"]))
            if tp is None:
                continue
            x_true = float(camera_from_world(top_ned_m, tp[0], matrix_from_quaternion(tp[1]))[0])
            got[name], got[f"{name}_true_m"] = float(e["ekf"]["x_c_m"][0]) - x_true, x_true
        if got:
            out[step] = got
    return out


def measurement_errors(rep: dict, top_ned_m: np.ndarray, lst: Listener, fx_px: float) -> list[dict[str, Any]]:
    """Each of the report's height measurements against the truth: its height and depth errors, and for each of
    its two sightings the autopilot's altitude error (estimate - truth, m), its pitch error (deg, the companion's
    telemetry sample nearest the sighting; 1 deg moves a levelled row by ``fx tan(1 deg)``) and the top's row
    error (measured - true, px; the true row from the true pose, levelled as the companion levels it)."""
    from companion.frames import euler_zyx_from_matrix, matrix_from_quaternion

    H = -float(top_ned_m[2])
    out = []
    for m in rep.get("measurements") or []:
        d: dict[str, Any] = {"step": m["step"], "used": m["used"], "height_error_m": None, "depth_error_m": None,
                             "sightings": []}
        if m.get("height_m") is not None:
            d["height_error_m"] = m["height_m"] - H
        for k, sg in enumerate(m["sightings"]):
            tp = lst.truth_at(float(sg["stamp"]))
            if tp is None:
                continue
            yaw = euler_zyx_from_matrix(matrix_from_quaternion(tp[1]))[2]
            rel = top_ned_m - tp[0]
            x_c = math.cos(yaw) * rel[0] + math.sin(yaw) * rel[1]  # along the level optical axis
            row_true = fx_px * (-rel[2]) / x_c
            pitch_err = None
            with lst._lock:
                tel = min(lst.telemetry, key=lambda m: abs(float(m["stamp"]) - float(sg["stamp"])), default=None)
            if tel is not None and tel.get("q_wxyz") is not None:
                pitch_est = euler_zyx_from_matrix(matrix_from_quaternion(np.asarray(tel["q_wxyz"], float)))[1]
                pitch_err = math.degrees(pitch_est - euler_zyx_from_matrix(matrix_from_quaternion(tp[1]))[1])
            d["sightings"].append({"alt_error_m": sg["alt_m"] + float(tp[0][2]), "row_error_px": sg["row_px"] - row_true,
                                   "depth_true_m": x_c, "pitch_error_deg": pitch_err})
            if k == 0 and m.get("depth_m") is not None:
                d["depth_error_m"] = m["depth_m"] - x_c
        out.append(d)
    return out


def _write_truth(path: Path, world: World, opts: DemoOptions, rep: dict, lst: Listener) -> None:
    """The truth beside the record, for ``python -m companion report DIR --truth DIR/truth.json``: the target's
    base and height, the true longitudinal distance ``x_c`` of the measured point (:func:`measured_point`) from the
    true camera pose per frame, and
    that pose (position NED, m; attitude quaternion w, x, y, z); for a turbine its rotor (hub, blade length, the
    heading its axis faces)."""
    from companion.estimation.geometry import camera_from_world
    from companion.frames import matrix_from_quaternion

    t = true_target(world, opts.target, lst.in_world(rep.get("target_ned_m")))
    if t is None:
        return
    base = np.asarray(t.base_ned_m, dtype=float)
    top = measured_point(t)
    with lst._lock:
        samples = list(lst.truth)
    lon = [[s, float(camera_from_world(top, p, matrix_from_quaternion(q))[0])] for s, p, q in samples]
    out = {"target_base_ned_m": base.tolist(), "target_height_m": true_height_m(t), "longitudinal_m": lon,
           "vehicle_ned_m": [[s, *p.tolist()] for s, p, _ in samples],
           "vehicle_q_wxyz": [[s, *np.asarray(q, dtype=float).tolist()] for s, _, q in samples]}
    if isinstance(t, Turbine):
        out["rotor"] = {"hub_ned_m": [float(c) for c in t.hub_ned_m], "blade_length_m": t.blade_length_m,
                        "axis_yaw_deg": t.nacelle_yaw_deg}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out))


def finish_flight(world: World, opts: DemoOptions, lst: Listener) -> dict[str, Any]:
    """After the companion's report: watch the true pose for 2 s (the end action), score the flight, and how far
    the vehicle moved in those 2 s (``end_motion_m``); the truth beside the record when there is one."""
    with lst._lock:
        n0 = len(lst.truth)
    time.sleep(2.0)
    summary = score(world, opts, lst.report, lst)
    with lst._lock:
        after = [p for _, p, _ in lst.truth[n0:]]
    summary["end_motion_m"] = float(max(np.linalg.norm(p - after[0]) for p in after)) if len(after) > 1 else None
    if opts.record:
        _write_truth(Path(opts.record) / "truth.json", world, opts, lst.report, lst)
    return summary


def score(world: World, opts: DemoOptions, rep: dict, lst: Listener) -> dict[str, Any]:
    """The demo's JSON summary from the report and the truth (module docstring)."""
    from companion.estimation.geometry import camera_from_world
    from companion.frames import matrix_from_quaternion

    out: dict[str, Any] = {"target": opts.target, "world": world.name, "autopilot": opts.autopilot,
                           "mission_success": bool(rep.get("success")), "reason": rep.get("reason", ""),
                           "height_est_m": rep.get("height_m"), "depth_est_m": rep.get("depth_m"),
                           "times_s": rep.get("times_s", {}), "height_true_m": None, "height_error_m": None,
                           "depth_true_m": None, "depth_error_m": None, "ekf_error_m": None,
                           "ekf_longitudinal_error_m": None, "closest_approach_m": None}
    t = true_target(world, opts.target, lst.in_world(rep.get("target_ned_m")))
    if t is not None:
        H = true_height_m(t)
        top = measured_point(t)
        base = np.array([top[0], top[1], 0.0])
        out["height_true_m"] = H
        if rep.get("height_m") is not None:
            out["height_error_m"] = rep["height_m"] - H
        # the true depth at the height report: the vehicle's true position then (the estimate event's stamp)
        est = next((e for e in lst.estimates if e.get("height_m") is not None), None)
        if est is not None and rep.get("depth_m") is not None:
            tp = lst.truth_at(float(est["stamp"]))
            if tp is not None:
                out["depth_true_m"] = float(math.hypot(base[0] - tp[0][0], base[1] - tp[0][1]))
                out["depth_error_m"] = rep["depth_m"] - out["depth_true_m"]
        if rep.get("ekf_pos_ned_m") is not None:
            out["ekf_error_m"] = float(np.linalg.norm(lst.in_world(rep["ekf_pos_ned_m"]) - top))
        if rep.get("ekf_longitudinal_m") is not None:
            tp = lst.truth_at(float(rep["stamp"]))
            if tp is not None:
                x_true = float(camera_from_world(top, tp[0], matrix_from_quaternion(tp[1]))[0])
                out["ekf_longitudinal_true_m"] = x_true
                out["ekf_longitudinal_error_m"] = rep["ekf_longitudinal_m"] - x_true
        out["ekf_approach_errors_m"] = ekf_approach_errors(lst, top)
        from configs.camera import load_camera

        cam = opts.extra_sitl[opts.extra_sitl.index("--camera") + 1] if "--camera" in opts.extra_sitl else "default"
        out["measurement_errors"] = measurement_errors(rep, top, lst, load_camera(cam).fx)
    with lst._lock:
        poses = [p for _, p, _ in lst.truth]
    if poses:
        out["closest_approach_m"] = float(min(clearance_m(world, p) for p in poses))
    standoff = float(rep.get("standoff_m") or 0.0)
    ok = out["mission_success"] and out["height_error_m"] is not None \
        and abs(out["height_error_m"]) <= opts.height_tolerance_m \
        and out["depth_error_m"] is not None and abs(out["depth_error_m"]) <= opts.depth_tolerance * out["depth_true_m"] \
        and (out["closest_approach_m"] is None or out["closest_approach_m"] >= standoff - 1.0)
    out["success"] = bool(ok)
    if rep.get("turbine") is not None:  # the turbine's steps as the companion reported them
        out["turbine"] = rep["turbine"]
    return out


def _start_pilot(url: str, altitude_m: float, stop: threading.Event, signing_key_hex: str | None = None):
    """The ground-station pilot (harness.pilot) in a thread: take off, hand over; its link closes when done."""
    from harness.pilot import PilotLog, connect_pilot, hand_over

    log = PilotLog()

    def fly() -> None:
        try:
            v = connect_pilot(url, signing_key_hex=signing_key_hex)
        except Exception as exc:
            log.error = f"pilot link: {type(exc).__name__}: {exc}"
            log.done.set()
            return
        try:
            hand_over(v, altitude_m, log, stop=stop)
            stop.wait()  # stays connected, as a ground station does, until the demo ends
        finally:
            v.close()

    th = threading.Thread(target=fly, name="pilot", daemon=True)
    th.start()
    return log, th


def companion_command(port: int, opts: DemoOptions, zenoh_connect: list[str], vehicle_id: str = "uav1",
                      zenoh_mode: str = "peer") -> list[str]:
    """The argv of ``python -m companion run`` for a flight: MAVLink from the SITL's ``udp:127.0.0.1:PORT``, Zenoh
    only through ``zenoh_connect`` (no scouting), the take-off unless a pilot hands over, the record, the config
    and the signing key of ``opts``."""
    cmd = [sys.executable, "-m", "companion", "run", "--target", opts.target, "--mavlink", f"udpin:127.0.0.1:{port}",
           "--vehicle-id", vehicle_id, "--zenoh-mode", zenoh_mode, "--no-zenoh-scouting", "-v"]
    for ep in zenoh_connect:
        cmd += ["--zenoh-connect", ep]
    if not opts.handover:
        cmd += ["--takeoff", str(opts.takeoff_m)]
    if opts.record:
        cmd += ["--record", opts.record]
    if opts.config:
        cmd += ["--config", opts.config]
    if opts.signing_key_hex:
        cmd += ["--signing-key", opts.signing_key_hex]
    return cmd


def start_companion(cmd: list[str], log_path: Path) -> subprocess.Popen:
    """Start a companion command in the repository, in its own process group, its output into ``log_path``; torch
    and OpenMP on one thread as the mission config asks (the SITL takes the other core)."""
    with open(log_path, "wb") as out:  # the child holds its own copy of the descriptor
        return subprocess.Popen(cmd, cwd=REPO, stdout=out, stderr=subprocess.STDOUT,
                                env={**os.environ, "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"},
                                start_new_session=True)


def run_demo(opts: DemoOptions, log=lambda s: print(s, file=sys.stderr, flush=True),
             keep_statuses: bool = False) -> dict[str, Any]:
    """Start both processes, wait for the report, stop both, score; always stops what it started.
    ``keep_statuses``: the summary also holds every ``status`` message the companion published (benches)."""
    from configs.wire.zenoh_session import open_session

    world = load_world(opts.world)
    port, zp, zc = free_udp_port(), free_tcp_port(), free_tcp_port()
    logs = Path(opts.log_dir or tempfile.mkdtemp(prefix="companion-demo-"))
    logs.mkdir(parents=True, exist_ok=True)
    extra = list(opts.extra_sitl) + (["--seed", str(opts.seed)] if opts.seed is not None else [])
    pilot_port = free_udp_port() if opts.handover else None
    if pilot_port is not None:
        extra += ["--mavlink-out", f"udp:127.0.0.1:{pilot_port}"]
    if opts.signing_key_hex:
        extra += ["--signing-key", opts.signing_key_hex, "--require-signing"]
    intruder_port = free_udp_port() if opts.intruder else None
    if intruder_port is not None:
        extra += ["--mavlink-out", f"udp:127.0.0.1:{intruder_port}"]
    relay = None
    if opts.link is not None:  # the SITL sends to the relay, the relay to the companion's port (both ways impaired)
        up = replace(opts.link, seed=opts.link.seed + 1)
        relay = LossyRelay(free_udp_port(), port, opts.link, up).start()
    try:
        sitl = start_sitl(relay.listen_port if relay is not None else port, opts.world, opts.autopilot,
                          opts.speedup, extra, logs / "sitl.log", camera=True, zenoh_listen=f"tcp/127.0.0.1:{zp}")
    except BaseException:
        if relay is not None:
            relay.close()
        raise
    session = None
    comp: subprocess.Popen | None = None
    pilot: threading.Thread | None = None
    intruder: threading.Thread | None = None
    fox: threading.Thread | None = None
    pilot_stop = threading.Event()
    summary: dict[str, Any] = {"target": opts.target, "success": False, "error": ""}
    try:
        # Zenoh peers without scouting do not route for each other: the demo listens on its own endpoint and the
        # companion connects to both it and the SITL (a user would run a router, or scouting, instead)
        session = open_session(connect=[f"tcp/127.0.0.1:{zp}"], listen=[f"tcp/127.0.0.1:{zc}"],
                               multicast_scouting=False)
        lst = Listener(session, "uav1")
        cmd = companion_command(port, opts, [f"tcp/127.0.0.1:{zp}", f"tcp/127.0.0.1:{zc}"])
        fox_port = free_tcp_port() if opts.foxglove else None
        if fox_port is not None:
            cmd += ["--foxglove", str(fox_port)]
        comp = start_companion(cmd, logs / "companion.log")
        log(f"demo: sitl pid {sitl.pid}, companion pid {comp.pid}, logs in {logs}")
        if pilot_port is not None:
            pilot_log, pilot = _start_pilot(f"udpin:127.0.0.1:{pilot_port}", opts.takeoff_m, pilot_stop,
                                            opts.signing_key_hex)
        if intruder_port is not None:
            intruder_log, intruder = start_intruder(intruder_port, opts.autopilot, pilot_stop)
        if fox_port is not None:
            fox_log, fox = start_client(fox_port, pilot_stop)
        wall_limit = opts.timeout_s / max(opts.speedup, 0.1) + 60.0  # simulated bound, plus start-up
        t_end = time.monotonic() + wall_limit
        while time.monotonic() < t_end and comp.poll() is None and not lst.got_report.is_set():
            if sitl.poll() is not None:
                summary["error"] = f"the SITL exited with {sitl.returncode} (see {logs / 'sitl.log'})"
                break
            time.sleep(0.2)
        if lst.got_report.is_set():
            try:
                comp.wait(timeout=15.0)  # it commands the end action and exits
            except subprocess.TimeoutExpired:
                pass
            summary = finish_flight(world, opts, lst)
        elif not summary["error"]:
            summary["error"] = (f"the companion exited with {comp.returncode} before a report (see "
                                f"{logs / 'companion.log'})" if comp.poll() is not None
                                else f"no report within {wall_limit:.0f} s")
        if keep_statuses:
            with lst._lock:
                summary["statuses"] = list(lst.statuses)
        summary["events"] = [f"{e.get('step')}: {e.get('kind')}: {e.get('detail')}" for e in lst.events
                             if e.get("severity") in ("emergency", "alert", "critical", "error", "warning")][-20:]
    finally:
        pilot_stop.set()
        if pilot is not None:
            pilot.join(timeout=10.0)
            summary["pilot"] = {"steps": [f"{t:.1f} s: {w}" for t, w in pilot_log.steps], "error": pilot_log.error}
        if fox is not None:
            fox.join(timeout=5.0)
            summary["foxglove"] = fox_log.summary()
        if intruder is not None:
            intruder.join(timeout=5.0)
            summary["intruder"] = {"sent": intruder_log.sent, "acked": intruder_log.acked,
                                   "heard": intruder_log.heard, "error": intruder_log.error}
        if comp is not None:
            stop_process(comp, 10.0)
        summary["companion_exit"] = comp.returncode if comp is not None else None
        summary["sitl_exit"] = stop_process(sitl)
        if relay is not None:
            relay.close()
            c = relay.counters
            summary["link"] = {"received": dict(c.received), "dropped": dict(c.dropped),
                               "delivered": dict(c.delivered)}
        summary["logs"] = str(logs)
        if session is not None:
            session.close()
    return summary


def readable(s: dict[str, Any]) -> str:
    """The demo's report for a person."""
    def f(x, fmt="{:.2f}"):
        return fmt.format(x) if isinstance(x, (int, float)) and x is not None else "-"
    lines = [f"target {s.get('target')} in {s.get('world', '?')} ({s.get('autopilot', '?')}): "
             f"{'SUCCESS' if s.get('success') else 'FAILED'}" + (f" ({s['error']})" if s.get("error") else
                                                               f" ({s.get('reason', '')})")]
    if "height_true_m" in s:
        lines.append(f"  height {f(s.get('height_est_m'))} m, true {f(s.get('height_true_m'))} m, error "
                     f"{f(s.get('height_error_m'), '{:+.3f}')} m")
        lines.append(f"  depth  {f(s.get('depth_est_m'))} m, true {f(s.get('depth_true_m'))} m, error "
                     f"{f(s.get('depth_error_m'), '{:+.3f}')} m")
        lines.append(f"  EKF    error {f(s.get('ekf_error_m'), '{:.3f}')} m, longitudinal error "
                     f"{f(s.get('ekf_longitudinal_error_m'), '{:+.3f}')} m; closest approach "
                     f"{f(s.get('closest_approach_m'))} m")
        for step, a in (s.get("ekf_approach_errors_m") or {}).items():
            lines.append(f"  EKF    {step}: longitudinal error {f(a.get('start'), '{:+.2f}')} m at "
                         f"{f(a.get('start_true_m'), '{:.1f}')} m, {f(a.get('end'), '{:+.2f}')} m at "
                         f"{f(a.get('end_true_m'), '{:.1f}')} m")
        for m in s.get("measurement_errors") or []:
            sg = " / ".join(f"row {f(x['row_error_px'], '{:+.2f}')} px, altitude {f(x['alt_error_m'], '{:+.3f}')} m, "
                            f"pitch {f(x.get('pitch_error_deg'), '{:+.2f}')} deg at {f(x['depth_true_m'], '{:.1f}')} m"
                            for x in m["sightings"])
            lines.append(f"  {m['step']:<6} height error {f(m['height_error_m'], '{:+.3f}')} m, depth error "
                         f"{f(m['depth_error_m'], '{:+.3f}')} m{' (reported)' if m['used'] else ''}; {sg}")
        ts = s.get("times_s") or {}
        lines.append("  times  " + ", ".join(f"{k} {v:.1f} s" for k, v in ts.items() if isinstance(v, (int, float))))
    for e in s.get("events", [])[-5:]:
        lines.append(f"  ! {e}")
    return "\n".join(lines)
