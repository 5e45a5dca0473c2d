"""Follow target (PX4 AUTO.FOLLOW_TARGET, multicopter): where to fly relative to a target, and how fast to get there.

Pure functions on the local NED frame about home (m, m/s, rad):

- :func:`target_course`: the target's course from its horizontal velocity, kept while it moves slower than
  ``MIN_COURSE_SPEED_MPS``;
- :func:`follow_point`: the point ``distance`` from the target at ``angle`` from its course (0 in front,
  clockwise, PX4's FLW_TGT_FA: 180 behind), ``height`` above home (FLW_TGT_ALT_M 0, constant; 1 terrain, the
  SITL's ground is flat so the same; 2, above the target's own altitude);
- :func:`step_toward`: a setpoint moved towards a goal by at most a speed per axis group (the follow setpoint's
  bound: FLW_TGT_MAX_VEL plus the target's own speed horizontally, the climb / descent limits vertically).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_COURSE_SPEED_MPS = 0.5
TARGET_TIMEOUT_S = 3.0  # a target not heard of for this long is lost: hold


@dataclass(frozen=True)
class FollowSettings:
    """Follow figures in SI units (PX4 parameter in brackets)."""

    height_m: float = 8.0  # FLW_TGT_HT
    distance_m: float = 8.0  # FLW_TGT_DST
    angle_rad: float = math.pi  # FLW_TGT_FA
    altitude_mode: int = 0  # FLW_TGT_ALT_M
    max_vel_mps: float = 5.0  # FLW_TGT_MAX_VEL


def target_course(vel_ned_mps: np.ndarray, course_prev_rad: float) -> float:
    """The target's course (rad from north, clockwise) from its velocity, or the previous one when it is slow or
    its velocity unknown (NaN)."""
    vn, ve = float(vel_ned_mps[0]), float(vel_ned_mps[1])
    if math.isfinite(vn) and math.isfinite(ve) and math.hypot(vn, ve) >= MIN_COURSE_SPEED_MPS:
        return math.atan2(ve, vn)
    return course_prev_rad


def follow_point(target_ned_m: np.ndarray, course_rad: float, s: FollowSettings) -> np.ndarray:
    """Where the vehicle should be (NED, m) for a target at ``target_ned_m`` moving along ``course_rad``."""
    a = course_rad + s.angle_rad
    t = np.asarray(target_ned_m, float)
    z = t[2] - s.height_m if s.altitude_mode == 2 else -s.height_m
    return np.array([t[0] + s.distance_m * math.cos(a), t[1] + s.distance_m * math.sin(a), z])


def step_toward(sp_ned_m: np.ndarray, goal_ned_m: np.ndarray, v_xy_mps: float, v_up_mps: float, v_dn_mps: float,
                dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Move a setpoint towards a goal by at most ``v_xy`` horizontally and ``v_up`` / ``v_dn`` vertically over
    ``dt_s``; returns the new setpoint and its velocity (the feed-forward)."""
    sp = np.asarray(sp_ned_m, float)
    d = np.asarray(goal_ned_m, float) - sp
    step = np.zeros(3)
    n = float(math.hypot(d[0], d[1]))
    lim = max(v_xy_mps, 0.0) * dt_s
    if n > 0.0:
        step[:2] = d[:2] * (min(n, lim) / n)
    step[2] = min(max(d[2], -max(v_up_mps, 0.0) * dt_s), max(v_dn_mps, 0.0) * dt_s)
    return sp + step, step / dt_s if dt_s > 0 else np.zeros(3)
