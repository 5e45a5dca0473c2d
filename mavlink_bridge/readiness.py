"""Is the vehicle ready for an autonomous flight? A typed answer from what real autopilots report.

Measured on real ArduCopter: GPS fix and home arrive about 21 s before the estimator gives a position, and
arming in STABILIZE is accepted in that gap, after which GUIDED is refused ("requires position"). So readiness
asks for each of these, from telemetry only:

- ``position_estimate``: LOCAL_POSITION_NED arriving (its newest sample at most ``POSITION_MAX_AGE_S`` of autopilot
  time older than the newest telemetry), and, where the autopilot streams it, its estimator's flags
  (ArduPilot's EKF_STATUS_REPORT, PX4's ESTIMATOR_STATUS): attitude, horizontal and vertical velocity, absolute
  horizontal and vertical position, not in constant-position mode, initialised, no GPS glitch;
- ``gps_fix``: GPS_RAW_INT fix type 3D or better;
- ``home``: HOME_POSITION received;
- ``sensors_healthy``: SYS_STATUS received, and every sensor it lists as present and enabled among gyro,
  accelerometer, magnetometer, barometer and GPS is healthy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

POSITION_MAX_AGE_S = 1.0

# ESTIMATOR_STATUS_FLAGS / EKF_STATUS_FLAGS (the same bits in both messages)
EST_ATTITUDE = 1
EST_VELOCITY_HORIZ = 2
EST_VELOCITY_VERT = 4
EST_POS_HORIZ_ABS = 16
EST_POS_VERT_ABS = 32
EST_CONST_POS_MODE = 128
EST_UNINITIALIZED = 1024
EST_GPS_GLITCH = 32768
EST_REQUIRED = EST_ATTITUDE | EST_VELOCITY_HORIZ | EST_VELOCITY_VERT | EST_POS_HORIZ_ABS | EST_POS_VERT_ABS
EST_FORBIDDEN = EST_CONST_POS_MODE | EST_UNINITIALIZED | EST_GPS_GLITCH

# MAV_SYS_STATUS_SENSOR bits that an autonomous flight needs
SENSORS = {1: "gyro", 2: "accelerometer", 4: "magnetometer", 8: "barometer", 32: "GPS"}


@dataclass(frozen=True)
class Readiness:
    """Each condition for an autonomous flight; :attr:`missing` says in words what is not there yet."""

    position_estimate: bool
    gps_fix: bool
    home: bool
    sensors_healthy: bool
    missing: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return not self.missing


def assess(s: Any) -> Readiness:
    """Readiness of a :class:`~mavlink_bridge.state.VehicleState` (pure: reads its fields only)."""
    missing: list[str] = []
    fresh = (math.isfinite(s.pos_stamp_s) and bool(all(math.isfinite(v) for v in s.pos_ned_m))
             and s.stamp_s - s.pos_stamp_s <= POSITION_MAX_AGE_S)
    pos_ok = fresh
    if not fresh:
        missing.append("position estimate (no LOCAL_POSITION_NED yet)" if not math.isfinite(s.pos_stamp_s)
                       else f"position estimate (LOCAL_POSITION_NED {s.stamp_s - s.pos_stamp_s:.1f} s old)")
    if s.estimator_flags is not None:
        f = int(s.estimator_flags)
        lacking = EST_REQUIRED & ~f
        bad = f & EST_FORBIDDEN
        if lacking or bad:
            pos_ok = False
            words = [f"no {n}" for bit, n in ((EST_ATTITUDE, "attitude"), (EST_VELOCITY_HORIZ, "horizontal velocity"),
                                              (EST_VELOCITY_VERT, "vertical velocity"),
                                              (EST_POS_HORIZ_ABS, "absolute horizontal position"),
                                              (EST_POS_VERT_ABS, "absolute vertical position")) if lacking & bit]
            words += [n for bit, n in ((EST_CONST_POS_MODE, "constant-position mode"),
                                       (EST_UNINITIALIZED, "uninitialised"), (EST_GPS_GLITCH, "GPS glitch"))
                      if bad & bit]
            missing.append(f"position estimate (estimator flags 0x{f:x}: {', '.join(words)})")
    gps_ok = s.gps_fix_type >= 3
    if not gps_ok:
        missing.append(f"GPS 3D fix (fix type {s.gps_fix_type})")
    home_ok = s.home is not None
    if not home_ok:
        missing.append("home position")
    if not s.sys_status_seen:
        sensors_ok = False
        missing.append("sensor health (no SYS_STATUS yet)")
    else:
        watched = s.sensors_present & s.sensors_enabled
        unhealthy = [name for bit, name in SENSORS.items() if watched & bit and not s.sensors_health & bit]
        sensors_ok = not unhealthy
        if unhealthy:
            missing.append("healthy " + ", ".join(unhealthy))
    return Readiness(pos_ok, gps_ok, home_ok, sensors_ok, tuple(missing))
