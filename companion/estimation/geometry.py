"""The paper's geometry (section III.C): yaw to the target (eqs. 2-6), lambda and visual servoing (eqs. 9-11),
depth from height (eq. 4 solved for x_c).

Frames: world local NED (m), body FRD = camera frame (Remark 1), ``R`` maps body to world, ``q_wxyz`` body->NED.
Pixels: ``u`` right, ``v`` down, principal point ``(cx, cy)``, focal length ``f`` (px).
"""

from __future__ import annotations

import math

import numpy as np


def yaw_to_target(pos_ned_m: np.ndarray, target_ned_m: np.ndarray) -> float:
    """Eq. (2): heading (rad, from north towards east) that faces the target from the vehicle; atan2 form."""
    d = np.asarray(target_ned_m, dtype=float)[:2] - np.asarray(pos_ned_m, dtype=float)[:2]
    return math.atan2(float(d[1]), float(d[0]))


def camera_from_world(p_ned_m: np.ndarray, pos_ned_m: np.ndarray, R_body_to_ned: np.ndarray) -> np.ndarray:
    """Eq. (3): world point(s) ``(..., 3)`` -> camera frame, ``x_c = R^T (p_w - pos_w)`` (m)."""
    d = np.asarray(p_ned_m, dtype=float) - np.asarray(pos_ned_m, dtype=float)
    return d @ np.asarray(R_body_to_ned, dtype=float)


def world_from_camera(p_c_m: np.ndarray, pos_ned_m: np.ndarray, R_body_to_ned: np.ndarray) -> np.ndarray:
    """Inverse of eq. (3): camera-frame point(s) ``(..., 3)`` -> world NED, ``p_w = pos_w + R x_c`` (m)."""
    return np.asarray(p_c_m, dtype=float) @ np.asarray(R_body_to_ned, dtype=float).T + np.asarray(pos_ned_m, float)


def lateral_from_pixel(u_px: float, x_c_m: float, cx_px: float, f_px: float) -> float:
    """Eq. (5): ``y_c = (u - u0) x_c / f`` (m)."""
    return (u_px - cx_px) * x_c_m / f_px


def yaw_offset_from_pixel(u_px: float, cx_px: float, f_px: float) -> float:
    """Eq. (6): yaw change (rad, positive = turn right/east of the current heading) that centres column ``u``.

    At the calibrated pose (R = I, yaw 0) this is the desired yaw itself; in general add it to the current yaw.
    """
    return math.atan((u_px - cx_px) / f_px)




def lambda_from_step(y_p_px: float, dz_des_m: float) -> float:
    """Eq. (9): ``lambda = (y_p - v0) / dz_des`` given the pixel error and the altitude change that cancels it.

    With a level camera ``lambda = f / x_c`` (px/m, positive): a point ``e`` px above the centre row is reached by
    ``dz = e / lambda`` (NED, negative = climb). Here ``y_p_px`` is already the error ``y_p - v0``.
    """
    if abs(dz_des_m) < 1e-9:
        raise ValueError("dz_des_m must be non-zero")
    return y_p_px / dz_des_m


def servo_setpoint_z(z_ned_m: float, y_p_px: float, cy_px: float, lam_px_per_m: float,
                     max_step_m: float) -> float:
    """Eq. (11): ``z_des = z_w + (y_p - v0) / lambda``, the step bounded to ``max_step_m`` (safety).

    A non-finite or non-positive lambda, or a non-finite pixel, holds the current altitude.
    """
    if not (math.isfinite(lam_px_per_m) and lam_px_per_m > 0.0 and math.isfinite(y_p_px) and math.isfinite(z_ned_m)):
        return z_ned_m
    step = (y_p_px - cy_px) / lam_px_per_m
    return z_ned_m + max(-max_step_m, min(max_step_m, step))


class LambdaEstimator:
    """Data-driven lambda, eqs. (9)-(10): stack consecutive differences of the predicted blade-tip row ``y_p`` and
    of the altitude ``z_w`` (NED) while stepping vertically; ``lambda = -sum(dy dz) / sum(dz^2)`` (least squares,
    px/m, positive). Converged once the estimate stops changing (``|d lambda| <= rel_tol * lambda``) for ``m``
    consecutive non-zero altitude differences (eq. 10).
    """

    def __init__(self, m: int, rel_tol: float, min_dz_m: float) -> None:
        self.m, self.rel_tol, self.min_dz_m = int(m), float(rel_tol), float(min_dz_m)
        self.reset()

    def reset(self) -> None:
        self._last: tuple[float, float] | None = None
        self._sxy = 0.0
        self._sxx = 0.0
        self.lam: float | None = None
        self.n_steps = 0
        self._still = 0

    @property
    def converged(self) -> bool:
        return self.lam is not None and self._still >= self.m

    def add(self, y_p_px: float, z_ned_m: float) -> float | None:
        """Add one (tip row, altitude) sample; returns the current lambda (px/m) or None. NaN samples are ignored."""
        if not (math.isfinite(y_p_px) and math.isfinite(z_ned_m)):
            return self.lam
        if self._last is None:
            self._last = (y_p_px, z_ned_m)
            return self.lam
        dy, dz = y_p_px - self._last[0], z_ned_m - self._last[1]
        if abs(dz) < self.min_dz_m:  # a zero measurement difference does not count (eq. 10)
            return self.lam
        self._last = (y_p_px, z_ned_m)
        self._sxy += dy * dz
        self._sxx += dz * dz
        new = -self._sxy / self._sxx
        self.n_steps += 1
        if self.lam is not None and new > 0 and abs(new - self.lam) <= self.rel_tol * abs(new):
            self._still += 1
        else:
            self._still = 0
        self.lam = new if new > 0 else None
        return self.lam


