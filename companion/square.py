"""The README's demo flight: start the SITL, connect through the bridge, arm, take off, fly a square in
offboard with position setpoints, (optionally hold an attitude), land, disarm, print one JSON summary.

``fly_square`` is the flight itself (any connected :class:`~mavlink_bridge.Vehicle`, real or simulated);
``run_demo`` wraps it with the SITL subprocess (launcher: :mod:`harness.sitl_process`), which it always
terminates.

Errors in the summary are measured from telemetry only (never simulator truth): for each corner, the
distance between the commanded corner and the reported position during a hold window after arrival
(max and RMS), and the largest distance from the straight leg while flying it.
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harness.ports import free_udp_port
from harness.sitl_process import connect_to_sitl, start_sitl, stop_process
from mavlink_bridge import (AttitudeTarget, BridgeError, PositionTarget, SetpointError, Vehicle)
from mavlink_bridge.state import LandedState, quat_from_euler


@dataclass
class FlightPlan:
    """The demo flight (SI units; times are simulated seconds, scaled by the SITL speed-up)."""

    altitude_m: float = 5.0
    side_m: float = 10.0
    accept_radius_m: float = 0.5
    accept_speed_mps: float = 0.5
    hold_s: float = 2.0  # hold window at each corner, where the error is measured
    leg_timeout_s: float = 40.0
    attitude_hold_s: float = 0.0  # > 0: hold a level attitude with hover thrust this long after the square
    speedup: float = 1.0


@dataclass
class Leg:
    corner_ned_m: list[float]
    time_s: float = math.nan  # wall time from the setpoint to arrival
    hold_max_error_m: float = math.nan
    hold_rms_error_m: float = math.nan
    track_max_deviation_m: float = math.nan
    samples: int = 0


@dataclass
class Summary:
    result: str = "failed"
    autopilot: str = ""
    error: str = ""
    legs: list[Leg] = field(default_factory=list)
    max_error_m: float = math.nan
    rms_error_m: float = math.nan
    times_s: dict[str, float] = field(default_factory=dict)
    attitude_hold: dict[str, float] = field(default_factory=dict)
    final_distance_to_home_m: float = math.nan
    setpoints_sent: int = 0
    events: list[str] = field(default_factory=list)


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-9), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def fly_square(v: Vehicle, plan: FlightPlan, log: Callable[[str], None] = lambda s: None,
               on_leg: Callable[[Leg], None] | None = None) -> Summary:
    """Arm, take off, fly the square in offboard, optionally hold an attitude, land and disarm.

    ``on_leg(leg)`` is called at the end of each corner's hold (e.g. for a test to read simulator truth).
    Never raises for a flight problem: the summary says what failed; the vehicle is told to land on failure.
    """
    sm = Summary(autopilot=v.autopilot)
    k = 1.0 / max(plan.speedup, 1e-3)  # simulated seconds -> wall seconds
    t0 = time.monotonic()
    phase = "preflight"
    try:
        v.wait_ready(max(60.0, 60.0 * k))  # position estimate, GPS fix, home, sensors (names what is missing)
        sm.times_s["ready"] = time.monotonic() - t0
        phase = "arm"
        v.arm()
        v.wait_for(lambda s: s.armed, 5.0)
        phase = "takeoff"
        t_tko = time.monotonic()
        v.takeoff(plan.altitude_m)
        v.wait_for(lambda s: -s.pos_ned_m[2] > plan.altitude_m - 0.3 and abs(s.vel_ned_mps[2]) < 0.3,
                   max(30.0, 30.0 * k))
        sm.times_s["takeoff"] = time.monotonic() - t_tko
        log(f"took off to {-v.state.pos_ned_m[2]:.2f} m in {sm.times_s['takeoff']:.1f} s")
        phase = "offboard"
        s0 = v.state
        start = np.array([s0.pos_ned_m[0], s0.pos_ned_m[1], -plan.altitude_m])
        t_off = time.monotonic()
        v.start_offboard(PositionTarget(start, yaw_rad=0.0))
        sm.times_s["offboard_entry"] = time.monotonic() - t_off
        a = plan.side_m
        corners = [start + d for d in (np.array([a, 0, 0]), np.array([a, a, 0]), np.array([0, a, 0]),
                                       np.array([0.0, 0, 0]))]
        prev = start
        t_sq = time.monotonic()
        for i, c in enumerate(corners):
            phase = f"leg {i + 1}"
            leg = _fly_leg(v, prev, c, plan, k)
            sm.legs.append(leg)
            if on_leg is not None:
                on_leg(leg)
            log(f"leg {i + 1} to {np.round(c, 2).tolist()}: {leg.time_s:.1f} s, hold max {leg.hold_max_error_m:.3f} m"
                f" rms {leg.hold_rms_error_m:.3f} m, track dev {leg.track_max_deviation_m:.3f} m")
            prev = c
        sm.times_s["square"] = time.monotonic() - t_sq
        errs = [leg for leg in sm.legs if leg.samples]
        sm.max_error_m = max(leg.hold_max_error_m for leg in errs)
        sm.rms_error_m = math.sqrt(sum(leg.hold_rms_error_m ** 2 * leg.samples for leg in errs)
                                   / sum(leg.samples for leg in errs))
        if plan.attitude_hold_s > 0:
            phase = "attitude hold"
            sm.attitude_hold = _attitude_hold(v, plan, k)
            log(f"attitude hold: {sm.attitude_hold}")
            v.set_setpoint(PositionTarget(prev, yaw_rad=0.0))
        phase = "land"
        t_land = time.monotonic()
        v.land()
        v.wait_for(lambda s: s.landed_state == LandedState.ON_GROUND and not s.in_air, max(60.0, 60.0 * k))
        try:
            v.wait_for(lambda s: not s.armed, max(6.0, 6.0 * k))  # auto-disarm after landing
        except TimeoutError:
            v.disarm()
            v.wait_for(lambda s: not s.armed, 5.0)
        sm.times_s["land"] = time.monotonic() - t_land
        s = v.state
        sm.final_distance_to_home_m = float(np.linalg.norm(s.pos_ned_m[:2] - (s.home.pos_ned_m[:2]
                                                                               if s.home else 0.0)))
        sm.result = "ok"
    except (BridgeError, TimeoutError) as exc:
        sm.error = f"{phase}: {type(exc).__name__}: {exc}"
        log(f"failed during {sm.error}")
        _abort(v, log)
    finally:
        sm.times_s["total"] = time.monotonic() - t0
        sm.setpoints_sent = v.streamer.sent if v.dialect else 0
        sm.events = [f"{e.kind}: {e.detail}" for e in list(v.events)[-20:]]
    return sm


def _fly_leg(v: Vehicle, a: np.ndarray, b: np.ndarray, plan: FlightPlan, k: float) -> Leg:
    leg = Leg(corner_ned_m=[float(x) for x in b])
    v.set_setpoint(PositionTarget(b, yaw_rad=0.0))
    t0 = time.monotonic()
    dev = 0.0
    deadline = t0 + max(plan.leg_timeout_s * k, 5.0)
    while True:
        s = v.state
        if not v.streaming:
            raise BridgeError(f"setpoint stream stopped: {v.streamer.stop_reason}")
        dev = max(dev, _seg_dist(s.pos_ned_m, a, b))
        if (np.linalg.norm(s.pos_ned_m - b) < plan.accept_radius_m
                and np.linalg.norm(s.vel_ned_mps) < plan.accept_speed_mps):
            break
        if time.monotonic() > deadline:
            raise TimeoutError(f"corner {np.round(b, 2).tolist()} not reached in {plan.leg_timeout_s:.0f} s "
                               f"(at {np.round(s.pos_ned_m, 2).tolist()})")
        time.sleep(0.02)
    leg.time_s = time.monotonic() - t0
    leg.track_max_deviation_m = dev
    errs = []
    t_end = time.monotonic() + plan.hold_s * k
    last_stamp = math.nan
    while time.monotonic() < t_end:
        s = v.state
        if s.pos_stamp_s != last_stamp:  # one sample per telemetry message
            last_stamp = s.pos_stamp_s
            errs.append(float(np.linalg.norm(s.pos_ned_m - b)))
        time.sleep(0.01)
    if errs:
        leg.samples = len(errs)
        leg.hold_max_error_m = max(errs)
        leg.hold_rms_error_m = math.sqrt(float(np.mean(np.square(errs))))
    return leg


def _attitude_hold(v: Vehicle, plan: FlightPlan, k: float) -> dict[str, float]:
    """Level attitude, current heading, hover thrust (PX4: MPC_THR_HOVER; ArduPilot: climb 0.5)."""
    s0 = v.state
    q = quat_from_euler(0.0, 0.0, s0.yaw_rad)
    if v.autopilot == "px4":
        target = AttitudeTarget(q, thrust_norm=float(v.get_param("MPC_THR_HOVER")))
    else:
        try:
            target = AttitudeTarget(q, climb_norm=0.5)
            v.dialect.check_setpoint(target)
        except SetpointError:
            target = AttitudeTarget(q, thrust_norm=float(v.get_param("MOT_THST_HOVER")))
    z0 = float(s0.pos_ned_m[2])
    v.set_setpoint(target)
    tilt_max = 0.0
    dz_max = 0.0
    t_end = time.monotonic() + plan.attitude_hold_s * k
    time.sleep(0.5 * k)  # settle
    while time.monotonic() < t_end:
        s = v.state
        if not v.streaming:
            raise BridgeError(f"setpoint stream stopped: {v.streamer.stop_reason}")
        r, p, _ = s.euler_rpy_rad
        tilt_max = max(tilt_max, math.degrees(math.hypot(r, p)))
        dz_max = max(dz_max, abs(float(s.pos_ned_m[2]) - z0))
        time.sleep(0.02)
    return {"duration_s": plan.attitude_hold_s, "max_tilt_deg": tilt_max, "max_altitude_change_m": dz_max}


def _abort(v: Vehicle, log: Callable[[str], None]) -> None:
    """After a failure: stop streaming and land if in the air; never leave the vehicle in offboard alone."""
    try:
        if v.dialect is not None and v.link_ok and v.state.armed:
            v.land()
            log("abort: land commanded")
    except BridgeError as exc:
        log(f"abort: land failed: {exc}")


# ---------------------------------------------------------------------------------------------------------
def run_demo(world: str = "configs/worlds/empty.yaml", autopilot: str = "px4", plan: FlightPlan | None = None,
             tlog: str | None = None, sitl_log: str | None = None, signing_key_hex: str | None = None,
             log: Callable[[str], None] = lambda s: print(s, file=sys.stderr)) -> dict[str, Any]:
    """Start the SITL, fly the demo through the bridge, stop the SITL; returns the summary as a dict."""
    plan = plan or FlightPlan()
    port = free_udp_port()
    sitl_log = sitl_log or str(Path(tempfile.gettempdir()) / f"sitl-demo-{port}.log")
    extra = ["--signing-key", signing_key_hex] if signing_key_hex else []
    proc = start_sitl(port, world, autopilot, plan.speedup, extra, sitl_log)
    log(f"sitl pid {proc.pid} -> udp:127.0.0.1:{port} (log {sitl_log})")
    sm = Summary()
    v: Vehicle | None = None
    try:
        overrides: dict[str, Any] = {"url": f"udpin:127.0.0.1:{port}", "tlog": tlog}
        if signing_key_hex:
            overrides["signing"] = {"key_hex": signing_key_hex, "incoming": "require"}
        v = connect_to_sitl(proc, overrides, 60.0)
        log(f"connected: {v.autopilot}, mode {v.state.mode}")
        sm = fly_square(v, plan, log)
    except BridgeError as exc:
        sm.error = f"connect: {type(exc).__name__}: {exc}"
        if proc.poll() is not None:
            sm.error += f" (SITL exited with {proc.returncode}; see {sitl_log})"
    finally:
        if v is not None:
            v.close()
        rc = stop_process(proc)
        log(f"sitl stopped (exit {rc})")
    out = asdict(sm)
    out["sitl_log"] = sitl_log
    return out
