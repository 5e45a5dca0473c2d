"""EKF localisation of one target point (paper section III "EKF Localization Module").

State ``x`` = the target point in the camera frame (m, camera = body FRD, Remark 1).
Process, eq. (12): ``dx/dt = -Omega x - v_c`` with ``Omega = skew(omega)`` from the gyro (rad/s, FRD) and
``v_c = R^T v_ned`` the vehicle velocity from GPS rotated into the body frame (the target is stationary).
Discretised exactly for ``omega`` and ``v_c`` constant over ``dt``: ``x' = F x + B v_c`` with
``F = exp(-Omega dt)`` (Rodrigues) and ``B = -int_0^dt exp(-Omega s) ds``.
Measurement, eq. (4): ``z = (u, v) = (cx + f y/x, cy + f z/x)`` (px). Jacobians are analytic.
Initialised from depth-from-height along the pixel ray; Mahalanobis gating of outliers; world-frame output.

Parallax gate. Depth along the pixel ray is observable only through parallax: motion across the line of sight.
Flying at the target head-on (the mission's approach) a plain EKF still moves the depth at every update, driven
by noise (the lateral error of the estimate tilts the linearised eq. 4; the GPS velocity noise enters the
Jacobian), and drifts: measured +10..+20 m over a 15 s head-on approach from 50 m with 1 px, 0.03 m/s noise.
Before each update the correlation between the along-ray component and the cross-ray components of ``P`` is
scaled by ``w = clip((|v_perp| - parallax_min_mps) / (parallax_full_mps - parallax_min_mps), 0, 1)``, with
``v_perp`` the camera velocity across the estimated ray. Since ``H`` is blind along the ray (``H x = 0``), with
``w = 0`` the update leaves the depth alone; with ``w = 1`` it is the plain EKF. Scaling the cross-covariance
keeps ``P`` positive semi-definite (a convex combination of ``P`` and its block-diagonal part).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from companion.estimation.camera_model import PinholeCamera
from companion.frames import skew
from configs.perception import EkfConfig


def process_matrices(omega_frd_radps: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (12) discretised: ``(F, B)`` with ``x' = F x + B v_c``; ``F = exp(-Omega dt)``,
    ``B = -int_0^dt exp(-Omega s) ds`` (closed forms of Rodrigues; dimensionless, s)."""
    w = np.asarray(omega_frd_radps, dtype=float).reshape(3)
    W = skew(w)
    W2 = W @ W
    th = float(np.linalg.norm(w))
    I = np.eye(3)
    a = th * dt_s
    if a < 1e-6:
        F = I - W * dt_s + 0.5 * W2 * dt_s * dt_s
        G = I * dt_s - 0.5 * W * dt_s * dt_s + W2 * dt_s ** 3 / 6.0
    else:
        s, c = math.sin(a), math.cos(a)
        # exp(-W t) = I - sin(th t)/th W + (1 - cos(th t))/th^2 W^2
        F = I - (s / th) * W + ((1.0 - c) / th ** 2) * W2
        # int_0^dt exp(-W s) ds = dt I - (1 - cos a)/th^2 W + (dt - sin a / th)/th^2 W^2
        G = dt_s * I - ((1.0 - c) / th ** 2) * W + ((dt_s - s / th) / th ** 2) * W2
    return F, -G


def process_model(x_c_m: np.ndarray, omega_frd_radps: np.ndarray, v_c_mps: np.ndarray, dt_s: float) -> np.ndarray:
    """Eq. (12) over ``dt_s``: the predicted point in the camera frame (m). Its Jacobian d x'/d x is ``F``."""
    F, B = process_matrices(omega_frd_radps, dt_s)
    return F @ np.asarray(x_c_m, dtype=float).reshape(3) + B @ np.asarray(v_c_mps, dtype=float).reshape(3)


