"""Masked Canny (paper III.C climb stage and III.D tracker seeding) and the upper contour point.

Everything outside the box is masked (the edge detector runs on the box crop only, so the box border itself never
becomes an edge); Canny thresholds are configured or derived from the crop's median grey level; the external
contours and texture edges become a list of 2D points (px, image coordinates, ``(u, v)`` = (column, row)).
Boxes are paper eq. (1): centre ``(u, v)`` and size ``(w, h)`` in pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from configs.perception import EdgesConfig


def to_gray(image: np.ndarray) -> np.ndarray:
    """uint8 grey image from grey / RGB (H, W, 3) / RGBA input; other dtypes are clipped to 0..255."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(np.nan_to_num(img.astype(np.float32)), 0, 255).astype(np.uint8)
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    if img.ndim == 3 and img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_RGBA2GRAY)
    if img.ndim == 3 and img.shape[2] == 1:
        return img[:, :, 0]
    if img.ndim != 2:
        raise ValueError(f"expected a grey or RGB image, got shape {img.shape}")
    return img


def box_window(box_uvwh: np.ndarray | tuple[float, float, float, float] | None,
               width: int, height: int) -> tuple[int, int, int, int] | None:
    """Eq. (1) box -> integer window ``(x0, y0, x1, y1)`` (x1, y1 exclusive) clipped to the image, or None when
    the box is missing, not finite, empty or wholly outside the image."""
    if box_uvwh is None:
        return None
    b = np.asarray(box_uvwh, dtype=float).reshape(-1)
    if b.size != 4 or not np.all(np.isfinite(b)) or b[2] <= 0 or b[3] <= 0:
        return None
    x0 = int(np.floor(b[0] - b[2] / 2.0))
    y0 = int(np.floor(b[1] - b[3] / 2.0))
    x1 = int(np.ceil(b[0] + b[2] / 2.0))
    y1 = int(np.ceil(b[1] + b[3] / 2.0))
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    return x0, y0, x1, y1


@dataclass(frozen=True)
class EdgeResult:
    """Masked Canny output. ``points``: (N, 2) float32 ``(u, v)`` edge pixels (thinned); ``contours``: external
    contours in image coordinates; ``edges``: the full-image binary edge map (0/255, zero outside the box)."""

    points: np.ndarray
    contours: list[np.ndarray]
    edges: np.ndarray
    window: tuple[int, int, int, int] | None
    thresholds: tuple[float, float]


def canny_thresholds(gray_crop: np.ndarray, cfg: EdgesConfig) -> tuple[float, float]:
    """Configured thresholds, or median-derived: ``hi = max(floor, min(255, (1+s) m))``,
    ``lo = min((1-s) m, hi/2)`` with ``m`` the crop's median grey level."""
    if cfg.low_threshold is not None and cfg.high_threshold is not None:
        return float(cfg.low_threshold), float(cfg.high_threshold)
    m = float(np.median(gray_crop))
    hi = max(cfg.min_high_threshold, min(255.0, (1.0 + cfg.auto_sigma) * m))
    lo = min(max(0.0, (1.0 - cfg.auto_sigma) * m), 0.5 * hi)
    return lo, hi


def thin_points(points_uv: np.ndarray, grid_px: int, max_points: int) -> np.ndarray:
    """Keep at most one point per ``grid_px`` cell (the first in row-major order), then at most ``max_points``
    spread evenly over the rest (deterministic). Float32 ``(N, 2)``."""
    if len(points_uv) == 0:
        return np.zeros((0, 2), np.float32)
    p = np.asarray(points_uv)
    cells = p.astype(np.int64) // grid_px
    key = cells[:, 1] * 1_000_003 + cells[:, 0]
    _, first = np.unique(key, return_index=True)
    pts = p[np.sort(first)]
    if len(pts) > max_points:
        pts = pts[np.linspace(0, len(pts) - 1, max_points).round().astype(int)]
    return pts.astype(np.float32)