def depth_from_box_height(height_m: float, box_h_px: float, f_px: float) -> float:
    """Eq. (4) solved for ``x_c`` with a level camera: an object spanning ``height_m`` vertically (ground to top)
    whose box is ``box_h_px`` tall lies at ``x_c = f * height / h`` (m). NaN when the box height is not positive."""
    if not (box_h_px > 0.0 and math.isfinite(box_h_px) and math.isfinite(height_m)):
        return math.nan
    return f_px * height_m / box_h_px


def depth_from_top_row(height_m: float, cam_alt_m: float, v_top_px: float, cy_px: float, f_px: float) -> float:
    """Eq. (4) solved for ``x_c`` from the top row alone (level camera at altitude ``cam_alt_m`` above the same
    ground): ``v_top = v0 - f (H - a) / x_c``  =>  ``x_c = f (H - a) / (v0 - v_top)`` (m); NaN if degenerate."""
    dv = cy_px - v_top_px
    dh = height_m - cam_alt_m
    if not (math.isfinite(dv) and math.isfinite(dh)) or abs(dv) < 1e-6 or dv * dh <= 0.0:
        return math.nan
    return f_px * dh / dv


def depth_along_ray_to_altitude(ray_c: np.ndarray, pos_ned_m: np.ndarray, R_body_to_ned: np.ndarray,
                                z_target_ned_m: float) -> float:
    """Depth-from-height for any attitude: ``x_c`` (m) at which the pixel ray ``ray_c`` (camera frame, ``x_c = 1``)
    reaches the world altitude ``z_target_ned_m`` (NED down). NaN if the ray is (near) horizontal or points away."""
    d_w = np.asarray(R_body_to_ned, dtype=float) @ np.asarray(ray_c, dtype=float).reshape(3)
    dz = z_target_ned_m - float(np.asarray(pos_ned_m, dtype=float)[2])
    if abs(d_w[2]) < 1e-9:
        return math.nan
    s = dz / float(d_w[2])
    return s if s > 0.0 and math.isfinite(s) else math.nan