def measurement_model(x_c_m: np.ndarray, cam: PinholeCamera) -> np.ndarray:
    """Eq. (4): ``h(x) = (u, v)`` as a (2, 1) column (px)."""
    x, y, z = (float(a) for a in np.asarray(x_c_m, dtype=float).reshape(3))
    return np.array([[cam.cx + cam.fx * y / x], [cam.cy + cam.fy * z / x]])


def measurement_jacobian(x_c_m: np.ndarray, cam: PinholeCamera) -> np.ndarray:
    """``H = dh/dx`` of eq. (4), analytic, 2x3 (px/m)."""
    return cam.project_jacobian(x_c_m)


@dataclass(frozen=True)
class EkfStatus:
    """What one predict/update did. ``reason``: ok, gated, nan_pixel, not_initialised, singular, reset_*, ..."""

    updated: bool
    gated: bool
    reset: bool
    mahalanobis2: float
    reason: str


def _is_spd(P: np.ndarray) -> bool:
    if not np.all(np.isfinite(P)):
        return False
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return False
    return True


class TargetEKF:
    """filterpy ``ExtendedKalmanFilter`` on the target point in the camera frame (eqs. 4, 12).

    Never raises in the loop and never outputs NaN: bad input is gated, a broken filter resets itself
    (``initialised`` becomes False) and the caller re-initialises from depth-from-height.
    """

    def __init__(self, cam: PinholeCamera, cfg: EkfConfig) -> None:
        self.cam = cam
        self.cfg = cfg
        self.kf = ExtendedKalmanFilter(dim_x=3, dim_z=2, dim_u=3)
        self.kf.R = np.eye(2) * cfg.pixel_sigma_px ** 2
        self.initialised = False
        self.n_gated = 0
        self.last_reason = "not_initialised"
        self._v_c = np.zeros(3)
        self.parallax_weight = 0.0

    # ------------------------------------------------------------------ state
    @property
    def x_c_m(self) -> np.ndarray:
        """Target point in the camera frame (m), shape (3,)."""
        return self.kf.x.reshape(3).copy()

    @property
    def P_c(self) -> np.ndarray:
        """Its covariance (m^2), 3x3."""
        return self.kf.P.copy()

    def world(self, pos_ned_m: np.ndarray, R_body_to_ned: np.ndarray,
              P_pos_ned: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """World-frame output (inverse of eq. 3): ``p_w = pos + R x_c`` (m) and ``P_w = R P R^T (+ P_pos)`` (m^2)."""
        R = np.asarray(R_body_to_ned, dtype=float)
        p_w = np.asarray(pos_ned_m, dtype=float).reshape(3) + R @ self.kf.x.reshape(3)
        P_w = R @ self.kf.P @ R.T
        if P_pos_ned is not None:
            P_w = P_w + np.asarray(P_pos_ned, dtype=float)
        return p_w, P_w

    def reset(self, reason: str) -> None:
        """Forget the estimate; the next :meth:`initialise` starts again."""
        self.initialised = False
        self.n_gated = 0
        self.last_reason = reason
        self.kf.x = np.zeros((3, 1))
        self.kf.P = np.eye(3)

    def initialise(self, uv_px: np.ndarray, depth_m: float, depth_sigma_m: float | None = None) -> bool:
        """Start on the pixel ray at longitudinal depth ``x_c = depth_m`` (depth-from-height, eq. 4).

        ``P0`` = ``depth_sigma_m^2`` along the ray (the depth measurement's own std, m; where it is not given or not
        finite, ``(depth_sigma_rel*depth)^2``) + ``(pixel_sigma*depth/f)^2`` across it.
        Returns False (and stays uninitialised) for a NaN pixel or a depth outside [min_depth_m, max_depth_m].
        """
        uv = np.asarray(uv_px, dtype=float).reshape(-1)
        c = self.cfg
        if uv.size != 2 or not np.all(np.isfinite(uv)) or not math.isfinite(depth_m) \
                or not (c.min_depth_m <= depth_m <= c.max_depth_m):
            self.last_reason = "bad_init"
            return False
        ray = self.cam.ray(uv)
        self.kf.x = (ray * depth_m).reshape(3, 1)
        known = depth_sigma_m is not None and math.isfinite(depth_sigma_m) and depth_sigma_m > 0.0
        sd = float(depth_sigma_m) if known else c.depth_sigma_rel * depth_m
        sl_y = c.pixel_sigma_px * depth_m / self.cam.fx
        sl_z = c.pixel_sigma_px * depth_m / self.cam.fy
        self.kf.P = sd * sd * np.outer(ray, ray) + np.diag([0.0, sl_y * sl_y, sl_z * sl_z])
        self.initialised = True
        self.n_gated = 0
        self.last_reason = "initialised"
        return True

    # ------------------------------------------------------------------ filter
    def predict(self, dt_s: float, omega_frd_radps: np.ndarray, v_ned_mps: np.ndarray,
                R_body_to_ned: np.ndarray) -> EkfStatus:
        """Eq. (12) over ``dt_s`` with the gyro rate and the GPS velocity rotated into the body (``R^T v``)."""
        if not self.initialised:
            return EkfStatus(False, False, False, math.nan, "not_initialised")
        c = self.cfg
        w = np.asarray(omega_frd_radps, dtype=float).reshape(3)
        R = np.asarray(R_body_to_ned, dtype=float)
        v_ned = np.asarray(v_ned_mps, dtype=float).reshape(3)
        if not (math.isfinite(dt_s) and np.all(np.isfinite(w)) and np.all(np.isfinite(v_ned)) and np.all(np.isfinite(R))):
            return EkfStatus(False, False, False, math.nan, "bad_input")
        if dt_s <= 0.0:
            return EkfStatus(False, False, False, math.nan, "no_time")
        if dt_s > c.max_gap_s:
            self.reset("reset_gap")
            return EkfStatus(False, False, True, math.nan, "reset_gap")
        v_c = R.T @ v_ned
        self._v_c = v_c
        n = max(1, int(math.ceil(dt_s / c.max_dt_s)))
        h = dt_s / n
        F, B = process_matrices(w, h)
        kf = self.kf
        kf.F, kf.B = F, B
        qv = (c.velocity_sigma_mps * h) ** 2 + 1e-12
        qw = (c.gyro_sigma_radps * h) ** 2
        for _ in range(n):
            # velocity error: isotropic; gyro error d_omega moves x by (x cross d_omega) dt: across the ray only
            X = skew(kf.x)
            kf.Q = qv * np.eye(3) + qw * (X @ X.T)
            kf.predict(u=v_c.reshape(3, 1))
        return self._check("predicted")

    def update(self, uv_px: np.ndarray) -> EkfStatus:
        """Eq. (4) update with the tracker's filtered box centre; Mahalanobis-gated (chi2 ``gate_chi2``, 2 dof)."""
        if not self.initialised:
            return EkfStatus(False, False, False, math.nan, "not_initialised")
        z = np.asarray(uv_px, dtype=float).reshape(-1)
        if z.size != 2 or not np.all(np.isfinite(z)):
            return EkfStatus(False, True, False, math.nan, "nan_pixel")
        kf, cam = self.kf, self.cam
        x = kf.x
        H = measurement_jacobian(x, cam)
        S = H @ kf.P @ H.T + kf.R
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        if not (math.isfinite(det) and det > 1e-12):
            self.reset("reset_singular")
            return EkfStatus(False, False, True, math.nan, "reset_singular")
        y = z.reshape(2, 1) - measurement_model(x, cam)
        Si = np.array([[S[1, 1], -S[0, 1]], [-S[1, 0], S[0, 0]]]) / det
        d2 = float((y.T @ Si @ y)[0, 0])
        if not math.isfinite(d2) or d2 > self.cfg.gate_chi2:
            self.n_gated += 1
            if self.n_gated >= self.cfg.reset_after_gated:
                self.reset("reset_gated")
                return EkfStatus(False, True, True, d2, "reset_gated")
            return EkfStatus(False, True, False, d2, "gated")
        self.n_gated = 0
        self._parallax_gate()
        try:
            kf.update(z.reshape(2, 1), measurement_jacobian, measurement_model, args=(cam,), hx_args=(cam,))
        except (np.linalg.LinAlgError, ValueError, ZeroDivisionError):
            self.reset("reset_singular")
            return EkfStatus(False, False, True, d2, "reset_singular")
        st = self._check("ok")
        return EkfStatus(not st.reset, False, st.reset, d2, st.reason)

    def _parallax_gate(self) -> None:
        """Scale the along-ray / cross-ray correlation of ``P`` by the parallax weight (module docstring)."""
        c, kf = self.cfg, self.kf
        x = kf.x.reshape(3)
        r = x / np.linalg.norm(x)
        v_perp = float(np.linalg.norm(self._v_c - (self._v_c @ r) * r))
        span = max(c.parallax_full_mps - c.parallax_min_mps, 1e-9)
        w = min(1.0, max(0.0, (v_perp - c.parallax_min_mps) / span))
        self.parallax_weight = w
        if w >= 1.0:
            return
        a = np.array([0.0, 0.0, 1.0]) if abs(r[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(r, a)
        e1 /= np.linalg.norm(e1)
        T = np.column_stack([r, e1, np.cross(r, e1)])  # ray-aligned orthonormal basis
        Pr = T.T @ kf.P @ T
        Pr[0, 1:] *= w
        Pr[1:, 0] *= w
        kf.P = T @ Pr @ T.T

    def update_longitudinal(self, x_c_m: float, sigma_m: float) -> EkfStatus:
        """A depth-from-height measurement (eq. 4) of the same point: ``x_c`` (m, the camera frame's longitudinal
        coordinate) with standard deviation ``sigma_m``; a linear Kalman update ``H = [1, 0, 0]`` (no gate: the
        caller checks it against its own). Ignored (status ``bad_input``) when not finite or not positive."""
        if not self.initialised:
            return EkfStatus(False, False, False, math.nan, "not_initialised")
        if not (math.isfinite(x_c_m) and math.isfinite(sigma_m) and x_c_m > 0.0 and sigma_m > 0.0):
            return EkfStatus(False, False, False, math.nan, "bad_input")
        kf = self.kf
        H = np.array([[1.0, 0.0, 0.0]])
        S = float((H @ kf.P @ H.T)[0, 0]) + sigma_m * sigma_m
        K = (kf.P @ H.T) / S
        kf.x = kf.x + K * (x_c_m - float(kf.x[0, 0]))
        I_KH = np.eye(3) - K @ H
        kf.P = I_KH @ kf.P @ I_KH.T + (K * sigma_m * sigma_m) @ K.T  # Joseph form
        st = self._check("depth_update")
        return EkfStatus(not st.reset, False, st.reset, math.nan, st.reason)

    def step(self, dt_s: float, omega_frd_radps: np.ndarray, v_ned_mps: np.ndarray, R_body_to_ned: np.ndarray,
             uv_px: np.ndarray | None) -> EkfStatus:
        """Predict then (if a pixel is given) update: one filter cycle per camera frame."""
        st = self.predict(dt_s, omega_frd_radps, v_ned_mps, R_body_to_ned)
        if st.reset or uv_px is None or not self.initialised:
            return st
        return self.update(uv_px)

    def _check(self, reason: str) -> EkfStatus:
        """Reset on a non-finite state, a depth out of range or a covariance that is not SPD (never NaN out)."""
        kf = self.kf
        kf.P = 0.5 * (kf.P + kf.P.T)
        x0 = float(kf.x[0, 0])
        if not np.all(np.isfinite(kf.x)) or not _is_spd(kf.P):
            self.reset("reset_singular")
            return EkfStatus(False, False, True, math.nan, "reset_singular")
        if not (self.cfg.min_depth_m <= x0 <= self.cfg.max_depth_m):
            self.reset("reset_depth")
            return EkfStatus(False, False, True, math.nan, "reset_depth")
        self.last_reason = reason
        return EkfStatus(False, False, False, math.nan, reason)
