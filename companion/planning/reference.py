"""A piecewise-cubic trajectory, its sampled reference (position, velocity, acceleration, jerk) and Frenet frame.

World frame: local NED about home, metres, seconds. A :class:`Trajectory` holds ``N`` cubic segments in the form
of eq. (14); segment ``k`` runs from ``t_knots_s[k]`` to ``t_knots_s[k+1]`` with coefficients ``coeffs[k]``
(shape ``(4, 3)``). Outside ``[t_knots_s[0], t_knots_s[-1]]`` the reference holds the end point with zero velocity
(start: the first point, end: the goal), so a follower can be stepped past the end without extrapolating.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

from companion.frames import cross3
from companion.planning.cubic import cubic_eval


@dataclass(frozen=True)
class Trajectory:
    """Piecewise cubic (eq. 14) in world NED. ``t_knots_s``: ``(N+1,)`` increasing; ``coeffs``: ``(N, 4, 3)``."""

    t_knots_s: np.ndarray
    coeffs: np.ndarray

    @property
    def n_segments(self) -> int:
        return int(self.coeffs.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_knots_s[-1] - self.t_knots_s[0])

    @property
    def segment_times_s(self) -> np.ndarray:
        return np.diff(self.t_knots_s)


@dataclass(frozen=True)
class Reference:
    """One sample of the desired path (world NED): position m, velocity m/s, acceleration m/s^2, jerk m/s^3."""

    t_s: float
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    acc_ned_mps2: np.ndarray
    jerk_ned_mps3: np.ndarray


def sample(traj: Trajectory, t_s: float) -> Reference:
    """Sample the trajectory at time ``t_s`` (same clock as ``t_knots_s``); held at the ends (see module doc)."""
    t0, tf = float(traj.t_knots_s[0]), float(traj.t_knots_s[-1])
    if not np.isfinite(t_s):
        raise ValueError(f"sample time must be finite, got {t_s!r}")
    if t_s <= t0 or t_s >= tf:
        k, tau = (0, 0.0) if t_s <= t0 else (traj.n_segments - 1, float(traj.segment_times_s[-1]))
        p = cubic_eval(traj.coeffs[k], tau, 0)
        z = np.zeros(3)
        return Reference(float(t_s), p, z, z.copy(), z.copy())
    k = int(np.searchsorted(traj.t_knots_s, t_s, side="right") - 1)
    k = min(max(k, 0), traj.n_segments - 1)
    tau = float(t_s - traj.t_knots_s[k])
    c = traj.coeffs[k]
    return Reference(
        float(t_s), cubic_eval(c, tau, 0), cubic_eval(c, tau, 1), cubic_eval(c, tau, 2), cubic_eval(c, tau, 3)
    )


def sample_many(traj: Trajectory, t_s: np.ndarray, order: int) -> np.ndarray:
    """Vectorised derivative ``order`` (0..3) at times ``t_s`` ``(K,)`` inside the trajectory; returns ``(K, 3)``."""
    t = np.clip(np.asarray(t_s, dtype=float), traj.t_knots_s[0], traj.t_knots_s[-1])
    k = np.clip(np.searchsorted(traj.t_knots_s, t, side="right") - 1, 0, traj.n_segments - 1)
    tau = t - traj.t_knots_s[k]
    out = np.empty((t.shape[0], 3))
    for seg in np.unique(k):
        m = k == seg
        out[m] = cubic_eval(traj.coeffs[seg], tau[m], order)
    return out


def frenet_frame(
    vel_ned_mps: np.ndarray,
    acc_ned_mps2: np.ndarray,
    fallback_tnb: np.ndarray | None = None,
    min_speed_mps: float = 0.3,
    min_curvature_acc_mps2: float = 1e-3,
) -> np.ndarray:
    """Frenet frame of the path as a ``(3, 3)`` array with rows tangent, normal, binormal (world NED, unit, right-handed).

    ``T = v/|v|``, ``B = (v x a)/|v x a|``, ``N = B x T``. Where it is undefined the frame degrades gracefully:
    speed below ``min_speed_mps`` returns ``fallback_tnb`` (e.g. the last frame) or, without one, the world axes
    (north, east, down); on a straight stretch (``|a_perp| < min_curvature_acc_mps2``) ``N`` is taken as the part of
    ``fallback``'s normal (or of world down, or north for a vertical tangent) perpendicular to ``T``.
    Plain-float arithmetic: the controller calls this every step.
    """
    vx, vy, vz = float(vel_ned_mps[0]), float(vel_ned_mps[1]), float(vel_ned_mps[2])
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    if not math.isfinite(speed) or speed < min_speed_mps:
        return np.eye(3) if fallback_tnb is None else np.array(fallback_tnb, dtype=float)
    t = (vx / speed, vy / speed, vz / speed)
    ax, ay, az = float(acc_ned_mps2[0]), float(acc_ned_mps2[1]), float(acc_ned_mps2[2])
    at = ax * t[0] + ay * t[1] + az * t[2]
    px, py, pz = ax - at * t[0], ay - at * t[1], az - at * t[2]
    npp = math.sqrt(px * px + py * py + pz * pz)
    n = None
    if npp >= min_curvature_acc_mps2 and math.isfinite(npp):
        n = (px / npp, py / npp, pz / npp)
    else:
        cands = [] if fallback_tnb is None else [tuple(float(c) for c in fallback_tnb[1])]
        for cx, cy, cz in cands + [(0.0, 0.0, 1.0), (1.0, 0.0, 0.0)]:
            ct = cx * t[0] + cy * t[1] + cz * t[2]
            qx, qy, qz = cx - ct * t[0], cy - ct * t[1], cz - ct * t[2]
            nq = math.sqrt(qx * qx + qy * qy + qz * qz)
            if nq > 0.1:
                n = (qx / nq, qy / nq, qz / nq)
                break
    b = cross3(t, n)
    return np.array([t, n, b])
