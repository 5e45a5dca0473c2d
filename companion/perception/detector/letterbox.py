"""Letterboxing: fit an image into the network input (keep aspect, pad with grey) and map boxes back."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

PAD_VALUE = 114
RESIZES = ("linear", "area")


def interpolation(scale: float, resize: str = "area") -> int:
    """The OpenCV flag of a letterbox resize by ``scale``: bilinear, or area averaging where ``resize`` is
    ``"area"`` and the image shrinks (``inference.resize`` of the detector's config)."""
    if resize not in RESIZES:
        raise ValueError(f"unknown letterbox resize {resize!r}; one of {RESIZES}")
    return cv2.INTER_AREA if resize == "area" and scale < 1 else cv2.INTER_LINEAR


@dataclass(frozen=True)
class LetterboxMap:
    """Input pixel = scale * image pixel + (pad_x, pad_y)."""

    scale: float
    pad_x: float
    pad_y: float

    def to_image(self, xyxy_in: np.ndarray) -> np.ndarray:
        """Boxes (N, 4) xyxy in input pixels -> image pixels."""
        b = np.asarray(xyxy_in, dtype=np.float64).copy()
        b[..., [0, 2]] = (b[..., [0, 2]] - self.pad_x) / self.scale
        b[..., [1, 3]] = (b[..., [1, 3]] - self.pad_y) / self.scale
        return b

    def to_input(self, xyxy_img: np.ndarray) -> np.ndarray:
        """Boxes (N, 4) xyxy in image pixels -> input pixels."""
        b = np.asarray(xyxy_img, dtype=np.float64).copy()
        b[..., [0, 2]] = b[..., [0, 2]] * self.scale + self.pad_x
        b[..., [1, 3]] = b[..., [1, 3]] * self.scale + self.pad_y
        return b


def letterbox(img: np.ndarray, out_w: int, out_h: int, resize: str = "area") -> tuple[np.ndarray, LetterboxMap]:
    """Resize ``img`` (H, W, 3) uint8 to fit (out_h, out_w) keeping the aspect ratio (:func:`interpolation`), pad
    centred with grey."""
    h, w = img.shape[:2]
    s = min(out_w / w, out_h / h)
    nw, nh = int(round(w * s)), int(round(h * s))
    px, py = (out_w - nw) // 2, (out_h - nh) // 2
    if (nw, nh) != (w, h):
        img = cv2.resize(img, (nw, nh), interpolation=interpolation(s, resize))
    out = np.full((out_h, out_w, 3), PAD_VALUE, dtype=np.uint8)
    out[py : py + nh, px : px + nw] = img
    return out, LetterboxMap(s, float(px), float(py))
