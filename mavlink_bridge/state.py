"""The vehicle's state as telemetry tells it: one typed, immutable :class:`VehicleState`, and the tracker that
folds MAVLink messages into it.

Frames and units: positions and velocities local NED about the autopilot's local origin (m, m/s); attitude
quaternion ``[w, x, y, z]`` body FRD -> NED and Euler ZYX (roll, pitch, yaw) in rad; body rates FRD rad/s;
IMU specific force FRD m/s^2. ``stamp_s`` is autopilot time since boot (from ``time_boot_ms`` / ``time_usec``).
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass, field, replace
from enum import IntEnum
from typing import Any

import numpy as np

from mavlink_bridge.readiness import Readiness, assess

G0_MPS2 = 9.80665
MAX_STAMP_S = 2**32 / 1000.0  # time_boot_ms's range (49.7 days): a later time_usec does not move the clock

log = logging.getLogger("mavlink_bridge.state")

# What a flying vehicle's telemetry can say, per component: a message with a value outside (or not finite) is
# dropped whole and counted, so a corrupted or hostile frame never reaches the state the companion flies on.
_BOUNDS = {"pos_ned_m": 1e7, "vel_ned_mps": 1e3, "euler_rpy_rad": 2.0 * math.pi, "rates_frd_radps": 100.0,
           "accel_frd_mps2": 2e3, "gyro_frd_radps": 100.0, "lat_deg": 90.0, "lon_deg": 180.0, "alt_amsl_m": 1e5,
           "rel_alt_m": 1e5, "battery_voltage_v": 1e3, "battery_current_a": 1e4, "battery_remaining": 1.0}


def implausible(upd: dict[str, Any]) -> str | None:
    """Why a handler's fields cannot be the vehicle's (a value not finite or beyond :data:`_BOUNDS`, a quaternion
    whose norm is not 1 within 10 %, a home off the globe), or None when they can."""
    for k, v in upd.items():
        lim = _BOUNDS.get(k)
        if lim is not None:
            a = np.asarray(v, dtype=float)
            if not np.all(np.isfinite(a)) or np.any(np.abs(a) > lim):
                return f"{k} {np.round(a, 6).tolist()} outside +-{lim:g}"
        elif k == "q_wxyz":
            n = float(np.linalg.norm(np.asarray(v, dtype=float)))
            if not (math.isfinite(n) and abs(n - 1.0) < 0.1):
                return f"q_wxyz of norm {n:g}"
        elif k == "home" and not (abs(v.lat_deg) <= 90.0 and abs(v.lon_deg) <= 180.0
                                  and math.isfinite(v.alt_amsl_m) and abs(v.alt_amsl_m) <= 1e5):
            return f"home {v.lat_deg:g}, {v.lon_deg:g}, {v.alt_amsl_m:g} m off the globe"
    return None


class LandedState(IntEnum):
    """MAV_LANDED_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    pos_ned_m: np.ndarray


def _nan3() -> np.ndarray:
    return np.full(3, np.nan)


@dataclass(frozen=True)
class VehicleState:
    """Everything the bridge knows about the vehicle. ``NaN`` / ``None`` = not received yet."""

    stamp_s: float = math.nan  # autopilot time of the newest sample
    pos_ned_m: np.ndarray = field(default_factory=_nan3)
    vel_ned_mps: np.ndarray = field(default_factory=_nan3)
    pos_stamp_s: float = math.nan
    q_wxyz: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    euler_rpy_rad: np.ndarray = field(default_factory=_nan3)  # ZYX: roll, pitch, yaw
    rates_frd_radps: np.ndarray = field(default_factory=_nan3)
    att_stamp_s: float = math.nan
    accel_frd_mps2: np.ndarray | None = None  # only where an IMU message is streamed
    gyro_frd_radps: np.ndarray | None = None
    imu_stamp_s: float = math.nan
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    alt_amsl_m: float = math.nan
    rel_alt_m: float = math.nan
    gps_fix_type: int = 0  # GPS_FIX_TYPE: 3 = 3D
    gps_satellites: int = 0
    home: Home | None = None
    armed: bool = False
    mode: str = "UNKNOWN"
    custom_mode: int = 0
    base_mode: int = 0
    system_status: int = 0
    landed_state: LandedState = LandedState.UNDEFINED
    battery_voltage_v: float = math.nan
    battery_current_a: float = math.nan
    battery_remaining: float = math.nan  # 0..1
    sensors_health: int = 0  # SYS_STATUS onboard_control_sensors_health
    sensors_present: int = 0  # SYS_STATUS onboard_control_sensors_present
    sensors_enabled: int = 0  # SYS_STATUS onboard_control_sensors_enabled
    sys_status_seen: bool = False
    estimator_flags: int | None = None  # EKF_STATUS_REPORT / ESTIMATOR_STATUS flags; None = not streamed

    @property
    def yaw_rad(self) -> float:
        return float(self.euler_rpy_rad[2])

    @property
    def in_air(self) -> bool:
        return self.landed_state in (LandedState.IN_AIR, LandedState.TAKEOFF, LandedState.LANDING)

    @property
    def readiness(self) -> "Readiness":
        """Position estimate, GPS fix, home and sensor health, each from telemetry (:mod:`mavlink_bridge.readiness`)."""
        return assess(self)


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ZYX Euler (rad) -> quaternion ``[w, x, y, z]`` body -> NED."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])


