"""Quad-X mixer: collective thrust (N) and body torques (N m, FRD) -> per-rotor thrust -> motor commands.

Effectiveness (from :class:`configs.vehicle.VehicleConfig`, rotor i at body (x_i, y_i), thrust t_i along -z):
``T = sum t_i``, ``L = sum -y_i t_i``, ``M = sum x_i t_i``, ``N = sum spin_i km t_i`` (spin +1 = ccw).
Saturation (PX4's priorities): roll/pitch are kept whole and shrunk only if their spread alone exceeds the motor
range; the collective is then shifted as far as needed to fit them (thrust gives way to attitude); yaw gets what
headroom is left. Motor command = sqrt(t_i / Tmax) (the model's thrust is Tmax * out^2).
"""

from __future__ import annotations

import math

import numpy as np

from configs.vehicle import VehicleConfig


class QuadXMixer:
    """Allocation of thrust and torques to four rotors (PX4 quad-X order) with saturation handling."""

    def __init__(self, vehicle: VehicleConfig) -> None:
        pos = vehicle.rotor_pos_frd_m
        spin = vehicle.rotor_spin_ccw
        self.thrust_max_n = float(vehicle.motor_thrust_max_n)
        # B maps per-rotor thrust (N) to [T, L, M, N]
        self.B = np.vstack([np.ones(4), -pos[:, 1], pos[:, 0], spin * vehicle.yaw_torque_coeff_m])
        self.B_inv = np.linalg.inv(self.B)
        # torque that one unit of normalised torque means (PX4 torque_setpoint in [-1, 1]): the largest torque
        # available about each axis around half collective (every rotor +-Tmax/2)
        half = 0.5 * self.thrust_max_n
        self.torque_max_nm = np.array([
            half * float(np.abs(pos[:, 1]).sum()),
            half * float(np.abs(pos[:, 0]).sum()),
            half * 4.0 * vehicle.yaw_torque_coeff_m,
        ])
        self.collective_max_n = 4.0 * self.thrust_max_n
        self._cols_lm = [(float(self.B_inv[i, 1]), float(self.B_inv[i, 2])) for i in range(4)]
        self._col_n = [float(self.B_inv[i, 3]) for i in range(4)]
        self._torque_max_f = [float(v) for v in self.torque_max_nm]

    def allocate(self, thrust_n: float, torque_frd_nm: np.ndarray) -> tuple[np.ndarray, bool]:
        """Per-rotor thrust (N, within 0..Tmax) for a collective and torques; returns (thrusts, saturated)."""
        tmax = self.thrust_max_n
        tx, ty, tz = (float(v) if math.isfinite(v) else 0.0 for v in torque_frd_nm)
        thrust_n = float(thrust_n) if math.isfinite(thrust_n) else 0.0
        sat = False
        c = min(max(thrust_n, 0.0), 4.0 * tmax) / 4.0
        d_rp = [bl * tx + bm * ty for bl, bm in self._cols_lm]
        lo_d, hi_d = min(d_rp), max(d_rp)
        spread = hi_d - lo_d
        if spread > tmax:
            k = tmax / spread
            d_rp = [d * k for d in d_rp]
            lo_d, hi_d = lo_d * k, hi_d * k
            sat = True
        lo, hi = -lo_d, tmax - hi_d
        if c < lo or c > hi:
            c = min(max(c, lo), hi)
            sat = True
        base = [c + d for d in d_rp]
        d_y = [bn * tz for bn in self._col_n]
        s = 1.0
        for b, dy in zip(base, d_y):
            if dy > 1e-12:
                s = min(s, (tmax - b) / dy)
            elif dy < -1e-12:
                s = min(s, b / -dy)
        s = max(s, 0.0)
        if s < 1.0:
            sat = True
        t = np.array([min(max(b + s * dy, 0.0), tmax) for b, dy in zip(base, d_y)])
        return t, sat

    def motor_commands(self, rotor_thrust_n: np.ndarray) -> np.ndarray:
        """Motor command 0..1 that yields each thrust in steady state: sqrt(t / Tmax)."""
        tm = self.thrust_max_n
        return np.array([math.sqrt(min(max(float(t) / tm, 0.0), 1.0)) if t == t else 0.0 for t in rotor_thrust_n])

    def mix_normalised(self, thrust_norm: float, torque_norm: np.ndarray) -> tuple[np.ndarray, bool]:
        """PX4-normalised inputs (collective 0..1 of 4*Tmax, torques in [-1, 1]) -> (motor commands, saturated)."""
        tm = self._torque_max_f
        t, sat = self.allocate(thrust_norm * self.collective_max_n,
                               [float(torque_norm[i]) * tm[i] for i in range(3)])
        return self.motor_commands(t), sat