def masked_canny(gray: np.ndarray, box_uvwh, cfg: EdgesConfig, with_contours: bool = True) -> EdgeResult:
    """Canny inside the box only (paper III.C/III.D). A missing, empty or outside box gives no points.
    ``with_contours=False`` skips the external contours (the tracker needs the points only)."""
    g = to_gray(gray)
    h, w = g.shape
    win = box_window(box_uvwh, w, h)
    edges = np.zeros((h, w), np.uint8)
    if win is None:
        return EdgeResult(np.zeros((0, 2), np.float32), [], edges, None, (0.0, 0.0))
    x0, y0, x1, y1 = win
    crop = g[y0:y1, x0:x1]
    if cfg.blur_ksize > 1:
        crop = cv2.GaussianBlur(crop, (cfg.blur_ksize, cfg.blur_ksize), 0)
    lo, hi = canny_thresholds(crop, cfg)
    e = cv2.Canny(crop, lo, hi, L2gradient=True)
    edges[y0:y1, x0:x1] = e
    contours: list[np.ndarray] = []
    if with_contours:
        found, _ = cv2.findContours(e, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        contours = [c.reshape(-1, 2) + np.array([x0, y0]) for c in found]
    nz = cv2.findNonZero(e)  # (N, 1, 2) int32 (u, v), row-major
    if nz is None:
        return EdgeResult(np.zeros((0, 2), np.float32), contours, edges, win, (lo, hi))
    pts = nz.reshape(-1, 2) + np.array([x0, y0], np.int32)
    return EdgeResult(thin_points(pts, cfg.grid_px, cfg.max_points), contours, edges, win, (lo, hi))


def upper_contour_point(contours: list[np.ndarray], cx_px: float, tolerance_px: float,
                        apex_reach_px: float = 2.0) -> np.ndarray | None:
    """The uppermost contour point nearest the principal point's column (the tower top of the climb stage):
    among contour points within ``tolerance_px`` rows of the topmost one, the one with the smallest ``|u - cx|``;
    from there up to the apex of that structure (repeatedly the topmost contour point within ``apex_reach_px``
    columns). Returns ``(u, v)`` (px) or None without contours.

    The climb to the apex matters when the top is not on the centre column (the alignment leaves up to its
    tolerance, 6 px): the point nearest ``cx`` then lies on a slope of the peak, up to ``tolerance_px`` below the
    apex, and its row gradient lower still (measured on rendered towers 0.6 m off the axis: 2-4 px low without
    the climb; ``bench/top_point_accuracy.py``)."""
    if not contours:
        return None
    pts = np.concatenate([np.asarray(c).reshape(-1, 2) for c in contours]).astype(float)
    if len(pts) == 0:
        return None
    v_top = pts[:, 1].min()
    cand = pts[pts[:, 1] <= v_top + tolerance_px]
    p = cand[np.argmin(np.abs(cand[:, 0] - cx_px))].copy()
    for _ in range(64):  # bounded: each step goes at least one row up
        near = pts[np.abs(pts[:, 0] - p[0]) <= apex_reach_px]
        q = near[np.argmin(near[:, 1])]
        if q[1] >= p[1]:
            break
        p = q.copy()
    return p


def refine_top_row(gray: np.ndarray, uv_px: np.ndarray, half_cols: int = 1, search_px: int = 3) -> float:
    """Sub-pixel row of the top edge at ``uv_px`` (an upper contour point): on each column within ``half_cols``,
    the peak of the vertical grey-level gradient within ``search_px`` rows, refined by a parabola through it and
    its neighbours; the highest of the columns' rows (at an apex the neighbouring columns lie on its slopes,
    below it: a median took a slope's row, 0.5-1 px low). Returns ``v`` (px) or NaN when no column has a
    gradient."""
    g = to_gray(gray).astype(np.float32)
    h, w = g.shape
    u0, v0 = int(round(float(uv_px[0]))), int(round(float(uv_px[1])))
    rows = []
    for u in range(max(0, u0 - half_cols), min(w, u0 + half_cols + 1)):
        lo, hi = max(1, v0 - search_px), min(h - 2, v0 + search_px)
        if hi <= lo:
            continue
        col = g[lo - 1:hi + 2, u]
        grad = np.abs(col[2:] - col[:-2])  # central difference at rows lo..hi
        i = int(np.argmax(grad))
        if grad[i] <= 0.0:
            continue
        off = 0.0
        if 0 < i < len(grad) - 1:
            a, b, c = float(grad[i - 1]), float(grad[i]), float(grad[i + 1])
            den = a - 2.0 * b + c
            if den < 0.0:
                off = max(-0.5, min(0.5, 0.5 * (a - c) / den))
        # the central difference at row r straddles r-1..r+1: an edge between rows k and k+1 peaks at k + 0.5
        rows.append(lo + i + off)
    return float(min(rows)) if rows else math.nan
