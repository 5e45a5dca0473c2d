"""Motion detection inside a box, paper eq. (7): ``|I_t - I_{t-1}|`` of grey frames, thresholded, cleaned by
morphology, with a rotating / not-rotating decision that has hysteresis (paper Fig. 4).

Boxes are eq. (1) ``(u, v, w, h)`` in pixels; masks are full-image uint8 (0/255), zero outside the box.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from companion.perception.edges import box_window, to_gray
from configs.perception import MotionConfig


def _kernel(k: int) -> np.ndarray | None:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)) if k > 1 else None


def _grad_mag(img: np.ndarray) -> np.ndarray:
    """|grad I| in grey levels per pixel (Sobel / 8), dilated by one pixel (aliased edges move by whole pixels)."""
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    return cv2.dilate(cv2.magnitude(gx, gy), np.ones((3, 3), np.uint8))


def register_shift(prev_crop: np.ndarray, crop: np.ndarray, max_shift_px: float) -> tuple[float, float]:
    """Global sub-pixel translation (px) of ``crop`` against ``prev_crop`` by phase correlation (Hann window):
    hover jitter of the camera. Larger than ``max_shift_px`` or non-finite -> (0, 0) (no compensation)."""
    a = prev_crop.astype(np.float32)
    b = crop.astype(np.float32)
    win = cv2.createHanningWindow((a.shape[1], a.shape[0]), cv2.CV_32F)
    (dx, dy), _ = cv2.phaseCorrelate(a, b, win)
    if not (np.isfinite(dx) and np.isfinite(dy)) or max(abs(dx), abs(dy)) > max_shift_px:
        return 0.0, 0.0
    return float(dx), float(dy)


def frame_difference(prev_gray: np.ndarray, gray: np.ndarray, window: tuple[int, int, int, int],
                     cfg: MotionConfig) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (7) inside ``window`` (x0, y0, x1, y1): returns ``(raw, clean)`` crops (uint8 0/255): ``raw`` the
    thresholded absolute difference (after moving the previous crop by the registered jitter shift when
    ``max_shift_px`` > 0; on edges the threshold grows by ``jitter_px * |grad I|``), ``clean`` without specks (blobs under
    ``min_blob_px``), after an opening and a closing (holes)."""
    x0, y0, x1, y1 = window
    a = prev_gray[y0:y1, x0:x1]
    b = gray[y0:y1, x0:x1]
    if cfg.max_shift_px > 0.0 and min(a.shape) >= 8:
        dx, dy = register_shift(a, b, cfg.max_shift_px)
        d = cv2.absdiff(b, a)
        if dx != 0.0 or dy != 0.0:
            M = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]], np.float32)
            a2 = cv2.warpAffine(a, M, (a.shape[1], a.shape[0]), flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_REPLICATE)
            d2 = cv2.absdiff(b, a2)
            if float(d2.sum()) < float(d.sum()):  # keep the registration only where it explains the change
                a, d = a2, d2
    else:
        d = cv2.absdiff(b, a)
    if cfg.jitter_px > 0.0:
        # a residual sub-pixel shift s changes a pixel by about |grad I| s: where both frames have an edge, demand
        # more than jitter_px * |grad I| (a moved blade has sky behind it in one of the two frames)
        g = np.minimum(_grad_mag(a), _grad_mag(b))
        raw = np.where(d.astype(np.float32) > cfg.diff_threshold + cfg.jitter_px * g, 255, 0).astype(np.uint8)
    else:
        _, raw = cv2.threshold(d, cfg.diff_threshold, 255, cv2.THRESH_BINARY)
    clean = raw
    if cfg.min_blob_px > 1:  # drop specks: 8-connected blobs smaller than min_blob_px (flickering aliased edges)
        n, lab, stats, _ = cv2.connectedComponentsWithStats(clean, connectivity=8)
        if n > 1:
            small = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] < cfg.min_blob_px)
            small = small[small > 0]
            if small.size:
                clean = np.where(np.isin(lab, small), 0, clean).astype(np.uint8)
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
    ``t0_s``, ``t1_s``: stamps of the two frames differenced (when the caller gave stamps; NaN otherwise).
    ``rotating``: the hysteresis decision. ``moving_fraction``: share of the box that moved (0 when not valid).
    ``mask`` / ``raw_mask``: cleaned / raw full-image masks. ``region``: eq. (1) box around the moving pixels.
    """

    valid: bool
    rotating: bool
    moving_fraction: float
    mask: np.ndarray | None
    raw_mask: np.ndarray | None
    region: tuple[float, float, float, float] | None
    t0_s: float = float("nan")
    t1_s: float = float("nan")


class MotionDetector:
    """Eq. (7) with hysteresis: ``rotating`` switches on after ``on_frames`` consecutive frames moving more than
    ``on_fraction`` of the box, and off after ``off_frames`` consecutive frames below ``off_fraction``."""

    def __init__(self, cfg: MotionConfig) -> None:
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        self._history: deque[tuple[np.ndarray, float]] = deque(maxlen=self.cfg.frame_gap)
        self.rotating = False
        self._on = 0
        self._off = 0

    def update(self, image: np.ndarray, box_uvwh, t_s: float = float("nan")) -> MotionResult:
        """Feed the next frame (grey or RGB) and the target's box in it; the difference is taken with the frame
        ``frame_gap`` frames earlier (1 = the previous frame, eq. 7 as written)."""
        try:
            gray = to_gray(image)
        except ValueError:  # not an image: no decision change, no exception in the loop
            return MotionResult(False, self.rotating, 0.0, None, None, None)
        prev, t0 = self._history[0] if len(self._history) == self.cfg.frame_gap else (None, float("nan"))
        self._history.append((gray, float(t_s)))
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
        return MotionResult(True, self.rotating, frac, mask, raw_full, region, t0, float(t_s))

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
