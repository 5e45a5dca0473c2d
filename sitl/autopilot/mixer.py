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
        self._rows_lmn = tuple(tuple(float(v) for v in self.B[i]) for i in (1, 2, 3))
        self._inv_tmax = 1.0 / self.thrust_max_n

    def allocate(self, thrust_n: float, torque_frd_nm: np.ndarray) -> tuple[np.ndarray, bool]:
        """Per-rotor thrust (N, within 0..Tmax) for a collective and torques; returns (thrusts, saturated)."""
        tx, ty, tz = (float(v) if math.isfinite(v) else 0.0 for v in torque_frd_nm)
        thrust_n = float(thrust_n) if math.isfinite(thrust_n) else 0.0
        t, sat = self._allocate_f(thrust_n, tx, ty, tz)
        return np.array(t), sat

    def _allocate_f(self, thrust_n: float, tx: float, ty: float, tz: float) -> tuple[list[float], bool]:
        """:meth:`allocate` on finite floats, returning a list (unrolled: this runs at the rate-loop rate)."""
        tmax = self.thrust_max_n
        sat = False
        c = thrust_n * 0.25
        c = 0.0 if c < 0.0 else (tmax if c > tmax else c)
        (l0, m0), (l1, m1), (l2, m2), (l3, m3) = self._cols_lm
        d0, d1, d2, d3 = l0 * tx + m0 * ty, l1 * tx + m1 * ty, l2 * tx + m2 * ty, l3 * tx + m3 * ty
        lo_d = min(d0, d1, d2, d3)
        hi_d = max(d0, d1, d2, d3)
        spread = hi_d - lo_d
        if spread > tmax:
            k = tmax / spread
            d0, d1, d2, d3 = d0 * k, d1 * k, d2 * k, d3 * k
            lo_d, hi_d = lo_d * k, hi_d * k
            sat = True
        lo, hi = -lo_d, tmax - hi_d
        if c < lo:
            c, sat = lo, True
        elif c > hi:
            c, sat = hi, True
        b0, b1, b2, b3 = c + d0, c + d1, c + d2, c + d3
        n0, n1, n2, n3 = self._col_n
        y0, y1, y2, y3 = n0 * tz, n1 * tz, n2 * tz, n3 * tz
        s = 1.0
        for b, dy in ((b0, y0), (b1, y1), (b2, y2), (b3, y3)):
            if dy > 1e-12:
                r = (tmax - b) / dy
                if r < s:
                    s = r
            elif dy < -1e-12:
                r = b / -dy
                if r < s:
                    s = r
        if s < 1.0:
            sat = True
            if s < 0.0:
                s = 0.0
        out = []
        for v in (b0 + s * y0, b1 + s * y1, b2 + s * y2, b3 + s * y3):
            out.append(0.0 if v < 0.0 else (tmax if v > tmax else v))
        return out, sat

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

    def mix_normalised_f(self, thrust_norm: float, tx: float, ty: float,
                         tz: float) -> tuple[list[float], tuple[float, float, float], bool]:
        """:meth:`mix_normalised` on finite floats: (motor commands, the normalised torques the rotors deliver,
        saturated). The delivered torques tell the rate loop which directions the mixer cut (anti-windup)."""
        tm = self._torque_max_f
        t, sat = self._allocate_f(thrust_norm * self.collective_max_n, tx * tm[0], ty * tm[1], tz * tm[2])
        inv = self._inv_tmax
        cmd = [math.sqrt(ti * inv) for ti in t]  # 0 <= t <= Tmax
        if not sat:
            return cmd, (tx, ty, tz), False
        bl, bm, bn = self._rows_lmn
        got = (sum(b * ti for b, ti in zip(bl, t)) / tm[0], sum(b * ti for b, ti in zip(bm, t)) / tm[1],
               sum(b * ti for b, ti in zip(bn, t)) / tm[2])
        return cmd, got, True
