"""PID hover controller for small deviations from hover (paper section III.C, the climb stage).

:class:`Pid` (per-axis gains, arrays in and out): ``u = kp e + ki int(e) dt + kd e_rate``, output clamped to
``+-out_limit``. Anti-windup: the integral term is clamped to ``+-i_limit`` (output units) and is not advanced on an
axis whose output is saturated in the direction the error would push it (conditional integration), nor while the
error is outside ``+-i_band`` (integral separation: a setpoint step is closed by P and D, the integral only trims the
small residual, so the step does not overshoot on the wound-up integral).

:class:`HoverPid`: NED position error -> desired acceleration (derivative on the measured velocity, so a setpoint
step gives no derivative kick) -> the same attitude/thrust chain as the geometric controller (``attitude.py``).
"""

from __future__ import annotations

import math

import numpy as np

from companion.control.attitude import attitude_thrust_setpoint
from companion.control.config import GeometricControlConfig, HoverPidConfig
from companion.control.hover_thrust import HoverThrustEstimator
from companion.frames import quaternion_from_matrix, matrix_from_quaternion
from companion.control.types import ControlFlags, ControlOutput, OutputMode


class Pid:
    """Vector PID with anti-windup and output limits. Gains and limits: scalars or one per axis of the error.

    Per-axis arithmetic in plain floats (the vectors are 1-3 long; numpy calls would dominate the step time).
    """

    def __init__(self, kp, ki, kd, i_limit, out_limit, i_band=math.inf) -> None:
        self._params = [np.atleast_1d(np.asarray(g, dtype=float)) for g in (kp, ki, kd, i_limit, out_limit, i_band)]
        if np.any(self._params[4] <= 0) or np.any(self._params[3] < 0):
            raise ValueError("out_limit must be > 0 and i_limit >= 0")
        self._n = 0
        self.reset()

    def _size(self, n: int) -> None:
        """Broadcast the gains to ``n`` axes (first call, or a new error length)."""
        cols = [np.broadcast_to(g, (n,)).tolist() for g in self._params]
        self._axes = list(zip(*cols))  # per axis: (kp, ki, kd, i_limit, out_limit, i_band)
        self._i = [0.0] * n
        self._sat = [0] * n  # sign of the last saturation per axis
        self._n = n

    def reset(self) -> None:
        self._i = [0.0] * self._n
        self._sat = [0] * self._n

    @property
    def i_term(self) -> np.ndarray:
        """The integral term per axis (output units)."""
        return np.array(self._i)

    def step(self, error: np.ndarray, error_rate: np.ndarray, dt_s: float) -> tuple[np.ndarray, bool, bool]:
        """One step; returns ``(u, saturated, integral_limited)``. Non-finite ``dt_s`` leaves the integral as is."""
        e = np.atleast_1d(np.asarray(error, dtype=float)).tolist()
        de = np.broadcast_to(np.asarray(error_rate, dtype=float), (len(e),)).tolist()
        if len(e) != self._n:
            self._size(len(e))
        integrate = math.isfinite(dt_s) and dt_s > 0.0
        u = [0.0] * self._n
        any_sat = i_lim = False
        for k, (kp, ki, kd, ilim, olim, band) in enumerate(self._axes):
            ek, ik = e[k], self._i[k]
            if integrate and abs(ek) <= band:  # integral separation
                push = 1 if ek > 0.0 else (-1 if ek < 0.0 else 0)
                if self._sat[k] == 0 or push != self._sat[k]:  # conditional integration
                    ik += ki * ek * dt_s
            if ik > ilim or ik < -ilim:
                ik, i_lim = (ilim if ik > 0.0 else -ilim), True
            self._i[k] = ik
            raw = kp * ek + ik + kd * de[k]
            sat = 1 if raw > olim else (-1 if raw < -olim else 0)
            self._sat[k] = sat
            any_sat = any_sat or sat != 0
            u[k] = olim if sat > 0 else (-olim if sat < 0 else raw)
        return np.array(u), any_sat, i_lim


