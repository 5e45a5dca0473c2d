"""The camera frame as the companion's perception sees it: one decoded image with its stamp and intrinsics.

Decoded once at the edge (``companion/io/camera_source.py``): the pixels are RGB, the order every perception
function assumes (``Detector.detect``, ``edges.to_gray``); the wire and OpenCV's capture carry BGR.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.estimation.camera_model import PinholeCamera


@dataclass(frozen=True)
class CameraFrame:
    """``rgb``: (H, W, 3) uint8, RGB; ``stamp_s``: the autopilot's clock (s since its boot) of the exposure, or
    the companion's receive time mapped onto it for a camera that has no such stamp; ``seq``: the source's frame
    counter; ``camera``: the intrinsics (points undistorted already when the source had a distortion model)."""

    rgb: np.ndarray
    stamp_s: float
    seq: int
    camera: PinholeCamera
