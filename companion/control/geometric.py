"""Geometric path-following controller (Lee, Leok, McClamroch 2010) with the position error on the path's
tangent, normal and binormal (paper section III.C), NED/FRD form.

Per step, with reference ``p_d, v_d, a_d, j_d`` (world NED) and Frenet frame ``E = [t; n; b]`` (rows) of the
reference (``reference.frenet_frame``):

    e_p = p - p_d,  e_v = v - v_d                                    (m, m/s, NED)
    a_cmd = a_d - E^T K_p E e_p - E^T K_v E e_v - k_i int(e_p) dt    (K_p = diag(kp_t, kp_n, kp_b), same for K_v)
    f = a_cmd - g e3  ->  limits (thrust range, tilt)  ->  R_d from f and yaw, thrust = h (f . -R e3) / g

(``attitude.py``). ``control.output`` picks what is sent: ``attitude`` (q of R_d, normalised thrust, feed-forward
body rates from the reference jerk) or ``position`` (the reference p, v, a, yaw for the autopilot's own loops).

Bad input: NaN state -> ``NAN_STATE`` and a safe fallback (attitude: level at the desired yaw with the hover thrust;
position: zero velocity, position unset, i.e. the autopilot brakes and holds); NaN reference -> ``NAN_REFERENCE``
and the controller holds the last measured position; thrust and tilt requests beyond their limits are clamped
and flagged. The mission treats ``ControlOutput.is_fault`` as a reason to hold or abort.
"""

from __future__ import annotations

import math

import numpy as np

from companion.control.attitude import G_MPS2, attitude_thrust_setpoint, feedforward_rates
from companion.control.config import GeometricControlConfig
from companion.control.hover_thrust import HoverThrustEstimator
from companion.frames import quaternion_from_matrix, norm3, matrix_from_quaternion
from companion.control.types import ControlFlags, ControlOutput, OutputMode
from companion.planning.reference import Reference, frenet_frame