class HoverPid:
    """Hold a position setpoint near hover. Output as chosen by ``control.output`` (attitude or position)."""

    def __init__(self, pid_cfg: HoverPidConfig, ctrl_cfg: GeometricControlConfig,
                 hte: HoverThrustEstimator | None = None) -> None:
        self.cfg = ctrl_cfg
        self.mode = OutputMode(ctrl_cfg.output)
        self.pid = Pid(pid_cfg.kp, pid_cfg.ki, pid_cfg.kd, pid_cfg.integral_limit_mps2, pid_cfg.accel_limit_mps2,
                       pid_cfg.integral_band_m)
        self.hte = hte
        self._last_thrust = float("nan")
        self._hold: np.ndarray | None = None

    @property
    def hover_thrust(self) -> float:
        return self.hte.x if self.hte is not None else self.cfg.hover_thrust

    def reset(self) -> None:
        self.pid.reset()
        self._hold = None

    def step(self, pos_ned_m: np.ndarray, vel_ned_mps: np.ndarray, q_wxyz: np.ndarray, pos_sp_ned_m: np.ndarray,
             yaw_sp_rad: float, dt_s: float, specific_force_z_frd_mps2: float | None = None) -> ControlOutput:
        """One step towards ``pos_sp_ned_m`` at heading ``yaw_sp_rad``. NaN state: level + hover thrust (attitude)
        or zero velocity (position), flagged ``NAN_STATE``; NaN setpoint: hold here, flagged ``NAN_REFERENCE``."""
        cfg = self.cfg
        flags = ControlFlags.NONE
        pos, vel, q = (np.asarray(a, dtype=float) for a in (pos_ned_m, vel_ned_mps, q_wxyz))
        sp = np.asarray(pos_sp_ned_m, dtype=float)
        if not (math.isfinite(float(pos.sum() + vel.sum() + q.sum())) and float(q @ q) > 1e-6):
            yaw = yaw_sp_rad if math.isfinite(yaw_sp_rad) else 0.0
            flags |= ControlFlags.NAN_STATE
            if self.mode is OutputMode.POSITION:
                return ControlOutput(mode=self.mode, vel_ned_mps=np.zeros(3), yawspeed_radps=0.0, flags=flags)
            return ControlOutput(mode=self.mode, q_wxyz=np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]),
                                 thrust_norm=self.hover_thrust, rates_ff_frd_radps=np.zeros(3), yaw_rad=yaw,
                                 flags=flags)
        R_now = matrix_from_quaternion(q)
        if not (math.isfinite(float(sp.sum())) and math.isfinite(yaw_sp_rad)):
            flags |= ControlFlags.NAN_REFERENCE  # hold where the vehicle was when the setpoint went bad
            if self._hold is None:
                self._hold = np.where(np.isfinite(sp), sp, pos)
            sp = self._hold
            if not math.isfinite(yaw_sp_rad):
                yaw_sp_rad = math.atan2(R_now[1, 0], R_now[0, 0])
        else:
            self._hold = None
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            flags |= ControlFlags.BAD_DT
        if self.mode is OutputMode.POSITION:
            return ControlOutput(mode=self.mode, pos_ned_m=sp, vel_ned_mps=np.zeros(3), acc_ned_mps2=np.zeros(3),
                                 yaw_rad=yaw_sp_rad, yawspeed_radps=0.0, flags=flags, err_tnb_m=pos - sp)
        if self.hte is not None and specific_force_z_frd_mps2 is not None and math.isfinite(dt_s) and dt_s > 0.0:
            self.hte.update(self._last_thrust, specific_force_z_frd_mps2, dt_s)
            if self.hte.clamped:
                flags |= ControlFlags.HOVER_THRUST_CLAMPED
        a_cmd, saturated, i_lim = self.pid.step(sp - pos, -vel, dt_s)
        if i_lim:
            flags |= ControlFlags.INTEGRATOR_LIMITED
        R_d, thrust, _f, lim = attitude_thrust_setpoint(a_cmd, yaw_sp_rad, R_now, self.hover_thrust, cfg.thrust_min,
                                                        cfg.thrust_max, cfg.tilt_max_rad)
        flags |= lim
        self._last_thrust = thrust
        return ControlOutput(mode=self.mode, q_wxyz=quaternion_from_matrix(R_d), thrust_norm=thrust,
                             rates_ff_frd_radps=np.zeros(3), pos_ned_m=sp, vel_ned_mps=np.zeros(3),
                             acc_ned_mps2=a_cmd, yaw_rad=yaw_sp_rad, yawspeed_radps=0.0, flags=flags,
                             err_tnb_m=pos - sp)
