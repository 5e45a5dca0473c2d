"""Pinhole camera rigidly on the body (paper Remark 1): camera frame = body FRD, optical axis = body x.

Eq. (4): ``u = cx + fx * y_c / x_c``, ``v = cy + fy * z_c / x_c`` with ``(x_c, y_c, z_c)`` in the camera frame.
Pixel convention (OpenCV's): the pixel in column ``i``, row ``j`` (``image[j, i]``) has its centre at
``(u, v) = (i, j)`` and covers ``[i - 0.5, i + 0.5] x [j - 0.5, j + 0.5]``; the image spans
``u in [-0.5, W - 0.5]``, ``v in [-0.5, H - 0.5]``. Depth is ``x_c`` (metres along the optical axis).
"""

from __future__ import annotations

import numpy as np

from configs.camera import CameraConfig
from sitl.dynamics.rotation import quat_to_dcm


def world_to_camera(pos_ned_m, q_wxyz) -> tuple[np.ndarray, np.ndarray]:
    """``(R_c, t_c)`` with ``p_c = R_c @ p_ned + t_c``: ``R_c = R^T`` (R body->NED), ``t_c = -R^T pos``."""
    R = quat_to_dcm(np.asarray(q_wxyz, float))
    Rc = R.T
    return Rc, -Rc @ np.asarray(pos_ned_m, float)


def to_camera(points_ned_m: np.ndarray, pos_ned_m, q_wxyz) -> np.ndarray:
    """(N,3) NED points -> (N,3) camera-frame points (m)."""
    Rc, tc = world_to_camera(pos_ned_m, q_wxyz)
    return np.asarray(points_ned_m, float).reshape(-1, 3) @ Rc.T + tc


def project_camera(points_c: np.ndarray, cam: CameraConfig) -> np.ndarray:
    """(N,3) camera-frame points -> (N,2) pixels ``(u, v)`` by eq. (4) (NaN for ``x_c <= 0``)."""
    p = np.asarray(points_c, float).reshape(-1, 3)
    x = np.where(p[:, 0] > 0.0, p[:, 0], np.nan)
    return np.column_stack([cam.cx + cam.fx * p[:, 1] / x, cam.cy + cam.fy * p[:, 2] / x])


def project_ned(points_ned_m: np.ndarray, pos_ned_m, q_wxyz, cam: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """(N,3) NED points -> ``(uv (N,2), x_c (N,))``."""
    pc = to_camera(points_ned_m, pos_ned_m, q_wxyz)
    return project_camera(pc, cam), pc[:, 0]


def projection_matrix(cam: CameraConfig) -> np.ndarray:
    """4x4 OpenGL clip matrix for camera-frame points, with eq. (4) and the pixel-centre convention above.

    GL window row ``j`` is image row ``v = j`` (no flip on read-back): ``ndc_x = (2u+1)/W - 1``,
    ``ndc_y = (2v+1)/H - 1``; ``clip_w = x_c``; depth uses the usual perspective mapping of ``x_c`` to [-1, 1]
    between ``near_m`` and ``far_m``.
    """
    W, H, n, f = float(cam.width), float(cam.height), cam.near_m, cam.far_m
    P = np.zeros((4, 4))
    P[0, 0] = (2.0 * cam.cx + 1.0) / W - 1.0
    P[0, 1] = 2.0 * cam.fx / W
    P[1, 0] = (2.0 * cam.cy + 1.0) / H - 1.0
    P[1, 2] = 2.0 * cam.fy / H
    P[2, 0] = (f + n) / (f - n)
    P[2, 3] = -2.0 * f * n / (f - n)
    P[3, 0] = 1.0
    return P


def view_matrix(pos_ned_m, q_wxyz) -> np.ndarray:
    """4x4 NED -> camera-frame matrix."""
    Rc, tc = world_to_camera(pos_ned_m, q_wxyz)
    V = np.eye(4)
    V[:3, :3] = Rc
    V[:3, 3] = tc
    return V


def depth_from_window(d: np.ndarray, cam: CameraConfig, out: np.ndarray | None = None) -> np.ndarray:
    """Window depth in [0, 1] -> ``x_c`` (m); 1.0 (nothing drawn) -> +inf. In place into ``out`` if given."""
    n, f = cam.near_m, cam.far_m
    out = np.empty_like(d, dtype=np.float32) if out is None else out
    sky = d >= 1.0  # before ``out`` (which may be ``d``) is overwritten
    # x_c = 2fn / (f + n - (2d - 1)(f - n)) = fn / (f - d (f - n))
    np.multiply(d, -(f - n), out=out)
    out += f
    np.divide(f * n, out, out=out)
    out[sky] = np.inf
    return out
