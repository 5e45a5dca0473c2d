"""The PX4 personality: PX4 custom modes, command semantics, bytewise params.

PX4 specifics implemented here and nowhere else:

- ``custom_mode = main << 16 | sub << 24`` (``px4_custom_mode.h``); DO_SET_MODE param2 = main, param3 = sub.
- COMPONENT_ARM_DISARM: param1 1/0, param2 = 21196 forces either way.
- NAV_TAKEOFF: param7 NaN -> ``MIS_TAKEOFF_ALT`` above home; a finite param7 is an AMSL altitude (PX4).
- Setpoints count as proof of life in any mode and are applied only in OFFBOARD (decoding: :mod:`offboard`).
- PARAM_VALUE: INT32 parameters are sent bytewise (int bits in the float field). PARAM_SET is decoded by the
  type the sender declares: INT32 bytewise (MAVSDK), REAL32 numeric (pymavlink ``param_set_send``).
"""

from __future__ import annotations

import math

import numpy as np

from sitl.autopilot.commander import (
    Commander,
    CommanderSettings,
    FailsafeAction,
    FlightMode,
    MavResult,
    Outcome,
)
from sitl.autopilot.follow import FollowSettings
from sitl.autopilot.mission_flight import RELATIVE_ALT_FRAMES
from sitl.autopilot.navigator import NavSettings
from sitl.autopilot.orbit import MAV_CMD_DO_ORBIT, OrbitYaw
from sitl.autopilot.offboard import (
    Decoded,
    decode_attitude_target,
    decode_position_target_global_int,
    decode_position_target_local_ned,
)
from sitl.autopilot.params import MAV_PARAM_TYPE_REAL32, ParamStore
from sitl.autopilot.sticks import Sticks, StickSettings, sticks_from_manual_control
from sitl.autopilot.personality import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_REPOSITION,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    CommandRequest,
    Personality,
    float_bits_of_int,
    int_of_float_bits,
    register,
)
from sitl.dynamics.rotation import wrap_pi
from sitl.geo import NedFrame

MAV_AUTOPILOT_PX4 = 12
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_DO_FLIGHTTERMINATION = 185
FORCE_MAGIC = 21196

# base_mode flags (MAV_MODE_FLAG)
CUSTOM_MODE_ENABLED, AUTO_ENABLED, GUIDED_ENABLED, STABILIZE_ENABLED, MANUAL_INPUT_ENABLED, SAFETY_ARMED = \
    1, 4, 8, 16, 64, 128

# (main, sub) of each mode, px4_custom_mode.h
PX4_MODES: dict[FlightMode, tuple[int, int]] = {
    FlightMode.MANUAL: (1, 0),
    FlightMode.ALTCTL: (2, 0),
    FlightMode.POSCTL: (3, 0),
    FlightMode.ORBIT: (3, 1),  # PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT
    FlightMode.AUTO_TAKEOFF: (4, 2),
    FlightMode.AUTO_LOITER: (4, 3),
    FlightMode.AUTO_MISSION: (4, 4),
    FlightMode.AUTO_RTL: (4, 5),
    FlightMode.AUTO_LAND: (4, 6),
    FlightMode.AUTO_FOLLOW_TARGET: (4, 8),
    FlightMode.ACRO: (5, 0),
    FlightMode.OFFBOARD: (6, 0),
    FlightMode.STABILIZED: (7, 0),
}
_BY_MAIN_SUB = {v: k for k, v in PX4_MODES.items()}

OBL_ACTIONS = {0: FailsafeAction.POSCTL, 1: FailsafeAction.ALTCTL, 2: FailsafeAction.STABILIZED,
               3: FailsafeAction.RETURN, 4: FailsafeAction.LAND, 5: FailsafeAction.HOLD,
               6: FailsafeAction.TERMINATE, 7: FailsafeAction.DISARM}
DLL_ACTIONS = {0: FailsafeAction.NONE, 1: FailsafeAction.HOLD, 2: FailsafeAction.RETURN, 3: FailsafeAction.LAND,
               5: FailsafeAction.TERMINATE, 6: FailsafeAction.DISARM}
RCL_ACTIONS = DLL_ACTIONS  # NAV_RCL_ACT numbers its actions as NAV_DLL_ACT
GF_ACTIONS = {0: FailsafeAction.NONE, 1: FailsafeAction.WARN, 2: FailsafeAction.HOLD, 3: FailsafeAction.RETURN,
              4: FailsafeAction.TERMINATE, 5: FailsafeAction.LAND}

