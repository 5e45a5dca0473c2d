"""Navigator: setpoints of the automatic modes (PX4 ``navigator`` / ``FlightTask`` equivalents).

Pure: the commander calls it with the estimate, the time step and its settings; it returns
:class:`~sitl.autopilot.types.TrajectorySetpoint` objects (local NED about home, m, m/s, rad). Modes:

- takeoff (AUTO.TAKEOFF): climb at up to ``takeoff_speed`` to ``alt`` above home over the take-off point, then hold;
- hold (AUTO.LOITER, and the POSCTL/ALTCTL equivalents with centred sticks): hold a captured position and heading;
- goto (DO_REPOSITION): fly to a point at up to the cruise speed (vertically the z limits), then hold there;
- land (AUTO.LAND): hold x/y, descend at a speed that slows from ``z_vel_max_dn`` above ``land_alt1`` to
  ``land_speed`` below ``land_alt2`` (PX4 ``MPC_LAND_ALT1/2``), the descent rate changing at most at
  ``acc_down`` (``MPC_ACC_DOWN_MAX``);
- return (AUTO.RTL): climb to ``max(current, rtl_return_alt)``, fly home at ``cruise_speed``, descend to
  ``rtl_descend_alt``, wait ``rtl_land_delay`` (negative: stay), land;
- orbit (PX4's ORBIT, MAV_CMD_DO_ORBIT): off the circle, a straight line at ``cruise_speed`` to its nearest point
  at the orbit's altitude, facing the centre; on it, :func:`~sitl.autopilot.orbit.circle_setpoint` (velocity and
  centripetal feed-forward) at the orbit's altitude, the heading by the yaw behaviour, slewed at ``yaw_rate_auto``
  (``MPC_YAWRAUTO_MAX``). Drifting more than 2 m off the circle starts the approach again (PX4);
- follow (AUTO.FOLLOW_TARGET): a position setpoint moved towards :func:`~sitl.autopilot.follow.follow_point` at
  up to ``FLW_TGT_MAX_VEL`` plus the target's speed, facing the target; no target: hold.

Straight moves (takeoff, goto, the RTL legs) follow a :class:`Segment`: a trapezoidal speed profile along the line
that accelerates and brakes at most at the axis's limit (``acc_hor`` = ``MPC_ACC_HOR`` horizontally, ``acc_up`` =
``MPC_ACC_UP_MAX`` for climbs, ``acc_down`` = ``MPC_ACC_DOWN_MAX`` for descents) and stops exactly at the end
point, smoothed (except the takeoff climb) so that the acceleration is continuous (PX4 limits the jerk of its auto
trajectories). The
setpoint carries position, velocity and acceleration (feed-forward), so the position loop never sees a step and
the vehicle does not overshoot when the climb ends (takeoff to 2.5 m: 0.29 m overshoot with the former constant-
speed carrot, 0.01 m now).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from sitl.autopilot.follow import FollowSettings, follow_point, step_toward, target_course
from sitl.autopilot.orbit import (
    DEFAULT_RADIUS_M,
    DEFAULT_VELOCITY_MPS,
    OrbitStatus,
    OrbitYaw,
    circle_setpoint,
    closest_point_on_circle,
    on_circle,
    orbit_yaw,
    sanitize_orbit,
    slew_yaw,
)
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
    acc_up_mps2: float = 4.0
    acc_down_mps2: float = 3.0
    orbit_radius_max_m: float = 1000.0  # MC_ORBIT_RAD_MAX
    yaw_rate_auto_radps: float = math.radians(45.0)  # MPC_YAWRAUTO_MAX
    alt_accept_m: float = 0.8  # NAV_MC_ALT_RAD: "at the orbit's altitude"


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
    ORBIT = "orbit"
    FOLLOW = "follow"


def yaw_from_q(q_wxyz: np.ndarray) -> float:
    """Heading (rad, ZYX yaw) of a body->NED quaternion."""
    return float(euler_from_quat(q_wxyz)[2])


class Segment:
    """A straight move from ``start`` to ``end`` (NED, m): a trapezoidal speed profile, smoothed.

    The trapezoid's speed starts at ``v0_mps`` (clamped to 0..``v_max_mps``), rises at ``a_max_mps2`` to at most
    ``v_max_mps`` and falls at ``a_max_mps2`` along the braking curve so that it stops exactly at the end. The
    setpoint follows it through a critically damped second-order filter (natural frequency ``smooth_radps``,
    default :attr:`SMOOTH_RADPS`; 0 = the trapezoid itself, which ends exactly at its end time): continuous acceleration (bounded jerk, in the spirit of PX4's jerk-limited auto
    trajectories), never faster or harder than the trapezoid, never past the end point (the filter's impulse
    response is positive). :meth:`step` advances it by ``dt_s``; :attr:`pos_ned_m`, :attr:`vel_ned_mps`,
    :attr:`acc_ned_mps2` are the setpoint and its feed-forward; :attr:`done` once it rests at the end. Pure.
    """

    SMOOTH_RADPS = 4.0  # default natural frequency of the smoothing filter (rad/s); 0 = no smoothing

    def __init__(self, start_ned_m: np.ndarray, end_ned_m: np.ndarray, v_max_mps: float, a_max_mps2: float,
                 v0_mps: float = 0.0, smooth_radps: float | None = None) -> None:
        self.start = np.asarray(start_ned_m, float).copy()
        self.end = np.asarray(end_ned_m, float).copy()
        d = self.end - self.start
        self.length_m = float(np.linalg.norm(d))
        self.dir = d / self.length_m if self.length_m > 1e-9 else np.zeros(3)
        self.v_max = max(float(v_max_mps), 1e-3)
        self.a_max = max(float(a_max_mps2), 1e-3)
        self.smooth_radps = self.SMOOTH_RADPS if smooth_radps is None else max(float(smooth_radps), 0.0)
        # the trapezoid (speed- and acceleration-limited) and the setpoint (it, smoothed); starting at a speed, the
        # trapezoid leads by the filter's steady lag 2 v0 / w so that the setpoint starts at v0 without a dip
        self._v_raw = min(max(float(v0_mps), 0.0), self.v_max) if self.length_m > 1e-9 else 0.0
        w = self.smooth_radps
        self._s_raw = min(2.0 * self._v_raw / w, self.length_m) if w > 0.0 else 0.0
        self.s_m, self.v_mps, self.a_mps2 = 0.0, self._v_raw, 0.0
        self.done = self.length_m <= 1e-9

    @classmethod
    def between(cls, start_ned_m: np.ndarray, end_ned_m: np.ndarray, v_hor_mps: float, v_up_mps: float,
                v_dn_mps: float, s: NavSettings, vel_ned_mps: np.ndarray | None = None) -> "Segment":
        """A segment whose speed and acceleration limits are those of each axis it moves along (the line's share
        of the horizontal and vertical limits); starts at the current velocity's component along the line."""
        d = np.asarray(end_ned_m, float) - np.asarray(start_ned_m, float)
        n = float(np.linalg.norm(d))
        if n <= 1e-9:
            return cls(start_ned_m, end_ned_m, 1.0, 1.0)
        uh, uz = math.hypot(d[0], d[1]) / n, d[2] / n  # uz > 0: descending
        v_z, a_z = (v_dn_mps, s.acc_down_mps2) if uz > 0 else (v_up_mps, s.acc_up_mps2)
        v_max = min(v_hor_mps / uh if uh > 1e-6 else math.inf, v_z / abs(uz) if abs(uz) > 1e-6 else math.inf)
        a_max = min(s.acc_hor_mps2 / uh if uh > 1e-6 else math.inf, a_z / abs(uz) if abs(uz) > 1e-6 else math.inf)
        v0 = float(np.dot(vel_ned_mps, d / n)) if vel_ned_mps is not None else 0.0
        return cls(start_ned_m, end_ned_m, v_max, a_max, v0)

    def step(self, dt_s: float) -> None:
        """Advance the profile by ``dt_s`` seconds."""
        if self.done or dt_s <= 0.0:
            self.a_mps2 = 0.0
            return
        v, a = self._v_raw, self.a_max
        rem = self.length_m - self._s_raw
        if rem > 0.0:
            # the braking curve caps the speed: the largest v_new from which braking at a still stops at the end
            # after this step's travel 0.5 (v + v_new) dt, i.e. v_new^2 = 2 a (rem - 0.5 (v + v_new) dt)
            q = a * a * dt_s * dt_s + 8.0 * a * (rem - 0.5 * v * dt_s)
            v_brake = 0.5 * (math.sqrt(q) - a * dt_s) if q > 0.0 else 0.0
            v_des = min(self.v_max, max(v_brake, 0.0))
            v_new = min(v_des, v + a * dt_s) if v_des >= v else max(v_des, v - 2.0 * a * dt_s)
            ds = 0.5 * (v + v_new) * dt_s
            if ds >= rem or (v_new <= 1e-3 and rem < 1e-3):
                self._s_raw, self._v_raw = self.length_m, 0.0
            else:
                self._s_raw += ds
                self._v_raw = v_new
        w = self.smooth_radps
        if w <= 0.0:  # no smoothing: the setpoint is the trapezoid
            self.a_mps2 = (self._v_raw - v) / dt_s
            self.s_m, self.v_mps = self._s_raw, self._v_raw
            if self._s_raw >= self.length_m:
                self.s_m, self.v_mps, self.a_mps2, self.done = self.length_m, 0.0, 0.0, True
            return
        # smoothing: a critically damped second-order filter of the trapezoid (continuous acceleration; its impulse
        # response is positive, so the setpoint never passes the end point)
        n = max(1, int(math.ceil(dt_s / 0.005)))
        h = dt_s / n
        for _ in range(n):
            acc = w * w * (self._s_raw - self.s_m) - 2.0 * w * self.v_mps
            self.v_mps += acc * h
            self.s_m += self.v_mps * h
        self.a_mps2 = acc
        if self._s_raw >= self.length_m and self.length_m - self.s_m < 1e-3 and abs(self.v_mps) < 1e-2:
            self.s_m, self.v_mps, self.a_mps2, self.done = self.length_m, 0.0, 0.0, True

    @property
    def profile_done(self) -> bool:
        """The trapezoid has reached the end (the smoothed setpoint is still converging until :attr:`done`)."""
        return self._s_raw >= self.length_m

    @property
    def pos_ned_m(self) -> np.ndarray:
        return self.end.copy() if self.done else self.start + self.dir * self.s_m

    @property
    def vel_ned_mps(self) -> np.ndarray:
        return self.dir * self.v_mps

    @property
    def acc_ned_mps2(self) -> np.ndarray:
        return self.dir * self.a_mps2

    def setpoint(self, yaw_rad: float) -> TrajectorySetpoint:
        return TrajectorySetpoint(pos_ned_m=self.pos_ned_m, vel_ned_mps=self.vel_ned_mps,
                                  acc_ned_mps2=self.acc_ned_mps2, yaw_rad=yaw_rad)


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
        self._target = np.zeros(3)
        self._seg: Segment | None = None
        self._yaw = 0.0
        self._phase_t_s = 0.0
        self._hold_sp: TrajectorySetpoint | None = None
        self._land_vz = 0.0
        self.takeoff_done = False
        # the orbit: centre (NED, m; z its altitude), radius (m), signed speed (m/s), yaw behaviour, the yaw setpoint
        self._orbit_center = np.zeros(3)
        self._orbit_r, self._orbit_v = DEFAULT_RADIUS_M, DEFAULT_VELOCITY_MPS
        self._orbit_yaw_mode = OrbitYaw.HOLD_FRONT_TO_CIRCLE_CENTER
        self._orbit_yaw_sp = 0.0

    def _segment(self, est: EstimatedState, end_ned_m: np.ndarray, v_hor_mps: float,
                 from_ned_m: np.ndarray | None = None) -> Segment:
        s = self.settings
        start = np.asarray(est.pos_ned_m, float) if from_ned_m is None else from_ned_m
        return Segment.between(start, end_ned_m, v_hor_mps, s.z_vel_max_up_mps, s.z_vel_max_dn_mps, s,
                               np.asarray(est.vel_ned_mps, float))

    # --- entering modes -------------------------------------------------------------------------------------
    def start_takeoff(self, est: EstimatedState, alt_m: float | None = None) -> None:
        """AUTO.TAKEOFF to ``alt_m`` above home (default the takeoff altitude setting) over the current x/y."""
        s = self.settings
        alt = s.takeoff_alt_m if alt_m is None or not math.isfinite(alt_m) else float(alt_m)
        p = np.asarray(est.pos_ned_m, float).copy()
        self._target = np.array([p[0], p[1], -alt])
        up = p[2] > self._target[2]
        # unsmoothed: the climb ends exactly when the profile does (the vehicle tracks a vertical profile closely)
        self._seg = Segment(p, self._target, s.takeoff_speed_mps if up else s.z_vel_max_dn_mps,
                            s.acc_up_mps2 if up else s.acc_down_mps2, smooth_radps=0.0)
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
        self._seg = None
        self._yaw = yaw_from_q(est.q_wxyz)
        self._enter(NavPhase.HOLD, est.t_s)

    def finish_takeoff(self, est: EstimatedState) -> None:
        """Takeoff complete: hold at its target, the setpoint settling there smoothly (no step)."""
        self._yaw = self._yaw if math.isfinite(self._yaw) else yaw_from_q(est.q_wxyz)
        self._enter(NavPhase.HOLD, est.t_s)

    def start_goto(self, est: EstimatedState, target_ned_m: np.ndarray, yaw_rad: float = float("nan"),
                   speed_mps: float | None = None) -> None:
        """Fly to ``target_ned_m`` (horizontally at up to the cruise speed or ``speed_mps``, vertically the z
        limits), then hold there (PX4 DO_REPOSITION in AUTO.LOITER). ``yaw_rad`` NaN keeps the heading."""
        self._target = np.asarray(target_ned_m, float).copy()
        self._yaw = yaw_rad if math.isfinite(yaw_rad) else yaw_from_q(est.q_wxyz)
        self._goto_speed = speed_mps if speed_mps is not None and speed_mps > 0 else self.settings.cruise_speed_mps
        self._seg = self._segment(est, self._target, self._goto_speed)
        self._enter(NavPhase.GOTO, est.t_s)

    def start_land(self, est: EstimatedState) -> None:
        self._target = np.asarray(est.pos_ned_m, float).copy()
        self._seg = None
        self._land_vz = max(float(est.vel_ned_mps[2]), 0.0)  # the descent rate ramps from the current one
        self._yaw = yaw_from_q(est.q_wxyz)
        self._enter(NavPhase.LAND, est.t_s)

    def start_rtl(self, est: EstimatedState) -> None:
        p = np.asarray(est.pos_ned_m, float).copy()
        alt = max(-p[2], self.settings.rtl_return_alt_m)
        self._target = np.array([p[0], p[1], -alt])
        self._seg = self._segment(est, self._target, self.settings.cruise_speed_mps)
        self._yaw = yaw_from_q(est.q_wxyz)
        self._enter(NavPhase.RTL_CLIMB, est.t_s)

    def start_orbit(self, est: EstimatedState, center_xy_m: np.ndarray | None = None,
                    center_z_m: float | None = None, radius_m: float | None = None,
                    velocity_mps: float | None = None, yaw_behaviour: OrbitYaw | None = None,
                    keep: bool = False) -> OrbitStatus:
        """Orbit a centre (x, y NED about home, m) at altitude ``center_z_m`` (NED z) with ``radius_m`` (> 0
        clockwise seen from above, < 0 counter-clockwise) at ``velocity_mps``. ``None`` keeps the value of the
        orbit being flown when ``keep`` (PX4 applyCommandParameters), else takes PX4's defaults: the centre and
        altitude here, 1 m, 1 m/s, front to the centre. The pair is bounded by
        :func:`~sitl.autopilot.orbit.sanitize_orbit`. Returns what will be flown."""
        p = np.asarray(est.pos_ned_m, float)
        if not (keep and self.phase == NavPhase.ORBIT):
            self._orbit_center = p.copy()
            self._orbit_r, self._orbit_v = DEFAULT_RADIUS_M, DEFAULT_VELOCITY_MPS
            self._orbit_yaw_mode = OrbitYaw.HOLD_FRONT_TO_CIRCLE_CENTER
            self._orbit_yaw_sp = yaw_from_q(est.q_wxyz)
        if center_xy_m is not None:
            self._orbit_center[:2] = np.asarray(center_xy_m, float)[:2]
        if center_z_m is not None:
            self._orbit_center[2] = float(center_z_m)
        r = self._orbit_r if radius_m is None else abs(float(radius_m))
        clockwise = self._orbit_v >= 0 if radius_m is None else radius_m > 0
        speed = abs(self._orbit_v) if velocity_mps is None else abs(float(velocity_mps))
        self._orbit_r, self._orbit_v = sanitize_orbit(r, speed if clockwise else -speed,
                                                      self.settings.orbit_radius_max_m)
        if yaw_behaviour is not None:
            self._orbit_yaw_mode = yaw_behaviour
        self._yaw = yaw_from_q(est.q_wxyz)  # the initial heading (HOLD_INITIAL_HEADING): at each command, as PX4
        self._seg = None
        if not on_circle(p, self._orbit_center, self._orbit_r, self.settings.alt_accept_m):
            self._orbit_approach(est)
        self._enter(NavPhase.ORBIT, est.t_s)
        return self.orbit_status()

    def start_follow(self, est: EstimatedState) -> None:
        """AUTO.FOLLOW_TARGET: from here; the first target fixes the course so that the vehicle keeps its side."""
        self._follow_sp = np.asarray(est.pos_ned_m, float).copy()
        self._follow_course: float | None = None
        self._yaw = yaw_from_q(est.q_wxyz)
        self._seg = None
        self._enter(NavPhase.FOLLOW, est.t_s)

    def follow_update(self, est: EstimatedState, dt_s: float, target_ned_m: np.ndarray | None,
                      target_vel_ned_mps: np.ndarray, fs: FollowSettings) -> TrajectorySetpoint:
        """The follow setpoint for a target (None: lost or not yet heard: hold)."""
        s = self.settings
        p = np.asarray(est.pos_ned_m, float)
        if target_ned_m is None:
            return TrajectorySetpoint(pos_ned_m=self._follow_sp.copy(), yaw_rad=self._yaw)
        t = np.asarray(target_ned_m, float)
        if self._follow_course is None:  # keep the side the vehicle is on
            self._follow_course = math.atan2(p[1] - t[1], p[0] - t[0]) - fs.angle_rad
        self._follow_course = target_course(target_vel_ned_mps, self._follow_course)
        goal = follow_point(t, self._follow_course, fs)
        v_t = float(np.hypot(*np.nan_to_num(np.asarray(target_vel_ned_mps, float)[:2])))
        self._follow_sp, vel = step_toward(self._follow_sp, goal, fs.max_vel_mps + v_t, s.z_vel_max_up_mps,
                                           s.z_vel_max_dn_mps, dt_s)
        to_t = t[:2] - p[:2]
        if float(np.hypot(*to_t)) > 1.0:  # face the target
            self._yaw = slew_yaw(self._yaw, math.atan2(to_t[1], to_t[0]), s.yaw_rate_auto_radps, dt_s)
        return TrajectorySetpoint(pos_ned_m=self._follow_sp.copy(), vel_ned_mps=vel, yaw_rad=self._yaw)

    def orbit_status(self) -> OrbitStatus | None:
        """The orbit being flown (None: not orbiting)."""
        if self.phase != NavPhase.ORBIT:
            return None
        return OrbitStatus(self._orbit_center.copy(), math.copysign(self._orbit_r, self._orbit_v),
                           self._orbit_yaw_mode)

    def _orbit_approach(self, est: EstimatedState) -> None:
        """A straight line from here to the circle's nearest point at the orbit's altitude (cruise speed)."""
        c = self._orbit_center
        xy = closest_point_on_circle(np.asarray(est.pos_ned_m, float), c, self._orbit_r)
        self._seg = self._segment(est, np.array([xy[0], xy[1], c[2]]), self.settings.cruise_speed_mps)

    def _orbit_update(self, est: EstimatedState, dt_s: float) -> TrajectorySetpoint:
        s = self.settings
        p = np.asarray(est.pos_ned_m, float)
        c, r, v = self._orbit_center, self._orbit_r, self._orbit_v
        if self._seg is None and not on_circle(p, c, r, s.alt_accept_m):
            self._orbit_approach(est)  # pushed off the circle: join it again (PX4)
        seg = self._seg
        if seg is not None:
            seg.step(dt_s)
            to_c = c[:2] - p[:2]
            if float(np.hypot(*to_c)) > 0.5:  # face the centre while approaching (PX4)
                self._orbit_yaw_sp = slew_yaw(self._orbit_yaw_sp, math.atan2(to_c[1], to_c[0]),
                                              s.yaw_rate_auto_radps, dt_s)
            sp = seg.setpoint(self._orbit_yaw_sp)
            if seg.done:
                self._seg = None
            return sp
        vel, acc = circle_setpoint(p, c, r, v)
        yaw, _rate = orbit_yaw(self._orbit_yaw_mode, p, c, r, v, self._yaw)
        nan = float("nan")
        if math.isfinite(yaw):
            self._orbit_yaw_sp = slew_yaw(self._orbit_yaw_sp, yaw, s.yaw_rate_auto_radps, dt_s)
        else:
            self._orbit_yaw_sp = yaw_from_q(est.q_wxyz)  # uncontrolled: the next controlled yaw slews from here
        return TrajectorySetpoint(pos_ned_m=np.array([nan, nan, c[2]]), vel_ned_mps=np.array([vel[0], vel[1], nan]),
                                  acc_ned_mps2=np.array([acc[0], acc[1], nan]), yaw_rad=yaw if not math.isfinite(yaw)
                                  else self._orbit_yaw_sp)

    def _enter(self, phase: NavPhase, t_s: float) -> None:
        self.phase = phase
        self._phase_t_s = t_s
        self._hold_sp = None  # HOLD's setpoint, built once per entry

    # --- the setpoint of the current phase --------------------------------------------------------------------
    def update(self, est: EstimatedState, dt_s: float) -> TrajectorySetpoint:
        """Advance the current phase by ``dt_s`` and return its setpoint."""
        s = self.settings
        p = np.asarray(est.pos_ned_m, float)
        nan = float("nan")
        seg = self._seg
        if self.phase == NavPhase.TAKEOFF:
            seg.step(dt_s)
            if seg.done and abs(p[2] - self._target[2]) < 0.2 and abs(est.vel_ned_mps[2]) < 0.3:
                self.takeoff_done = True
            return seg.setpoint(self._yaw)
        if self.phase == NavPhase.HOLD:
            if seg is not None and not seg.done:  # a finished takeoff's setpoint still settling on the target
                seg.step(dt_s)
                return seg.setpoint(self._yaw)
            if self._hold_sp is None:
                self._hold_sp = TrajectorySetpoint(pos_ned_m=self._target.copy(), yaw_rad=self._yaw)
            return self._hold_sp
        if self.phase == NavPhase.GOTO:
            seg.step(dt_s)
            sp = seg.setpoint(self._yaw)
            if seg.done:
                self._seg = None
                self._enter(NavPhase.HOLD, est.t_s)
            return sp
        if self.phase == NavPhase.ORBIT:
            return self._orbit_update(est, dt_s)
        if self.phase == NavPhase.LAND:
            vz_want = land_descent_speed(-p[2], s)
            dv = max(s.acc_down_mps2, 0.1) * dt_s
            self._land_vz = min(max(vz_want, self._land_vz - dv), self._land_vz + dv)
            return TrajectorySetpoint(pos_ned_m=np.array([self._target[0], self._target[1], nan]),
                                      vel_ned_mps=np.array([nan, nan, self._land_vz]), yaw_rad=self._yaw)
        if self.phase == NavPhase.RTL_CLIMB:
            seg.step(dt_s)
            sp = seg.setpoint(self._yaw)
            if seg.done and abs(p[2] - self._target[2]) < 0.5:
                self._target = np.array([0.0, 0.0, self._target[2]])
                self._seg = self._segment(est, self._target, s.cruise_speed_mps, from_ned_m=seg.end)
                self._enter(NavPhase.RTL_RETURN, est.t_s)
            return sp
        if self.phase == NavPhase.RTL_RETURN:
            seg.step(dt_s)
            sp = seg.setpoint(self._yaw)
            if seg.done and float(np.linalg.norm(p[:2])) < 1.0:
                self._target = np.array([0.0, 0.0, -min(-self._target[2], s.rtl_descend_alt_m)])
                self._seg = self._segment(est, self._target, s.cruise_speed_mps, from_ned_m=seg.end)
                self._enter(NavPhase.RTL_DESCEND, est.t_s)
            return sp
        if self.phase == NavPhase.RTL_DESCEND:
            seg.step(dt_s)
            sp = seg.setpoint(self._yaw)
            if seg.done and abs(p[2] - self._target[2]) < 0.5:
                self._enter(NavPhase.RTL_LOITER, est.t_s)
            return sp
        if self.phase == NavPhase.RTL_LOITER:
            delay = s.rtl_land_delay_s
            if delay >= 0.0 and est.t_s - self._phase_t_s >= delay:
                self._target = np.array([0.0, 0.0, seg.end[2]])
                self._seg = None
                self._land_vz = max(float(est.vel_ned_mps[2]), 0.0)
                self._enter(NavPhase.LAND, est.t_s)
            return TrajectorySetpoint(pos_ned_m=seg.end.copy(), yaw_rad=self._yaw)
        # IDLE: hold where we are
        return TrajectorySetpoint(pos_ned_m=p.copy(), yaw_rad=yaw_from_q(est.q_wxyz))
