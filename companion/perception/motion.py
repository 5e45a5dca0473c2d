"""Motion detection inside a box, paper eq. (7): ``|I_t - I_{t-1}|`` of grey frames, thresholded, cleaned by
morphology, with a rotating / not-rotating decision that has hysteresis (paper Fig. 4).

Boxes are eq. (1) ``(u, v, w, h)`` in pixels; masks are full-image uint8 (0/255), zero outside the box.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from companion.perception.edges import box_window, to_gray
from configs.perception import MotionConfig


def _kernel(k: int) -> np.ndarray | None:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)) if k > 1 else None


def frame_difference(prev_gray: np.ndarray, gray: np.ndarray, window: tuple[int, int, int, int],
                     cfg: MotionConfig) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (7) inside ``window`` (x0, y0, x1, y1): returns ``(raw, clean)`` crops (uint8 0/255): ``raw`` the
    thresholded absolute difference, ``clean`` after an opening (ghost / jitter lines) and a closing (holes)."""
    x0, y0, x1, y1 = window
    d = cv2.absdiff(gray[y0:y1, x0:x1], prev_gray[y0:y1, x0:x1])
    _, raw = cv2.threshold(d, cfg.diff_threshold, 255, cv2.THRESH_BINARY)
    clean = raw
    k = _kernel(cfg.open_ksize)
    if k is not None:
        clean = cv2.morphologyEx(clean, cv2.MORPH_OPEN, k)
    k = _kernel(cfg.close_ksize)
    if k is not None:
        clean = cv2.morphologyEx(clean, cv2.MORPH_CLOSE, k)
    return raw, clean


@dataclass(frozen=True)
class MotionResult:
    """One frame of motion detection.

    ``valid``: a difference could be formed (a previous frame of the same size and a usable box).
    ``rotating``: the hysteresis decision. ``moving_fraction``: share of the box that moved (0 when not valid).
    ``mask`` / ``raw_mask``: cleaned / raw full-image masks. ``region``: eq. (1) box around the moving pixels.
    """

    valid: bool
    rotating: bool
    moving_fraction: float
    mask: np.ndarray | None
    raw_mask: np.ndarray | None
    region: tuple[float, float, float, float] | None


class MotionDetector:
    """Eq. (7) with hysteresis: ``rotating`` switches on after ``on_frames`` consecutive frames moving more than
    ``on_fraction`` of the box, and off after ``off_frames`` consecutive frames below ``off_fraction``."""

    def __init__(self, cfg: MotionConfig) -> None:
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        self._prev: np.ndarray | None = None
        self.rotating = False
        self._on = 0
        self._off = 0

    def update(self, image: np.ndarray, box_uvwh) -> MotionResult:
        """Feed the next frame (grey or RGB) and the target's box in it."""
        gray = to_gray(image)
        prev, self._prev = self._prev, gray
        h, w = gray.shape
        win = box_window(box_uvwh, w, h)
        if prev is None or prev.shape != gray.shape or win is None:
            return MotionResult(False, self.rotating, 0.0, None, None, None)
        raw, clean = frame_difference(prev, gray, win, self.cfg)
        x0, y0, x1, y1 = win
        frac = float(np.count_nonzero(clean)) / float(clean.size)
        self._hysteresis(frac)
        mask = np.zeros((h, w), np.uint8)
        mask[y0:y1, x0:x1] = clean
        raw_full = np.zeros((h, w), np.uint8)
        raw_full[y0:y1, x0:x1] = raw
        region = None
        if frac > 0.0:
            rx, ry, rw, rh = cv2.boundingRect(clean)
            region = (x0 + rx + rw / 2.0, y0 + ry + rh / 2.0, float(rw), float(rh))
        return MotionResult(True, self.rotating, frac, mask, raw_full, region)

    def _hysteresis(self, frac: float) -> None:
        c = self.cfg
        if frac >= c.on_fraction:
            self._on += 1
            self._off = 0
            if not self.rotating and self._on >= c.on_frames:
                self.rotating = True
        elif frac <= c.off_fraction:
            self._off += 1
            self._on = 0
            if self.rotating and self._off >= c.off_frames:
                self.rotating = False
        else:  # between the thresholds: keep the decision, restart both counts
            self._on = 0
            self._off = 0
