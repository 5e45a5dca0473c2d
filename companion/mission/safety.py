"""The envelope every mission setpoint is held to: geofence, altitude band and speed (configs/mission safety).

Pure: a controller output in, the bounded output and what was clipped out. A non-finite position becomes a hold
at ``hold_ned_m``; the bridge checks its own limits again before anything is sent.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from companion.control.types import ControlOutput, OutputMode
from configs.mission import SafetyConfig


def bound_setpoint(out: ControlOutput, cfg: SafetyConfig, hold_ned_m: np.ndarray) -> tuple[ControlOutput, list[str]]:
    """Clip ``out`` (position mode) into the envelope around home; returns it and the names of what was clipped.

    Horizontal: within ``geofence_radius_m`` of home (scaled towards it). Vertical: altitude within
    ``[min_altitude_m, max_altitude_m]``. Velocity and acceleration feed-forward: speed at most ``max_speed_mps``.
    Attitude outputs pass unchanged (their limits are the controller's tilt and thrust bounds).
    """
    if out.mode is not OutputMode.POSITION:
        return out, []
    clipped: list[str] = []
    pos = np.array(out.pos_ned_m, dtype=float)
    if not np.all(np.isfinite(pos)):
        pos = np.array(hold_ned_m, dtype=float)
        clipped.append("non-finite position: hold")
    r = math.hypot(pos[0], pos[1])
    if r > cfg.geofence_radius_m:
        pos[:2] *= cfg.geofence_radius_m / r
        clipped.append("geofence")
    z = float(np.clip(pos[2], -cfg.max_altitude_m, -cfg.min_altitude_m))
    if z != pos[2]:
        clipped.append("altitude")
        pos[2] = z
    vel = np.array(out.vel_ned_mps, dtype=float)
    if np.all(np.isfinite(vel)):
        sp = float(np.linalg.norm(vel))
        if sp > cfg.max_speed_mps:
            vel *= cfg.max_speed_mps / sp
            clipped.append("speed")
    acc = np.array(out.acc_ned_mps2, dtype=float)
    if "geofence" in clipped or "altitude" in clipped:  # a clipped position must not be flown through
        vel = np.zeros(3)
        acc = np.full(3, np.nan)
    return dataclasses.replace(out, pos_ned_m=pos, vel_ned_mps=vel, acc_ned_mps2=acc), clipped


def hold_output(pos_ned_m: np.ndarray, yaw_rad: float) -> ControlOutput:
    """A position setpoint that holds ``pos_ned_m`` at ``yaw_rad`` (zero velocity)."""
    return ControlOutput(OutputMode.POSITION, pos_ned_m=np.asarray(pos_ned_m, dtype=float).copy(),
                         vel_ned_mps=np.zeros(3), yaw_rad=float(yaw_rad), yawspeed_radps=math.nan)
