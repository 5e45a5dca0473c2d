"""Orbit geometry (PX4 ``FlightTaskOrbit``, multicopter): the circle's limits and its setpoints.

Pure functions on the local NED frame about home (m, m/s, m/s^2, rad). The sign convention is PX4's (and
MAV_CMD_DO_ORBIT's): a positive velocity (positive radius in the command) circles clockwise seen from above.

- :func:`sanitize_orbit`: the radius clipped to ``[RADIUS_MIN_M, radius_max]`` (``MC_ORBIT_RAD_MAX``), the speed to
  ``VELOCITY_MAX_MPS``, and then the speed lowered so that the centripetal acceleration ``v^2 / r`` stays below
  ``ACCEL_MAX_MPS2`` (PX4 keeps the small radius and slows down: small radius and low speed is the safer pair);
- :func:`circle_setpoint`: on the circle, the horizontal velocity (tangential at the orbit speed plus a radial
  correction of 1/s times the radius error) and the centripetal acceleration feed-forward;
- :func:`orbit_yaw`: the heading of each ORBIT_YAW_BEHAVIOUR;
- :func:`on_circle` / :func:`closest_point_on_circle`: when the vehicle orbits and where it joins the circle from
  elsewhere (PX4 flies there in a straight line first).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from sitl.dynamics.rotation import wrap_pi

RADIUS_MIN_M = 1.0  # FlightTaskOrbit::_radius_min
VELOCITY_MAX_MPS = 10.0  # FlightTaskOrbit::_velocity_max
ACCEL_MAX_MPS2 = 2.0  # FlightTaskOrbit::_acceleration_max (centripetal)
ON_CIRCLE_TOL_M = 2.0  # FlightTaskOrbit::_horizontal_acceptance_radius
DEFAULT_RADIUS_M = RADIUS_MIN_M  # what a fresh orbit starts with before the command's values (PX4 activate())
DEFAULT_VELOCITY_MPS = 1.0
MAV_CMD_DO_ORBIT = 34


class OrbitYaw(IntEnum):
    """ORBIT_YAW_BEHAVIOUR."""

    HOLD_FRONT_TO_CIRCLE_CENTER = 0
    HOLD_INITIAL_HEADING = 1
    UNCONTROLLED = 2
    HOLD_FRONT_TANGENT_TO_CIRCLE = 3
    RC_CONTROLLED = 4


@dataclass(frozen=True)
class OrbitStatus:
    """The orbit being flown (for ORBIT_EXECUTION_STATUS): centre (local NED about home, m; z = the orbit's
    altitude), radius signed by direction (m, > 0 clockwise) and the yaw behaviour."""

    center_ned_m: np.ndarray
    radius_m: float
    yaw_behaviour: OrbitYaw


def sanitize_orbit(radius_m: float, velocity_mps: float, radius_max_m: float) -> tuple[float, float]:
    """PX4 ``_sanitizeParams``: ``(radius, signed velocity)`` within the limits (see the module text)."""
    r = min(max(abs(float(radius_m)), RADIUS_MIN_M), max(float(radius_max_m), RADIUS_MIN_M))
    v = min(max(float(velocity_mps), -VELOCITY_MAX_MPS), VELOCITY_MAX_MPS)
    if v * v >= ACCEL_MAX_MPS2 * r:
        v = math.copysign(math.sqrt(ACCEL_MAX_MPS2 * r), v)
    return r, v


def _radial(pos_xy: np.ndarray, center_xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit vector from the centre to the position and the distance (m). At the centre itself the direction is
    north (PX4 would sit there; the SITL leaves towards the circle's northern point)."""
    d = np.asarray(pos_xy, float)[:2] - np.asarray(center_xy, float)[:2]
    n = float(math.hypot(d[0], d[1]))
    if n < 1e-3:
        return np.array([1.0, 0.0]), n
    return d / n, n


def closest_point_on_circle(pos_xy: np.ndarray, center_xy: np.ndarray, radius_m: float) -> np.ndarray:
    """The point of the circle nearest the position (x, y; m)."""
    u, _ = _radial(pos_xy, center_xy)
    return np.asarray(center_xy, float)[:2] + u * radius_m


def on_circle(pos_ned_m: np.ndarray, center_ned_m: np.ndarray, radius_m: float, alt_tol_m: float) -> bool:
    """PX4 ``_is_position_on_circle``: within ``ON_CIRCLE_TOL_M`` of the radius and ``alt_tol_m`` of the altitude."""
    _, d = _radial(pos_ned_m, center_ned_m)
    return abs(d - radius_m) < ON_CIRCLE_TOL_M and abs(float(pos_ned_m[2]) - float(center_ned_m[2])) < alt_tol_m


def circle_setpoint(pos_xy: np.ndarray, center_xy: np.ndarray, radius_m: float,
                    velocity_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """PX4 ``_generate_circle_setpoints``: horizontal velocity and acceleration setpoints (x, y) on the circle.

    Velocity: ``velocity_mps`` along the tangent (clockwise for > 0) plus ``(radius - distance) * 1/s`` outwards;
    acceleration: the centripetal ``v^2 / r`` towards the centre."""
    u, d = _radial(pos_xy, center_xy)
    tangent = np.array([-u[1], u[0]])
    vel = tangent * velocity_mps + (radius_m - d) * u
    acc = -u * velocity_mps * velocity_mps / max(radius_m, RADIUS_MIN_M)
    return vel, acc


def orbit_yaw(behaviour: OrbitYaw, pos_xy: np.ndarray, center_xy: np.ndarray, radius_m: float,
              velocity_mps: float, initial_yaw_rad: float) -> tuple[float, float]:
    """PX4 ``_generate_circle_yaw_setpoints``: ``(yaw, yaw rate)`` (rad, rad/s; NaN = not controlled).

    RC_CONTROLLED is flown as UNCONTROLLED (the heading held) unless the caller applies the yaw stick."""
    u, _ = _radial(pos_xy, center_xy)
    rate = velocity_mps / max(radius_m, RADIUS_MIN_M)
    nan = float("nan")
    if behaviour == OrbitYaw.HOLD_INITIAL_HEADING:
        return float(initial_yaw_rad), nan
    if behaviour in (OrbitYaw.UNCONTROLLED, OrbitYaw.RC_CONTROLLED):
        return nan, nan
    if behaviour == OrbitYaw.HOLD_FRONT_TANGENT_TO_CIRCLE:
        s = 1.0 if velocity_mps >= 0 else -1.0
        return math.atan2(s * u[0], -s * u[1]), rate
    return math.atan2(-u[1], -u[0]), rate  # front to the centre (PX4's default for unknown values too)


def slew_yaw(yaw_prev_rad: float, yaw_target_rad: float, max_rate_radps: float, dt_s: float) -> float:
    """Move a yaw setpoint towards a target by at most ``max_rate * dt`` the short way round (PX4 SlewRateYaw)."""
    if not math.isfinite(yaw_prev_rad) or not math.isfinite(yaw_target_rad) or max_rate_radps <= 0:
        return yaw_target_rad
    err = wrap_pi(yaw_target_rad - yaw_prev_rad)
    step = max_rate_radps * max(dt_s, 0.0)
    return wrap_pi(yaw_prev_rad + min(max(err, -step), step))
