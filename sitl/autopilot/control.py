"""PX4's multicopter control cascade (mc_pos_control, mc_att_control, mc_rate_control, control allocation).

``update`` runs, per step, as much of the cascade as the setpoint asks for:

- :class:`TrajectorySetpoint` -> position P (``MPC_XY_P``, ``MPC_Z_P``) -> velocity limits (``MPC_XY_VEL_MAX``
  horizontally, prioritising the position part over the feed-forward as PX4's ``constrainXY``;
  ``MPC_Z_VEL_MAX_UP``/``_DN``) -> velocity PID (``MPC_*_VEL_{P,I,D}_ACC``, D on the low-passed acceleration) ->
  acceleration -> thrust vector: tilt limited to ``MPC_TILTMAX_AIR``, collective from the hover thrust
  (``MPC_THR_HOVER`` or the hover-thrust estimate when ``MPC_USE_HTE``), bounded by ``MPC_THR_MIN``/``_MAX``,
  vertical thrust prioritised over horizontal with the ``MPC_THR_XY_MARG`` margin, tracking anti-windup ->
  attitude setpoint from the thrust direction and the yaw setpoint (PX4 ``bodyzToAttitude``).
  Per axis NaN = unset (PX4 ``addIfNotNan``): position+velocity+acceleration feed-forward, velocity only or
  acceleration only; an axis with nothing set holds zero velocity. Yaw: ``yaw_rad``; else ``yawspeed_radps``
  integrated; else the heading held since the last yaw command.
- :class:`AttitudeSetpoint` -> attitude P on the quaternion error (``MC_*_P``; yaw weighted by
  ``MC_YAW_P / mean(MC_ROLL_P, MC_PITCH_P)`` as PX4's reduced-attitude split) -> body-rate setpoint limited by
  ``MC_*RATE_MAX``.
- :class:`RatesSetpoint` -> rate PID (``MC_*RATE_{P,I,D}``, I limited by ``MC_*_INT_LIM`` and frozen while the
  mixer saturates in that direction, D on the low-passed angular acceleration) -> normalised torques ->
  :class:`~sitl.autopilot.mixer.QuadXMixer` -> motor commands.
- ``None`` -> all motors 0 (disarmed).

Normalisation (PX4's): collective thrust 0..1 is the share of the four rotors' maximum thrust, a torque of 1 is the
mixer's authority about that axis at half collective. Units SI, frames NED / FRD, quaternions body->NED [w,x,y,z].
"""

from __future__ import annotations

import math

import numpy as np

from configs.vehicle import VehicleConfig
from sitl.autopilot.mixer import QuadXMixer
from sitl.autopilot.params import ParamStore
from sitl.autopilot.types import (
    AttitudeSetpoint,
    ControllerOutput,
    EstimatedState,
    RatesSetpoint,
    Setpoint,
    TrajectorySetpoint,
)
from sitl.dynamics.rotation import cross3, dcm_to_quat, quat_to_dcm

ONE_G = 9.80665


def _nan0(v: np.ndarray) -> np.ndarray:
    """NaN -> 0 (cheaper than ``np.nan_to_num`` on small arrays)."""
    return np.where(np.isnan(v), 0.0, v)


def _finite3(v: np.ndarray | None) -> np.ndarray:
    """A 3-vector as float array; None -> all NaN; +-inf -> NaN (unset)."""
    if v is None:
        return np.full(3, np.nan)
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,):
        return np.full(3, np.nan)
    return np.where(np.isfinite(a), a, np.nan)


