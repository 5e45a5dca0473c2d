"""Navigator: setpoints of the automatic modes (PX4 ``navigator`` / ``FlightTask`` equivalents).

Pure: the commander calls it with the estimate, the time step and its settings; it returns
:class:`~sitl.autopilot.types.TrajectorySetpoint` objects (local NED about home, m, m/s, rad). Modes:

- takeoff (AUTO.TAKEOFF): climb at ``takeoff_speed`` to ``alt`` above home over the take-off point, then hold there;
- hold (AUTO.LOITER, and the POSCTL/ALTCTL equivalents with centred sticks): hold a captured position and heading;
- goto (DO_REPOSITION): fly to a point at the cruise speed, then hold there;
- land (AUTO.LAND): hold x/y, descend at a speed that slows from ``z_vel_max_dn`` above ``land_alt1`` to
  ``land_speed`` below ``land_alt2`` (PX4 ``MPC_LAND_ALT1/2``);
- return (AUTO.RTL): climb to ``max(current, rtl_return_alt)``, fly home at ``cruise_speed``, descend to
  ``rtl_descend_alt``, wait ``rtl_land_delay`` (negative: stay), land.

Position targets move as a "carrot" at the allowed speed so that the position loop never sees a step larger than
one time step's travel (keeps the PX4 speed limits meaningful in auto modes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from sitl.autopilot.types import EstimatedState, TrajectorySetpoint
from sitl.dynamics.rotation import euler_from_quat


@dataclass(frozen=True)
class NavSettings:
    """Navigator figures in SI units (built from the personality's parameters)."""

    takeoff_alt_m: float = 2.5
    takeoff_speed_mps: float = 1.5
    cruise_speed_mps: float = 5.0
    z_vel_max_up_mps: float = 3.0
    z_vel_max_dn_mps: float = 1.5
    land_speed_mps: float = 0.7
    land_alt1_m: float = 10.0
    land_alt2_m: float = 5.0
    rtl_return_alt_m: float = 30.0
    rtl_descend_alt_m: float = 10.0
    rtl_land_delay_s: float = 0.0
    acc_hor_mps2: float = 3.0


class NavPhase(Enum):
    IDLE = "idle"
    TAKEOFF = "takeoff"
    HOLD = "hold"
    LAND = "land"
    RTL_CLIMB = "rtl_climb"
    RTL_RETURN = "rtl_return"
    RTL_DESCEND = "rtl_descend"
    RTL_LOITER = "rtl_loiter"
    GOTO = "goto"


def yaw_from_q(q_wxyz: np.ndarray) -> float:
    """Heading (rad, ZYX yaw) of a body->NED quaternion."""
    return float(euler_from_quat(q_wxyz)[2])


def move_toward(cur: np.ndarray, target: np.ndarray, max_step: float) -> np.ndarray:
    """Move ``cur`` towards ``target`` by at most ``max_step`` (Euclidean), returns the new point."""
    d = target - cur
    n = float(np.linalg.norm(d))
    if n <= max_step or n < 1e-9:
        return target.copy()
    return cur + d * (max_step / n)


def land_descent_speed(alt_above_home_m: float, s: NavSettings) -> float:
    """Descent speed (m/s, positive down) of AUTO.LAND at an altitude: PX4's ``MPC_LAND_ALT1/2`` ramp."""
    fast = max(s.z_vel_max_dn_mps, s.land_speed_mps)
    if alt_above_home_m >= s.land_alt1_m:
        return fast
    if alt_above_home_m <= s.land_alt2_m or s.land_alt1_m <= s.land_alt2_m:
        return s.land_speed_mps
    f = (alt_above_home_m - s.land_alt2_m) / (s.land_alt1_m - s.land_alt2_m)
    return s.land_speed_mps + f * (fast - s.land_speed_mps)


class Navigator:
    """State of the automatic mode being flown. All positions local NED about home (m)."""

    def __init__(self, settings: NavSettings | None = None) -> None:
        self.settings = settings or NavSettings()
        self.phase = NavPhase.IDLE
        self._carrot = np.zeros(3)
        self._target = np.zeros(3)
        self._yaw = 0.0
        self._phase_t_s = 0.0
        self._hold_sp: TrajectorySetpoint | None = None
        self.takeoff_done = False

    # --- entering modes -------------------------------------------------------------------------------------
    def start_takeoff(self, est: EstimatedState, alt_m: float | None = None) -> None:
        """AUTO.TAKEOFF to ``alt_m`` above home (default the takeoff altitude setting) over the current x/y."""
        alt = self.settings.takeoff_alt_m if alt_m is None or not math.isfinite(alt_m) else float(alt_m)
        self._carrot = np.asarray(est.pos_ned_m, float).copy()
        self._target = np.array([self._carrot[0], self._carrot[1], -alt])
        self._yaw = yaw_from_q(est.q_wxyz)
        self.takeoff_done = False
        self._enter(NavPhase.TAKEOFF, est.t_s)

    def start_hold(self, est: EstimatedState, at_ned_m: np.ndarray | None = None) -> None:
        """Hold ``at_ned_m`` or the current stopping point (position + braking distance) and heading."""
        if at_ned_m is None:
            p = np.asarray(est.pos_ned_m, float).copy()
            v = np.asarray(est.vel_ned_mps, float)
            a = max(self.settings.acc_hor_mps2, 0.5)
            p[:2] += v[:2] * np.linalg.norm(v[:2]) / (2.0 * a)
            at_ned_m = p
        self._target = np.asarray(at_ned_m, float).copy()
        self._carrot = self._target.copy()
        self._yaw = yaw_from_q(est.q_wxyz)
        self._enter(NavPhase.HOLD, est.t_s)

    def start_goto(self, est: EstimatedState, target_ned_m: np.ndarray, yaw_rad: float = float("nan"),
                   speed_mps: float | None = None) -> None:
        """Fly to ``target_ned_m`` (x/y at the cruise speed or ``speed_mps``, z at the vertical limits), then hold
        there (PX4 DO_REPOSITION in AUTO.LOITER). ``yaw_rad`` NaN keeps the heading."""
        self._carrot = np.asarray(est.pos_ned_m, float).copy()
        self._target = np.asarray(target_ned_m, float).copy()
        self._yaw = yaw_rad if math.isfinite(yaw_rad) else yaw_from_q(est.q_wxyz)
        self._goto_speed = speed_mps if speed_mps is not None and speed_mps > 0 else self.settings.cruise_speed_mps
        self._enter(NavPhase.GOTO, est.t_s)

    def start_land(self, est: EstimatedState) -> None:
        self._target = np.asarray(est.pos_ned_m, float).copy()
        self._yaw = yaw_from_q(est.q_wxyz)
        self._enter(NavPhase.LAND, est.t_s)

    def start_rtl(self, est: EstimatedState) -> None:
        p = np.asarray(est.pos_ned_m, float).copy()
        self._carrot = p.copy()
        alt = max(-p[2], self.settings.rtl_return_alt_m)
        self._target = np.array([p[0], p[1], -alt])
        self._yaw = yaw_from_q(est.q_wxyz)
        self._enter(NavPhase.RTL_CLIMB, est.t_s)

    def _enter(self, phase: NavPhase, t_s: float) -> None:
        self.phase = phase
        self._phase_t_s = t_s
        self._hold_sp: TrajectorySetpoint | None = None  # HOLD's setpoint, built once per entry

    # --- the setpoint of the current phase --------------------------------------------------------------------
    def update(self, est: EstimatedState, dt_s: float) -> TrajectorySetpoint:
        """Advance the current phase by ``dt_s`` and return its setpoint."""
        s = self.settings
        p = np.asarray(est.pos_ned_m, float)
        nan = float("nan")
        if self.phase == NavPhase.TAKEOFF:
            self._carrot = move_toward(self._carrot, self._target, s.takeoff_speed_mps * dt_s)
            climbing = self._carrot[2] > self._target[2] + 1e-6
            if not climbing and abs(p[2] - self._target[2]) < 0.2 and abs(est.vel_ned_mps[2]) < 0.3:
                self.takeoff_done = True
            vz = -s.takeoff_speed_mps if climbing else 0.0
            return TrajectorySetpoint(pos_ned_m=self._carrot.copy(), vel_ned_mps=np.array([nan, nan, vz]),
                                      yaw_rad=self._yaw)
        if self.phase == NavPhase.HOLD:
            if self._hold_sp is None:
                self._hold_sp = TrajectorySetpoint(pos_ned_m=self._target.copy(), yaw_rad=self._yaw)
            return self._hold_sp
        if self.phase == NavPhase.GOTO:
            xy = move_toward(self._carrot[:2], self._target[:2], self._goto_speed * dt_s)
            dz = self._target[2] - self._carrot[2]
            vz_max = s.z_vel_max_dn_mps if dz > 0 else s.z_vel_max_up_mps
            z = self._carrot[2] + max(-vz_max * dt_s, min(vz_max * dt_s, dz))
            self._carrot = np.array([xy[0], xy[1], z])
            if np.allclose(self._carrot, self._target):
                self._enter(NavPhase.HOLD, est.t_s)
            return TrajectorySetpoint(pos_ned_m=self._carrot.copy(), yaw_rad=self._yaw)
        if self.phase == NavPhase.LAND:
            vz = land_descent_speed(-p[2], s)
            return TrajectorySetpoint(pos_ned_m=np.array([self._target[0], self._target[1], nan]),
                                      vel_ned_mps=np.array([nan, nan, vz]), yaw_rad=self._yaw)
        if self.phase == NavPhase.RTL_CLIMB:
            self._carrot = move_toward(self._carrot, self._target, s.z_vel_max_up_mps * dt_s)
            if np.allclose(self._carrot, self._target) and abs(p[2] - self._target[2]) < 0.5:
                self._target = np.array([0.0, 0.0, self._target[2]])
                self._enter(NavPhase.RTL_RETURN, est.t_s)
            return TrajectorySetpoint(pos_ned_m=self._carrot.copy(), yaw_rad=self._yaw)
        if self.phase == NavPhase.RTL_RETURN:
            self._carrot = move_toward(self._carrot, self._target, s.cruise_speed_mps * dt_s)
            if np.allclose(self._carrot, self._target) and float(np.linalg.norm(p[:2])) < 1.0:
                self._target = np.array([0.0, 0.0, -min(-self._target[2], s.rtl_descend_alt_m)])
                self._enter(NavPhase.RTL_DESCEND, est.t_s)
            return TrajectorySetpoint(pos_ned_m=self._carrot.copy(), yaw_rad=self._yaw)
        if self.phase == NavPhase.RTL_DESCEND:
            self._carrot = move_toward(self._carrot, self._target, s.z_vel_max_dn_mps * dt_s)
            if np.allclose(self._carrot, self._target) and abs(p[2] - self._target[2]) < 0.5:
                self._enter(NavPhase.RTL_LOITER, est.t_s)
            return TrajectorySetpoint(pos_ned_m=self._carrot.copy(), yaw_rad=self._yaw)
        if self.phase == NavPhase.RTL_LOITER:
            delay = s.rtl_land_delay_s
            if delay >= 0.0 and est.t_s - self._phase_t_s >= delay:
                self._target = np.array([0.0, 0.0, self._carrot[2]])
                self._enter(NavPhase.LAND, est.t_s)
            return TrajectorySetpoint(pos_ned_m=self._carrot.copy(), yaw_rad=self._yaw)
        # IDLE: hold where we are
        return TrajectorySetpoint(pos_ned_m=p.copy(), yaw_rad=yaw_from_q(est.q_wxyz))
