"""ActivePerceptionNet (paper section III.A, Fig. 2): from the 32x32x3 RGB crop of the detector's box, predict
``dt1``, the time in seconds until the detector's confidence on the turning rotor reaches its next peak.

Exactly the paper's layout: six conv2d layers, each followed by ReLU; then three fully connected layers, the
first two with ReLU and the last linear, giving one scalar (seconds)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

APNET_FORMAT = "uav-apnet/1"
DEFAULT_APNET_WEIGHTS = Path(__file__).resolve().parent / "weights" / "apnet.pt"
CROP = 32


class ActivePerceptionNet(nn.Module):
    """(B, 3, 32, 32) RGB in [0, 1] -> (B,) seconds to the next confidence peak."""

    def __init__(self, width: int = 32, fc: tuple[int, int] = (128, 32)) -> None:
        super().__init__()
        c = width
        self.features = nn.Sequential(
            nn.Conv2d(3, c, 3, 1, 1), nn.ReLU(inplace=True),  # 32x32
            nn.Conv2d(c, c, 3, 2, 1), nn.ReLU(inplace=True),  # 16x16
            nn.Conv2d(c, 2 * c, 3, 1, 1), nn.ReLU(inplace=True),
            nn.Conv2d(2 * c, 2 * c, 3, 2, 1), nn.ReLU(inplace=True),  # 8x8
            nn.Conv2d(2 * c, 4 * c, 3, 1, 1), nn.ReLU(inplace=True),
            nn.Conv2d(4 * c, 4 * c, 3, 2, 1), nn.ReLU(inplace=True),  # 4x4
        )
        self.head = nn.Sequential(
            nn.Flatten(),
            nn.Linear(4 * c * 4 * 4, fc[0]), nn.ReLU(inplace=True),
            nn.Linear(fc[0], fc[1]), nn.ReLU(inplace=True),
            nn.Linear(fc[1], 1),
        )
        self.width, self.fc = width, fc

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x)).squeeze(-1)


def crop_box(image_rgb: np.ndarray, u: float, v: float, w: float, h: float, size: int = CROP) -> np.ndarray:
    """The detector box (eq. 1: centre u, v and size w, h in pixels) cut from the image and resized to
    (size, size, 3) uint8 (area interpolation); parts outside the image are zero."""
    H, W = image_rgb.shape[:2]
    x1, y1 = int(np.floor(u - w / 2)), int(np.floor(v - h / 2))
    x2, y2 = int(np.ceil(u + w / 2)), int(np.ceil(v + h / 2))
    x2, y2 = max(x2, x1 + 1), max(y2, y1 + 1)
    out = np.zeros((y2 - y1, x2 - x1, 3), np.uint8)
    sx1, sy1, sx2, sy2 = max(x1, 0), max(y1, 0), min(x2, W), min(y2, H)
    if sx2 > sx1 and sy2 > sy1:
        out[sy1 - y1 : sy2 - y1, sx1 - x1 : sx2 - x1] = image_rgb[sy1:sy2, sx1:sx2]
    return cv2.resize(out, (size, size), interpolation=cv2.INTER_AREA)


def to_tensor(crops: np.ndarray) -> torch.Tensor:
    """(N, 32, 32, 3) uint8 -> (N, 3, 32, 32) float in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(crops)).permute(0, 3, 1, 2).float().div_(255.0)


def save_apnet(path: str | Path, net: ActivePerceptionNet, meta: dict) -> None:
    torch.save({"format": APNET_FORMAT, "width": net.width, "fc": list(net.fc), "state_dict": net.state_dict(), "meta": meta}, str(path))


def load_apnet(path: str | Path | None = None) -> tuple[ActivePerceptionNet, dict]:
    """Load ActivePerceptionNet weights; a wrong file raises ValueError naming it."""
    path = Path(path) if path is not None else DEFAULT_APNET_WEIGHTS
    if not path.is_file():
        raise ValueError(f"{path}: no such ActivePerceptionNet weights file")
    try:
        ck = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001
        raise ValueError(f"{path}: not a readable torch weights file ({type(exc).__name__})") from None
    if not isinstance(ck, dict) or ck.get("format") != APNET_FORMAT:
        raise ValueError(f"{path}: not ActivePerceptionNet weights (format {ck.get('format') if isinstance(ck, dict) else None!r})")
    try:
        net = ActivePerceptionNet(int(ck["width"]), tuple(ck["fc"]))
        net.load_state_dict(ck["state_dict"], strict=True)
    except (KeyError, RuntimeError, TypeError) as exc:
        raise ValueError(f"{path}: weights do not fit ActivePerceptionNet: {str(exc)[:300]}") from None
    return net.eval(), dict(ck.get("meta", {}))


class ActivePerception:
    """Inference wrapper: ``predict_dt(image_rgb, detection) -> seconds``, clamped to [0, max_dt_s]; a network
    calibrated at a viewpoint (:func:`companion.perception.apnet_calibration.calibrate_apnet`) carries the blade
    period ``period_s`` and its output is read modulo that period instead."""

    def __init__(self, net: ActivePerceptionNet, max_dt_s: float = 5.0, meta: dict | None = None,
                 period_s: float | None = None) -> None:
        self.net = net.eval()
        self.max_dt_s = max_dt_s
        self.meta = meta or {}
        self.period_s = period_s

    @classmethod
    def load(cls, path: str | Path | None = None) -> "ActivePerception":
        net, meta = load_apnet(path)
        return cls(net, float(meta.get("max_dt_s", 5.0)), meta)

    @torch.inference_mode()
    def predict_crops(self, crops: np.ndarray) -> np.ndarray:
        """(N, 32, 32, 3) uint8 RGB crops -> (N,) seconds."""
        y = self.net(to_tensor(crops)).numpy().astype(np.float64)
        if self.period_s is not None:
            return np.mod(y, self.period_s)
        return np.clip(y, 0.0, self.max_dt_s)

    def predict_dt(self, image_rgb: np.ndarray, u: float, v: float, w: float, h: float) -> float:
        return float(self.predict_crops(crop_box(image_rgb, u, v, w, h)[None])[0])
