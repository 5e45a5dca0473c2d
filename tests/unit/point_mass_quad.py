"""A small quadrotor model for closed-loop unit tests of the controllers (not the SITL).

Translational dynamics of eq. (19) without drag, world NED: ``a = g e3 - g (T / h_true) z_b``; the thrust axis
``z_b`` follows the commanded one with a first-order lag (``tau_att_s``, the autopilot's attitude loop), the yaw is
taken as commanded. Thrust is linear in the command with the true hover thrust ``h_true``. Integrated with
semi-implicit Euler at ``dt_s``.
"""

from __future__ import annotations

import math

import numpy as np

from companion.frames import quaternion_from_matrix, matrix_from_quaternion

G = 9.80665


class PointMassQuad:
    def __init__(self, pos_ned_m, h_true: float = 0.5, tau_att_s: float = 0.08) -> None:
        self.p = np.array(pos_ned_m, dtype=float)
        self.v = np.zeros(3)
        self.R = np.eye(3)
        self.h_true = h_true
        self.tau = tau_att_s
        self.thrust = h_true
        self.f_body_z = -G

    @property
    def q_wxyz(self) -> np.ndarray:
        return quaternion_from_matrix(self.R)

    def step(self, q_sp_wxyz: np.ndarray, thrust_norm: float, dt_s: float) -> None:
        R_sp = matrix_from_quaternion(q_sp_wxyz)
        alpha = 1.0 - math.exp(-dt_s / self.tau)
        z = self.R[:, 2] + alpha * (R_sp[:, 2] - self.R[:, 2])
        z /= np.linalg.norm(z)
        x_c = R_sp[:, 0]
        y = np.cross(z, x_c)
        y /= np.linalg.norm(y)
        self.R = np.column_stack([np.cross(y, z), y, z])
        self.thrust = thrust_norm
        acc_thrust = G * thrust_norm / self.h_true
        a = np.array([0.0, 0.0, G]) - acc_thrust * self.R[:, 2]
        self.f_body_z = -acc_thrust  # accelerometer body z (specific force)
        self.v = self.v + a * dt_s
        self.p = self.p + self.v * dt_s