ONBOARD_STREAMS = {  # PX4 MAVLINK_MODE_ONBOARD, trimmed to what the SITL has (Hz)
    "SYS_STATUS": 5.0, "EXTENDED_SYS_STATE": 5.0, "HIGHRES_IMU": 50.0, "ATTITUDE": 50.0,
    "ATTITUDE_QUATERNION": 50.0, "LOCAL_POSITION_NED": 30.0, "GLOBAL_POSITION_INT": 50.0, "GPS_RAW_INT": 10.0,
    "ALTITUDE": 10.0, "BATTERY_STATUS": 0.5, "HOME_POSITION": 0.5, "ATTITUDE_TARGET": 10.0,
    "POSITION_TARGET_LOCAL_NED": 10.0, "VFR_HUD": 10.0, "SYSTEM_TIME": 1.0, "MISSION_CURRENT": 1.0,
    "ORBIT_EXECUTION_STATUS": 2.0,
}
NORMAL_STREAMS = {  # PX4 MAVLINK_MODE_NORMAL (ground station link)
    "SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 1.0, "ATTITUDE": 20.0, "ATTITUDE_QUATERNION": 10.0,
    "LOCAL_POSITION_NED": 5.0, "GLOBAL_POSITION_INT": 5.0, "GPS_RAW_INT": 1.0, "ALTITUDE": 1.0,
    "BATTERY_STATUS": 0.5, "HOME_POSITION": 0.5, "VFR_HUD": 4.0, "SYSTEM_TIME": 1.0,
    "POSITION_TARGET_LOCAL_NED": 1.5, "ATTITUDE_TARGET": 2.0, "MISSION_CURRENT": 1.0,
    "ORBIT_EXECUTION_STATUS": 2.0,
}


