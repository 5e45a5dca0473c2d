"""The ArduPilot Copter personality: ``python -m sitl run --autopilot ardupilot``.

What it presents on the wire:

- HEARTBEAT autopilot 3 (ARDUPILOTMEGA), ``custom_mode`` = Copter mode number (GUIDED 4, LOITER 5, RTL 6, LAND 9,
  ...); DO_SET_MODE param2 / SET_MODE custom_mode = the mode number.
- COMPONENT_ARM_DISARM: param2 = 2989 forces arming, 21196 forces disarming (in air).
- NAV_TAKEOFF: only in GUIDED, armed and landed; param7 = altitude above home in metres (climbs and holds in
  GUIDED).
- GUIDED: entering it holds the current position; SET_POSITION_TARGET_LOCAL_NED / SET_ATTITUDE_TARGET are ignored
  in any other mode. Complete 3-axis vectors only (a partly ignored vector is ignored whole); accepted
  combinations pos, pos+vel(+acc), vel(+acc), acc; anything else, FORCE with acceleration or non-finite values
  make the vehicle stop (hold where it is). Frames LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED.
  Position targets do not expire; velocity / acceleration / attitude targets expire after ``GUID_TIMEOUT``
  (velocity and acceleration: stop; position+velocity: keep the position; attitude: level, hold the climb rate 0).
- SET_ATTITUDE_TARGET thrust is a climb-rate demand (0.5 hold, 1 = WPNAV_SPEED_UP, 0 = WPNAV_SPEED_DN) unless
  ``GUID_OPTIONS`` bit 3 (8) is set, then it is thrust. Throttle-ignore is refused; rates all three or none.
- AUTO flies the uploaded mission with ArduCopter's conventions (:data:`MISSION_RULES`): item 0 is home (a download
  answers it with home; MISSION_CURRENT's total leaves it out) and flight starts at item 1; NAV_WAYPOINT reached
  within param2 m, or ``WPNAV_RADIUS`` (cm) when param2 is 0, of the 3-D distance; entering AUTO armed on the ground
  needs a NAV_TAKEOFF first ("Auto: Missing Takeoff Cmd"), and the mission then waits for MAV_CMD_MISSION_START
  (300, params 1-2 must be 0; it also switches to AUTO); arming in AUTO only with ``AUTO_OPTIONS`` bit 0. A final
  NAV_LAND disarms on touchdown (not reported reached, the item stays current until the disarm resets the mission
  to 0); a mission whose last item is not a land or return holds at its last waypoint in AUTO (MISSION_STATE
  COMPLETE). MISSION_CURRENT is in the EXTENDED_STATUS group and goes out when the item changes.
- Fence with FENCE_ENABLE 1: FENCE_TYPE 1 FENCE_ALT_MAX, 2 FENCE_RADIUS, 4 the uploaded polygons and circles (inside
  every inclusion area, as ArduPilot; FENCE_OPTIONS bit 1: any); FENCE_ACTION once per breach.
- Streams nothing but HEARTBEAT until asked (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM).
- Parameters numerically cast in PARAM_VALUE (no bytewise encoding), ArduPilot names and units.

GUIDED maps onto the core's OFFBOARD mode; :class:`GuidedStream` replaces the core's offboard stream to give it
ArduPilot's semantics (no stream-loss failsafe, one-shot positions, GUID_TIMEOUT expiry, climb-rate thrust).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from configs.loader import load_model
from sitl.autopilot.commander import (Commander, CommanderSettings, FailsafeAction, FlightMode, MavResult,
                                      Outcome)
from sitl.autopilot.mission_flight import MissionRules
from sitl.autopilot.navigator import NavSettings, yaw_from_q
from sitl.autopilot.offboard import Decoded, OffboardStream
from sitl.autopilot.params import ParamStore, ParamTable
from sitl.autopilot.personality import (MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE, MAV_CMD_MISSION_START,
                                        MAV_CMD_NAV_LAND, MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_TAKEOFF,
                                        MISSION_MODE_IN_MISSION, MISSION_MODE_UNKNOWN, CommandRequest,
                                        MissionCurrent, Personality, mission_state, register)
from sitl.autopilot.types import AttitudeSetpoint, EstimatedState, RatesSetpoint, Setpoint, TrajectorySetpoint

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
FORCE_ARM_MAGIC = 2989
FORCE_DISARM_MAGIC = 21196
G0 = 9.80665

COPTER_MODES: dict[FlightMode, int] = {
    FlightMode.STABILIZED: 0, FlightMode.ACRO: 1, FlightMode.ALTCTL: 2, FlightMode.AUTO_MISSION: 3,
    FlightMode.OFFBOARD: 4, FlightMode.AUTO_LOITER: 5, FlightMode.AUTO_RTL: 6, FlightMode.AUTO_LAND: 9,
    FlightMode.POSCTL: 16,
    FlightMode.MANUAL: 0, FlightMode.AUTO_TAKEOFF: 4,  # no Copter equivalent: shown as STABILIZE / GUIDED
}
_BY_NUMBER = {0: FlightMode.STABILIZED, 1: FlightMode.ACRO, 2: FlightMode.ALTCTL, 3: FlightMode.AUTO_MISSION,
              4: FlightMode.OFFBOARD, 5: FlightMode.AUTO_LOITER, 6: FlightMode.AUTO_RTL, 9: FlightMode.AUTO_LAND,
              16: FlightMode.POSCTL}

# MAV_MODE_FLAG
CUSTOM_MODE_ENABLED, GUIDED_ENABLED, STABILIZE_ENABLED, MANUAL_INPUT_ENABLED, SAFETY_ARMED = 1, 8, 16, 64, 128

# REQUEST_DATA_STREAM groups -> messages the SITL can build (ArduCopter's GCS_MAVLink stream lists, trimmed)
DATA_STREAMS: dict[int, tuple[str, ...]] = {
    1: ("SCALED_IMU",),  # RAW_SENSORS (ArduPilot sends RAW_IMU too; the SITL builds SCALED_IMU)
    2: ("SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE", "MISSION_CURRENT"),  # EXTENDED_STATUS
    6: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),  # POSITION
    10: ("ATTITUDE",),  # EXTRA1
    11: ("VFR_HUD",),  # EXTRA2
    12: ("SYSTEM_TIME", "BATTERY_STATUS", "EKF_STATUS_REPORT"),  # EXTRA3
}

# SET_POSITION_TARGET type_mask bits
_POS, _VEL, _ACC = 0b111, 0b111 << 3, 0b111 << 6
_FORCE, _YAW, _YAW_RATE = 1 << 9, 1 << 10, 1 << 11
MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED = 1, 7, 8, 9

#: ArduCopter's AUTO (the acceptance radius comes from WPNAV_RADIUS: :meth:`ArduPilotPersonality.commander_settings`)
MISSION_RULES = MissionRules(first_item=1, accept_sphere=True, insert_takeoff=False, wait_for_start=True,
                             disarm_on_land=True)

# inner-loop tuning the SITL's (PX4-cascade) controller reads, taken from px4.yaml
_INNER_PREFIXES = ("MPC_", "MC_", "HTE_", "IMU_")


@dataclass(frozen=True)
class GuidedPosVel:
    """A GUIDED SET_POSITION_TARGET_LOCAL_NED as received; resolved against the estimate when it arrives."""

    frame: int
    pos: np.ndarray | None
    vel: np.ndarray | None
    acc: np.ndarray | None
    yaw: float | None
    yaw_rate: float | None


@dataclass(frozen=True)
class GuidedAttitude:
    """A GUIDED SET_ATTITUDE_TARGET: attitude (or None for rate-only) with a climb rate or a thrust."""

    q_wxyz: np.ndarray | None
    rates_frd_radps: np.ndarray | None
    climb_mps: float | None
    thrust_norm: float | None


@dataclass(frozen=True)
class GuidedStop:
    """A target GUIDED refuses: the vehicle stops and holds where it is."""

    why: str


def _heading_rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class GuidedStream(OffboardStream):
    """The core's offboard stream with ArduPilot GUIDED semantics (see the module docstring).

    Time: the commander calls :meth:`alive` every step in GUIDED (and before using the setpoint), which gives
    the stream the simulator clock for expiry and the climb-rate loop.
    """

    def __init__(self, commander: Commander | None = None,
                 personality: "ArduPilotPersonality | None" = None) -> None:
        self.commander = commander
        self.personality = personality
        self._sp: Setpoint | None = None
        self._kind = ""  # pos (never expires), posvel, vel, att
        self._att: GuidedAttitude | None = None
        self._t_now = -math.inf
        self._t_eval = -math.inf
        self._climb_int = 0.0
        self.last_t_s = -math.inf
        self.count = 0
        self.expired = False
        self.stops: list[str] = []

    # OffboardStream API ------------------------------------------------------------------------------------
    def alive(self, t_s: float, timeout_s: float) -> bool:
        """GUIDED has no setpoint-stream failsafe: always alive (and the clock advances)."""
        self._t_now = max(self._t_now, t_s)
        return True

    def age_s(self, t_s: float) -> float:
        return t_s - self.last_t_s

    def clear(self) -> None:
        self._sp, self._kind, self._att = None, "", None

    def on_setpoint(self, t_s: float, setpoint: object) -> None:
        self._t_now = max(self._t_now, t_s)
        self.last_t_s = t_s
        self.count += 1
        self.expired = False
        est = self.commander._est if self.commander is not None else None
        if isinstance(setpoint, GuidedStop):
            self.stops.append(setpoint.why)
            self.hold_here(est)
        elif isinstance(setpoint, GuidedPosVel):
            self._resolve_posvel(setpoint, est)
        elif isinstance(setpoint, GuidedAttitude):
            self._kind, self._att, self._sp = "att", setpoint, None
            self._climb_int = 0.0
            self._t_eval = t_s
        elif isinstance(setpoint, TrajectorySetpoint):  # takeoff / hold injected by the personality
            self._kind = "pos" if np.isfinite(setpoint.pos_ned_m).all() else "vel"
            self._sp, self._att = setpoint, None

    @property
    def setpoint(self) -> Setpoint | None:  # type: ignore[override]
        timeout = self.personality.guid_timeout_s if self.personality is not None else 3.0
        if self._kind in ("posvel", "vel", "att") and self._t_now - self.last_t_s > timeout and not self.expired:
            self._expire()
        if self._kind == "att":
            return self._attitude_setpoint()
        return self._sp

    @setpoint.setter
    def setpoint(self, value: Setpoint | None) -> None:
        self._sp = value

    # GUIDED behaviour ----------------------------------------------------------------------------------------
    def hold_here(self, est: EstimatedState | None) -> None:
        """Position target = where the vehicle is now (GUIDED entry, a refused target)."""
        if est is None:
            self._sp, self._kind = TrajectorySetpoint(vel_ned_mps=np.zeros(3)), "pos"
            return
        self._sp = TrajectorySetpoint(pos_ned_m=np.asarray(est.pos_ned_m, float).copy(),
                                      yaw_rad=yaw_from_q(est.q_wxyz))
        self._kind, self._att = "pos", None

    def _expire(self) -> None:
        """GUID_TIMEOUT passed without an update."""
        self.expired = True
        if self._kind == "posvel" and isinstance(self._sp, TrajectorySetpoint):
            self._sp = TrajectorySetpoint(pos_ned_m=self._sp.pos_ned_m, yaw_rad=self._sp.yaw_rad)
            self._kind = "pos"
        elif self._kind == "vel":
            self._sp = TrajectorySetpoint(vel_ned_mps=np.zeros(3))
        elif self._kind == "att" and self._att is not None:
            est = self.commander._est if self.commander is not None else None
            yaw = yaw_from_q(est.q_wxyz) if est is not None else 0.0
            q = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
            self._att = GuidedAttitude(q, None, 0.0, None)  # level, hold altitude

    def _resolve_posvel(self, g: GuidedPosVel, est: EstimatedState | None) -> None:
        if est is None:
            self.hold_here(est)
            return
        here = np.asarray(est.pos_ned_m, float)
        yaw_now = yaw_from_q(est.q_wxyz)
        body = g.frame in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED)
        rot = _heading_rot(yaw_now) if body else np.eye(3)
        pos = vel = acc = None
        if g.pos is not None:
            if g.frame == MAV_FRAME_LOCAL_NED:
                pos = g.pos
            else:  # offset and body frames: relative to the current position (body: rotated by heading)
                pos = here + rot @ g.pos
        if g.vel is not None:
            vel = rot @ g.vel
        if g.acc is not None:
            acc = rot @ g.acc
        yaw = g.yaw
        if yaw is not None and body:
            yaw = yaw_now + yaw
        nan3 = np.full(3, np.nan)
        sp = TrajectorySetpoint(pos_ned_m=pos if pos is not None else nan3,
                                vel_ned_mps=vel if vel is not None else nan3,
                                acc_ned_mps2=acc if acc is not None else nan3,
                                yaw_rad=float("nan") if yaw is None else float(yaw),
                                yawspeed_radps=float("nan") if g.yaw_rate is None else float(g.yaw_rate))
        if yaw is None and g.yaw_rate is None:  # keep the current heading
            sp = TrajectorySetpoint(pos_ned_m=sp.pos_ned_m, vel_ned_mps=sp.vel_ned_mps, acc_ned_mps2=sp.acc_ned_mps2,
                                    yaw_rad=yaw_now)
        self._sp, self._att = sp, None
        self._kind = "pos" if (pos is not None and vel is None) else ("posvel" if pos is not None else "vel")

    def _attitude_setpoint(self) -> Setpoint | None:
        a = self._att
        if a is None:
            return None
        hover = self.commander.settings.hover_thrust if self.commander is not None else 0.5
        if a.thrust_norm is not None:
            thrust = a.thrust_norm
        else:  # climb-rate demand -> thrust: P + I on vertical speed, tilt-compensated
            est = self.commander._est if self.commander is not None else None
            dt = min(max(self._t_now - self._t_eval, 0.0), 0.05)
            self._t_eval = self._t_now
            climb_now = -float(est.vel_ned_mps[2]) if est is not None else 0.0
            err = float(a.climb_mps or 0.0) - climb_now
            self._climb_int = float(np.clip(self._climb_int + 1.0 * err * dt, -3.0, 3.0))
            acc_up = 3.0 * err + self._climb_int
            tilt_cos = 1.0
            if a.q_wxyz is not None:
                w, x, y, z = a.q_wxyz
                tilt_cos = max(1.0 - 2.0 * (x * x + y * y), 0.5)
            thrust = hover * (1.0 + acc_up / G0) / tilt_cos
        thrust = float(np.clip(thrust, 0.0, 1.0))
        if a.q_wxyz is None:
            return RatesSetpoint(rates_frd_radps=np.asarray(a.rates_frd_radps, float), thrust_norm=thrust)
        ff = float(a.rates_frd_radps[2]) if a.rates_frd_radps is not None else float("nan")
        return AttitudeSetpoint(q_wxyz=np.asarray(a.q_wxyz, float), thrust_norm=thrust, yawspeed_ff_radps=ff)


class ArduPilotPersonality(Personality):
    name = "ardupilot"
    autopilot_type = MAV_AUTOPILOT_ARDUPILOTMEGA
    vehicle_type = 2
    param_file = "ardupilot"
    # MISSION_FLOAT | PARAM_FLOAT | MISSION_INT | COMMAND_INT | SET_ATTITUDE_TARGET | SET_POSITION_TARGET_LOCAL_NED
    # | SET_POSITION_TARGET_GLOBAL_INT | MAVLINK2 | PARAM_ENCODE_C_CAST
    capabilities = 1 | 2 | 4 | 8 | 64 | 128 | 256 | 8192 | 131072
    flight_sw_version = (4 << 24) | (5 << 16) | (0 << 8) | 255  # 4.5.0 official
    # Boot as real ArduCopter: origin set (and home) some seconds after the first 3D fix, "using GPS" later (21 s
    # later on real ArduCopter SITL; 7 s here), LOCAL_POSITION_NED and GUIDED only from then; arming in STABILIZE
    # accepted in between, refused for the first GYRO_SETTLE_S while the gyros settle.
    origin_delay_s = 3.0
    position_delay_s = 10.0
    origin_set_text = "EKF3 IMU0 origin set"
    gps_in_use_text = "EKF3 IMU0 is using GPS"
    GYRO_SETTLE_S = 2.0
    mission_home_first = True

    def __init__(self) -> None:
        self.guid_options = 0
        self.guid_timeout_s = 3.0
        self.speed_up_mps = 2.5
        self.speed_dn_mps = 1.5

    # --- wiring ---------------------------------------------------------------------------------------------
    def load_params(self) -> ParamStore:
        """ArduPilot's table, then the inner-loop tuning of the simulated airframe from px4.yaml."""
        table = load_model(ParamTable, self.param_file, kind="autopilot")
        px4 = load_model(ParamTable, "px4", kind="autopilot")
        params = dict(table.params)
        for name, spec in px4.params.items():
            if name.startswith(_INNER_PREFIXES) and name not in params:
                params[name] = spec
        return ParamStore(ParamTable(personality="ardupilot", params=params))

    def attach(self, commander: Commander) -> None:
        """Give the commander GUIDED's setpoint semantics."""
        commander.stream = GuidedStream(commander=commander, personality=self)

    # --- modes ------------------------------------------------------------------------------------------------
    def custom_mode(self, mode: FlightMode) -> int:
        return COPTER_MODES[mode]

    def base_mode(self, mode: FlightMode, armed: bool) -> int:
        b = CUSTOM_MODE_ENABLED | STABILIZE_ENABLED | MANUAL_INPUT_ENABLED | (SAFETY_ARMED if armed else 0)
        if mode in (FlightMode.OFFBOARD, FlightMode.AUTO_MISSION, FlightMode.AUTO_RTL, FlightMode.AUTO_TAKEOFF):
            b |= GUIDED_ENABLED
        return b

    def mode_name(self, mode: FlightMode) -> str:
        return {v: k for k, v in {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5,
                                  "RTL": 6, "LAND": 9, "POSHOLD": 16}.items()}[COPTER_MODES[mode]]

    def mode_from_set_mode(self, base_mode: int, custom_mode: int) -> FlightMode | None:
        if not base_mode & CUSTOM_MODE_ENABLED:
            return None
        return _BY_NUMBER.get(int(custom_mode))

    def mode_from_do_set_mode(self, p1: float, p2: float, p3: float) -> FlightMode | None:
        if not (math.isfinite(p1) and math.isfinite(p2)) or not int(p1) & CUSTOM_MODE_ENABLED:
            return None
        return _BY_NUMBER.get(int(p2))

    # --- commands ---------------------------------------------------------------------------------------------
    def handle_command(self, cmd: CommandRequest, commander: Commander, t_s: float) -> Outcome | None:
        p = cmd.params
        c = cmd.command
        if c == MAV_CMD_COMPONENT_ARM_DISARM:
            magic = int(round(p[1])) if math.isfinite(p[1]) else 0
            if p[0] == 1.0:
                if magic != FORCE_ARM_MAGIC and t_s < self.GYRO_SETTLE_S and not commander.armed:
                    return Outcome(MavResult.FAILED, "Arm: Gyros inconsistent")
                out = commander.arm(t_s, force=magic == FORCE_ARM_MAGIC)
                if out.result == MavResult.TEMPORARILY_REJECTED:  # ArduPilot refuses arming with FAILED
                    return Outcome(MavResult.FAILED, out.text.replace("Arming denied: ", "PreArm: "))
                return out
            if p[0] == 0.0:
                return commander.disarm(t_s, force=magic == FORCE_DISARM_MAGIC)
            return Outcome(MavResult.DENIED, f"Arm/disarm: param1 {p[0]!r} must be 0 or 1")
        if c == MAV_CMD_NAV_TAKEOFF:
            return self._takeoff(commander, t_s, p[6])
        if c == MAV_CMD_NAV_LAND:
            return commander.land(t_s)
        if c == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return commander.return_to_launch(t_s)
        if c == MAV_CMD_DO_SET_MODE:
            mode = self.mode_from_do_set_mode(p[0], p[1], p[2])
            if mode is None:
                return Outcome(MavResult.DENIED, f"Unknown mode {p[1]!r}")
            return self.enter(commander, t_s, mode)
        if c == MAV_CMD_MISSION_START:
            if p[0] != 0.0 or p[1] != 0.0:  # first / last item: ArduCopter supports neither
                return Outcome(MavResult.DENIED, "Mission start: first/last item unsupported")
            out = self.enter(commander, t_s, FlightMode.AUTO_MISSION)
            return commander.start_mission(t_s) if out.ok else out
        return None

    def enter(self, commander: Commander, t_s: float, mode: FlightMode) -> Outcome:
        """A mode change; GUIDED starts by holding the current position. A refused change answers FAILED, as
        ArduCopter's ``set_mode``."""
        if mode == FlightMode.OFFBOARD and commander.mode != FlightMode.OFFBOARD:
            if commander._est is None or not commander.health.local_position:
                return Outcome(MavResult.FAILED, "Mode change to GUIDED failed: requires position")
            if isinstance(commander.stream, GuidedStream):
                commander.stream.hold_here(commander._est)
        out = commander.set_mode(t_s, mode)
        return out if out.ok or out.result == MavResult.UNSUPPORTED else Outcome(MavResult.FAILED, out.text)

    def _takeoff(self, commander: Commander, t_s: float, alt_m: float) -> Outcome:
        est = commander._est
        if commander.mode != FlightMode.OFFBOARD:
            return Outcome(MavResult.TEMPORARILY_REJECTED, "Takeoff: mode does not support user takeoff")
        if not commander.armed:
            return Outcome(MavResult.TEMPORARILY_REJECTED, "Takeoff: motors not armed")
        if commander.in_air:
            return Outcome(MavResult.TEMPORARILY_REJECTED, "Takeoff: already flying")
        if est is None:
            return Outcome(MavResult.TEMPORARILY_REJECTED, "Takeoff: no position")
        here = np.asarray(est.pos_ned_m, float)
        if not math.isfinite(alt_m) or not alt_m > -here[2] or alt_m > 1000.0:
            return Outcome(MavResult.DENIED, f"Takeoff: altitude {alt_m!r} m must be above the current one")
        commander.external_setpoint(t_s, TrajectorySetpoint(pos_ned_m=np.array([here[0], here[1], -alt_m]),
                                                            yaw_rad=yaw_from_q(est.q_wxyz)))
        return Outcome(MavResult.ACCEPTED)

    # --- setpoints --------------------------------------------------------------------------------------------
    def accepts_setpoints_in(self, mode: FlightMode) -> bool:
        return mode == FlightMode.OFFBOARD  # GUIDED only; silently ignored elsewhere

    def decode_position_target_local_ned(self, msg: object, q_wxyz_now: np.ndarray) -> Decoded:
        m = msg
        mask = int(m.type_mask)
        frame = int(m.coordinate_frame)
        if frame not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_NED,
                         MAV_FRAME_BODY_OFFSET_NED):
            return Decoded(GuidedStop(f"frame {frame} unsupported"))
        pos = None if mask & _POS else np.array([m.x, m.y, m.z], float)
        vel = None if mask & _VEL else np.array([m.vx, m.vy, m.vz], float)
        acc = None if mask & _ACC else np.array([m.afx, m.afy, m.afz], float)
        for name, v in (("position", pos), ("velocity", vel), ("acceleration", acc)):
            if v is not None and not np.isfinite(v).all():
                return Decoded(GuidedStop(f"non-finite {name}"))
        if acc is not None and mask & _FORCE:
            return Decoded(GuidedStop("force with acceleration"))
        if pos is None and vel is None and acc is None:
            return Decoded(GuidedStop("no position, velocity or acceleration"))
        if pos is not None and acc is not None and vel is None:
            return Decoded(GuidedStop("position + acceleration without velocity"))
        yaw = None if mask & _YAW else float(m.yaw)
        yaw_rate = None if mask & _YAW_RATE else float(m.yaw_rate)
        if (yaw is not None and not math.isfinite(yaw)) or (yaw_rate is not None and not math.isfinite(yaw_rate)):
            return Decoded(GuidedStop("non-finite yaw"))
        return Decoded(GuidedPosVel(frame, pos, vel, acc, yaw, yaw_rate))

    def decode_attitude_target(self, msg: object) -> Decoded:
        m = msg
        mask = int(m.type_mask)
        if mask & 64:
            return Decoded(GuidedStop("throttle ignored"))
        rates_bits = mask & 7
        if rates_bits not in (0, 7):
            return Decoded(GuidedStop("body rates: all three or none"))
        rates = None if rates_bits == 7 else np.array([m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate], float)
        q = None
        if not mask & 128:
            q = np.array(m.q, float)
            if not np.isfinite(q).all() or abs(float(np.linalg.norm(q)) - 1.0) > 1e-3:
                return Decoded(GuidedStop("attitude quaternion not unit length"))
        elif rates is None:
            return Decoded(GuidedStop("attitude and rates both ignored"))
        if rates is not None and not np.isfinite(rates).all():
            return Decoded(GuidedStop("non-finite body rates"))
        thrust = float(m.thrust)
        if not math.isfinite(thrust):
            return Decoded(GuidedStop("non-finite thrust"))
        if self.guid_options & 8:
            return Decoded(GuidedAttitude(q, rates, None, float(np.clip(thrust, 0.0, 1.0))))
        t = float(np.clip(thrust, 0.0, 1.0))
        climb = (t - 0.5) * 2.0 * (self.speed_up_mps if t >= 0.5 else self.speed_dn_mps)
        return Decoded(GuidedAttitude(q, rates, climb, None))

    # --- parameters -------------------------------------------------------------------------------------------
    def encode_param(self, value: float, mav_type: int) -> float:
        return float(value)  # ArduPilot: numeric cast, whatever the type

    def decode_param(self, wire: float, mav_type: int) -> float:
        if mav_type in (1, 2, 3, 4, 5, 6) and math.isfinite(wire):
            return float(round(wire))
        return float(wire)

    def commander_settings(self, params: ParamStore) -> CommanderSettings:
        g = params.get
        self.guid_options = params.get_int("GUID_OPTIONS")
        self.guid_timeout_s = g("GUID_TIMEOUT")
        self.speed_up_mps = g("WPNAV_SPEED_UP") / 100.0
        self.speed_dn_mps = g("WPNAV_SPEED_DN") / 100.0
        nav = NavSettings(
            takeoff_alt_m=2.5, takeoff_speed_mps=self.speed_up_mps, cruise_speed_mps=g("WPNAV_SPEED") / 100.0,
            z_vel_max_up_mps=self.speed_up_mps, z_vel_max_dn_mps=self.speed_dn_mps,
            land_speed_mps=g("LAND_SPEED") / 100.0, land_alt1_m=g("LAND_ALT_LOW") / 100.0,
            land_alt2_m=min(g("LAND_ALT_LOW") / 100.0, 5.0),
            rtl_return_alt_m=g("RTL_ALT") / 100.0, rtl_descend_alt_m=max(g("RTL_ALT_FINAL") / 100.0, 2.0),
            rtl_land_delay_s=g("RTL_LOIT_TIME") / 1000.0, acc_hor_mps2=g("WPNAV_ACCEL") / 100.0)
        fence = params.get_int("FENCE_ENABLE") == 1
        fence_type = params.get_int("FENCE_TYPE") if fence else 0  # 1 max altitude, 2 circle, 4 polygons
        fence_action = {0: FailsafeAction.WARN, 1: FailsafeAction.RETURN, 2: FailsafeAction.LAND,
                        3: FailsafeAction.RETURN, 4: FailsafeAction.HOLD, 5: FailsafeAction.RETURN}
        delay = float(params.get_int("DISARM_DELAY")) or -1.0
        return CommanderSettings(
            nav=nav,
            offboard_loss_timeout_s=1e9,  # GUIDED has no setpoint-stream failsafe
            offboard_loss_action=FailsafeAction.HOLD,
            geofence_action=fence_action.get(params.get_int("FENCE_ACTION"), FailsafeAction.RETURN),
            geofence_max_hor_m=g("FENCE_RADIUS") if fence_type & 2 else 0.0,
            geofence_max_ver_m=g("FENCE_ALT_MAX") if fence_type & 1 else 0.0,
            geofence_uploaded=bool(fence_type & 4),  # the uploaded polygons and circles
            geofence_inclusion_union=bool(params.get_int("FENCE_OPTIONS") & 2),
            disarm_land_s=min(delay, 2.0) if delay > 0 else -1.0, disarm_preflight_s=delay,
            arm_without_gps=params.get_int("ARMING_CHECK") == 0,
            hover_thrust=g("MOT_THST_HOVER"),
            manual_control=True,  # ArduPilot's SITL simulates RC: sticks centred, throttle low
            restore_mode_on_disarm=False,  # ArduPilot stays in the mode it disarmed in (LAND is not armable)
            mission=replace(MISSION_RULES, accept_radius_m=g("WPNAV_RADIUS") / 100.0),
            arm_in_mission=bool(params.get_int("AUTO_OPTIONS") & 1),
            boot_mode=FlightMode.STABILIZED,
            arm_without_position_in=frozenset({FlightMode.STABILIZED, FlightMode.ALTCTL, FlightMode.ACRO,
                                               FlightMode.MANUAL}))

    # --- telemetry --------------------------------------------------------------------------------------------
    def default_streams(self, profile: str) -> dict[str, float]:
        return {}  # nothing but HEARTBEAT until a stream is requested

    def mission_current(self, seq: int, n_items: int, in_mission: bool, complete: bool) -> MissionCurrent:
        """As ArduPilot's ``send_mission_current``: total without home (item 0); no mission with home alone;
        mission_mode 1 in AUTO, else 0."""
        total = max(n_items - 1, 0)
        return MissionCurrent(seq, total, mission_state(total, in_mission, complete),
                              MISSION_MODE_IN_MISSION if in_mission else MISSION_MODE_UNKNOWN)

    def data_stream_messages(self, stream_id: int) -> tuple[str, ...]:
        """REQUEST_DATA_STREAM group -> messages (0 = all groups)."""
        if stream_id == 0:
            return tuple(n for names in DATA_STREAMS.values() for n in names)
        return DATA_STREAMS.get(int(stream_id), ())


register("ardupilot", ArduPilotPersonality)