def euler_from_quat(q_wxyz: np.ndarray) -> np.ndarray:
    """Quaternion ``[w, x, y, z]`` -> ZYX Euler ``[roll, pitch, yaw]`` (rad)."""
    w, x, y, z = (float(v) for v in q_wxyz)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


class StateTracker:
    """Folds messages from the autopilot (one sysid/compid) into a :class:`VehicleState`; thread-safe.

    ``mode_name`` turns (custom_mode, base_mode) into a name (the dialect's job).
    """

    def __init__(self, mode_name: Any) -> None:
        self._mode_name = mode_name
        self._s = VehicleState()
        self._lock = threading.Lock()
        self._seen: set[str] = set()
        self._battery_status_seen = False
        #: messages dropped as implausible, per type, and the first one's reason
        self.rejected: dict[str, int] = {}
        self.first_rejection: str | None = None
        self.last_rejection: str | None = None

    def snapshot(self) -> VehicleState:
        with self._lock:
            return self._s

    def seen(self, msg_type: str) -> bool:
        with self._lock:
            return msg_type in self._seen

    def update(self, msg: Any) -> bool:
        """Apply one message; returns True if it changed the state."""
        t = msg.get_type()
        fn = getattr(self, f"_on_{t.lower()}", None)
        if fn is None:
            return False
        with self._lock:
            upd = fn(msg)
            if not upd:
                return False
            why = implausible(upd)
            if why is not None:
                self.rejected[t] = self.rejected.get(t, 0) + 1
                if self.rejected[t] == 1:
                    log.warning("%s dropped: %s", t, why)
                self.last_rejection = f"{t}: {why}"
                if self.first_rejection is None:
                    self.first_rejection = self.last_rejection
                return False
            if "q_wxyz" in upd:
                upd["q_wxyz"] = np.asarray(upd["q_wxyz"], dtype=float) / np.linalg.norm(upd["q_wxyz"])
            self._seen.add(t)
            stamp = upd.pop("_stamp", None)
            # newest autopilot time (NaN-safe); a jump back of more than 5 s is a reboot of the autopilot
            if stamp is not None and stamp <= MAX_STAMP_S and (not (stamp <= self._s.stamp_s)
                                                                or stamp < self._s.stamp_s - 5.0):
                upd["stamp_s"] = stamp
            self._s = replace(self._s, **upd)
        return True

    # --- one handler per message: returns the fields to replace (``_stamp`` = autopilot time in s)
    def _on_heartbeat(self, m: Any) -> dict[str, Any]:
        return {
            "armed": bool(m.base_mode & 128),
            "custom_mode": int(m.custom_mode),
            "base_mode": int(m.base_mode),
            "system_status": int(m.system_status),
            "mode": self._mode_name(int(m.custom_mode), int(m.base_mode)),
        }

    def _on_local_position_ned(self, m: Any) -> dict[str, Any]:
        ts = m.time_boot_ms * 1e-3
        return {
            "pos_ned_m": np.array([m.x, m.y, m.z], dtype=float),
            "vel_ned_mps": np.array([m.vx, m.vy, m.vz], dtype=float),
            "pos_stamp_s": ts,
            "_stamp": ts,
        }

    def _on_attitude(self, m: Any) -> dict[str, Any]:
        ts = m.time_boot_ms * 1e-3
        upd: dict[str, Any] = {
            "euler_rpy_rad": np.array([m.roll, m.pitch, m.yaw], dtype=float),
            "rates_frd_radps": np.array([m.rollspeed, m.pitchspeed, m.yawspeed], dtype=float),
            "att_stamp_s": ts,
            "_stamp": ts,
        }
        if "ATTITUDE_QUATERNION" not in self._seen:
            upd["q_wxyz"] = quat_from_euler(m.roll, m.pitch, m.yaw)
        return upd

    def _on_attitude_quaternion(self, m: Any) -> dict[str, Any]:
        ts = m.time_boot_ms * 1e-3
        q = np.array([m.q1, m.q2, m.q3, m.q4], dtype=float)
        upd: dict[str, Any] = {
            "q_wxyz": q,
            "rates_frd_radps": np.array([m.rollspeed, m.pitchspeed, m.yawspeed], dtype=float),
            "att_stamp_s": ts,
            "_stamp": ts,
        }
        if "ATTITUDE" not in self._seen:
            upd["euler_rpy_rad"] = euler_from_quat(q)
        return upd

    def _on_highres_imu(self, m: Any) -> dict[str, Any]:
        ts = m.time_usec * 1e-6
        return {
            "accel_frd_mps2": np.array([m.xacc, m.yacc, m.zacc], dtype=float),
            "gyro_frd_radps": np.array([m.xgyro, m.ygyro, m.zgyro], dtype=float),
            "imu_stamp_s": ts,
            "_stamp": ts,
        }

    def _on_scaled_imu(self, m: Any) -> dict[str, Any]:
        ts = m.time_boot_ms * 1e-3
        return {  # mG and mrad/s
            "accel_frd_mps2": np.array([m.xacc, m.yacc, m.zacc], dtype=float) * (G0_MPS2 / 1000.0),
            "gyro_frd_radps": np.array([m.xgyro, m.ygyro, m.zgyro], dtype=float) / 1000.0,
            "imu_stamp_s": ts,
            "_stamp": ts,
        }

    _on_scaled_imu2 = _on_scaled_imu

    def _on_global_position_int(self, m: Any) -> dict[str, Any]:
        ts = m.time_boot_ms * 1e-3
        return {
            "lat_deg": m.lat * 1e-7,
            "lon_deg": m.lon * 1e-7,
            "alt_amsl_m": m.alt * 1e-3,
            "rel_alt_m": m.relative_alt * 1e-3,
            "_stamp": ts,
        }

    def _on_gps_raw_int(self, m: Any) -> dict[str, Any]:
        upd: dict[str, Any] = {"gps_fix_type": int(m.fix_type), "gps_satellites": int(m.satellites_visible)}
        if "GLOBAL_POSITION_INT" not in self._seen and m.fix_type >= 3:
            upd.update(lat_deg=m.lat * 1e-7, lon_deg=m.lon * 1e-7, alt_amsl_m=m.alt * 1e-3)
        return upd

    def _on_home_position(self, m: Any) -> dict[str, Any]:
        return {
            "home": Home(m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3,
                         np.array([m.x, m.y, m.z], dtype=float))
        }

    def _on_extended_sys_state(self, m: Any) -> dict[str, Any]:
        try:
            ls = LandedState(int(m.landed_state))
        except ValueError:
            ls = LandedState.UNDEFINED
        return {"landed_state": ls}

    def _on_battery_status(self, m: Any) -> dict[str, Any]:
        self._battery_status_seen = True
        cells = [v for v in m.voltages if v != 65535]
        upd: dict[str, Any] = {}
        if cells:
            upd["battery_voltage_v"] = sum(cells) * 1e-3
        if m.current_battery >= 0:
            upd["battery_current_a"] = m.current_battery * 1e-2
        if m.battery_remaining >= 0:
            upd["battery_remaining"] = m.battery_remaining / 100.0
        return upd or {"battery_remaining": self._s.battery_remaining}

    def _on_ekf_status_report(self, m: Any) -> dict[str, Any]:
        return {"estimator_flags": int(m.flags)}

    def _on_estimator_status(self, m: Any) -> dict[str, Any]:
        return {"estimator_flags": int(m.flags), "_stamp": m.time_usec * 1e-6}

    def _on_sys_status(self, m: Any) -> dict[str, Any]:
        upd: dict[str, Any] = {"sensors_health": int(m.onboard_control_sensors_health),
                               "sensors_present": int(m.onboard_control_sensors_present),
                               "sensors_enabled": int(m.onboard_control_sensors_enabled),
                               "sys_status_seen": True}
        if not self._battery_status_seen:  # MAVSDK's rule: SYS_STATUS battery only without BATTERY_STATUS
            if m.voltage_battery != 65535:
                upd["battery_voltage_v"] = m.voltage_battery * 1e-3
            if m.current_battery >= 0:
                upd["battery_current_a"] = m.current_battery * 1e-2
            if m.battery_remaining >= 0:
                upd["battery_remaining"] = m.battery_remaining / 100.0
        return upd
