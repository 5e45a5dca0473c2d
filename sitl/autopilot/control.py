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
from sitl.dynamics.rotation import dcm_to_quat_f

ONE_G = 9.80665


NAN = float("nan")


def _f3(v: np.ndarray | None) -> list[float]:
    """A setpoint 3-vector as floats; None, wrong shape or +-inf -> NaN (unset)."""
    if v is None:
        return [NAN, NAN, NAN]
    try:
        out = v.tolist() if type(v) is np.ndarray else [float(c) for c in v]
        if len(out) != 3:
            return [NAN, NAN, NAN]
        a, b, c = float(out[0]), float(out[1]), float(out[2])
    except (TypeError, ValueError):
        return [NAN, NAN, NAN]
    inf = math.inf
    return [a if -inf < a < inf else NAN, b if -inf < b < inf else NAN, c if -inf < c < inf else NAN]


def _add_if_not_nan(sp: float, add: float) -> float:
    """PX4 ``ControlMath::addIfNotNan``: sp + add; sp NaN -> add; add NaN -> sp."""
    if sp == sp:
        return sp + add if add == add else sp
    return add


def constrain_xy(v0: tuple[float, float], v1: tuple[float, float], vmax: float) -> tuple[float, float]:
    """PX4 ``ControlMath::constrainXY``: v0 + v1 limited to ``vmax``, keeping v0 (position part) first."""
    sx, sy = v0[0] + v1[0], v0[1] + v1[1]
    if math.hypot(sx, sy) <= vmax:
        return sx, sy
    n0 = math.hypot(v0[0], v0[1])
    if n0 >= vmax:
        return v0[0] / n0 * vmax, v0[1] / n0 * vmax
    if math.hypot(v1[0] - v0[0], v1[1] - v0[1]) < 0.001:
        return (v0[0] / n0 * vmax, v0[1] / n0 * vmax) if n0 > 0.0 else (0.0, 0.0)
    n1 = math.hypot(v1[0], v1[1])
    if n0 < 0.001:
        return v1[0] / n1 * vmax, v1[1] / n1 * vmax
    ux, uy = v1[0] / n1, v1[1] / n1
    m = ux * v0[0] + uy * v0[1]
    c = v0[0] * v0[0] + v0[1] * v0[1] - vmax * vmax
    k = -m + math.sqrt(m * m - c)
    return v0[0] + ux * k, v0[1] + uy * k


def limit_tilt(body_z: tuple[float, float, float], max_angle_rad: float) -> tuple[float, float, float]:
    """PX4 ``ControlMath::limitTilt`` of a unit body-z vector about the world z axis (0, 0, 1)."""
    dot = max(-1.0, min(1.0, body_z[2]))
    angle = min(math.acos(dot), max_angle_rad)
    rx, ry, rz = body_z[0], body_z[1], body_z[2] - dot
    n = math.sqrt(rx * rx + ry * ry + rz * rz)
    if n > 1e-9:
        rx, ry, rz = rx / n, ry / n, rz / n
    else:
        rx, ry, rz = 1.0, 0.0, 0.0
    sa, ca = math.sin(angle), math.cos(angle)
    return sa * rx, sa * ry, ca + sa * rz


def bodyz_to_attitude(body_z: tuple[float, float, float], yaw_rad: float) -> np.ndarray:
    """PX4 ``ControlMath::bodyzToAttitude``: attitude whose body z axis is ``body_z`` (NED) at heading ``yaw_rad``.

    ``body_z`` points down through the vehicle, i.e. along minus the thrust. Returns [w, x, y, z] with w >= 0.
    """
    return np.array(_bodyz_to_quat(*(float(c) for c in body_z), float(yaw_rad)))


