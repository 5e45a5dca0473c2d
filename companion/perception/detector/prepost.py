"""Pre- and post-processing of :class:`~companion.perception.detector.infer.Detector` without waste.

Pre: the letterbox of :func:`letterbox.letterbox` (same geometry, same interpolation) written into a reused uint8
buffer, then scaled to [0, 1] and transposed to (B, 3, H, W) once into a reused float32 buffer; a BGR frame is
swapped on that last copy (the area resize works per channel, so the result equals resizing the RGB frame).

Post: the anchors whose class logit can pass ``conf_thres`` are found on the raw output first; only those are
decoded (DFL expectation) and go through the class-aware greedy NMS, in NumPy. The arithmetic is that of
:func:`model.decode` and :func:`nms.batched_nms`, so the result equals theirs on the whole output to float32
rounding (:func:`postprocess` docstring).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from companion.perception.detector.letterbox import PAD_VALUE, LetterboxMap, interpolation

# logit margin of the pre-selection: sigmoid's slope is at most 1/4, so 0.01 in logit is at most 0.0025 in score;
# the exact ``score > conf_thres`` test follows on the selected anchors.
_LOGIT_MARGIN = 0.01


class Preprocessor:
    """Letterbox frames into reused buffers: ``boxed`` (in_h, in_w, 3) uint8 and ``batch(n)`` (n, 3, in_h, in_w)
    float32 in [0, 1]. One instance per detector; not thread-safe (the buffers are shared between calls)."""

    def __init__(self, in_w: int, in_h: int, resize: str = "area") -> None:
        self.in_w, self.in_h = in_w, in_h
        self.resize = resize
        interpolation(1.0, resize)  # an unknown name fails here, not at the first frame
        self.boxed = np.full((in_h, in_w, 3), PAD_VALUE, np.uint8)
        self._input = np.empty((1, 3, in_h, in_w), np.float32)
        self._geometry: dict[tuple[int, int], tuple[int, int, int, int, LetterboxMap]] = {}

    def batch(self, n: int) -> np.ndarray:
        """The reused (n, 3, in_h, in_w) float32 input buffer (grown when n exceeds its size)."""
        if self._input.shape[0] < n:
            self._input = np.empty((n, 3, self.in_h, self.in_w), np.float32)
        return self._input[:n]

    def _geom(self, w: int, h: int) -> tuple[int, int, int, int, LetterboxMap]:
        g = self._geometry.get((w, h))
        if g is None:  # as letterbox.letterbox
            s = min(self.in_w / w, self.in_h / h)
            nw, nh = int(round(w * s)), int(round(h * s))
            px, py = (self.in_w - nw) // 2, (self.in_h - nh) // 2
            g = self._geometry[(w, h)] = (nw, nh, px, py, LetterboxMap(s, float(px), float(py)))
        return g

    def letterbox(self, img: np.ndarray) -> LetterboxMap:
        """Letterbox ``img`` (H, W, 3) uint8 into ``self.boxed``; same pixels as :func:`letterbox.letterbox`."""
        h, w = img.shape[:2]
        nw, nh, px, py, m = self._geom(w, h)
        interp = interpolation(m.scale, self.resize)
        if (nw, nh) == (self.in_w, self.in_h):  # no bands: resize straight into the buffer
            if (nw, nh) != (w, h):
                cv2.resize(img, (nw, nh), dst=self.boxed, interpolation=interp)
            else:
                self.boxed[:] = img
        else:
            self.boxed[:] = PAD_VALUE
            self.boxed[py : py + nh, px : px + nw] = cv2.resize(img, (nw, nh), interpolation=interp) if (nw, nh) != (w, h) else img
        return m

    def __call__(self, images: list[np.ndarray], bgr: bool = False) -> tuple[np.ndarray, list[LetterboxMap]]:
        """Network input (B, 3, in_h, in_w) float32 (a view of the reused buffer) and each frame's map."""
        x = self.batch(len(images))
        maps = []
        for i, img in enumerate(images):
            maps.append(self.letterbox(np.ascontiguousarray(img)))
            chw = self.boxed.transpose(2, 0, 1)
            np.divide(chw[::-1] if bgr else chw, np.float32(255.0), out=x[i], casting="unsafe")
        return x, maps


