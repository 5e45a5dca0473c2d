"""Commander: arming, flight modes, failsafes, geofence, land detector and auto-disarm (PX4 ``commander``).

Personality-free core: modes are :class:`FlightMode`, settings come in SI units as :class:`CommanderSettings`
(a personality builds them from its parameter table), results are MAVLink ``MAV_RESULT`` values. The MAVLink
encoding of modes and commands lives in :mod:`sitl.autopilot.personality` implementations.

Pure with respect to time: every call takes the simulator clock ``t_s``; no I/O. State changes are reported to an
optional ``on_event(text)`` callback (one line each) and refusals are queued as status texts.

Frames: local NED about home (m), heights above home are ``-pos_ned_m[2]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import Enum, IntEnum

import numpy as np

from sitl.autopilot.follow import TARGET_TIMEOUT_S, FollowSettings
from sitl.autopilot.geofence import Fence, FenceItemLike, fence_from_items
from sitl.autopilot.mission_flight import (NAV_TAKEOFF, PX4_RULES, MissionFlight, MissionItemLike, MissionRules,
                                           first_nav_item)
from sitl.autopilot.navigator import Navigator, NavPhase, NavSettings, yaw_from_q
from sitl.autopilot.offboard import OffboardStream
from sitl.autopilot.orbit import OrbitStatus, OrbitYaw
from sitl.autopilot.sticks import StickFlight, Sticks, StickSettings, expo_deadzone
from sitl.autopilot.types import AttitudeSetpoint, EstimatedState, Setpoint, TrajectorySetpoint
from sitl.geo import NedFrame


class FlightMode(Enum):
    """Flight modes of the core (PX4 names; a personality maps them to its own numbers)."""

    MANUAL = "MANUAL"
    ALTCTL = "ALTCTL"
    POSCTL = "POSCTL"
    STABILIZED = "STABILIZED"
    ACRO = "ACRO"
    OFFBOARD = "OFFBOARD"
    AUTO_TAKEOFF = "AUTO.TAKEOFF"
    AUTO_LOITER = "AUTO.LOITER"
    AUTO_MISSION = "AUTO.MISSION"
    AUTO_RTL = "AUTO.RTL"
    AUTO_LAND = "AUTO.LAND"
    ORBIT = "ORBIT"  # PX4's NAVIGATION_STATE_ORBIT (reported as POSCTL, sub mode ORBIT)
    AUTO_FOLLOW_TARGET = "AUTO.FOLLOW_TARGET"


class LandedState(IntEnum):
    """MAV_LANDED_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class MavResult(IntEnum):
    """MAV_RESULT."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5


class FailsafeAction(Enum):
    """What a failsafe does (each personality maps its parameter values onto these)."""

    NONE = "none"
    WARN = "warn"
    HOLD = "hold"
    POSCTL = "posctl"
    ALTCTL = "altctl"
    STABILIZED = "stabilized"
    RETURN = "return"
    LAND = "land"
    TERMINATE = "terminate"
    DISARM = "disarm"


@dataclass(frozen=True)
class Outcome:
    """Result of a request: MAV_RESULT and, for refusals, the text sent as STATUSTEXT."""

    result: MavResult
    text: str = ""

    @property
    def ok(self) -> bool:
        return self.result == MavResult.ACCEPTED


ACCEPTED = Outcome(MavResult.ACCEPTED)

# STATUSTEXT severities (MAV_SEVERITY)
SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 4, 5, 6


@dataclass(frozen=True)
class Health:
    """Sensor and estimator health as the arming checks and SYS_STATUS see it."""

    gyro: bool = True
    accel: bool = True
    mag: bool = True
    baro: bool = True
    gps: bool = True  # 3D fix
    local_position: bool = True
    global_position: bool = True

    @property
    def all_ok(self) -> bool:
        return all((self.gyro, self.accel, self.mag, self.baro, self.gps, self.local_position, self.global_position))


@dataclass(frozen=True)
class CommanderSettings:
    """Commander figures in SI units (PX4 parameter in brackets)."""

    nav: NavSettings = NavSettings()
    offboard_loss_timeout_s: float = 1.0  # COM_OF_LOSS_T
    offboard_loss_action: FailsafeAction = FailsafeAction.POSCTL  # COM_OBL_RC_ACT
    offboard_stream_max_age_s: float = 0.5  # "fresh stream" for switching/arming: >= 2 Hz
    datalink_loss_timeout_s: float = 10.0  # COM_DL_LOSS_T
    datalink_loss_action: FailsafeAction = FailsafeAction.NONE  # NAV_DLL_ACT
    geofence_action: FailsafeAction = FailsafeAction.HOLD  # GF_ACTION
    geofence_max_hor_m: float = 0.0  # GF_MAX_HOR_DIST, 0 = off
    geofence_max_ver_m: float = 0.0  # GF_MAX_VER_DIST, 0 = off
    geofence_uploaded: bool = True  # the uploaded fence (polygons, circles) is enforced too
    geofence_inclusion_union: bool = True  # inside any inclusion area (PX4); False: inside all (ArduPilot)
    sticks: StickSettings = StickSettings()  # MPC_VEL_MANUAL, MPC_MAN_Y_MAX, MPC_HOLD_DZ, ...
    manual_loss_timeout_s: float = 0.5  # COM_RC_LOSS_T
    manual_loss_action: FailsafeAction = FailsafeAction.NONE  # NAV_RCL_ACT
    stick_override_auto: bool = True  # COM_RC_OVERRIDE bit 0: sticks moved take an AUTO.* mode over (POSCTL)
    stick_override_offboard: bool = False  # COM_RC_OVERRIDE bit 1: ... and OFFBOARD
    stick_override_throttle: bool = True  # COM_RC_OVERRIDE bit 2 clear: the throttle stick counts too
    stick_override_threshold: float = 0.3  # COM_RC_STICK_OV (fraction of full deflection from centre)
    follow: FollowSettings = FollowSettings()  # FLW_TGT_*
    disarm_land_s: float = 2.0  # COM_DISARM_LAND, < 0 off
    disarm_preflight_s: float = 10.0  # COM_DISARM_PRFLT, < 0 off
    land_z_vel_max_mps: float = 0.25  # LNDMC_Z_VEL_MAX
    land_xy_vel_max_mps: float = 1.5  # LNDMC_XY_VEL_MAX
    land_trigger_s: float = 1.0  # LNDMC_TRIG_TIME
    arm_without_gps: bool = False  # COM_ARM_WO_GPS
    hover_thrust: float = 0.5  # MPC_THR_HOVER
    manual_control: bool = False  # COM_RC_IN_MODE != 4: modes needing sticks are allowed
    # PX4's user mode intention: a disarm returns to the last mode the user chose that allows arming (Land and
    # Return do not), so a vehicle that landed in AUTO.LAND can be armed again without a mode change
    restore_mode_on_disarm: bool = True
    boot_mode: FlightMode = FlightMode.AUTO_LOITER  # the mode after power-on (ArduCopter: STABILIZE)
    # modes that arm without a position estimate or GPS (ArduCopter's manual modes; PX4 needs a position always)
    arm_without_position_in: frozenset = frozenset()
    # modes this personality does not fly
    unsupported_modes: frozenset = frozenset()
    mission: MissionRules = PX4_RULES  # how AUTO.MISSION flies the list (ArduCopter: item 0 is home, ...)
    arm_in_mission: bool = False  # arming allowed in AUTO.MISSION (ArduCopter AUTO_OPTIONS bit 0)


_NEEDS_STICKS = {FlightMode.MANUAL, FlightMode.STABILIZED, FlightMode.ACRO}
_STICK_MODES = (FlightMode.POSCTL, FlightMode.ALTCTL)  # flown from MANUAL_CONTROL sticks when they come
_PREVENTS_ARMING = {FlightMode.AUTO_RTL, FlightMode.AUTO_LAND, FlightMode.AUTO_MISSION}


class LandDetector:
    """Landed / in-air decision (PX4 ``land_detector``, multicopter), on the estimate and the thrust.

    Landed: low vertical and horizontal speed, a descending or idle demand, and either low thrust (< 0.8 hover) or
    a height within 0.3 m of the arming height, all held for ``trigger_s``. In air: 0.3 m above the arming height,
    or climbing faster than 0.5 m/s.
    """

    def __init__(self) -> None:
        self.landed = True
        self.ground_z_m = 0.0
        self._cand_since: float | None = None

    def reset(self, est: EstimatedState) -> None:
        self.landed = True
        self.ground_z_m = float(est.pos_ned_m[2])
        self._cand_since = None

    def update(self, t_s: float, est: EstimatedState, thrust_norm: float, descending: bool,
               s: CommanderSettings) -> bool:
        z = float(est.pos_ned_m[2])
        vx, vy, vz = np.asarray(est.vel_ned_mps, float).tolist()
        if self.landed:
            if self.ground_z_m - z > 0.3 or vz < -0.5:
                self.landed = False
                self._cand_since = None
            return self.landed
        slow = abs(vz) < s.land_z_vel_max_mps and math.hypot(vx, vy) < s.land_xy_vel_max_mps
        low = thrust_norm < 0.8 * s.hover_thrust or (self.ground_z_m - z) < 0.3
        if slow and descending and low:
            if self._cand_since is None:
                self._cand_since = t_s
            if t_s - self._cand_since >= s.land_trigger_s:
                self.landed = True
                self.ground_z_m = z
                self._cand_since = None
        else:
            self._cand_since = None
        return self.landed


class Commander:
    """The autopilot's state machine. Call :meth:`update` every autopilot step; requests may come any time."""

    def __init__(self, settings: CommanderSettings | None = None,
                 on_event: Callable[[str], None] | None = None) -> None:
        self.settings = settings or CommanderSettings()
        self.nav = Navigator(self.settings.nav)
        self.stream = OffboardStream()
        self.land_detector = LandDetector()
        self.armed = False
        self.mode = self.settings.boot_mode
        self._mode_after_disarm = self.settings.boot_mode  # the last user-chosen mode that allows arming
        self.landed_state = LandedState.ON_GROUND
        self.failsafe: str | None = None
        self.health = Health()
        self.has_flown = False
        self._on_event = on_event
        self._texts: list[tuple[int, str]] = []
        self._est: EstimatedState | None = None
        self._t_s = 0.0
        self._armed_t_s = 0.0
        self._landed_t_s = 0.0
        self._fence_breached = False
        self._thrust = 0.0
        self._last_sp: Setpoint | None = None
        self._gcs_hb_t_s: float | None = None
        self._datalink_lost = False
        #: home (lat deg, lon deg, alt AMSL m): the local NED origin, for commands given in geodetic coordinates
        self.home_lla: tuple[float, float, float] | None = None
        #: the stored mission (AUTO.MISSION flies it from ``mission_seq``) and the run in progress
        self.mission: list[MissionItemLike] = []
        self.mission_seq = 0
        self._flight: MissionFlight | None = None
        self._mission_reached: list[int] = []
        self._mission_seq_changed = False
        #: the stored fence list and its areas on home's tangent plane (built when home is known)
        self.fence_items: list[FenceItemLike] = []
        self._fence: tuple[tuple[float, float, float], Fence] | None = None  # (the home it was projected about, areas)
        #: virtual sticks (MANUAL_CONTROL): the latest, when they came (simulator s), whether the stream is lost
        self._sticks: Sticks | None = None
        self._sticks_t_s = -math.inf
        self._sticks_lost = False
        self.stick_flight = StickFlight()
        #: the follow target (FOLLOW_TARGET): position, velocity (local NED about home), when it came (simulator s)
        self._target: tuple[np.ndarray, np.ndarray] | None = None
        self._target_t_s = -math.inf

    # --- configuration ------------------------------------------------------------------------------------
    def apply_settings(self, settings: CommanderSettings) -> None:
        self.settings = settings
        self.nav.settings = settings.nav

    # --- output towards the endpoint ----------------------------------------------------------------------
    def pop_status_texts(self) -> list[tuple[int, str]]:
        out, self._texts = self._texts, []
        return out

    def pop_mission_progress(self) -> tuple[list[int], int | None]:
        """(items completed since the last call, for MISSION_ITEM_REACHED; the new current item or None)."""
        reached, self._mission_reached = self._mission_reached, []
        seq = self.mission_seq if self._mission_seq_changed else None
        self._mission_seq_changed = False
        return reached, seq

    @property
    def mission_complete(self) -> bool:
        """AUTO.MISSION has flown its last item (and holds, or has landed)."""
        return self._flight is not None and self._flight.finished

    @property
    def has_mission_progress(self) -> bool:
        return bool(self._mission_reached) or self._mission_seq_changed

    def _text(self, severity: int, text: str) -> None:
        self._texts.append((severity, text))

    def _event(self, text: str) -> None:
        if self._on_event is not None:
            self._on_event(text)

    def _refuse(self, result: MavResult, text: str) -> Outcome:
        self._text(SEV_CRITICAL, text)
        return Outcome(result, text)

    @property
    def in_air(self) -> bool:
        return self.landed_state in (LandedState.IN_AIR, LandedState.TAKEOFF, LandedState.LANDING)

    # --- requests -----------------------------------------------------------------------------------------
    def arm(self, t_s: float, force: bool = False) -> Outcome:
        """Arm after the pre-arm checks (``force`` skips them, PX4 21196)."""
        if self.armed:
            return ACCEPTED
        if not force:
            why = self.prearm_failure(t_s)
            if why:
                return self._refuse(MavResult.TEMPORARILY_REJECTED, f"Arming denied: {why}")
        self.armed = True
        self.has_flown = False
        self._armed_t_s = t_s
        self._landed_t_s = t_s
        if self._est is not None:
            self.land_detector.reset(self._est)
            if self.mode in (FlightMode.AUTO_LOITER, FlightMode.POSCTL, FlightMode.ALTCTL):
                self.nav.start_hold(self._est, at_ned_m=np.asarray(self._est.pos_ned_m, float).copy())
        self._event(f"armed{' (forced)' if force else ''} in {self.mode.value}")
        return ACCEPTED

    def prearm_failure(self, t_s: float) -> str | None:
        """Why arming is refused now, or ``None``."""
        h = self.health
        if self._est is None:
            return "no estimate yet"
        if not (h.gyro and h.accel):
            return "inertial sensors not healthy"
        if not h.baro:
            return "barometer not healthy"
        if not h.mag:
            return "compass not healthy"
        needs_position = self.mode not in self.settings.arm_without_position_in
        if needs_position and not self.settings.arm_without_gps and not (h.gps and h.global_position):
            return "no 3D GPS fix"
        if needs_position and not h.local_position:
            return "no local position"
        if self.in_air:
            return "vehicle in air"
        armable_mission = self.mode == FlightMode.AUTO_MISSION and self.settings.arm_in_mission
        if self.mode in _PREVENTS_ARMING and not armable_mission:
            return f"mode {self.mode.value} not suitable for arming"
        if self.mode == FlightMode.OFFBOARD and not self.stream.alive(t_s, self.settings.offboard_stream_max_age_s):
            return "offboard setpoint stream missing"
        if self.mode in _NEEDS_STICKS and not self.settings.manual_control:
            return "no manual control input"
        return None

    def disarm(self, t_s: float, force: bool = False, reason: str = "") -> Outcome:
        """Disarm; refused in air unless ``force`` (flight termination)."""
        if not self.armed:
            return ACCEPTED
        if self.in_air and not force:
            return self._refuse(MavResult.TEMPORARILY_REJECTED, "Disarming denied: not landed")
        self.armed = False
        self.landed_state = LandedState.ON_GROUND
        self.land_detector.landed = True
        why = reason or ("forced" if force else "")
        self._event("disarmed" + (f" ({why})" if why else ""))
        f = self._flight
        if f is not None and (f.finished or f.disarm_requested):  # a mission flown to its end starts again at 0
            self._flight = None
            self.mission_seq = 0
            self._mission_seq_changed = True
        if self.settings.restore_mode_on_disarm and self.mode != self._mode_after_disarm:
            self._set_mode_value(self._mode_after_disarm, "disarmed")  # on the ground: the hold is re-anchored there
        return ACCEPTED

    def set_mode(self, t_s: float, mode: FlightMode, reason: str = "") -> Outcome:
        """Switch flight mode (user request or failsafe)."""
        if mode in self.settings.unsupported_modes:
            return self._refuse(MavResult.UNSUPPORTED, f"Mode {mode.value} not supported")
        if mode == FlightMode.AUTO_MISSION:
            rules = self.settings.mission
            if len(self.mission) <= rules.first_item:
                return self._refuse(MavResult.TEMPORARILY_REJECTED,
                                    "Switching to Mission is currently not available: no valid mission")
            first = first_nav_item(self.mission, max(self.mission_seq, rules.first_item))
            if (not rules.insert_takeoff and self.armed and not self.in_air and self.mode != mode
                    and (first is None or first.command != NAV_TAKEOFF)):
                return self._refuse(MavResult.TEMPORARILY_REJECTED, "Auto: Missing Takeoff Cmd")
        if mode in _NEEDS_STICKS and not self.settings.manual_control and not reason:
            return self._refuse(MavResult.TEMPORARILY_REJECTED, f"Switching to {mode.value} is currently not "
                                "available: no manual control input")
        if mode == FlightMode.OFFBOARD and not self.stream.alive(t_s, self.settings.offboard_stream_max_age_s):
            return self._refuse(MavResult.TEMPORARILY_REJECTED,
                                "Switching to Offboard is currently not available: no setpoint stream")
        if mode == FlightMode.AUTO_TAKEOFF:
            return self.takeoff(t_s)
        if mode == FlightMode.AUTO_FOLLOW_TARGET and not (self.armed and self.in_air):
            return self._refuse(MavResult.TEMPORARILY_REJECTED, "Follow target denied: not flying")
        if mode == FlightMode.ORBIT and not reason:
            return self.orbit(t_s)  # PX4: the default orbit (1 m, 1 m/s) about where the vehicle is
        if self._est is None:
            return self._refuse(MavResult.TEMPORARILY_REJECTED, "No position estimate yet")
        if not reason:
            self.failsafe = None
            if mode not in _PREVENTS_ARMING:
                self._mode_after_disarm = mode
        self._enter(t_s, mode, reason)
        return ACCEPTED

    def takeoff(self, t_s: float, alt_m: float | None = None) -> Outcome:
        """AUTO.TAKEOFF to ``alt_m`` above home (None: the takeoff altitude setting). Needs armed and landed."""
        if not self.armed:
            return self._refuse(MavResult.TEMPORARILY_REJECTED, "Takeoff denied: disarmed")
        if self.in_air and self.landed_state != LandedState.TAKEOFF:
            return self._refuse(MavResult.TEMPORARILY_REJECTED, "Takeoff denied: already in air")
        if alt_m is not None and (not math.isfinite(alt_m) or not 0.5 <= alt_m <= 1000.0):
            return self._refuse(MavResult.DENIED, f"Takeoff denied: altitude {alt_m!r} m out of range")
        if self._est is None:
            return self._refuse(MavResult.TEMPORARILY_REJECTED, "No position estimate yet")
        self.failsafe = None
        self.nav.start_takeoff(self._est, alt_m)
        self._set_mode_value(FlightMode.AUTO_TAKEOFF, "")
        return ACCEPTED

    def land(self, t_s: float) -> Outcome:
        return self.set_mode(t_s, FlightMode.AUTO_LAND)

    def return_to_launch(self, t_s: float) -> Outcome:
        return self.set_mode(t_s, FlightMode.AUTO_RTL)

    def hold(self, t_s: float) -> Outcome:
        return self.set_mode(t_s, FlightMode.AUTO_LOITER)

    def reposition(self, t_s: float, target_ned_m: np.ndarray, yaw_rad: float = float("nan"),
                   speed_mps: float | None = None) -> Outcome:
        """Fly to a point (local NED about home) and hold there, in AUTO.LOITER (PX4 DO_REPOSITION)."""
        t = np.asarray(target_ned_m, float)
        if t.shape != (3,) or not np.isfinite(t).all() or float(np.max(np.abs(t))) > 10_000.0:
            return self._refuse(MavResult.DENIED, "Reposition denied: invalid target")
        if not self.armed or not self.in_air or self._est is None:
            return self._refuse(MavResult.TEMPORARILY_REJECTED, "Reposition denied: not flying")
        # PX4's navigator ignores a reposition outside the fence unless the fence only warns (GF_ACTION 0 / 1)
        if self.settings.geofence_action not in (FailsafeAction.NONE, FailsafeAction.WARN) \
                and self.outside_geofence(t):
            return self._refuse(MavResult.DENIED, "Reposition denied: target outside the geofence")
        self.failsafe = None
        self.nav.start_goto(self._est, t, yaw_rad, speed_mps)
        self._set_mode_value(FlightMode.AUTO_LOITER, "reposition")
        return ACCEPTED

    def orbit(self, t_s: float, center_xy_m: np.ndarray | None = None, center_z_m: float | None = None,
              radius_m: float | None = None, velocity_mps: float | None = None,
              yaw_behaviour: OrbitYaw | None = None) -> Outcome:
        """Orbit a point (PX4 MAV_CMD_DO_ORBIT; local NED about home, m; ``None`` keeps the orbit's value or its
        default, :meth:`Navigator.start_orbit`). Refused on the ground, and outside the geofence as a reposition."""
        if not self.armed or not self.in_air or self._est is None:
            return self._refuse(MavResult.TEMPORARILY_REJECTED, "Orbit denied: not flying")
        vals = [v for v in (center_z_m, radius_m, velocity_mps) if v is not None]
        if center_xy_m is not None:
            vals += [float(x) for x in np.asarray(center_xy_m, float)[:2]]
        if not all(math.isfinite(v) and abs(v) <= 10_000.0 for v in vals):
            return self._refuse(MavResult.DENIED, "Orbit denied: invalid centre, radius or speed")
        if self.settings.geofence_action not in (FailsafeAction.NONE, FailsafeAction.WARN) and center_xy_m is not None \
                and self.outside_geofence(np.array([center_xy_m[0], center_xy_m[1], self._est.pos_ned_m[2]])):
            return self._refuse(MavResult.DENIED, "Orbit denied: centre outside the geofence")
        self.failsafe = None
        st = self.nav.start_orbit(self._est, center_xy_m, center_z_m, radius_m, velocity_mps, yaw_behaviour,
                                  keep=self.mode == FlightMode.ORBIT)
        self._set_mode_value(FlightMode.ORBIT, f"orbit r {st.radius_m:+.1f} m")
        return ACCEPTED

    def orbit_status(self) -> OrbitStatus | None:
        """The orbit being flown (None unless in ORBIT)."""
        return self.nav.orbit_status() if self.mode == FlightMode.ORBIT else None

    def set_mission(self, items: list[MissionItemLike]) -> None:
        """A new mission list (accepted upload or clear): current item 0; a mission being flown stops (hold)."""
        self.mission = list(items)
        self.mission_seq = 0
        if self.mode == FlightMode.AUTO_MISSION and self._est is not None:
            self._enter(self._t_s, FlightMode.AUTO_LOITER, "mission changed")

    def outside_fence_of(self, items: list[FenceItemLike]) -> bool:
        """Would the vehicle (its estimate now) be outside the uploaded fence ``items`` make (home known, a
        position estimate; the personality's inclusion rule)? The mission protocol refuses such a fence."""
        if self.home_lla is None or self._est is None or not self.settings.geofence_uploaded:
            return False
        fence = fence_from_items(list(items), NedFrame(*self.home_lla))
        p = np.asarray(self._est.pos_ned_m, float)
        return not fence.empty and not fence.contains(float(p[0]), float(p[1]),
                                                      self.settings.geofence_inclusion_union)

    def set_fence(self, items: list[FenceItemLike]) -> None:
        """A new fence list (accepted upload or clear); the protocol has refused one the vehicle is outside of
        (:meth:`outside_fence_of`)."""
        self.fence_items = list(items)
        self._fence = None

    def _uploaded_fence(self) -> Fence | None:
        """The uploaded fence's areas on home's tangent plane (None: no areas, or home not known yet)."""
        if not self.fence_items or self.home_lla is None or not self.settings.geofence_uploaded:
            return None
        if self._fence is None or self._fence[0] != self.home_lla:
            self._fence = (self.home_lla, fence_from_items(self.fence_items, NedFrame(*self.home_lla)))
        fence = self._fence[1]
        return None if fence.empty else fence

    def outside_geofence(self, pos_ned_m: np.ndarray, margin: float = 1.0) -> bool:
        """Is a point (local NED about home, m) outside the geofence: farther than ``margin`` times
        GF_MAX_HOR_DIST from home or higher than ``margin`` times GF_MAX_VER_DIST above it, or outside the
        uploaded fence (:meth:`~sitl.autopilot.geofence.Fence.contains`, PX4's or ArduPilot's inclusion rule)?"""
        s = self.settings
        px, py, pz = np.asarray(pos_ned_m, float).tolist()
        if (s.geofence_max_hor_m > 0 and math.hypot(px, py) > margin * s.geofence_max_hor_m) or \
                (s.geofence_max_ver_m > 0 and -pz > margin * s.geofence_max_ver_m):
            return True
        fence = self._uploaded_fence()
        return fence is not None and not fence.contains(px, py, s.geofence_inclusion_union)

    def set_mission_seq(self, seq: int) -> None:
        """MISSION_SET_CURRENT: fly on from item ``seq`` (at once if AUTO.MISSION is flying)."""
        self.mission_seq = int(seq)
        if self.mode == FlightMode.AUTO_MISSION and self.home_lla is not None:
            released = self._flight is not None and self._flight.released
            self._flight = self._new_flight(self._est)
            self._flight.released |= released
            self.mission_seq = self._flight.current_seq

    def start_mission(self, t_s: float) -> Outcome:
        """MISSION_START in AUTO.MISSION: a mission waiting on the ground (ArduCopter) may lift off."""
        if self.mode != FlightMode.AUTO_MISSION:
            return self._refuse(MavResult.FAILED, "Mission start: not in AUTO")
        if self._flight is None:  # the last run ended with a disarm: start again
            self._flight = self._new_flight(self._est)
        self._flight.released = True
        return ACCEPTED

    def _new_flight(self, est: EstimatedState | None) -> MissionFlight:
        """A run of the stored mission from ``mission_seq``, about home (unknown: where the vehicle is)."""
        home = self.home_lla
        if home is None:
            assert est is not None
            home = (est.lat_deg, est.lon_deg, est.alt_amsl_m)
        return MissionFlight(self.nav, self.mission, home, self.mission_seq, self.settings.mission, self.in_air)

    def terminate(self, t_s: float, reason: str = "flight termination") -> Outcome:
        """Motors off now, in air or not."""
        self._text(SEV_CRITICAL, f"Flight termination: {reason}")
        return self.disarm(t_s, force=True, reason=reason)

    def gcs_heartbeat(self, t_s: float) -> None:
        """A ground station's HEARTBEAT arrived (for the data link loss failsafe, NAV_DLL_ACT)."""
        self._gcs_hb_t_s = t_s
        if self._datalink_lost:
            self._datalink_lost = False
            self._event("data link regained")

    def manual_input(self, t_s: float, sticks: Sticks) -> None:
        """Stick positions (MANUAL_CONTROL, as RC): flown in POSCTL / ALTCTL, ignored in every other mode except
        that, as PX4's COM_RC_OVERRIDE, a stick moved more than COM_RC_STICK_OV from centre in the air takes an
        AUTO.* mode (bit 0) or OFFBOARD (bit 1) over: POSCTL, flown from these sticks."""
        self._sticks = sticks
        self._sticks_t_s = t_s
        if self._sticks_lost:
            self._sticks_lost = False
            self.stick_flight.reset()  # the locks are taken afresh where the vehicle is now
            self._text(SEV_INFO, "Manual control regained")
            self._event("manual control regained")
        s = self.settings
        m = self.mode
        overridable = (s.stick_override_auto and m.value.startswith("AUTO.")) or \
            (s.stick_override_offboard and m == FlightMode.OFFBOARD)
        if overridable and self.armed and self.in_air and self._est is not None:
            axes = [sticks.pitch, sticks.roll, sticks.yaw] + ([sticks.throttle] if s.stick_override_throttle else [])
            if max(abs(a) for a in axes) > s.stick_override_threshold:
                self._text(SEV_INFO, "Pilot took over using sticks")
                self.set_mode(t_s, FlightMode.POSCTL)

    def follow_target(self, t_s: float, pos_ned_m: np.ndarray, vel_ned_mps: np.ndarray) -> None:
        """A follow target's position and velocity (local NED about home; velocity NaN = unknown): flown to in
        AUTO.FOLLOW_TARGET; a target not heard of for TARGET_TIMEOUT_S is lost (hold)."""
        p = np.asarray(pos_ned_m, float)
        if p.shape != (3,) or not np.isfinite(p).all() or float(np.max(np.abs(p))) > 10_000.0:
            return
        v = np.asarray(vel_ned_mps, float)
        v = np.where(np.isfinite(v) & (np.abs(v) < 50.0), v, np.nan)
        self._target = (p.copy(), v)
        self._target_t_s = t_s

    def _live_sticks(self, t_s: float) -> Sticks | None:
        fresh = t_s - self._sticks_t_s <= self.settings.manual_loss_timeout_s
        return self._sticks if fresh and not self._sticks_lost else None

    def external_setpoint(self, t_s: float, setpoint: Setpoint) -> None:
        """An accepted offboard setpoint: proof of life in any mode, applied only in OFFBOARD."""
        self.stream.on_setpoint(t_s, setpoint)

    # --- internals ----------------------------------------------------------------------------------------
    def _set_mode_value(self, mode: FlightMode, reason: str) -> None:
        if mode != self.mode:
            old = self.mode
            self.mode = mode
            self._event(f"mode {old.value} -> {mode.value}" + (f" ({reason})" if reason else ""))

    def _enter(self, t_s: float, mode: FlightMode, reason: str) -> None:
        est = self._est
        assert est is not None
        if mode in (FlightMode.AUTO_LOITER, FlightMode.POSCTL, FlightMode.ALTCTL):
            if mode != self.mode or self.nav.phase != NavPhase.HOLD:
                self.nav.start_hold(est)
            if mode != self.mode:
                self.stick_flight.reset()
        elif mode == FlightMode.AUTO_LAND:
            if self.mode != FlightMode.AUTO_LAND:
                self.nav.start_land(est)
        elif mode == FlightMode.AUTO_FOLLOW_TARGET:
            if self.mode != FlightMode.AUTO_FOLLOW_TARGET:
                self.nav.start_follow(est)
        elif mode == FlightMode.AUTO_RTL:
            if self.mode != FlightMode.AUTO_RTL:
                self.nav.start_rtl(est)
        elif mode == FlightMode.AUTO_MISSION:
            if self.mode != FlightMode.AUTO_MISSION or self._flight is None:
                self._flight = self._new_flight(est)
        self._set_mode_value(mode, reason)

    def _failsafe(self, t_s: float, what: str, action: FailsafeAction) -> None:
        self.failsafe = what
        self._text(SEV_CRITICAL, f"Failsafe: {what}, action {action.value}")
        self._event(f"failsafe {what}: {action.value}")
        reason = f"failsafe: {what}"
        if action in (FailsafeAction.NONE, FailsafeAction.WARN):
            return
        if action in (FailsafeAction.TERMINATE, FailsafeAction.DISARM):
            self.terminate(t_s, reason)
            return
        mode = {FailsafeAction.HOLD: FlightMode.AUTO_LOITER, FailsafeAction.POSCTL: FlightMode.POSCTL,
                FailsafeAction.ALTCTL: FlightMode.ALTCTL, FailsafeAction.STABILIZED: FlightMode.STABILIZED,
                FailsafeAction.RETURN: FlightMode.AUTO_RTL, FailsafeAction.LAND: FlightMode.AUTO_LAND}[action]
        if not self.in_air and mode != FlightMode.AUTO_LAND:
            mode = FlightMode.AUTO_LOITER
        self._enter(t_s, mode, reason)

    def _check_failsafes(self, t_s: float, est: EstimatedState) -> None:
        s = self.settings
        if self._sticks is not None and not self._sticks_lost and t_s - self._sticks_t_s > s.manual_loss_timeout_s:
            self._sticks_lost = True  # until sticks come again
            if self.mode in _STICK_MODES:
                self.nav.start_hold(est)  # centred sticks: hold here
            if s.manual_loss_action != FailsafeAction.NONE and self.armed and self.in_air \
                    and self.mode in _STICK_MODES:
                self._failsafe(t_s, "manual control lost", s.manual_loss_action)
            else:
                self._text(SEV_WARNING, "Manual control lost")
                self._event("manual control lost")
        if self.mode == FlightMode.OFFBOARD and not self.stream.alive(t_s, s.offboard_loss_timeout_s):
            self._failsafe(t_s, "offboard signal lost", s.offboard_loss_action)
        if (s.datalink_loss_action != FailsafeAction.NONE and self._gcs_hb_t_s is not None
                and not self._datalink_lost and t_s - self._gcs_hb_t_s > s.datalink_loss_timeout_s):
            self._datalink_lost = True  # latched until a heartbeat comes back
            if self.armed and self.in_air:
                self._failsafe(t_s, "data link lost", s.datalink_loss_action)
            else:
                self._text(SEV_WARNING, "Data link lost")
        if not (self.armed and self.in_air):
            self._fence_breached = False
            return
        if s.geofence_max_hor_m <= 0 and s.geofence_max_ver_m <= 0 and not self.fence_items \
                and not self._fence_breached:
            return
        # once per breach (PX4): latched until back inside (the distance limits 5 % inside), so a vehicle flying
        # back in is never turned round again
        if not self._fence_breached and self.outside_geofence(est.pos_ned_m):
            self._fence_breached = True
            self._failsafe(t_s, "geofence violated", s.geofence_action)
        elif self._fence_breached and not self.outside_geofence(est.pos_ned_m, margin=0.95):
            self._fence_breached = False

    def _descending(self, sp: Setpoint | None, est: EstimatedState) -> bool:
        """Does the current demand push down (or is it idle)? Used by the land detector."""
        if sp is None:
            return True
        if self._landing():
            return True
        if isinstance(sp, TrajectorySetpoint):
            z = float(est.pos_ned_m[2])
            if math.isfinite(sp.pos_ned_m[2]):
                return sp.pos_ned_m[2] > z - 0.05
            if math.isfinite(sp.vel_ned_mps[2]):
                return sp.vel_ned_mps[2] > 0.05
            return False
        return sp.thrust_norm < self.settings.hover_thrust

    def update(self, t_s: float, est: EstimatedState, dt_s: float, health: Health | None = None,
               thrust_norm: float | None = None) -> Setpoint | None:
        """One autopilot step: failsafes, land detector, auto-disarm, then the setpoint (``None`` = motors off).

        ``thrust_norm``: the collective thrust the controller produced last step (for the land detector).
        """
        self._t_s = t_s
        self._est = est
        if health is not None:
            self.health = health
        if thrust_norm is not None:
            self._thrust = float(thrust_norm)
        if not self.armed:
            self.land_detector.reset(est)
            self.landed_state = LandedState.ON_GROUND
            self._fence_breached = False
            if self.mode == FlightMode.OFFBOARD and not self.stream.alive(t_s, self.settings.offboard_loss_timeout_s):
                self._set_mode_value(FlightMode.AUTO_LOITER, "offboard stream stopped while disarmed")
                self.nav.start_hold(est)
            self._last_sp = None
            return None
        self._check_failsafes(t_s, est)
        if not self.armed:
            return None
        # landed state
        landed = self.land_detector.update(t_s, est, self._thrust, self._descending(self._last_sp, est), self.settings)
        prev = self.landed_state
        if landed:
            new = LandedState.ON_GROUND
        elif self.mode == FlightMode.AUTO_TAKEOFF:
            new = LandedState.TAKEOFF
        elif self._landing():
            new = LandedState.LANDING
        else:
            new = LandedState.IN_AIR
        if new != prev:
            self.landed_state = new
            self._event(f"landed state {prev.name} -> {new.name}")
            if new == LandedState.ON_GROUND:
                self._landed_t_s = t_s
            elif prev == LandedState.ON_GROUND:
                self.has_flown = True
        # auto-disarm
        if self.landed_state == LandedState.ON_GROUND:
            delay = self.settings.disarm_land_s if self.has_flown else self.settings.disarm_preflight_s
            if delay >= 0 and t_s - self._landed_t_s >= delay and self.mode != FlightMode.AUTO_TAKEOFF:
                self.disarm(t_s, reason="auto: landed" if self.has_flown else "auto: no takeoff")
                self._last_sp = None
                return None
        sp = self._setpoint(t_s, est, dt_s)
        if self.landed_state == LandedState.TAKEOFF and self.mode != FlightMode.AUTO_TAKEOFF:
            self.landed_state = LandedState.IN_AIR  # takeoff completed this step
            self._event("landed state TAKEOFF -> IN_AIR")
        self._last_sp = sp
        return sp

    def _landing(self) -> bool:
        """Is the vehicle coming down to land (AUTO.LAND, or the land phase of a return or a mission)?"""
        return self.mode == FlightMode.AUTO_LAND or (
            self.mode in (FlightMode.AUTO_RTL, FlightMode.AUTO_MISSION) and self.nav.phase == NavPhase.LAND)

    def _mission_setpoint(self, est: EstimatedState, dt_s: float, on_ground: bool) -> Setpoint | None:
        if self._flight is None:  # armed again in AUTO after the last run ended (ArduCopter AUTO_OPTIONS bit 0)
            self._flight = self._new_flight(est)
        f = self._flight
        sp = f.update(est, dt_s, on_ground, self.settings.nav.takeoff_alt_m)
        if f.reached:
            for seq in f.reached:
                self._event(f"mission item {seq} reached")
            self._mission_reached += f.reached
            f.reached = []
        if f.current_seq != self.mission_seq:
            self.mission_seq = f.current_seq
            self._mission_seq_changed = True
        if f.disarm_requested:
            self.disarm(est.t_s, reason="mission landed")  # ArduCopter: at once, not after DISARM_DELAY
            return None
        return sp

    def _setpoint(self, t_s: float, est: EstimatedState, dt_s: float) -> Setpoint | None:
        on_ground = self.landed_state == LandedState.ON_GROUND
        m = self.mode
        if m == FlightMode.AUTO_MISSION:
            return self._mission_setpoint(est, dt_s, on_ground)
        if m == FlightMode.OFFBOARD:
            sp = self.stream.setpoint
            if on_ground and isinstance(sp, TrajectorySetpoint) and not self._wants_takeoff(sp, est):
                return None  # landed: motors idle until the stream asks to climb (PX4's takeoff handling)
            return sp
        if m == FlightMode.AUTO_TAKEOFF:
            sp = self.nav.update(est, dt_s)
            if self.nav.takeoff_done:
                self.nav.finish_takeoff(est)
                self._set_mode_value(FlightMode.AUTO_LOITER, "takeoff complete")
            return sp
        if m == FlightMode.AUTO_FOLLOW_TARGET and not on_ground:
            fresh = self._target is not None and t_s - self._target_t_s <= TARGET_TIMEOUT_S
            tgt, vel = self._target if fresh else (None, np.full(3, np.nan))
            return self.nav.follow_update(est, dt_s, tgt, vel, self.settings.follow)
        sticks = self._live_sticks(t_s) if m in _STICK_MODES else None
        if sticks is not None and (not on_ground or expo_deadzone(sticks.throttle, 0.0, self.settings.sticks.deadzone)
                                   > 0.0):  # on the ground, throttle up lifts off (PX4's stick takeoff)
            return self.stick_flight.update(est, sticks, yaw_from_q(est.q_wxyz), self.settings.sticks, dt_s,
                                            altitude_only=m == FlightMode.ALTCTL)
        if on_ground:
            self._hold_on_ground(est)
            return None  # idle on the ground until a takeoff (PX4: auto modes do not lift off by themselves)
        if m == FlightMode.STABILIZED:
            yaw = yaw_from_q(est.q_wxyz)
            q = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
            return AttitudeSetpoint(q_wxyz=q, thrust_norm=self.settings.hover_thrust)
        if m == FlightMode.ALTCTL:
            sp = self.nav.update(est, dt_s)
            nan = float("nan")
            return replace(sp, pos_ned_m=np.array([nan, nan, sp.pos_ned_m[2]]), vel_ned_mps=np.array([0.0, 0.0, nan]))
        return self.nav.update(est, dt_s)

    @staticmethod
    def _wants_takeoff(sp: TrajectorySetpoint, est: EstimatedState) -> bool:
        """Does a position / velocity / acceleration setpoint ask a landed vehicle to lift off? As PX4's
        multicopter takeoff handling: a position more than 0.2 m above, or an upward velocity or acceleration.
        A setpoint at or below the ground (how an offboard landing ends) keeps the motors idle, so the vehicle
        settles on its feet and auto-disarms as after a LAND."""
        z = float(est.pos_ned_m[2])
        pz, vz, az = float(sp.pos_ned_m[2]), float(sp.vel_ned_mps[2]), float(sp.acc_ned_mps2[2])
        if math.isfinite(pz):
            return pz < z - 0.2
        if math.isfinite(vz):
            return vz < -0.1
        return math.isfinite(az) and az < -0.5

    def _hold_on_ground(self, est: EstimatedState) -> None:
        if self.nav.phase != NavPhase.HOLD:
            self.nav.start_hold(est, at_ned_m=np.asarray(est.pos_ned_m, float).copy())