def constrain_xy(v0: np.ndarray, v1: np.ndarray, vmax: float) -> np.ndarray:
    """PX4 ``ControlMath::constrainXY``: v0 + v1 limited to ``vmax``, keeping v0 (position part) first."""
    s01 = v0 + v1
    if math.hypot(s01[0], s01[1]) <= vmax:
        return s01
    n0 = math.hypot(v0[0], v0[1])
    if n0 >= vmax:
        return v0 / n0 * vmax
    if math.hypot(v1[0] - v0[0], v1[1] - v0[1]) < 0.001:
        return v0 / n0 * vmax if n0 > 0.0 else np.zeros(2)
    n1 = math.hypot(v1[0], v1[1])
    if n0 < 0.001:
        return v1 / n1 * vmax
    u1 = v1 / n1
    m = float(u1 @ v0)
    c = float(v0 @ v0) - vmax * vmax
    return v0 + u1 * (-m + math.sqrt(m * m - c))


def limit_tilt(body_z: np.ndarray, max_angle_rad: float) -> np.ndarray:
    """PX4 ``ControlMath::limitTilt`` about the world up direction (0, 0, 1) of a body-z-up unit vector."""
    dot = max(-1.0, min(1.0, float(body_z[2])))
    angle = min(math.acos(dot), max_angle_rad)
    rej = body_z - np.array([0.0, 0.0, dot])
    n = math.sqrt(float(rej @ rej))
    rej = rej / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
    return math.cos(angle) * np.array([0.0, 0.0, 1.0]) + math.sin(angle) * rej


def bodyz_to_attitude(body_z: np.ndarray, yaw_rad: float) -> np.ndarray:
    """PX4 ``ControlMath::bodyzToAttitude``: attitude whose body z axis is ``body_z`` (NED) at heading ``yaw_rad``.

    ``body_z`` is the desired body z axis in NED (pointing down through the vehicle, i.e. minus the thrust).
    """
    n = math.sqrt(float(body_z @ body_z))
    bz = body_z / n if n > 1e-9 else np.array([0.0, 0.0, 1.0])
    y_c = np.array([-math.sin(yaw_rad), math.cos(yaw_rad), 0.0])
    bx = cross3(y_c, bz)
    if bz[2] < 0.0:
        bx = -bx
    if abs(bz[2]) < 1e-6:
        bx = np.array([0.0, 0.0, 1.0])
    bx = bx / math.sqrt(float(bx @ bx))
    by = cross3(bz, bx)
    return dcm_to_quat(np.column_stack([bx, by, bz]))