def _iou_upper(b: np.ndarray) -> np.ndarray:
    """Strictly-upper pairwise IoU of (N, 4) float32 xyxy boxes: the float32 arithmetic of ``boxes.box_iou``."""
    lt = np.maximum(b[:, None, :2], b[None, :, :2])
    rb = np.minimum(b[:, None, 2:], b[None, :, 2:])
    wh = np.clip(rb - lt, 0, None)
    inter = wh[..., 0] * wh[..., 1]
    d = np.clip(b[:, 2:] - b[:, :2], 0, None)
    area = d[:, 0] * d[:, 1]
    return np.triu(inter / (area[:, None] + area[None, :] - inter + np.float32(1e-9)), 1)


def _greedy_keep(iou_upper: np.ndarray, iou_thres: float) -> np.ndarray:
    """Greedy NMS on the strictly-upper IoU matrix of score-sorted boxes: the mask of kept boxes (as nms.nms)."""
    suppress = iou_upper > np.float32(iou_thres)
    keep = np.ones(len(suppress), bool)
    for i in range(len(suppress)):
        if keep[i]:
            keep &= ~suppress[i]
    return keep


def postprocess(
    raw: np.ndarray,
    anchors: tuple[np.ndarray, np.ndarray],
    reg_max: int,
    conf_thres: float,
    iou_thres: float,
    max_det: int,
    max_candidates: int = 300,
) -> np.ndarray:
    """One image's raw output (A, 4*reg_max + nc) float32 -> (K, 6) float32 rows (x1, y1, x2, y2, confidence,
    class) in input pixels, highest confidence first: what ``batched_nms(*decode(raw))`` gives, computed on the
    anchors above ``conf_thres`` only. ``anchors``: :func:`model.make_anchors` as arrays (points (A, 2), strides
    (A, 1) float32).

    NumPy float32 throughout (torch's dispatch cost more than the arithmetic on a few dozen rows, and more again
    right after the network has filled the caches: 0.5 against 0.8 ms there): the sigmoid, the DFL softmax
    expectation (:func:`model.dfl_expect`) and the box corners agree with torch's to float32 rounding; equal
    scores keep their row-major order (a stable sort)."""
    r4 = 4 * reg_max
    best = raw[:, r4:].max(1)
    cand = np.flatnonzero(best > math.log(conf_thres / (1.0 - conf_thres)) - _LOGIT_MARGIN)
    if cand.size == 0:
        return np.zeros((0, 6), np.float32)
    sub = raw[cand]  # (K, 4R + nc): the few candidates
    probs = np.float32(1.0) / (np.float32(1.0) + np.exp(-sub[:, r4:]))
    idx, cls = np.nonzero(probs > np.float32(conf_thres))  # row-major
    if idx.size == 0:
        return np.zeros((0, 6), np.float32)
    sc = probs[idx, cls]
    order = np.argsort(-sc, kind="stable")[:max_candidates]  # the top-k by score, highest first
    idx, cls, sc = idx[order], cls[order], sc[order]
    reg = sub[:, :r4].reshape(-1, 4, reg_max)
    e = np.exp(reg - reg.max(-1, keepdims=True))
    dist = (e @ np.arange(reg_max, dtype=np.float32)) / e.sum(-1) * anchors[1][cand]  # (K, 4) l, t, r, b in pixels
    pts = anchors[0][cand]
    boxes = np.concatenate((pts - dist[:, :2], pts + dist[:, 2:]), 1)[idx]
    clsf = cls.astype(np.float32)
    k = np.flatnonzero(_greedy_keep(_iou_upper(boxes + clsf[:, None] * np.float32(1e5)), iou_thres))[:max_det]
    return np.concatenate((boxes[k], sc[k, None], clsf[k, None]), 1)