def level_pixels(uv_px: np.ndarray, R_body_to_ned: np.ndarray, cx_px: float, cy_px: float, fx_px: float,
                 fy_px: float) -> np.ndarray:
    """The pixels at which a level camera with the same heading would see what ``uv_px`` (N, 2) shows (eqs. 3-4),
    as an (N, 2) array; NaN rows where the ray points backwards in the level frame.

    The climb compares image rows across hover poses; a 1 deg pitch moves every row by ``f tan(1 deg)`` (5.6 px
    at f = 320 px), more than the accuracy sought, so rows are compared in this levelled image.
    """
    uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    R = np.asarray(R_body_to_ned, dtype=float)
    rays = np.stack([np.ones(len(uv)), (uv[:, 0] - cx_px) / fx_px, (uv[:, 1] - cy_px) / fy_px], axis=1)
    d_w = rays @ R.T
    yaw = math.atan2(R[1, 0], R[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    x_l = c * d_w[:, 0] + s * d_w[:, 1]  # Rz(yaw)^T d_w
    y_l = -s * d_w[:, 0] + c * d_w[:, 1]
    out = np.full((len(uv), 2), np.nan)
    ok = x_l > 1e-9
    out[ok, 0] = cx_px + fx_px * y_l[ok] / x_l[ok]
    out[ok, 1] = cy_px + fy_px * d_w[ok, 2] / x_l[ok]
    return out


def level_pixel(uv_px: np.ndarray, R_body_to_ned: np.ndarray, cx_px: float, cy_px: float, fx_px: float,
                fy_px: float) -> tuple[float, float]:
    """:func:`level_pixels` of one pixel, as ``(u, v)`` (NaN when the ray points backwards)."""
    u, v = level_pixels(uv_px, R_body_to_ned, cx_px, cy_px, fx_px, fy_px)[0]
    return float(u), float(v)


def height_and_depth_from_two_rows(alt0_m: float, row0_px: float, alt1_m: float, row1_px: float,
                                   f_px: float) -> tuple[float, float]:
    """Height of a point and its longitudinal distance from two level views at one horizontal position (eq. 4).

    ``row = f (H - a) / x_c`` is the point's height above the centre row (px, ``cy - v`` in the levelled image)
    seen from camera altitude ``a``. Two altitudes give ``x_c = f (a1 - a0) / (row0 - row1)`` and
    ``H = (a1 row0 - a0 row1) / (row0 - row1)``: with ``row1 = 0`` (the climb ended on the centre row) this is
    ``H = a1``, the altitude there; a residual ``row1`` is corrected at the measured depth. NaN when the rows do
    not differ in the direction the altitudes do.
    """
    dr = row0_px - row1_px
    da = alt1_m - alt0_m
    if not all(math.isfinite(a) for a in (alt0_m, row0_px, alt1_m, row1_px, f_px)) or abs(dr) < 1e-6 \
            or da * dr <= 0.0:
        return math.nan, math.nan
    return (alt1_m * row0_px - alt0_m * row1_px) / dr, f_px * da / dr


def depth_sigma_from_two_rows(depth_m: float, dz_m: float, f_px: float, row_sigma_px: float) -> float:
    """Standard deviation of eq. (4)'s two-sighting depth ``x = f dz / (row0 - row1)`` (m) when each row has an
    independent error of ``row_sigma_px``: ``x^2 / (f |dz|) sqrt(2) row_sigma`` (first order). Inf for ``dz = 0``."""
    if not (math.isfinite(depth_m) and math.isfinite(dz_m) and dz_m != 0.0):
        return math.inf
    return depth_m * depth_m / (f_px * abs(dz_m)) * math.sqrt(2.0) * row_sigma_px


def longitudinal_of_point_ahead(pos_ned_m: np.ndarray, R_body_to_ned: np.ndarray, heading_rad: float,
                                distance_m: float, height_m: float) -> float:
    """The camera-frame longitudinal coordinate (m, along the optical axis) of the point ``distance_m`` ahead of the
    camera's vertical line along ``heading_rad`` (NED yaw) at ``height_m`` above the NED origin: eq. (4)'s depth,
    measured level along the heading, as a measurement of the point the EKF tracks from the camera's pose now."""
    pos = np.asarray(pos_ned_m, dtype=float)
    point = np.array([pos[0] + math.cos(heading_rad) * distance_m, pos[1] + math.sin(heading_rad) * distance_m,
                      -height_m])
    return float(camera_from_world(point, pos, R_body_to_ned)[0])


def height_and_depth_from_rows(alts_m: np.ndarray, rows_px: np.ndarray, f_px: float, min_span_m: float = 1.0,
                               reject_sigma: float = 3.0) -> tuple[float, float, int]:
    """Height and longitudinal distance of a point from many level views along one vertical line: eq. (4) as a
    least-squares line ``row = f (H - a) / x = alpha - beta a`` through every (altitude, row) pair, so
    ``x = f / beta`` and ``H = alpha / beta`` (the rate ``beta`` is the paper's lambda, px per metre, eq. 9).

    Rows averaged over a whole climb instead of two settled poses: the attitude estimate's error (a levelled row
    moves ``f tan(err)``) and the top point's noise average out over the frames. Outliers (residuals beyond
    ``reject_sigma`` robust standard deviations, at least 0.5 px) are dropped and the line is fitted again.
    Returns ``(H, x, n_used)``; NaNs with fewer than 3 pairs, an altitude span under ``min_span_m`` or rows that
    do not fall as the altitude rises.
    """
    a = np.asarray(alts_m, dtype=float).reshape(-1)
    r = np.asarray(rows_px, dtype=float).reshape(-1)
    ok = np.isfinite(a) & np.isfinite(r)
    a, r = a[ok], r[ok]
    keep = np.ones(len(a), bool)
    for _ in range(2):
        if keep.sum() < 3 or np.ptp(a[keep]) < min_span_m:
            return math.nan, math.nan, 0
        slope, alpha = np.polyfit(a[keep], r[keep], 1)
        res = r - (alpha + slope * a)
        mad = float(np.median(np.abs(res[keep] - np.median(res[keep]))))
        keep = np.abs(res) <= max(0.5, reject_sigma * 1.4826 * mad)
    if keep.sum() < 3 or np.ptp(a[keep]) < min_span_m:
        return math.nan, math.nan, 0
    slope, alpha = np.polyfit(a[keep], r[keep], 1)
    beta = -float(slope)
    if not (beta > 0.0 and math.isfinite(alpha)):
        return math.nan, math.nan, 0
    return float(alpha) / beta, f_px / beta, int(keep.sum())