def yaw_from_quat(q: np.ndarray) -> float:
    w, x, y, z = (float(c) for c in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class HoverThrustEstimator:
    """PX4's zero-order hover-thrust EKF (mc_hover_thrust_estimator), one state ``h`` (normalised thrust).

    Measurement: vertical acceleration (NED, m/s^2) = g * (1 - T_z / h), with T_z the vertical share of the
    collective (upward positive). Innovation gate ``HTE_ACC_GATE`` sigma; process noise ``HTE_HT_NOISE``.
    To keep the thrust and the acceleration it causes consistent, the thrust setpoint is passed through the motor
    lag, and both go through the same 2 Hz low-pass before the update; ``h`` moves at most 0.1 per second.
    """

    LP_HZ = 2.0
    MAX_RATE_PER_S = 0.1

    def __init__(self, hover_thrust: float, process_noise: float, gate_sigma: float, motor_tau_s: float) -> None:
        self.h = hover_thrust
        self.P = 0.1**2
        self.q_std = process_noise
        self.gate = gate_sigma
        self.R = 5.0  # acceleration noise variance (m/s^2)^2, adapted from the innovations
        self.motor_tau_s = motor_tau_s
        self._min, self._max = 0.1, 0.9
        self.restart()

    def restart(self) -> None:
        """Forget the filter memories (not ``h``): call when the vehicle (re)starts flying."""
        self._t_motor: float | None = None
        self._t_lp = 0.0
        self._a_lp = 0.0

    def update(self, acc_down_mps2: float, thrust_up: float, dt_s: float) -> None:
        if not (math.isfinite(acc_down_mps2) and math.isfinite(thrust_up)) or dt_s <= 0.0:
            return
        if self._t_motor is None:
            self._t_motor = self._t_lp = thrust_up
            self._a_lp = acc_down_mps2
            return
        self._t_motor += (thrust_up - self._t_motor) * min(1.0, dt_s / self.motor_tau_s)
        k = dt_s / (dt_s + 1.0 / (2.0 * math.pi * self.LP_HZ))
        self._t_lp += k * (self._t_motor - self._t_lp)
        self._a_lp += k * (acc_down_mps2 - self._a_lp)
        t_up, a = self._t_lp, self._a_lp
        if t_up <= 0.05:
            return
        self.P += (self.q_std**2) * dt_s
        pred = ONE_G * (1.0 - t_up / self.h)
        H = ONE_G * t_up / (self.h * self.h)
        S = H * self.P * H + self.R
        innov = a - pred
        if innov * innov > self.gate**2 * S:
            return
        K = self.P * H / S
        step = max(-self.MAX_RATE_PER_S * dt_s, min(self.MAX_RATE_PER_S * dt_s, K * innov))
        self.h = min(max(self.h + step, self._min), self._max)
        self.P = max((1.0 - K * H) * self.P, 1e-8)
        # adapt R slowly to the observed innovation level (PX4 low-passes the innovation variance too)
        self.R = min(max(0.999 * self.R + 0.001 * innov * innov, 0.05), 25.0)


class MulticopterController:
    """The PX4 multicopter cascade for one vehicle; parameters read from a :class:`ParamStore` (PX4 names)."""

    def __init__(self, vehicle: VehicleConfig, params: ParamStore) -> None:
        self.vehicle = vehicle
        self.params = params
        self.mixer = QuadXMixer(vehicle)
        self._load_params()
        params.on_change(lambda _n, _v: self._load_params())
        self.hte = HoverThrustEstimator(self.p["MPC_THR_HOVER"], self.p["HTE_HT_NOISE"], self.p["HTE_ACC_GATE"],
                                        vehicle.motor_time_constant_s)
        self.in_air: bool | None = None  # None = decide from altitude gain since reset()
        self.invalid_estimates = 0  # updates refused because the estimate had non-finite values
        self._last_out: ControllerOutput | None = None
        self.reset()

    def _load_params(self) -> None:
        names = [
            "MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_P_ACC", "MPC_XY_VEL_I_ACC", "MPC_XY_VEL_D_ACC", "MPC_Z_VEL_P_ACC",
            "MPC_Z_VEL_I_ACC", "MPC_Z_VEL_D_ACC", "MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN",
            "MPC_TILTMAX_AIR", "MPC_THR_HOVER", "MPC_USE_HTE", "MPC_THR_MIN", "MPC_THR_MAX", "MPC_THR_XY_MARG",
            "MPC_VELD_LP", "HTE_HT_NOISE", "HTE_ACC_GATE", "MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P",
            "MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX", "MC_ROLLRATE_P", "MC_ROLLRATE_I",
            "MC_ROLLRATE_D", "MC_PITCHRATE_P", "MC_PITCHRATE_I", "MC_PITCHRATE_D", "MC_YAWRATE_P", "MC_YAWRATE_I",
            "MC_YAWRATE_D", "MC_RR_INT_LIM", "MC_PR_INT_LIM", "MC_YR_INT_LIM", "IMU_DGYRO_CUTOFF",
        ]
        p = {n: self.params.get(n) for n in names}
        self.p = p
        self._pos_p = np.array([p["MPC_XY_P"], p["MPC_XY_P"], p["MPC_Z_P"]])
        self._vel_p = np.array([p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_P_ACC"], p["MPC_Z_VEL_P_ACC"]])
        self._vel_i = np.array([p["MPC_XY_VEL_I_ACC"], p["MPC_XY_VEL_I_ACC"], p["MPC_Z_VEL_I_ACC"]])
        self._vel_d = np.array([p["MPC_XY_VEL_D_ACC"], p["MPC_XY_VEL_D_ACC"], p["MPC_Z_VEL_D_ACC"]])
        self._att_p = np.array([p["MC_ROLL_P"], p["MC_PITCH_P"], p["MC_YAW_P"]])
        self._rate_max = np.radians([p["MC_ROLLRATE_MAX"], p["MC_PITCHRATE_MAX"], p["MC_YAWRATE_MAX"]])
        self._rate_p = np.array([p["MC_ROLLRATE_P"], p["MC_PITCHRATE_P"], p["MC_YAWRATE_P"]])
        self._rate_i = np.array([p["MC_ROLLRATE_I"], p["MC_PITCHRATE_I"], p["MC_YAWRATE_I"]])
        self._rate_d = np.array([p["MC_ROLLRATE_D"], p["MC_PITCHRATE_D"], p["MC_YAWRATE_D"]])
        self._rate_int_lim = np.array([p["MC_RR_INT_LIM"], p["MC_PR_INT_LIM"], p["MC_YR_INT_LIM"]])
        self._att_p_f = [float(v) for v in self._att_p]
        self._rate_max_f = [float(v) for v in self._rate_max]
        self._rate_p_f = [float(v) for v in self._rate_p]
        self._rate_i_f = [float(v) for v in self._rate_i]
        self._rate_d_f = [float(v) for v in self._rate_d]
        self._rate_int_lim_f = [float(v) for v in self._rate_int_lim]
        self._tilt_max = math.radians(p["MPC_TILTMAX_AIR"])
        self._thr_min = p["MPC_THR_MIN"]
        self._thr_max = max(p["MPC_THR_MAX"], p["MPC_THR_MIN"])
        if hasattr(self, "hte") and not p["MPC_USE_HTE"]:
            self.hte.h = p["MPC_THR_HOVER"]

    # -- state -------------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Clear integrators, filters and held setpoints (call on arming and on mode changes)."""
        self._vel_int = np.zeros(3)
        self._rate_int_f = [0.0, 0.0, 0.0]
        self._rates_prev: list[float] | None = None
        self._ang_acc_f = [0.0, 0.0, 0.0]
        self._acc_lp: np.ndarray | None = None
        self._yaw_hold: float | None = None
        self._sat_pos_f = [False, False, False]
        self._sat_neg_f = [False, False, False]
        self._z_reset: float | None = None
        self._auto_in_air = False
        if hasattr(self, "hte"):
            self.hte.restart()

    def set_in_air(self, in_air: bool | None) -> None:
        """Tell the controller whether the vehicle flies (the commander's land detector); None = decide itself
        (airborne once 0.3 m above the height at :meth:`reset`). While not airborne the velocity integrators stay
        at zero (PX4 resets them while landed) and the hover-thrust estimator does not learn."""
        self.in_air = in_air

    @property
    def hover_thrust(self) -> float:
        return self.hte.h if self.p["MPC_USE_HTE"] else self.p["MPC_THR_HOVER"]

    # -- main --------------------------------------------------------------------------------------------------
    def update(self, est: EstimatedState, sp: Setpoint | None, dt_s: float) -> ControllerOutput:
        """One control step: the motor commands for this estimate and setpoint (see the module docstring)."""
        if sp is None:
            self._rates_prev = None
            self._last_out = None
            return ControllerOutput(motor_cmd_norm=np.zeros(4), thrust_norm=0.0, saturated=False)
        dt = float(dt_s) if math.isfinite(dt_s) and dt_s > 0.0 else 1e-3
        dt = min(dt, 0.1)
        q = np.asarray(est.q_wxyz, dtype=float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(est.rates_frd_radps))
                and np.all(np.isfinite(est.pos_ned_m)) and np.all(np.isfinite(est.vel_ned_mps))
                and np.all(np.isfinite(est.accel_frd_mps2)) and float(q @ q) > 0.5):
            # no usable estimate: repeat the last commands (the commander's failsafe decides what next)
            self.invalid_estimates += 1
            last = self._last_out
            cmd = last.motor_cmd_norm if last is not None else np.zeros(4)
            return ControllerOutput(motor_cmd_norm=cmd, thrust_norm=last.thrust_norm if last else 0.0, saturated=True)
        R = quat_to_dcm(q)
        acc_ned = R @ np.asarray(est.accel_frd_mps2, dtype=float) + np.array([0.0, 0.0, ONE_G])
        self._filter_acc(acc_ned, dt)
        if self._z_reset is None:
            self._z_reset = float(est.pos_ned_m[2])
        if not self._auto_in_air and self._z_reset - float(est.pos_ned_m[2]) > 0.3:
            self._auto_in_air = True

        if isinstance(sp, TrajectorySetpoint):
            q_sp, thrust_norm, yawspeed_ff = self._position_velocity(est, sp, R, dt)
            self._update_hte(acc_ned, R, dt)
        elif isinstance(sp, AttitudeSetpoint):
            q_sp = np.asarray(sp.q_wxyz, dtype=float).reshape(-1)
            thrust_norm = float(sp.thrust_norm)
            yawspeed_ff = float(sp.yawspeed_ff_radps)
            if q_sp.shape != (4,) or not np.all(np.isfinite(q_sp)) or float(q_sp @ q_sp) < 0.5:
                # unusable attitude: level at the current heading
                q_sp = bodyz_to_attitude(np.array([0.0, 0.0, 1.0]), yaw_from_quat(q))
            if not math.isfinite(thrust_norm):
                thrust_norm = self.hover_thrust
            thrust_norm = min(max(thrust_norm, 0.0), 1.0)
            self._yaw_hold = None
        elif isinstance(sp, RatesSetpoint):
            rates_sp = _finite3(sp.rates_frd_radps)
            rates_sp = np.minimum(np.maximum(_nan0(rates_sp), -self._rate_max), self._rate_max)
            thrust_norm = float(sp.thrust_norm) if math.isfinite(sp.thrust_norm) else self.hover_thrust
            self._yaw_hold = None
            self._last_out = self._rates(est, rates_sp, min(max(thrust_norm, 0.0), 1.0), dt, None)
            return self._last_out
        else:
            raise TypeError(f"unsupported setpoint type {type(sp).__name__}")
        rates_sp = self._attitude(q, q_sp, yawspeed_ff)
        out = self._rates(est, rates_sp, thrust_norm, dt, q_sp)
        self._last_out = out
        return out

    # -- position / velocity / acceleration (mc_pos_control) --------------------------------------------------
    def _filter_acc(self, acc_ned: np.ndarray, dt: float) -> None:
        fc = self.p["MPC_VELD_LP"]
        if self._acc_lp is None or fc <= 0.0:
            self._acc_lp = acc_ned.copy()
            return
        a = dt / (dt + 1.0 / (2.0 * math.pi * fc))
        self._acc_lp = self._acc_lp + a * (acc_ned - self._acc_lp)

    def _airborne(self) -> bool:
        return self._auto_in_air if self.in_air is None else bool(self.in_air)

    def _update_hte(self, acc_ned: np.ndarray, R: np.ndarray, dt: float) -> None:
        if not self.p["MPC_USE_HTE"] or not self._airborne() or not hasattr(self, "_thr_sp"):
            return
        thrust_up = -float(self._thr_sp[2])
        self.hte.update(float(acc_ned[2]), thrust_up, dt)

    def _position_velocity(self, est: EstimatedState, sp: TrajectorySetpoint, R: np.ndarray,
                           dt: float) -> tuple[np.ndarray, float, float]:
        pos = np.asarray(est.pos_ned_m, dtype=float)
        vel = np.asarray(est.vel_ned_mps, dtype=float)
        pos_sp, vel_ff, acc_ff = _finite3(sp.pos_ned_m), _finite3(sp.vel_ned_mps), _finite3(sp.acc_ned_mps2)
        # position P -> velocity setpoint (addIfNotNan semantics)
        vel_from_pos = (pos_sp - pos) * self._pos_p
        vel_sp = np.where(np.isfinite(vel_ff), np.where(np.isfinite(vel_from_pos), vel_ff + vel_from_pos, vel_ff),
                          vel_from_pos)
        # an axis with neither position, velocity nor acceleration set: hold zero velocity there
        nothing = ~np.isfinite(vel_sp) & ~np.isfinite(acc_ff)
        vel_sp[nothing] = 0.0
        vp = _nan0(vel_from_pos)
        vmax = self.p["MPC_XY_VEL_MAX"]
        if np.isfinite(vel_sp[0]) and np.isfinite(vel_sp[1]):
            vel_sp[:2] = constrain_xy(vp[:2], vel_sp[:2] - vp[:2], vmax)
        else:  # one horizontal axis under velocity control, the other under acceleration control
            for i in (0, 1):
                if np.isfinite(vel_sp[i]):
                    vel_sp[i] = min(max(vel_sp[i], -vmax), vmax)
        if np.isfinite(vel_sp[2]):
            vel_sp[2] = min(max(vel_sp[2], -self.p["MPC_Z_VEL_MAX_UP"]), self.p["MPC_Z_VEL_MAX_DN"])
        # velocity PID -> acceleration setpoint
        self._vel_int[2] = min(max(self._vel_int[2], -ONE_G), ONE_G)
        vel_err = vel_sp - vel
        acc_lp = self._acc_lp if self._acc_lp is not None else np.zeros(3)
        acc_from_vel = vel_err * self._vel_p + self._vel_int - acc_lp * self._vel_d
        acc_sp = np.where(np.isfinite(acc_ff), np.where(np.isfinite(acc_from_vel), acc_ff + acc_from_vel, acc_ff),
                          acc_from_vel)
        acc_sp = _nan0(acc_sp)
        thr_sp = self._acceleration(acc_sp)
        # vertical anti-windup
        if (thr_sp[2] >= -self._thr_min and vel_err[2] >= 0.0) or (thr_sp[2] <= -self._thr_max and vel_err[2] <= 0.0):
            vel_err[2] = 0.0
        # prioritise vertical thrust, keep a horizontal margin
        thr_xy_norm = math.hypot(thr_sp[0], thr_sp[1])
        thr_max_sq = self._thr_max**2
        alloc_xy = min(thr_xy_norm, self.p["MPC_THR_XY_MARG"])
        thr_sp[2] = max(thr_sp[2], -math.sqrt(max(thr_max_sq - alloc_xy**2, 0.0)))
        thr_max_xy = math.sqrt(max(thr_max_sq - thr_sp[2] ** 2, 0.0))
        if thr_xy_norm > thr_max_xy:
            thr_sp[:2] *= thr_max_xy / thr_xy_norm
        # tracking anti-windup horizontally (Rundqwist)
        hover = self.hover_thrust
        acc_xy_produced = thr_sp[:2] * (ONE_G / hover)
        arw_gain = 2.0 / max(self._vel_p[0], 1e-3)
        acc_xy = acc_sp[:2]
        acc_lim = acc_xy_produced if float(acc_xy @ acc_xy) > float(acc_xy_produced @ acc_xy_produced) else acc_xy
        vel_err[:2] = vel_err[:2] - arw_gain * (acc_xy - acc_lim)
        vel_err = _nan0(vel_err)
        if self._airborne():
            self._vel_int += vel_err * self._vel_i * dt
        else:  # PX4 resets the velocity integrators while landed (no wind-up while spooling up on the ground)
            self._vel_int[:] = 0.0
        self._thr_sp = thr_sp
        # yaw
        yaw_now = yaw_from_quat(np.asarray(est.q_wxyz, dtype=float))
        yawspeed_ff = float("nan")
        if math.isfinite(sp.yaw_rad):
            yaw_sp = float(sp.yaw_rad)
        elif math.isfinite(sp.yawspeed_radps):
            ys = min(max(float(sp.yawspeed_radps), -self._rate_max[2]), self._rate_max[2])
            base = self._yaw_hold if self._yaw_hold is not None else yaw_now
            yaw_sp = base + ys * dt
            yawspeed_ff = ys
        else:
            yaw_sp = self._yaw_hold if self._yaw_hold is not None else yaw_now
        yaw_sp = math.atan2(math.sin(yaw_sp), math.cos(yaw_sp))
        self._yaw_hold = yaw_sp
        thrust_norm = math.sqrt(float(thr_sp @ thr_sp))
        q_sp = bodyz_to_attitude(-thr_sp, yaw_sp)
        return q_sp, thrust_norm, yawspeed_ff

    def _acceleration(self, acc_sp: np.ndarray) -> np.ndarray:
        """PX4 ``_accelerationControl`` (horizontal and vertical decoupled): thrust vector (NED, normalised)."""
        body_z = np.array([-acc_sp[0], -acc_sp[1], ONE_G])
        body_z /= math.sqrt(float(body_z @ body_z))
        body_z = limit_tilt(body_z, self._tilt_max)
        hover = self.hover_thrust
        thrust_ned_z = acc_sp[2] * (hover / ONE_G) - hover
        cos_tilt = max(float(body_z[2]), 1e-3)
        collective = min(thrust_ned_z / cos_tilt, -self._thr_min)
        return body_z * collective

    # -- attitude (mc_att_control) -----------------------------------------------------------------------------
    def _attitude(self, q: np.ndarray, q_sp: np.ndarray, yawspeed_ff: float) -> np.ndarray:
        """PX4 ``AttitudeControl::update``: body rate setpoint (rad/s) from the quaternion error.

        Roll/pitch first: the reduced attitude turns the body z axis onto the desired one; the yaw part of the
        remaining rotation is scaled by ``yaw_w = MC_YAW_P / mean(MC_ROLL_P, MC_PITCH_P)``; the error's vector
        part (2 sin(angle/2) * axis) times the gains is the rate setpoint, plus yaw-rate feed-forward.
        Plain floats: this runs every step.
        """
        g_r, g_p, g_y = self._att_p_f
        rp_gain = 0.5 * (g_r + g_p)
        yaw_w = min(max(g_y / rp_gain, 0.0), 1.0) if rp_gain > 1e-6 else 0.0
        n = math.sqrt(float(q @ q))
        w, x, y, z = (float(c) / n for c in q)
        n = math.sqrt(float(q_sp @ q_sp))
        dw, dx, dy, dz = (float(c) / n for c in q_sp)
        # body z axes in NED (third column of R)
        ez = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
        ezd = (2 * (dx * dz + dw * dy), 2 * (dy * dz - dw * dx), 1 - 2 * (dx * dx + dy * dy))
        # shortest arc ez -> ezd
        cx = ez[1] * ezd[2] - ez[2] * ezd[1]
        cy = ez[2] * ezd[0] - ez[0] * ezd[2]
        cz = ez[0] * ezd[1] - ez[1] * ezd[0]
        d = ez[0] * ezd[0] + ez[1] * ezd[1] + ez[2] * ezd[2]
        r0, r1, r2, r3 = 1.0 + d, cx, cy, cz
        nr = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
        if d < -1.0 + 1e-6 or nr < 1e-9 or abs(r1 / nr) > 1.0 - 1e-5 or abs(r2 / nr) > 1.0 - 1e-5:
            red = (dw, dx, dy, dz)  # thrust reversal corner case: full attitude control
        else:
            red = _qmul((r0 / nr, r1 / nr, r2 / nr, r3 / nr), (w, x, y, z))
        mix = _qmul((red[0], -red[1], -red[2], -red[3]), (dw, dx, dy, dz))
        if mix[0] < 0.0:
            mix = (-mix[0], -mix[1], -mix[2], -mix[3])
        m0 = min(max(mix[0], -1.0), 1.0)
        m3 = min(max(mix[3], -1.0), 1.0)
        qd = _qmul(red, (math.cos(yaw_w * math.acos(m0)), 0.0, 0.0, math.sin(yaw_w * math.asin(m3))))
        qe = _qmul((w, -x, -y, -z), qd)
        sgn = 2.0 if qe[0] >= 0.0 else -2.0
        rate = [sgn * qe[1] * rp_gain, sgn * qe[2] * rp_gain, sgn * qe[3] * rp_gain]
        if math.isfinite(yawspeed_ff):
            # world z axis in body axes = third row of R
            rate[0] += 2 * (x * z - w * y) * yawspeed_ff
            rate[1] += 2 * (y * z + w * x) * yawspeed_ff
            rate[2] += (1 - 2 * (x * x + y * y)) * yawspeed_ff
        lim = self._rate_max_f
        return np.array([min(max(rate[i], -lim[i]), lim[i]) for i in range(3)])

    # -- rates (mc_rate_control) and allocation ----------------------------------------------------------------
    def _rates(self, est: EstimatedState, rates_sp: np.ndarray, thrust_norm: float, dt: float,
               q_sp: np.ndarray | None) -> ControllerOutput:
        """PX4 ``RateControl::update``: PID on the body rates, I with anti-windup; then the mixer."""
        rates = [float(v) for v in est.rates_frd_radps]
        prev = self._rates_prev
        fc = self.p["IMU_DGYRO_CUTOFF"]
        a = 1.0 if fc <= 0.0 else dt / (dt + 1.0 / (2.0 * math.pi * fc))
        torque = [0.0, 0.0, 0.0]
        inv400 = 1.0 / math.radians(400.0)
        for i in range(3):
            if prev is not None:
                self._ang_acc_f[i] += a * ((rates[i] - prev[i]) / dt - self._ang_acc_f[i])
            err = float(rates_sp[i]) - rates[i]
            tq = self._rate_p_f[i] * err + self._rate_int_f[i] - self._rate_d_f[i] * self._ang_acc_f[i]
            # PX4 reduces the I action for large errors, and freezes it against saturation
            inc = max(1.0 - (err * inv400) ** 2, 0.0) * self._rate_i_f[i] * err * dt
            if (self._sat_pos_f[i] and inc > 0.0) or (self._sat_neg_f[i] and inc < 0.0):
                inc = 0.0
            lim = self._rate_int_lim_f[i]
            self._rate_int_f[i] = min(max(self._rate_int_f[i] + inc, -lim), lim)
            torque[i] = min(max(tq, -1.0), 1.0)
        self._rates_prev = rates
        thrust_norm = min(max(thrust_norm, 0.0), 1.0)
        cmd, sat = self.mixer.mix_normalised(thrust_norm, torque)
        # which torque directions did the mixer not deliver in full: block the integrator there next step
        if sat:
            t = np.square(cmd) * self.mixer.thrust_max_n
            got = (self.mixer.B @ t)[1:] / self.mixer.torque_max_nm
            for i in range(3):
                short = abs(float(got[i])) + 1e-6 < abs(torque[i])
                self._sat_pos_f[i] = short and torque[i] > 0.0
                self._sat_neg_f[i] = short and torque[i] < 0.0
        else:
            self._sat_pos_f = [False, False, False]
            self._sat_neg_f = [False, False, False]
        return ControllerOutput(motor_cmd_norm=cmd, thrust_norm=thrust_norm, saturated=sat, att_sp_q_wxyz=q_sp)


def _qmul(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> tuple[float, ...]:
    """Hamilton product of two quaternions given as float tuples."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)
