"""Closed-form single-segment cubic (paper eqs. 14-16) and cubic evaluation helpers.

A cubic ``r(t) = sum_i c_i (t - t0)^i`` (eq. 14) is stored as a coefficient array ``c`` of shape ``(4, D)``
(row i = ``c_i``, one column per axis, world NED, metres and seconds). Its derivatives are eqs. (15)-(16).
"""

from __future__ import annotations

import numpy as np


def hermite_cubic(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, T: float) -> np.ndarray:
    """Coefficients ``(4, D)`` of the unique cubic with ``r(0)=p0, r'(0)=v0, r(T)=p1, r'(T)=v1``.

    This is also the minimiser of eq. (13) over one segment with position and velocity fixed at both ends
    (four conditions fix all four coefficients), so it is the known answer the QP must reproduce.
    Units: m, m/s, s. Raises ``ValueError`` for a non-positive or non-finite duration.
    """
    if not np.isfinite(T) or T <= 0.0:
        raise ValueError(f"segment duration must be a positive finite number of seconds, got {T!r}")
    p0, v0, p1, v1 = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (p0, v0, p1, v1))
    dp = p1 - p0
    c2 = (3.0 * dp - (2.0 * v0 + v1) * T) / T**2
    c3 = (-2.0 * dp + (v0 + v1) * T) / T**3
    return np.stack([p0, v0, c2, c3])


def cubic_eval(c: np.ndarray, tau: np.ndarray | float, order: int = 0) -> np.ndarray:
    """Value (order 0, eq. 14), velocity (1, eq. 15), acceleration (2, eq. 16) or jerk (3) at ``tau = t - t0``.

    ``c``: ``(4, D)``; ``tau``: scalar or ``(K,)`` seconds. Returns ``(D,)`` or ``(K, D)``.
    """
    tau_arr = np.asarray(tau, dtype=float)
    s = np.atleast_1d(tau_arr)[:, None]
    if order == 0:
        out = c[0] + s * (c[1] + s * (c[2] + s * c[3]))
    elif order == 1:
        out = c[1] + s * (2.0 * c[2] + s * 3.0 * c[3])
    elif order == 2:
        out = 2.0 * c[2] + 6.0 * c[3] * s
    elif order == 3:
        out = np.broadcast_to(6.0 * c[3], (s.shape[0], c.shape[1])).copy()
    else:
        raise ValueError(f"order must be 0..3, got {order}")
    return out[0] if tau_arr.ndim == 0 else out


def accel_cost(c: np.ndarray, T: float) -> float:
    """Eq. (13) for one cubic: ``int_0^T ||2 c2 + 6 c3 t||^2 dt = sum_axes 4 c2^2 T + 12 c2 c3 T^2 + 12 c3^2 T^3``."""
    c2, c3 = c[2], c[3]
    return float(np.sum(4.0 * c2**2 * T + 12.0 * c2 * c3 * T**2 + 12.0 * c3**2 * T**3))