def _bodyz_to_quat(bzx: float, bzy: float, bzz: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """:func:`bodyz_to_attitude` in plain floats."""
    n = math.sqrt(bzx * bzx + bzy * bzy + bzz * bzz)
    if n > 1e-9:
        bzx, bzy, bzz = bzx / n, bzy / n, bzz / n
    else:
        bzx, bzy, bzz = 0.0, 0.0, 1.0
    ycx, ycy = -math.sin(yaw_rad), math.cos(yaw_rad)  # y_C = (ycx, ycy, 0)
    bxx, bxy, bxz = ycy * bzz, -ycx * bzz, ycx * bzy - ycy * bzx  # y_C x body_z
    if bzz < 0.0:
        bxx, bxy, bxz = -bxx, -bxy, -bxz
    if abs(bzz) < 1e-6:
        bxx, bxy, bxz = 0.0, 0.0, 1.0
    n = math.sqrt(bxx * bxx + bxy * bxy + bxz * bxz)
    bxx, bxy, bxz = bxx / n, bxy / n, bxz / n
    byx, byy, byz = bzy * bxz - bzz * bxy, bzz * bxx - bzx * bxz, bzx * bxy - bzy * bxx  # body_z x body_x
    return dcm_to_quat_f(bxx, byx, bzx, bxy, byy, bzy, bxz, byz, bzz)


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
    """The PX4 multicopter cascade for one vehicle; parameters read from a :class:`ParamStore` (PX4 names).

    Loop rates (PX4-like): :meth:`update` is the rate loop (call it at the IMU rate, 400 Hz here); inside it the
    attitude loop runs every ``1/IMU_INTEG_RATE`` s and the position/velocity loop every ``1/MPC_LOOP_RATE`` s
    of accumulated ``dt_s`` (each with its own elapsed time as its step), and at once after :meth:`reset` or a
    change of setpoint kind. Between their runs the rate loop follows the last rate / thrust setpoints.
    Parameters are read once and re-read on ``ParamStore.on_change``.
    """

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
            "IMU_INTEG_RATE", "MPC_LOOP_RATE",
        ]
        p = {n: self.params.get(n) for n in names}
        self.p = p
        self._att_rp_gain = 0.5 * (p["MC_ROLL_P"] + p["MC_PITCH_P"])
        rp = self._att_rp_gain
        self._att_yaw_w = min(max(p["MC_YAW_P"] / rp, 0.0), 1.0) if rp > 1e-6 else 0.0
        self._rate_max_f = [math.radians(p["MC_ROLLRATE_MAX"]), math.radians(p["MC_PITCHRATE_MAX"]),
                            math.radians(p["MC_YAWRATE_MAX"])]
        self._rate_p_f = [p["MC_ROLLRATE_P"], p["MC_PITCHRATE_P"], p["MC_YAWRATE_P"]]
        self._rate_i_f = [p["MC_ROLLRATE_I"], p["MC_PITCHRATE_I"], p["MC_YAWRATE_I"]]
        self._rate_d_f = [p["MC_ROLLRATE_D"], p["MC_PITCHRATE_D"], p["MC_YAWRATE_D"]]
        self._rate_int_lim_f = [p["MC_RR_INT_LIM"], p["MC_PR_INT_LIM"], p["MC_YR_INT_LIM"]]
        self._pos_p_f = [p["MPC_XY_P"], p["MPC_XY_P"], p["MPC_Z_P"]]
        self._vel_p_f = [p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_P_ACC"], p["MPC_Z_VEL_P_ACC"]]
        self._vel_i_f = [p["MPC_XY_VEL_I_ACC"], p["MPC_XY_VEL_I_ACC"], p["MPC_Z_VEL_I_ACC"]]
        self._vel_d_f = [p["MPC_XY_VEL_D_ACC"], p["MPC_XY_VEL_D_ACC"], p["MPC_Z_VEL_D_ACC"]]
        self._tilt_max = math.radians(p["MPC_TILTMAX_AIR"])
        self._thr_min = p["MPC_THR_MIN"]
        self._thr_max = max(p["MPC_THR_MAX"], p["MPC_THR_MIN"])
        self._use_hte = bool(p["MPC_USE_HTE"])
        self._veld_lp_hz = p["MPC_VELD_LP"]
        self._dgyro_hz = p["IMU_DGYRO_CUTOFF"]
        self._att_period_s = 1.0 / p["IMU_INTEG_RATE"]
        self._pos_period_s = 1.0 / p["MPC_LOOP_RATE"]
        if hasattr(self, "hte") and not p["MPC_USE_HTE"]:
            self.hte.h = p["MPC_THR_HOVER"]

    # -- state -------------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Clear integrators, filters and held setpoints (call on arming and on mode changes)."""
        self._vel_int = [0.0, 0.0, 0.0]
        self._thr_sp: list[float] | None = None
        self._rate_int_f = [0.0, 0.0, 0.0]
        self._rates_prev: list[float] | None = None
        self._ang_acc_f = [0.0, 0.0, 0.0]
        self._acc_lp: list[float] | None = None
        self._yaw_hold: float | None = None
        self._sat_pos_f = [False, False, False]
        self._sat_neg_f = [False, False, False]
        self._z_reset: float | None = None
        self._auto_in_air = False
        self._sp_kind: type | None = None  # kind of the setpoint the held loop outputs belong to
        self._sp_obj: object = None  # the attitude / rates setpoint object last decoded
        self._pos_due_s = 0.0  # time accumulated since the position loop last ran
        self._att_due_s = 0.0
        self._q_sp: tuple[float, float, float, float] | None = None  # attitude setpoint (held between runs)
        self._q_sp_arr: np.ndarray | None = None
        self._thrust_sp = 0.0
        self._yawspeed_ff = NAN
        self._rates_sp: list[float] | None = None
        if hasattr(self, "hte"):
            self.hte.restart()

    def set_in_air(self, in_air: bool | None) -> None:
        """Tell the controller whether the vehicle flies (the commander's land detector); None = decide itself
        (airborne once 0.3 m above the height at :meth:`reset`). While not airborne the velocity integrators stay
        at zero (PX4 resets them while landed) and the hover-thrust estimator does not learn."""
        self.in_air = in_air

    @property
    def hover_thrust(self) -> float:
        return self.hte.h if self._use_hte else self.p["MPC_THR_HOVER"]

    # -- main --------------------------------------------------------------------------------------------------
    def update(self, est: EstimatedState, sp: Setpoint | None, dt_s: float) -> ControllerOutput:
        """One rate-loop step (the attitude and position loops when due): the motor commands for this estimate
        and setpoint (see the module and class docstrings)."""
        if sp is None:
            self._rates_prev = None
            self._last_out = None
            self._sp_kind = None
            return ControllerOutput(motor_cmd_norm=np.zeros(4), thrust_norm=0.0, saturated=False)
        dt = float(dt_s) if math.isfinite(dt_s) and dt_s > 0.0 else 1e-3
        dt = min(dt, 0.1)
        try:  # one sum is finite iff every term is (a term near 1e308 also counts as unusable)
            ql, rl, pl = _floats(est.q_wxyz), _floats(est.rates_frd_radps), _floats(est.pos_ned_m)
            usable = len(ql) == 4 and len(rl) == 3 and len(pl) == 3 and math.isfinite(sum(ql) + sum(rl) + sum(pl)) \
                and ql[0] * ql[0] + ql[1] * ql[1] + ql[2] * ql[2] + ql[3] * ql[3] > 0.5
            kind = type(sp)
            fresh = kind is not self._sp_kind
            pos_due = kind is TrajectorySetpoint and (fresh or self._pos_due_s + dt >= self._pos_period_s - 1e-9)
            if usable and pos_due:  # the position loop also needs velocity and acceleration
                usable = math.isfinite(sum(_floats(est.vel_ned_mps)) + sum(_floats(est.accel_frd_mps2)))
        except (TypeError, ValueError):
            usable = False
        if not usable:
            # no usable estimate: repeat the last commands (the commander's failsafe decides what next)
            self.invalid_estimates += 1
            last = self._last_out
            cmd = last.motor_cmd_norm if last is not None else np.zeros(4)
            return ControllerOutput(motor_cmd_norm=cmd, thrust_norm=last.thrust_norm if last else 0.0, saturated=True)
        if self._z_reset is None:
            self._z_reset = pl[2]
        if not self._auto_in_air and self._z_reset - pl[2] > 0.3:
            self._auto_in_air = True
        self._sp_kind = kind
        self._pos_due_s += dt
        self._att_due_s += dt
        if kind is TrajectorySetpoint:
            if pos_due:
                self._position_loop(est, sp, ql, pl, dt if fresh else self._pos_due_s)
                self._pos_due_s = 0.0
        elif kind is AttitudeSetpoint:
            if fresh or sp is not self._sp_obj:
                self._decode_attitude_sp(sp, ql)
        elif kind is RatesSetpoint:
            if fresh or sp is not self._sp_obj:
                lim = self._rate_max_f
                self._rates_sp = [min(max(r, -lim[i]), lim[i]) if r == r else 0.0
                                  for i, r in enumerate(_f3(sp.rates_frd_radps))]
                thr = float(sp.thrust_norm) if math.isfinite(sp.thrust_norm) else self.hover_thrust
                self._thrust_sp = min(max(thr, 0.0), 1.0)
                self._q_sp = self._q_sp_arr = None
                self._yaw_hold = None
                self._sp_obj = sp
        else:
            raise TypeError(f"unsupported setpoint type {type(sp).__name__}")
        if kind is not RatesSetpoint and (fresh or self._rates_sp is None
                                          or self._att_due_s >= self._att_period_s - 1e-9):
            self._rates_sp = self._attitude_f(ql, self._q_sp, self._yawspeed_ff)
            self._att_due_s = 0.0
        out = self._rates(rl, self._rates_sp, self._thrust_sp, dt)
        self._last_out = out
        return out

    def _decode_attitude_sp(self, sp: AttitudeSetpoint, ql: list[float]) -> None:
        """An attitude + thrust setpoint, checked once per new setpoint object."""
        q_sp = np.asarray(sp.q_wxyz, dtype=float).reshape(-1)
        thrust_norm = float(sp.thrust_norm)
        if q_sp.shape != (4,) or not np.all(np.isfinite(q_sp)) or float(q_sp @ q_sp) < 0.5:
            # unusable attitude: level at the current heading
            w, x, y, z = ql
            q_sp = bodyz_to_attitude((0.0, 0.0, 1.0), math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
        if not math.isfinite(thrust_norm):
            thrust_norm = self.hover_thrust
        n = math.sqrt(float(q_sp @ q_sp))
        self._q_sp = tuple(float(c) / n for c in q_sp)
        self._q_sp_arr = q_sp
        self._thrust_sp = min(max(thrust_norm, 0.0), 1.0)
        yff = float(sp.yawspeed_ff_radps)
        self._yawspeed_ff = yff if math.isfinite(yff) else NAN
        self._yaw_hold = None
        self._sp_obj = sp

    # -- position / velocity / acceleration (mc_pos_control) --------------------------------------------------
    def _position_loop(self, est: EstimatedState, sp: TrajectorySetpoint, ql: list[float], pl: list[float],
                       dt: float) -> None:
        """Acceleration low-pass, position/velocity control and hover-thrust estimation, one ``dt`` step."""
        w, x, y, z = ql
        fx, fy, fz = _floats(est.accel_frd_mps2)
        acc_ned = [  # R(q) f + g: the NED acceleration (for the D term and the hover-thrust estimator)
            (1 - 2 * (y * y + z * z)) * fx + 2 * (x * y - w * z) * fy + 2 * (x * z + w * y) * fz,
            2 * (x * y + w * z) * fx + (1 - 2 * (x * x + z * z)) * fy + 2 * (y * z - w * x) * fz,
            2 * (x * z - w * y) * fx + 2 * (y * z + w * x) * fy + (1 - 2 * (x * x + y * y)) * fz + ONE_G,
        ]
        yaw_now = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        self._filter_acc(acc_ned, dt)
        q_sp, self._thrust_sp, self._yawspeed_ff = self._position_velocity(est, sp, yaw_now, dt, pl)
        self._q_sp = q_sp
        self._q_sp_arr = None
        self._update_hte(acc_ned[2], dt)

    def _filter_acc(self, acc_ned: list[float], dt: float) -> None:
        fc = self._veld_lp_hz
        if self._acc_lp is None or fc <= 0.0:
            self._acc_lp = list(acc_ned)
            return
        a = dt / (dt + 1.0 / (2.0 * math.pi * fc))
        self._acc_lp = [lp + a * (v - lp) for lp, v in zip(self._acc_lp, acc_ned)]

    def _airborne(self) -> bool:
        return self._auto_in_air if self.in_air is None else bool(self.in_air)

    def _update_hte(self, acc_down_mps2: float, dt: float) -> None:
        if not self._use_hte or not self._airborne() or self._thr_sp is None:
            return
        self.hte.update(acc_down_mps2, -self._thr_sp[2], dt)

    def _position_velocity(self, est: EstimatedState, sp: TrajectorySetpoint, yaw_now: float,
                           dt: float, pos: list[float] | None = None) -> tuple[tuple[float, ...], float, float]:
        """PX4 ``PositionControl::update`` (position P, velocity PID, acceleration -> thrust) and the yaw setpoint.

        Returns the attitude setpoint quaternion, the collective (0..1) and the yaw-rate feed-forward (NaN: none).
        """
        p = self.p
        pos = pos if pos is not None else _floats(est.pos_ned_m)
        vel = _floats(est.vel_ned_mps)
        pos_sp, vel_ff, acc_ff = _f3(sp.pos_ned_m), _f3(sp.vel_ned_mps), _f3(sp.acc_ned_mps2)
        kp, kv, ki, kd = self._pos_p_f, self._vel_p_f, self._vel_i_f, self._vel_d_f
        # position P -> velocity setpoint; an axis with nothing set holds zero velocity
        vel_from_pos = [(pos_sp[i] - pos[i]) * kp[i] for i in range(3)]
        vel_sp = [_add_if_not_nan(vel_ff[i], vel_from_pos[i]) for i in range(3)]
        for i in range(3):
            if vel_sp[i] != vel_sp[i] and acc_ff[i] != acc_ff[i]:
                vel_sp[i] = 0.0
        vp = [v if v == v else 0.0 for v in vel_from_pos]
        vmax = p["MPC_XY_VEL_MAX"]
        if vel_sp[0] == vel_sp[0] and vel_sp[1] == vel_sp[1]:
            vel_sp[0], vel_sp[1] = constrain_xy((vp[0], vp[1]), (vel_sp[0] - vp[0], vel_sp[1] - vp[1]), vmax)
        else:  # one horizontal axis under velocity control, the other under acceleration control
            for i in (0, 1):
                if vel_sp[i] == vel_sp[i]:
                    vel_sp[i] = min(max(vel_sp[i], -vmax), vmax)
        if vel_sp[2] == vel_sp[2]:
            vel_sp[2] = min(max(vel_sp[2], -p["MPC_Z_VEL_MAX_UP"]), p["MPC_Z_VEL_MAX_DN"])
        # velocity PID -> acceleration setpoint
        vint = self._vel_int
        vint[2] = min(max(vint[2], -ONE_G), ONE_G)
        err = [vel_sp[i] - vel[i] for i in range(3)]
        acc_lp = self._acc_lp if self._acc_lp is not None else [0.0, 0.0, 0.0]
        acc_sp = [_add_if_not_nan(acc_ff[i], err[i] * kv[i] + vint[i] - acc_lp[i] * kd[i]) for i in range(3)]
        acc_sp = [a if a == a else 0.0 for a in acc_sp]
        thr = self._acceleration(acc_sp)
        # vertical anti-windup
        if (thr[2] >= -self._thr_min and err[2] >= 0.0) or (thr[2] <= -self._thr_max and err[2] <= 0.0):
            err[2] = 0.0
        # prioritise vertical thrust, keep a horizontal margin
        thr_xy = math.hypot(thr[0], thr[1])
        thr_max_sq = self._thr_max * self._thr_max
        alloc_xy = min(thr_xy, p["MPC_THR_XY_MARG"])
        thr[2] = max(thr[2], -math.sqrt(max(thr_max_sq - alloc_xy * alloc_xy, 0.0)))
        thr_max_xy = math.sqrt(max(thr_max_sq - thr[2] * thr[2], 0.0))
        if thr_xy > thr_max_xy:
            k = thr_max_xy / thr_xy
            thr[0] *= k
            thr[1] *= k
        # tracking anti-windup horizontally (Rundqwist)
        g_h = ONE_G / self.hover_thrust
        prod_x, prod_y = thr[0] * g_h, thr[1] * g_h
        if acc_sp[0] ** 2 + acc_sp[1] ** 2 > prod_x * prod_x + prod_y * prod_y:
            arw = 2.0 / max(kv[0], 1e-3)
            err[0] -= arw * (acc_sp[0] - prod_x)
            err[1] -= arw * (acc_sp[1] - prod_y)
        if self._airborne():
            for i in range(3):
                if err[i] == err[i]:
                    vint[i] += err[i] * ki[i] * dt
        else:  # PX4 resets the velocity integrators while landed (no wind-up while spooling up on the ground)
            vint[0] = vint[1] = vint[2] = 0.0
        self._thr_sp = thr
        # yaw: absolute, rate (integrated), or the held heading
        yawspeed_ff = NAN
        yaw_max = self._rate_max_f[2]
        if math.isfinite(sp.yaw_rad):
            yaw_sp = float(sp.yaw_rad)
        elif math.isfinite(sp.yawspeed_radps):
            ys = min(max(float(sp.yawspeed_radps), -yaw_max), yaw_max)
            yaw_sp = (self._yaw_hold if self._yaw_hold is not None else yaw_now) + ys * dt
            yawspeed_ff = ys
        else:
            yaw_sp = self._yaw_hold if self._yaw_hold is not None else yaw_now
        yaw_sp = math.atan2(math.sin(yaw_sp), math.cos(yaw_sp))
        self._yaw_hold = yaw_sp
        thrust_norm = math.sqrt(thr[0] * thr[0] + thr[1] * thr[1] + thr[2] * thr[2])
        return _bodyz_to_quat(-thr[0], -thr[1], -thr[2], yaw_sp), thrust_norm, yawspeed_ff

    def _acceleration(self, acc_sp: list[float]) -> list[float]:
        """PX4 ``_accelerationControl`` (horizontal and vertical decoupled): thrust vector (NED, normalised)."""
        bx, by, bz = -acc_sp[0], -acc_sp[1], ONE_G
        n = math.sqrt(bx * bx + by * by + bz * bz)
        bx, by, bz = limit_tilt((bx / n, by / n, bz / n), self._tilt_max)
        hover = self.hover_thrust
        thrust_ned_z = acc_sp[2] * (hover / ONE_G) - hover
        collective = min(thrust_ned_z / max(bz, 1e-3), -self._thr_min)
        return [bx * collective, by * collective, bz * collective]

    # -- attitude (mc_att_control) -----------------------------------------------------------------------------
    def _attitude_f(self, q: list[float], q_sp: tuple[float, ...], yawspeed_ff: float) -> list[float]:
        """PX4 ``AttitudeControl::update``: body rate setpoint (rad/s) from the quaternion error.

        Roll/pitch first: the reduced attitude turns the body z axis onto the desired one; the yaw part of the
        remaining rotation is scaled by ``yaw_w = MC_YAW_P / mean(MC_ROLL_P, MC_PITCH_P)``; the error's vector
        part (2 sin(angle/2) * axis) times the gains is the rate setpoint, plus yaw-rate feed-forward.
        Plain floats: this runs at ``IMU_INTEG_RATE``.
        """
        rp_gain, yaw_w = self._att_rp_gain, self._att_yaw_w
        w, x, y, z = q
        n = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / n, x / n, y / n, z / n
        dw, dx, dy, dz = q_sp
        n = math.sqrt(dw * dw + dx * dx + dy * dy + dz * dz)
        dw, dx, dy, dz = dw / n, dx / n, dy / n, dz / n
        # body z axes in NED (third column of R)
        ez0, ez1, ez2 = 2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)
        ed0, ed1, ed2 = 2 * (dx * dz + dw * dy), 2 * (dy * dz - dw * dx), 1 - 2 * (dx * dx + dy * dy)
        # shortest arc ez -> ezd
        cx = ez1 * ed2 - ez2 * ed1
        cy = ez2 * ed0 - ez0 * ed2
        cz = ez0 * ed1 - ez1 * ed0
        d = ez0 * ed0 + ez1 * ed1 + ez2 * ed2
        r0, r1, r2, r3 = 1.0 + d, cx, cy, cz
        nr = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
        if d < -1.0 + 1e-6 or nr < 1e-9 or abs(r1 / nr) > 1.0 - 1e-5 or abs(r2 / nr) > 1.0 - 1e-5:
            red = (dw, dx, dy, dz)  # thrust reversal corner case: full attitude control
        else:
            red = _qmul((r0 / nr, r1 / nr, r2 / nr, r3 / nr), (w, x, y, z))
        mix = _qmul((red[0], -red[1], -red[2], -red[3]), (dw, dx, dy, dz))
        if mix[0] < 0.0:
            mix = (-mix[0], -mix[1], -mix[2], -mix[3])
        m0 = -1.0 if mix[0] < -1.0 else (1.0 if mix[0] > 1.0 else mix[0])
        m3 = -1.0 if mix[3] < -1.0 else (1.0 if mix[3] > 1.0 else mix[3])
        qd = _qmul(red, (math.cos(yaw_w * math.acos(m0)), 0.0, 0.0, math.sin(yaw_w * math.asin(m3))))
        qe = _qmul((w, -x, -y, -z), qd)
        sgn = 2.0 if qe[0] >= 0.0 else -2.0
        r_x, r_y, r_z = sgn * qe[1] * rp_gain, sgn * qe[2] * rp_gain, sgn * qe[3] * rp_gain
        if yawspeed_ff == yawspeed_ff and abs(yawspeed_ff) != math.inf:
            # world z axis in body axes = third row of R
            r_x += 2 * (x * z - w * y) * yawspeed_ff
            r_y += 2 * (y * z + w * x) * yawspeed_ff
            r_z += (1 - 2 * (x * x + y * y)) * yawspeed_ff
        l0, l1, l2 = self._rate_max_f
        return [-l0 if r_x < -l0 else (l0 if r_x > l0 else r_x), -l1 if r_y < -l1 else (l1 if r_y > l1 else r_y),
                -l2 if r_z < -l2 else (l2 if r_z > l2 else r_z)]

    # -- rates (mc_rate_control) and allocation ----------------------------------------------------------------
    def _rates(self, rates: list[float], rates_sp: list[float], thrust_norm: float, dt: float) -> ControllerOutput:
        """PX4 ``RateControl::update``: PID on the body rates, I with anti-windup; then the mixer.

        PX4 reduces the I action for large errors (factor 1 - (e / 400 deg/s)^2) and freezes it in a direction the
        mixer could not deliver last step. Unrolled per axis: this runs at the IMU rate.
        """
        prev = self._rates_prev
        fc = self._dgyro_hz
        a = 1.0 if fc <= 0.0 else dt / (dt + 1.0 / (2.0 * math.pi * fc))
        r0, r1, r2 = rates
        aa = self._ang_acc_f
        if prev is not None:
            aa[0] += a * ((r0 - prev[0]) / dt - aa[0])
            aa[1] += a * ((r1 - prev[1]) / dt - aa[1])
            aa[2] += a * ((r2 - prev[2]) / dt - aa[2])
        self._rates_prev = rates
        kp, ki, kd = self._rate_p_f, self._rate_i_f, self._rate_d_f
        rint = self._rate_int_f
        e0, e1, e2 = rates_sp[0] - r0, rates_sp[1] - r1, rates_sp[2] - r2
        t0 = kp[0] * e0 + rint[0] - kd[0] * aa[0]
        t1 = kp[1] * e1 + rint[1] - kd[1] * aa[1]
        t2 = kp[2] * e2 + rint[2] - kd[2] * aa[2]
        t0 = -1.0 if t0 < -1.0 else (1.0 if t0 > 1.0 else t0)
        t1 = -1.0 if t1 < -1.0 else (1.0 if t1 > 1.0 else t1)
        t2 = -1.0 if t2 < -1.0 else (1.0 if t2 > 1.0 else t2)
        sat_p, sat_n, ilim = self._sat_pos_f, self._sat_neg_f, self._rate_int_lim_f
        for i, e in ((0, e0), (1, e1), (2, e2)):
            f = e * _INV_400DEG
            f = 1.0 - f * f
            if f <= 0.0:
                continue
            inc = f * ki[i] * e * dt
            if (inc > 0.0 and sat_p[i]) or (inc < 0.0 and sat_n[i]):
                continue
            v = rint[i] + inc
            lim = ilim[i]
            rint[i] = -lim if v < -lim else (lim if v > lim else v)
        thrust_norm = 0.0 if thrust_norm < 0.0 else (1.0 if thrust_norm > 1.0 else thrust_norm)
        cmd, got, sat = self.mixer.mix_normalised_f(thrust_norm, t0, t1, t2)
        # which torque directions did the mixer not deliver in full: block the integrator there next step
        if sat:
            for i, tq in ((0, t0), (1, t1), (2, t2)):
                short = abs(got[i]) + 1e-6 < abs(tq)
                sat_p[i] = short and tq > 0.0
                sat_n[i] = short and tq < 0.0
        elif sat_p[0] or sat_p[1] or sat_p[2] or sat_n[0] or sat_n[1] or sat_n[2]:
            self._sat_pos_f = [False, False, False]
            self._sat_neg_f = [False, False, False]
        q_sp = self._q_sp_arr
        if q_sp is None and self._q_sp is not None:
            q_sp = self._q_sp_arr = np.array(self._q_sp)
        return ControllerOutput(motor_cmd_norm=np.array(cmd), thrust_norm=thrust_norm, saturated=sat,
                                att_sp_q_wxyz=q_sp)


_INV_400DEG = 1.0 / math.radians(400.0)


def _floats(v) -> list[float]:
    """A vector as a list of Python floats (``tolist`` for arrays: ~10x cheaper than per-element float())."""
    return v.tolist() if type(v) is np.ndarray else [float(c) for c in v]


def _qmul(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> tuple[float, ...]:
    """Hamilton product of two quaternions given as float tuples."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)
