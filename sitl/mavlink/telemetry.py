"""Telemetry: the vehicle snapshot the endpoint publishes and one builder per streamed MAVLink message.

Builders are pure: snapshot (SI units, local NED about home, body FRD) in, pymavlink message out, converted to
MAVLink's units at this one boundary (1e7 deg, mm, cm/s, cdeg, mV, cA). Time fields are simulator time since boot.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot.commander import FlightMode, Health, LandedState
from sitl.autopilot.control import ONE_G
from sitl.autopilot.orbit import OrbitStatus
from sitl.autopilot.types import EstimatedState, TrajectorySetpoint
from sitl.dynamics.rotation import euler_from_quat
from sitl.geo import NedFrame
from sitl.sensors import BaroSample, GpsSample, ImuSample, MagSample

# MAV_SYS_STATUS_SENSOR bits
S_GYRO, S_ACCEL, S_MAG, S_BARO, S_GPS = 1, 2, 4, 8, 32
S_RATE_CTRL, S_ATT_STAB, S_YAW_POS, S_Z_CTRL, S_XY_CTRL, S_MOTORS = 1024, 2048, 4096, 8192, 16384, 32768
S_AHRS, S_BATTERY, S_PREARM = 0x200000, 0x2000000, 0x10000000
SENSORS_PRESENT = (S_GYRO | S_ACCEL | S_MAG | S_BARO | S_GPS | S_RATE_CTRL | S_ATT_STAB | S_YAW_POS | S_Z_CTRL
                   | S_XY_CTRL | S_MOTORS | S_AHRS | S_BATTERY | S_PREARM)


@dataclass(frozen=True)
class VehicleSnapshot:
    """What telemetry reports at one instant (the autopilot's view, never simulator truth)."""

    t_s: float
    est: EstimatedState
    armed: bool
    mode: FlightMode
    landed_state: LandedState
    in_failsafe: bool
    health: Health
    armable: bool
    home_lat_deg: float
    home_lon_deg: float
    home_alt_amsl_m: float
    imu: ImuSample | None = None
    gps: GpsSample | None = None
    baro: BaroSample | None = None
    mag: MagSample | None = None
    battery_voltage_v: float = 16.8
    battery_current_a: float = 0.0
    battery_consumed_mah: float = 0.0
    battery_remaining_pct: int = 100
    thrust_norm: float = 0.0
    att_sp_q_wxyz: np.ndarray | None = None
    traj_sp: TrajectorySetpoint | None = None
    load: float = 0.0
    orbit: OrbitStatus | None = None


def _ms(t_s: float) -> int:
    return max(0, int(round(t_s * 1e3))) & 0xFFFFFFFF


def _us(t_s: float) -> int:
    return max(0, int(round(t_s * 1e6)))


def _i32(v: float) -> int:
    return int(max(-2**31, min(2**31 - 1, round(v))))


def _i16(v: float) -> int:
    return int(max(-32768, min(32767, round(v))))


def _hdg_cdeg(q: np.ndarray) -> int:
    return int(round(math.degrees(euler_from_quat(q)[2]) * 100.0)) % 36000


def sys_status(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
    h = s.health
    health = (S_GYRO * h.gyro | S_ACCEL * h.accel | S_MAG * h.mag | S_BARO * h.baro | S_GPS * h.gps
              | S_RATE_CTRL | S_ATT_STAB | S_YAW_POS | S_Z_CTRL | S_XY_CTRL | S_MOTORS | S_AHRS
              | S_BATTERY | (S_PREARM if s.armable else 0))
    return mav.sys_status_encode(SENSORS_PRESENT, SENSORS_PRESENT, health, int(min(1000, s.load * 1000)),
                                 int(s.battery_voltage_v * 1000), int(s.battery_current_a * 100),
                                 int(s.battery_remaining_pct), 0, 0, 0, 0, 0, 0)


def extended_sys_state(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
    return mav.extended_sys_state_encode(0, int(s.landed_state))


def gps_raw_int(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message | None:
    g = s.gps
    if g is None:
        return mav.gps_raw_int_encode(_us(s.t_s), 0, 0, 0, 0, 65535, 65535, 65535, 65535, 0)
    vn, ve = float(g.vel_ned_mps[0]), float(g.vel_ned_mps[1])
    vel = math.hypot(vn, ve)
    cog = int(round(math.degrees(math.atan2(ve, vn)) * 100)) % 36000 if vel > 0.1 else 65535
    return mav.gps_raw_int_encode(_us(s.t_s), int(g.fix_type), _i32(g.lat_deg * 1e7), _i32(g.lon_deg * 1e7),
                                  _i32(g.alt_amsl_m * 1e3), min(65534, int(g.eph_m * 100)),
                                  min(65534, int(g.epv_m * 100)), min(65534, int(vel * 100)), cog,
                                  int(g.satellites), _i32(g.alt_amsl_m * 1e3), int(g.eph_m * 1e3),
                                  int(g.epv_m * 1e3))


def global_position_int(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
    e = s.est
    v = e.vel_ned_mps
    return mav.global_position_int_encode(_ms(s.t_s), _i32(e.lat_deg * 1e7), _i32(e.lon_deg * 1e7),
                                          _i32(e.alt_amsl_m * 1e3), _i32(-e.pos_ned_m[2] * 1e3),
                                          _i16(v[0] * 100), _i16(v[1] * 100), _i16(v[2] * 100), _hdg_cdeg(e.q_wxyz))


def local_position_ned(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message | None:
    if not s.health.local_position:  # as PX4 and ArduPilot: only once the estimator's position is usable
        return None
    p, v = s.est.pos_ned_m, s.est.vel_ned_mps
    return mav.local_position_ned_encode(_ms(s.t_s), *(float(c) for c in p), *(float(c) for c in v))


def attitude(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
    r, p, y = euler_from_quat(s.est.q_wxyz)
    w = s.est.rates_frd_radps
    return mav.attitude_encode(_ms(s.t_s), float(r), float(p), float(y), float(w[0]), float(w[1]), float(w[2]))


def attitude_quaternion(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
    q, w = s.est.q_wxyz, s.est.rates_frd_radps
    return mav.attitude_quaternion_encode(_ms(s.t_s), *(float(c) for c in q), float(w[0]), float(w[1]), float(w[2]))


def highres_imu(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message | None:
    if s.imu is None:
        return None
    a, g = s.imu.accel_frd_mps2, s.imu.gyro_frd_radps
    m = s.mag.field_frd_gauss if s.mag is not None else np.zeros(3)
    fields = 0x3F | (0x1C0 if s.mag is not None else 0)
    pa = pr = alt = temp = 0.0
    if s.baro is not None:
        pa, alt, temp = s.baro.pressure_hpa, s.baro.pressure_alt_m, s.baro.temperature_degc
        fields |= 0x200 | 0x800 | 0x1000
    return mav.highres_imu_encode(_us(s.t_s), *(float(c) for c in a), *(float(c) for c in g),
                                  *(float(c) for c in m), float(pa), float(pr), float(alt), float(temp), fields)


def scaled_imu(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message | None:
    """ArduPilot's first IMU in its units: specific force in mG, rates in mrad/s, field in mgauss (FRD)."""
    if s.imu is None:
        return None
    a = s.imu.accel_frd_mps2 * (1000.0 / ONE_G)
    g = s.imu.gyro_frd_radps * 1000.0
    m = s.mag.field_frd_gauss * 1000.0 if s.mag is not None else np.zeros(3)
    temp = s.baro.temperature_degc * 100.0 if s.baro is not None else 0.0
    return mav.scaled_imu_encode(_ms(s.t_s), *(_i16(c) for c in a), *(_i16(c) for c in g), *(_i16(c) for c in m),
                                 _i16(temp))


def altitude(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
    rel = -float(s.est.pos_ned_m[2])
    mono = s.baro.pressure_alt_m if s.baro is not None else s.est.alt_amsl_m
    return mav.altitude_encode(_us(s.t_s), float(mono), float(s.est.alt_amsl_m), rel, rel, float("nan"),
                               float("nan"))


def battery_status(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
    volts = [int(s.battery_voltage_v * 1000)] + [65535] * 9
    return mav.battery_status_encode(0, 1, 3, 32767, volts, int(s.battery_current_a * 100),
                                     int(s.battery_consumed_mah), -1, int(s.battery_remaining_pct))


def home_position(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message | None:
    if not s.health.global_position:  # home is set with the first 3D fix (ArduPilot: "origin set")
        return None
    return mav.home_position_encode(_i32(s.home_lat_deg * 1e7), _i32(s.home_lon_deg * 1e7),
                                    _i32(s.home_alt_amsl_m * 1e3), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                    0.0, 0.0, 0.0, _us(s.t_s))


def vfr_hud(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
    v = s.est.vel_ned_mps
    gs = float(math.hypot(v[0], v[1]))
    return mav.vfr_hud_encode(gs, gs, _hdg_cdeg(s.est.q_wxyz) // 100, int(round(100 * s.thrust_norm)),
                              float(s.est.alt_amsl_m), -float(v[2]))


def system_time(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
    return mav.system_time_encode(int(time.time() * 1e6), _ms(s.t_s))


def attitude_target(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message | None:
    if s.att_sp_q_wxyz is None:
        return None
    return mav.attitude_target_encode(_ms(s.t_s), 0, [float(c) for c in s.att_sp_q_wxyz], 0.0, 0.0, 0.0,
                                      float(s.thrust_norm))


def position_target_local_ned(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message | None:
    sp = s.traj_sp
    if sp is None:
        return None
    vals = list(sp.pos_ned_m) + list(sp.vel_ned_mps) + list(sp.acc_ned_mps2)
    mask = 0
    for i, v in enumerate(vals):
        if not math.isfinite(v):
            mask |= 1 << i
    if not math.isfinite(sp.yaw_rad):
        mask |= 1024
    if not math.isfinite(sp.yawspeed_radps):
        mask |= 2048
    f = [float(v) if math.isfinite(v) else 0.0 for v in vals]
    return mav.position_target_local_ned_encode(_ms(s.t_s), 1, mask, *f,
                                                float(sp.yaw_rad) if math.isfinite(sp.yaw_rad) else 0.0,
                                                float(sp.yawspeed_radps) if math.isfinite(sp.yawspeed_radps) else 0.0)


# ESTIMATOR_STATUS_FLAGS (ArduPilot's EKF_STATUS_FLAGS are the same bits)
E_ATTITUDE, E_VEL_HORIZ, E_VEL_VERT, E_POS_HORIZ_REL, E_POS_HORIZ_ABS, E_POS_VERT_ABS = 1, 2, 4, 8, 16, 32
E_CONST_POS_MODE, E_PRED_POS_HORIZ_REL, E_PRED_POS_HORIZ_ABS = 128, 256, 512


def estimator_flags(h: Health) -> int:
    """The estimator's solution as its status flags say it: attitude (gyro and accelerometer healthy) from the
    start; velocities and the relative horizontal position once the local position is usable, absolute positions
    with the global one; constant-position mode (no horizontal aiding) before."""
    f = E_ATTITUDE if h.gyro and h.accel else 0
    if not h.local_position:
        return f | E_CONST_POS_MODE
    f |= E_VEL_HORIZ | E_VEL_VERT | E_POS_HORIZ_REL | E_PRED_POS_HORIZ_REL
    if h.global_position:
        f |= E_POS_HORIZ_ABS | E_POS_VERT_ABS | E_PRED_POS_HORIZ_ABS
    return f


def _accuracy_m(s: VehicleSnapshot) -> tuple[float, float]:
    g = s.gps
    return (float(g.eph_m), float(g.epv_m)) if g is not None else (math.nan, math.nan)


def estimator_status(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
    """PX4's ESTIMATOR_STATUS: the flags, test ratios of a healthy filter (0.1), the GPS's accuracy."""
    eph, epv = _accuracy_m(s)
    return mav.estimator_status_encode(_us(s.t_s), estimator_flags(s.health), 0.1, 0.1, 0.1, 0.1, 0.0, 0.0,
                                       eph if math.isfinite(eph) else 0.0, epv if math.isfinite(epv) else 0.0)


def ekf_status_report(s: VehicleSnapshot, mav: mavlink.MAVLink) -> apm.MAVLink_message:
    """ArduPilot's EKF_STATUS_REPORT (its own dialect's message; packed with any dialect's encoder, its CRC_EXTRA
    travels with it): the flags and the variances of a healthy filter (0.1)."""
    return apm.MAVLink_ekf_status_report_message(estimator_flags(s.health), 0.1, 0.1, 0.1, 0.1, 0.0, 0.0)


def orbit_execution_status(s: VehicleSnapshot, mav: mavlink.MAVLink) -> mavlink.MAVLink_message | None:
    """ORBIT_EXECUTION_STATUS while orbiting (PX4: radius signed by direction, centre in MAV_FRAME_GLOBAL, z the
    orbit's altitude AMSL); nothing otherwise."""
    o = s.orbit
    if o is None:
        return None
    lat, lon, alt = NedFrame(s.home_lat_deg, s.home_lon_deg, s.home_alt_amsl_m).ned_to_geodetic(o.center_ned_m)
    return mav.orbit_execution_status_encode(_us(s.t_s), float(o.radius_m), 0, _i32(lat * 1e7), _i32(lon * 1e7),
                                             float(alt))


Builder = Callable[[VehicleSnapshot, mavlink.MAVLink], "mavlink.MAVLink_message | None"]

BUILDERS: dict[str, Builder] = {
    "SYS_STATUS": sys_status,
    "EXTENDED_SYS_STATE": extended_sys_state,
    "GPS_RAW_INT": gps_raw_int,
    "GLOBAL_POSITION_INT": global_position_int,
    "LOCAL_POSITION_NED": local_position_ned,
    "ATTITUDE": attitude,
    "ATTITUDE_QUATERNION": attitude_quaternion,
    "HIGHRES_IMU": highres_imu,
    "SCALED_IMU": scaled_imu,
    "ALTITUDE": altitude,
    "BATTERY_STATUS": battery_status,
    "HOME_POSITION": home_position,
    "VFR_HUD": vfr_hud,
    "SYSTEM_TIME": system_time,
    "ATTITUDE_TARGET": attitude_target,
    "POSITION_TARGET_LOCAL_NED": position_target_local_ned,
    "ESTIMATOR_STATUS": estimator_status,
    "EKF_STATUS_REPORT": ekf_status_report,
    "ORBIT_EXECUTION_STATUS": orbit_execution_status,
}

#: MAVLink message id -> builder name
BUILDER_IDS: dict[int, str] = {i: c.msgname for i, c in apm.mavlink_map.items() if c.msgname in BUILDERS}
