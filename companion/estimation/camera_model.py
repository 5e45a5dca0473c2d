"""Pinhole camera, eq. (4), with the camera frame coincident with body FRD (paper Remark 1).

Camera axes: x forward (optical axis), y right (image u), z down (image v). A point ``p_c = (x_c, y_c, z_c)`` in
metres projects to ``u = cx + fx*y_c/x_c``, ``v = cy + fy*z_c/x_c`` (pixels, origin at the top-left pixel corner
convention of OpenCV: pixel centres at integer coordinates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from configs.camera import CameraConfig


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics in pixels; the image is ``width`` x ``height``."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @classmethod
    def from_config(cls, cfg: CameraConfig) -> "PinholeCamera":
        """Build from ``configs.camera.CameraConfig`` (fx = fy from the horizontal field of view)."""
        return cls(fx=float(cfg.fx), fy=float(cfg.fy), cx=float(cfg.cx), cy=float(cfg.cy),
                   width=int(cfg.width), height=int(cfg.height))

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix acting on (y_c, z_c, x_c) (OpenCV's right-down-forward order)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, p_c_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (4): points ``(..., 3)`` in the camera frame (m) -> pixels ``(..., 2)`` and ``in_front`` mask.

        Points at or behind the camera (x_c <= 0) get NaN pixels and ``in_front = False``.
        """
        p = np.asarray(p_c_m, dtype=float)
        x = p[..., 0]
        in_front = x > 1e-9
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(in_front, 1.0 / np.where(in_front, x, 1.0), np.nan)
        uv = np.stack([self.cx + self.fx * p[..., 1] * inv, self.cy + self.fy * p[..., 2] * inv], axis=-1)
        return uv, in_front

    def project_jacobian(self, p_c_m: np.ndarray) -> np.ndarray:
        """d(u, v)/d(x_c, y_c, z_c) of eq. (4) at one point: 2x3, px/m."""
        x, y, z = (float(a) for a in np.asarray(p_c_m, dtype=float).reshape(3))
        ix = 1.0 / x
        return np.array([[-self.fx * y * ix * ix, self.fx * ix, 0.0],
                         [-self.fy * z * ix * ix, 0.0, self.fy * ix]])

    def ray(self, uv_px: np.ndarray) -> np.ndarray:
        """Pixel(s) ``(..., 2)`` -> ray direction(s) ``(..., 3)`` in the camera frame with ``x_c = 1`` (eq. 5)."""
        uv = np.asarray(uv_px, dtype=float)
        return np.stack([np.ones(uv.shape[:-1]), (uv[..., 0] - self.cx) / self.fx, (uv[..., 1] - self.cy) / self.fy],
                        axis=-1)

    def back_project(self, uv_px: np.ndarray, depth_m: np.ndarray | float) -> np.ndarray:
        """Invert eq. (4): pixel(s) and longitudinal depth ``x_c`` (m, along the optical axis) -> ``p_c`` (m)."""
        return self.ray(uv_px) * np.asarray(depth_m, dtype=float)[..., None]

    def in_image(self, uv_px: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """True where the pixel lies inside the image (less ``margin_px``) and is finite."""
        uv = np.asarray(uv_px, dtype=float)
        u, v = uv[..., 0], uv[..., 1]
        with np.errstate(invalid="ignore"):
            return (np.isfinite(u) & np.isfinite(v) & (u >= -0.5 + margin_px) & (u <= self.width - 0.5 - margin_px)
                    & (v >= -0.5 + margin_px) & (v <= self.height - 0.5 - margin_px))