class Px4Personality(Personality):
    name = "px4"
    autopilot_type = MAV_AUTOPILOT_PX4
    vehicle_type = 2
    param_file = "px4"
    # MISSION_FLOAT | MISSION_INT | COMMAND_INT | PARAM_ENCODE_BYTEWISE | SET_ATTITUDE_TARGET |
    # SET_POSITION_TARGET_LOCAL_NED | FLIGHT_TERMINATION | MAVLINK2 | MISSION_FENCE | MISSION_RALLY
    capabilities = 1 | 4 | 8 | 16 | 64 | 128 | 2048 | 8192 | 16384 | 32768
    sends_param_error = True
    set_mode_ack_command = MAV_CMD_DO_SET_MODE  # SET_MODE runs as DO_SET_MODE and is acknowledged so (PX4)
    flight_sw_version = (1 << 24) | (15 << 16) | (0 << 8) | 255  # v1.15.0 official

    # --- modes --------------------------------------------------------------------------------------------
    def custom_mode(self, mode: FlightMode) -> int:
        main, sub = PX4_MODES[mode]
        return (main << 16) | (sub << 24)

    def base_mode(self, mode: FlightMode, armed: bool) -> int:
        b = CUSTOM_MODE_ENABLED | (SAFETY_ARMED if armed else 0)
        if mode in (FlightMode.MANUAL, FlightMode.ACRO):
            b |= MANUAL_INPUT_ENABLED
        elif mode in (FlightMode.ALTCTL, FlightMode.POSCTL, FlightMode.ORBIT, FlightMode.STABILIZED):
            b |= MANUAL_INPUT_ENABLED | STABILIZE_ENABLED
            if mode in (FlightMode.POSCTL, FlightMode.ORBIT):
                b |= GUIDED_ENABLED
        else:  # AUTO.* and OFFBOARD
            b |= AUTO_ENABLED | GUIDED_ENABLED | STABILIZE_ENABLED
        return b

    def mode_from_main_sub(self, main: int, sub: int) -> FlightMode | None:
        if main == 4 and sub == 1:  # AUTO.READY: PX4 treats it as a hold
            return FlightMode.AUTO_LOITER
        if main != 4 and (main, sub) != PX4_MODES[FlightMode.ORBIT]:
            sub = 0
        if main == 4 and sub == 0:
            return FlightMode.AUTO_MISSION
        return _BY_MAIN_SUB.get((main, sub))

    def mode_from_set_mode(self, base_mode: int, custom_mode: int) -> FlightMode | None:
        if not base_mode & CUSTOM_MODE_ENABLED:
            return None
        return self.mode_from_main_sub((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    def mode_from_do_set_mode(self, p1: float, p2: float, p3: float) -> FlightMode | None:
        if not all(math.isfinite(v) for v in (p1, p2)) or not int(p1) & CUSTOM_MODE_ENABLED:
            return None
        sub = int(p3) if math.isfinite(p3) else 0
        return self.mode_from_main_sub(int(p2), sub)

    # --- commands -----------------------------------------------------------------------------------------
    def handle_command(self, cmd: CommandRequest, commander: Commander, t_s: float) -> Outcome | None:
        p = cmd.params
        c = cmd.command
        if c == MAV_CMD_COMPONENT_ARM_DISARM:
            force = math.isfinite(p[1]) and int(round(p[1])) == FORCE_MAGIC
            if p[0] == 1.0:
                return commander.arm(t_s, force=force)
            if p[0] == 0.0:
                return commander.disarm(t_s, force=force)
            return Outcome(MavResult.DENIED, f"Arm/disarm: param1 {p[0]!r} must be 0 or 1")
        if c == MAV_CMD_NAV_TAKEOFF:
            alt = None
            if math.isfinite(p[6]):
                est = commander._est
                if est is None:
                    return Outcome(MavResult.TEMPORARILY_REJECTED, "No position estimate yet")
                home_amsl = est.alt_amsl_m + float(est.pos_ned_m[2])
                alt = p[6] - home_amsl
            return commander.takeoff(t_s, alt)
        if c == MAV_CMD_NAV_LAND:
            return commander.land(t_s)
        if c == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return commander.return_to_launch(t_s)
        if c == MAV_CMD_NAV_LOITER_UNLIM:
            return commander.hold(t_s)
        if c == MAV_CMD_DO_FLIGHTTERMINATION:
            if math.isfinite(p[0]) and p[0] > 0.5:
                return commander.terminate(t_s, "commanded")
            return Outcome(MavResult.ACCEPTED)
        if c == MAV_CMD_DO_REPOSITION:
            return self._reposition(cmd, commander, t_s)
        if c == MAV_CMD_DO_ORBIT:
            return self._orbit(cmd, commander, t_s)
        if c == MAV_CMD_DO_SET_MODE:
            mode = self.mode_from_do_set_mode(p[0], p[1], p[2])
            if mode is None:
                return Outcome(MavResult.DENIED, f"Unknown mode {p[0]!r}/{p[1]!r}/{p[2]!r}")
            return commander.set_mode(t_s, mode)
        return None

    @staticmethod
    def _command_position(cmd: CommandRequest, commander: Commander, what: str,
                          frame_alt: bool = True) -> Outcome | tuple:
        """A command's x / y / z as ``(estimate, home, lat deg, lon deg, alt AMSL m)``, each of the last three None
        where unset: NaN (COMMAND_LONG); INT32_MAX or both 0 (COMMAND_INT, deg * 1e7). z is AMSL, or above home in
        the GLOBAL_RELATIVE frames when ``frame_alt``. A refusal (no position yet, coordinates off the globe) as an
        Outcome."""
        est, home = commander._est, commander.home_lla
        if est is None or home is None:
            return Outcome(MavResult.TEMPORARILY_REJECTED, f"{what} denied: no position yet")
        p = cmd.params
        if cmd.is_int:
            unset = (p[4] == 0 and p[5] == 0) or p[4] >= 2**31 - 1 or p[5] >= 2**31 - 1
            lat, lon = (None, None) if unset else (p[4] * 1e-7, p[5] * 1e-7)
        else:
            lat, lon = (p[4], p[5]) if math.isfinite(p[4]) and math.isfinite(p[5]) else (None, None)
        if lat is not None and not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return Outcome(MavResult.DENIED, f"{what} denied: invalid coordinates")
        alt = None
        if math.isfinite(p[6]):
            alt = p[6] + home[2] if frame_alt and cmd.frame in RELATIVE_ALT_FRAMES else p[6]
        return est, home, lat, lon, alt

    def _reposition(self, cmd: CommandRequest, commander: Commander, t_s: float) -> Outcome:
        """DO_REPOSITION: p1 ground speed (m/s, <= 0 default), p4 yaw (NaN keep), x/y lat/lon (deg, 1e7 in
        COMMAND_INT; NaN keep), z altitude (AMSL, or above home in the GLOBAL_RELATIVE frames; NaN keep).

        Yaw is read as PX4's navigator reads it: radians, copied into the position setpoint's yaw. The MAVLink
        text says degrees; MAVSDK's ``goto_location`` follows PX4 and sends radians."""
        p = cmd.params
        got = self._command_position(cmd, commander, "Reposition")
        if isinstance(got, Outcome):
            return got
        est, home, lat, lon, alt = got
        if lat is None:
            lat, lon = est.lat_deg, est.lon_deg
        target = NedFrame(*home).geodetic_to_ned(lat, lon, est.alt_amsl_m if alt is None else alt)
        yaw = wrap_pi(p[3]) if math.isfinite(p[3]) else float("nan")
        speed = p[0] if math.isfinite(p[0]) and p[0] > 0 else None
        return commander.reposition(t_s, np.asarray(target, float), yaw, speed)

    def _orbit(self, cmd: CommandRequest, commander: Commander, t_s: float) -> Outcome:
        """MAV_CMD_DO_ORBIT as PX4: p1 radius (m, > 0 clockwise, < 0 counter-clockwise; NaN keep), p2 tangential
        speed (m/s; NaN keep), p3 ORBIT_YAW_BEHAVIOUR (NaN keep; values PX4 does not enumerate fly its default,
        front to the centre), x/y centre lat/lon (unset: keep, or here), z altitude AMSL whatever the frame (PX4's
        FlightTaskOrbit; MAVSDK's ``do_orbit`` sends its absolute altitude in COMMAND_INT's default frame,
        GLOBAL_RELATIVE_ALT; NaN keep, or here). "Keep" applies while orbiting; a fresh orbit starts at 1 m and
        1 m/s (PX4). Radius and speed are bounded by :func:`~sitl.autopilot.orbit.sanitize_orbit`
        (``MC_ORBIT_RAD_MAX``, 10 m/s, 2 m/s^2 centripetal)."""
        p = cmd.params
        got = self._command_position(cmd, commander, "Orbit", frame_alt=False)
        if isinstance(got, Outcome):
            return got
        est, home, lat, lon, alt = got
        frame = NedFrame(*home)
        xy = None if lat is None else frame.geodetic_to_ned(lat, lon, est.alt_amsl_m)[:2]
        z = None if alt is None else float(frame.geodetic_to_ned(est.lat_deg, est.lon_deg, alt)[2])
        radius = p[0] if math.isfinite(p[0]) else None
        speed = p[1] if math.isfinite(p[1]) else None
        yaw_mode = None
        if math.isfinite(p[2]):
            yaw_mode = OrbitYaw(int(p[2])) if int(p[2]) in OrbitYaw._value2member_map_ \
                else OrbitYaw.HOLD_FRONT_TO_CIRCLE_CENTER
        return commander.orbit(t_s, xy, z, radius, speed, yaw_mode)

    # --- setpoints ----------------------------------------------------------------------------------------
    def decode_position_target_local_ned(self, msg: object, q_wxyz_now: np.ndarray) -> Decoded:
        m = msg
        return decode_position_target_local_ned(
            m.type_mask, m.coordinate_frame, (m.x, m.y, m.z), (m.vx, m.vy, m.vz), (m.afx, m.afy, m.afz),
            m.yaw, m.yaw_rate, q_wxyz_now)

    def decode_position_target_global_int(self, msg: object, q_wxyz_now: np.ndarray,
                                          home_lla: tuple[float, float, float]) -> Decoded:
        m = msg
        return decode_position_target_global_int(
            m.type_mask, m.coordinate_frame, m.lat_int, m.lon_int, m.alt, (m.vx, m.vy, m.vz), (m.afx, m.afy, m.afz),
            m.yaw, m.yaw_rate, q_wxyz_now, NedFrame(*home_lla).geodetic_to_ned, home_lla[2])

    def decode_attitude_target(self, msg: object) -> Decoded:
        m = msg
        tb = getattr(m, "thrust_body", None)
        return decode_attitude_target(m.type_mask, tuple(m.q), (m.body_roll_rate, m.body_pitch_rate,
                                      m.body_yaw_rate), m.thrust, tuple(tb) if tb is not None else None)

    def decode_manual_control(self, msg: object, params: ParamStore) -> Sticks | None:
        """MANUAL_CONTROL -> sticks (PX4's mapping), unless COM_RC_IN_MODE takes RC only (0; the SITL has no RC)
        or no sticks at all (4)."""
        if params.get_int("COM_RC_IN_MODE") in (0, 4):
            return None
        m = msg
        return sticks_from_manual_control(int(m.x), int(m.y), int(m.z), int(m.r))

    # --- parameters ---------------------------------------------------------------------------------------
    def encode_param(self, value: float, mav_type: int) -> float:
        if mav_type == MAV_PARAM_TYPE_REAL32:
            return float(value)
        return float_bits_of_int(int(value))

    def decode_param(self, wire: float, mav_type: int) -> float:
        if mav_type in (7, 8, 9, 10):  # REAL32, REAL64 ... and (U)INT64: numeric
            return float(wire)
        return float(int_of_float_bits(wire))  # INT8..INT32 / UINT*: bytewise (PX4)

    def commander_settings(self, params: ParamStore) -> CommanderSettings:
        g = params.get
        nav = NavSettings(
            takeoff_alt_m=g("MIS_TAKEOFF_ALT"), takeoff_speed_mps=g("MPC_TKO_SPEED"),
            cruise_speed_mps=min(g("MPC_XY_CRUISE"), g("MPC_XY_VEL_MAX")),
            z_vel_max_up_mps=g("MPC_Z_VEL_MAX_UP"), z_vel_max_dn_mps=g("MPC_Z_VEL_MAX_DN"),
            land_speed_mps=g("MPC_LAND_SPEED"), land_alt1_m=g("MPC_LAND_ALT1"), land_alt2_m=g("MPC_LAND_ALT2"),
            rtl_return_alt_m=g("RTL_RETURN_ALT"), rtl_descend_alt_m=g("RTL_DESCEND_ALT"),
            rtl_land_delay_s=g("RTL_LAND_DELAY"), acc_hor_mps2=g("MPC_ACC_HOR"), acc_up_mps2=g("MPC_ACC_UP_MAX"),
            acc_down_mps2=g("MPC_ACC_DOWN_MAX"), orbit_radius_max_m=g("MC_ORBIT_RAD_MAX"),
            yaw_rate_auto_radps=math.radians(g("MPC_YAWRAUTO_MAX")))
        return CommanderSettings(
            nav=nav,
            offboard_loss_timeout_s=g("COM_OF_LOSS_T"),
            offboard_loss_action=OBL_ACTIONS.get(params.get_int("COM_OBL_RC_ACT"), FailsafeAction.HOLD),
            datalink_loss_timeout_s=g("COM_DL_LOSS_T"),
            datalink_loss_action=DLL_ACTIONS.get(params.get_int("NAV_DLL_ACT"), FailsafeAction.HOLD),
            geofence_action=GF_ACTIONS.get(params.get_int("GF_ACTION"), FailsafeAction.HOLD),
            geofence_max_hor_m=g("GF_MAX_HOR_DIST"), geofence_max_ver_m=g("GF_MAX_VER_DIST"),
            disarm_land_s=g("COM_DISARM_LAND"), disarm_preflight_s=g("COM_DISARM_PRFLT"),
            land_z_vel_max_mps=g("LNDMC_Z_VEL_MAX"), land_xy_vel_max_mps=g("LNDMC_XY_VEL_MAX"),
            land_trigger_s=g("LNDMC_TRIG_TIME"), arm_without_gps=bool(params.get_int("COM_ARM_WO_GPS")),
            hover_thrust=g("MPC_THR_HOVER"), manual_control=False,
            sticks=StickSettings(
                vel_manual_mps=g("MPC_VEL_MANUAL"), z_vel_up_mps=g("MPC_Z_VEL_MAX_UP"),
                z_vel_dn_mps=g("MPC_Z_VEL_MAX_DN"), yaw_rate_max_radps=math.radians(g("MPC_MAN_Y_MAX")),
                deadzone=g("MPC_HOLD_DZ"), xy_expo=g("MPC_XY_MAN_EXPO"), z_expo=g("MPC_Z_MAN_EXPO"),
                yaw_expo=g("MPC_YAW_EXPO"), tilt_max_rad=math.radians(g("MPC_MAN_TILT_MAX")),
                acc_hor_mps2=g("MPC_ACC_HOR_MAX"), acc_up_mps2=g("MPC_ACC_UP_MAX"),
                acc_down_mps2=g("MPC_ACC_DOWN_MAX")),
            follow=FollowSettings(height_m=g("FLW_TGT_HT"), distance_m=g("FLW_TGT_DST"),
                                  angle_rad=math.radians(g("FLW_TGT_FA")),
                                  altitude_mode=params.get_int("FLW_TGT_ALT_M"), max_vel_mps=g("FLW_TGT_MAX_VEL")),
            stick_override_auto=bool(params.get_int("COM_RC_OVERRIDE") & 1),
            stick_override_offboard=bool(params.get_int("COM_RC_OVERRIDE") & 2),
            stick_override_throttle=not params.get_int("COM_RC_OVERRIDE") & 4,
            stick_override_threshold=g("COM_RC_STICK_OV") / 100.0,
            manual_loss_timeout_s=g("COM_RC_LOSS_T"),
            manual_loss_action=RCL_ACTIONS.get(params.get_int("NAV_RCL_ACT"), FailsafeAction.HOLD))

    # --- telemetry ----------------------------------------------------------------------------------------
    def default_streams(self, profile: str) -> dict[str, float]:
        return dict(ONBOARD_STREAMS if profile == "onboard" else NORMAL_STREAMS)


register("px4", Px4Personality)