def tnb_feedback(e_p: np.ndarray, e_v: np.ndarray, tnb: np.ndarray, kp_tnb: np.ndarray,
                 kv_tnb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Feedback acceleration ``-E^T (K_p E e_p + K_v E e_v)`` (NED, m/s^2) and the position error on t, n, b.

    ``tnb``: rows tangent, normal, binormal (``frenet_frame``); gains per direction (1/s^2, 1/s).
    """
    e_tnb = tnb @ e_p
    return -(tnb.T @ (kp_tnb * e_tnb + kv_tnb * (tnb @ e_v))), e_tnb


def _finite(*arrays) -> bool:
    """All entries finite (one reduction per array; a sum is non-finite if any entry is)."""
    total = 0.0
    for a in arrays:
        total += sum(a.tolist()) if isinstance(a, np.ndarray) else float(np.sum(a))
    return math.isfinite(total)


class GeometricController:
    """Stateful only in its integral, last Frenet frame, hold point and hover-thrust estimate; time comes as ``dt_s``."""

    def __init__(self, cfg: GeometricControlConfig, hte: HoverThrustEstimator | None = None) -> None:
        """``hte``: the online hover-thrust estimate (shared with the hover PID), or None for the fixed figure."""
        self.cfg = cfg
        self.mode = OutputMode(cfg.output)
        self.kp = np.asarray(cfg.kp_tnb, dtype=float)
        self.kv = np.asarray(cfg.kv_tnb, dtype=float)
        self.hte = hte
        self.reset()

    def reset(self) -> None:
        """Clear the integral, the held frame and the hold point (keeps the hover-thrust estimate)."""
        self.i_ned = np.zeros(3)
        self._tnb: np.ndarray | None = None
        self._hold_pos: np.ndarray | None = None
        self._last_pos: np.ndarray | None = None
        self._last_thrust = float("nan")
        self._saturated = False

    @property
    def hover_thrust(self) -> float:
        """Hover thrust in use: the online estimate when enabled, else the configured figure."""
        return self.hte.x if self.hte is not None else self.cfg.hover_thrust

    def step(
        self,
        pos_ned_m: np.ndarray,
        vel_ned_mps: np.ndarray,
        q_wxyz: np.ndarray,
        ref: Reference,
        yaw_rad: float,
        dt_s: float,
        yawspeed_radps: float = 0.0,
        specific_force_z_frd_mps2: float | None = None,
    ) -> ControlOutput:
        """One control step. ``specific_force_z_frd_mps2`` (accelerometer body z, m/s^2) feeds the hover-thrust
        estimate with the thrust commanded on the previous step (attitude mode only)."""
        cfg = self.cfg
        flags = 0  # ControlFlags bits as a plain int until the output is built (IntFlag operations are slow)
        dt_ok = math.isfinite(dt_s) and dt_s > 0.0
        if not dt_ok:
            flags |= ControlFlags.BAD_DT.value
        pos = np.asarray(pos_ned_m, dtype=float)
        vel = np.asarray(vel_ned_mps, dtype=float)
        q_wxyz = np.asarray(q_wxyz, dtype=float)
        if not _finite(pos, vel, q_wxyz) or float(q_wxyz @ q_wxyz) < 1e-6:
            return self._fallback(yaw_rad, ControlFlags(flags) | ControlFlags.NAN_STATE)
        self._last_pos = pos
        yaw_ok = math.isfinite(yaw_rad) and math.isfinite(yawspeed_radps)
        if not (_finite(ref.pos_ned_m, ref.vel_ned_mps, ref.acc_ned_mps2, ref.jerk_ned_mps3) and yaw_ok):
            flags |= ControlFlags.NAN_REFERENCE.value
            if self._hold_pos is None:
                self._hold_pos = pos.copy()
            z = np.zeros(3)
            ref = Reference(ref.t_s, self._hold_pos, z, z, z)
            if not yaw_ok:
                R_now = matrix_from_quaternion(q_wxyz)
                yaw_rad, yawspeed_radps = math.atan2(R_now[1, 0], R_now[0, 0]), 0.0
        else:
            self._hold_pos = None

        if self.hte is not None and self.mode is OutputMode.ATTITUDE and specific_force_z_frd_mps2 is not None \
                and dt_ok:
            self.hte.update(self._last_thrust, specific_force_z_frd_mps2, dt_s)
            if self.hte.clamped:
                flags |= ControlFlags.HOVER_THRUST_CLAMPED.value

        tnb = frenet_frame(ref.vel_ned_mps, ref.acc_ned_mps2, self._tnb, cfg.frenet_min_speed_mps)
        self._tnb = tnb
        e_p = pos - ref.pos_ned_m
        e_v = vel - ref.vel_ned_mps
        a_fb, e_tnb = tnb_feedback(e_p, e_v, tnb, self.kp, self.kv)
        a_cmd = ref.acc_ned_mps2 + a_fb
        if cfg.ki > 0.0:
            if dt_ok and not self._saturated:
                self.i_ned = self.i_ned + e_p * dt_s
            a_i = cfg.ki * self.i_ned
            n_i = norm3(a_i)
            if n_i > cfg.integral_limit_mps2:  # anti-windup: clamp the integral's contribution
                a_i *= cfg.integral_limit_mps2 / n_i
                self.i_ned = a_i / cfg.ki
                flags |= ControlFlags.INTEGRATOR_LIMITED.value
            a_cmd = a_cmd - a_i

        yaw_rate_max = math.radians(cfg.yaw_rate_max_deg_s)
        yawspeed = min(max(yawspeed_radps, -yaw_rate_max), yaw_rate_max)
        if self.mode is OutputMode.POSITION:
            return self._position_output(ref, yaw_rad, yawspeed, ControlFlags(flags), e_tnb, tnb)

        R_d, thrust, f, lim_flags = attitude_thrust_setpoint(
            a_cmd, yaw_rad, matrix_from_quaternion(q_wxyz), self.hover_thrust, cfg.thrust_min, cfg.thrust_max, cfg.tilt_max_rad)
        flags |= lim_flags.value
        self._saturated = bool(lim_flags)
        self._last_thrust = thrust
        if cfg.rates_ff:
            p, q, r = feedforward_rates(R_d, norm3(f), ref.jerk_ned_mps3, yawspeed).tolist()
            rmax = math.radians(cfg.rate_ff_max_deg_s)
            rates = np.array([min(max(p, -rmax), rmax), min(max(q, -rmax), rmax), min(max(r, -rmax), rmax)])
        else:
            rates = np.full(3, np.nan)
        return ControlOutput(
            mode=OutputMode.ATTITUDE, q_wxyz=quaternion_from_matrix(R_d), thrust_norm=thrust, rates_ff_frd_radps=rates,
            pos_ned_m=ref.pos_ned_m, vel_ned_mps=ref.vel_ned_mps, acc_ned_mps2=ref.acc_ned_mps2, yaw_rad=yaw_rad,
            yawspeed_radps=yawspeed, flags=ControlFlags(flags), err_tnb_m=e_tnb,
        )

    def _position_output(self, ref: Reference, yaw_rad: float, yawspeed: float, flags: ControlFlags,
                         e_tnb: np.ndarray, tnb: np.ndarray) -> ControlOutput:
        """Reference p, v, a and yaw for the autopilot's own loops. Path following on top: the velocity
        feed-forward gets ``-E^T K_c e_tnb`` (``position_kp_tnb``, at most ``position_correction_max_mps``); the
        feed-forward acceleration is kept within the tilt limit."""
        corr = -(tnb.T @ (np.asarray(self.cfg.position_kp_tnb) * e_tnb))
        n_c = norm3(corr)
        if n_c > self.cfg.position_correction_max_mps:
            corr *= self.cfg.position_correction_max_mps / n_c
        acc = np.array(ref.acc_ned_mps2, dtype=float)
        a_xy_max = G_MPS2 * math.tan(self.cfg.tilt_max_rad)
        n_xy = math.hypot(acc[0], acc[1])
        if n_xy > a_xy_max:
            acc[:2] *= a_xy_max / n_xy
            flags |= ControlFlags.TILT_LIMITED
        return ControlOutput(
            mode=OutputMode.POSITION, pos_ned_m=np.array(ref.pos_ned_m, dtype=float),
            vel_ned_mps=np.asarray(ref.vel_ned_mps, dtype=float) + corr, acc_ned_mps2=acc, yaw_rad=yaw_rad,
            yawspeed_radps=yawspeed, flags=flags, err_tnb_m=e_tnb,
        )

    def _fallback(self, yaw_rad: float, flags: ControlFlags) -> ControlOutput:
        """NaN state: nothing to close a loop on. Level attitude + hover thrust, or a zero-velocity setpoint."""
        self._saturated = False
        yaw = yaw_rad if math.isfinite(yaw_rad) else 0.0
        if self.mode is OutputMode.POSITION:
            return ControlOutput(mode=OutputMode.POSITION, vel_ned_mps=np.zeros(3), yaw_rad=yaw_rad if
                                 math.isfinite(yaw_rad) else float("nan"), yawspeed_radps=0.0, flags=flags)
        q = np.array([math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)])
        return ControlOutput(mode=OutputMode.ATTITUDE, q_wxyz=q, thrust_norm=self.hover_thrust,
                             rates_ff_frd_radps=np.zeros(3), yaw_rad=yaw, yawspeed_radps=0.0, flags=flags)
