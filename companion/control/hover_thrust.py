"""Online hover-thrust estimate: a one-state Kalman filter (in the manner of PX4's mc_hover_thrust_estimator).

State ``x`` = hover thrust ``h`` (normalised 0..1, the command that balances gravity). Measurement: the body-z
specific force ``f_z`` (m/s^2, FRD; an accelerometer reads ``-g`` in hover) produced by the normalised collective
``T`` that was applied: ``f_z = -g T / h`` (thrust linear in the command). Linearised: ``H = g T / h^2``.
Process: random walk, ``Q = (process_std)^2 dt``. Innovations beyond ``gate_sigma`` are rejected (transients,
ground contact).
"""

from __future__ import annotations

import math

import numpy as np

from companion.control.attitude import G_MPS2
from companion.frames import matrix_from_quaternion


def specific_force_z_frd(acc_ned_mps2: np.ndarray, q_wxyz: np.ndarray) -> float:
    """Body-z specific force (m/s^2) from a world NED acceleration and the attitude: ``e3 . R^T (a - g e3)``."""
    R = matrix_from_quaternion(q_wxyz)
    f_ned = np.asarray(acc_ned_mps2, dtype=float) - np.array([0.0, 0.0, G_MPS2])
    return float(R[:, 2] @ f_ned)


class HoverThrustEstimator:
    """``x``: hover thrust; ``P``: its variance. filterpy naming (x, P, Q, R)."""

    def __init__(self, hover_thrust: float, initial_std: float, process_std_per_sqrt_s: float,
                 accel_std_mps2: float, gate_sigma: float, h_min: float, h_max: float,
                 min_thrust_for_update: float) -> None:
        self.x = float(hover_thrust)
        self.P = initial_std**2
        self.q_rate = process_std_per_sqrt_s**2
        self.R = accel_std_mps2**2
        self.gate_sigma = gate_sigma
        self.h_min, self.h_max = h_min, h_max
        self.min_thrust = min_thrust_for_update
        self.clamped = False
        self.rejected = 0
        self.accepted = 0

    @classmethod
    def from_config(cls, hover_thrust: float, cfg) -> "HoverThrustEstimator":
        """From ``control.hover_thrust`` and a :class:`HoverThrustEstimatorConfig`."""
        return cls(hover_thrust, cfg.initial_std, cfg.process_std_per_sqrt_s, cfg.accel_std_mps2, cfg.gate_sigma,
                   cfg.min, cfg.max, cfg.min_thrust_for_update)

    def update(self, thrust_norm: float, specific_force_z_frd_mps2: float, dt_s: float) -> float:
        """Predict over ``dt_s`` and correct with one measurement; returns the estimate. Non-finite input is ignored."""
        if not (math.isfinite(thrust_norm) and math.isfinite(specific_force_z_frd_mps2) and math.isfinite(dt_s)) \
                or dt_s <= 0.0:
            return self.x
        self.P += self.q_rate * dt_s
        if thrust_norm < self.min_thrust:
            return self.x
        z_pred = -G_MPS2 * thrust_norm / self.x
        H = G_MPS2 * thrust_norm / self.x**2
        y = specific_force_z_frd_mps2 - z_pred
        S = H * self.P * H + self.R
        if y * y > self.gate_sigma**2 * S:
            self.rejected += 1
            return self.x
        K = self.P * H / S
        self.x += K * y
        self.P = (1.0 - K * H) * self.P
        self.accepted += 1
        self.clamped = not (self.h_min <= self.x <= self.h_max)
        self.x = min(max(self.x, self.h_min), self.h_max)
        return self.x


def make_hover_thrust_estimator(cfg) -> HoverThrustEstimator | None:
    """From a whole :class:`ControlConfigFile`: the estimator when ``control.use_hover_thrust_estimate``, else None."""
    if not cfg.control.use_hover_thrust_estimate:
        return None
    return HoverThrustEstimator.from_config(cfg.control.hover_thrust, cfg.hover_thrust_estimator)
