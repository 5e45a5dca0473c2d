"""Synthetic frames with known truth for the perception tests (drawn with OpenCV, deterministic).

- :func:`textured_background`: a smooth random texture (grey levels 60..200).
- :func:`draw_textured_polygon`: a polygon filled with its own texture, moved by a translation and a scale.
- :func:`draw_rotor`: a three-blade rotor (eq. 8 convention: beta = 0 points up, clockwise on the image) in front
  of a still tower, returning the exact tip positions.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def textured_background(h: int, w: int, seed: int, scale: int = 8) -> np.ndarray:
    rng = np.random.default_rng(seed)
    small = rng.uniform(0, 255, (h // scale + 2, w // scale + 2)).astype(np.float32)
    big = cv2.resize(small, (w + 2 * scale, h + 2 * scale), interpolation=cv2.INTER_CUBIC)[scale:scale + h, scale:scale + w]
    fine = rng.normal(0, 12, (h, w)).astype(np.float32)
    img = np.clip(60 + 0.55 * big + fine, 0, 255).astype(np.uint8)
    return cv2.GaussianBlur(img, (3, 3), 0)


def polygon_frame(bg: np.ndarray, tex: np.ndarray, poly_uv: np.ndarray, centre_uv, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Paste ``tex`` (the object's texture, in object coordinates) through the polygon ``poly_uv`` (object coords
    about its centre), placed at ``centre_uv`` with ``scale``; returns the grey frame and the truth xyxy box."""
    h, w = bg.shape
    M = np.array([[scale, 0, centre_uv[0] - scale * tex.shape[1] / 2],
                  [0, scale, centre_uv[1] - scale * tex.shape[0] / 2]], np.float32)
    warped = cv2.warpAffine(tex, M, (w, h), flags=cv2.INTER_LINEAR)
    pts = poly_uv * scale + np.asarray(centre_uv, float)
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [np.round(pts * 16).astype(np.int32)], 255, lineType=cv2.LINE_8, shift=4)
    out = bg.copy()
    out[mask > 0] = warped[mask > 0]
    ys, xs = np.nonzero(mask)
    box = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)
    return out, box


def rotor_frame(bg: np.ndarray, centre_uv, l_b: float, beta_rad: float, n_blades: int = 3,
                root_w: float = 10.0, tip_w: float = 3.0, tower_w: float = 14.0) -> tuple[np.ndarray, np.ndarray]:
    """A bright rotor on ``bg`` (grey), a darker still tower below the hub; returns the frame and the n tips."""
    img = bg.copy()
    h, w = img.shape
    cx, cy = centre_uv
    cv2.rectangle(img, (int(cx - tower_w / 2), int(cy)), (int(cx + tower_w / 2), h), 110, -1)
    tips = []
    for j in range(n_blades):
        b = beta_rad + 2 * math.pi * j / n_blades
        d = np.array([math.sin(b), -math.cos(b)])
        nrm = np.array([-d[1], d[0]])
        tip = np.array([cx, cy]) + l_b * d
        root = np.array([cx, cy]) + 4.0 * d
        poly = np.array([root + nrm * root_w / 2, tip + nrm * tip_w / 2, tip - nrm * tip_w / 2, root - nrm * root_w / 2])
        cv2.fillConvexPoly(img, np.round(poly * 16).astype(np.int32), 235, lineType=cv2.LINE_AA, shift=4)
        tips.append(tip)
    cv2.circle(img, (int(round(cx)), int(round(cy))), 6, 200, -1, lineType=cv2.LINE_AA)
    return img, np.array(tips)
