"""Inference wrapper: ``Detector.load(path) -> .detect(image) -> list[Detection]`` with boxes as paper eq. (1):
(u, v) the box centre and (w, h) its size, in pixels of the given image.

Weights file (torch.save of a dict): ``format`` = WEIGHTS_FORMAT, ``spec`` (ModelSpec as dict), ``classes``,
``input_wh``, ``state_dict``, ``meta`` (training command, seed, figures). A file that does not match raises
:class:`WeightsError` naming the file. A blank, constant or corrupted frame yields ``[]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from companion.perception.detector.letterbox import letterbox
from companion.perception.detector.model import ConvBnAct, ModelSpec, YoloDetector, decode, make_anchors
from companion.perception.detector.nms import batched_nms

WEIGHTS_FORMAT = "uav-yolo-detector/1"
WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
DEFAULT_WEIGHTS = WEIGHTS_DIR / "detector.pt"


class WeightsError(ValueError):
    """Weights that cannot be used with this architecture; the message names the file."""


@dataclass(frozen=True)
class Detection:
    """One detection, eq. (1): centre (u, v) and size (w, h) in image pixels; confidence in [0, 1]."""

    u: float
    v: float
    w: float
    h: float
    confidence: float
    cls: int
    name: str

    def xyxy(self) -> tuple[float, float, float, float]:
        return (self.u - self.w / 2, self.v - self.h / 2, self.u + self.w / 2, self.v + self.h / 2)


def fuse_conv_bn(model: nn.Module) -> nn.Module:
    """Fold every BatchNorm into its conv (inference only; same outputs, fewer ops)."""
    for mod in model.modules():
        if isinstance(mod, ConvBnAct) and isinstance(mod.bn, nn.BatchNorm2d):
            c, b = mod.conv, mod.bn
            k = b.weight / torch.sqrt(b.running_var + b.eps)
            fused = nn.Conv2d(c.in_channels, c.out_channels, c.kernel_size, c.stride, c.padding, bias=True)
            fused.weight.data = (c.weight * k.reshape(-1, 1, 1, 1)).detach()
            fused.bias.data = (b.bias - b.running_mean * k).detach()
            mod.conv, mod.bn = fused, nn.Identity()
    return model


def save_weights(path: str | Path, model: YoloDetector, classes: list[str], input_wh: tuple[int, int], meta: dict[str, Any]) -> None:
    """Write a weights file that :meth:`Detector.load` accepts (half precision keeps it small)."""
    sd = {k: (v.half() if v.is_floating_point() else v) for k, v in model.state_dict().items()}
    torch.save(
        {"format": WEIGHTS_FORMAT, "spec": model.spec.to_dict(), "classes": list(classes), "input_wh": list(input_wh), "state_dict": sd, "meta": meta},
        str(path),
    )


def load_weights(path: str | Path) -> tuple[YoloDetector, list[str], tuple[int, int], dict[str, Any]]:
    """Read a weights file into a model; any mismatch raises :class:`WeightsError` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: no such weights file")
    try:
        ck = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is a weights error
        raise WeightsError(f"{path}: not a readable torch weights file ({type(exc).__name__}: {exc})") from None
    if not isinstance(ck, dict) or ck.get("format") != WEIGHTS_FORMAT:
        got = ck.get("format") if isinstance(ck, dict) else type(ck).__name__
        raise WeightsError(f"{path}: wrong weights format {got!r}, expected {WEIGHTS_FORMAT!r}")
    try:
        spec = ModelSpec.from_dict(ck["spec"])
        model = YoloDetector(spec)
        sd = {k: v.float() if v.is_floating_point() else v for k, v in ck["state_dict"].items()}
        model.load_state_dict(sd, strict=True)
        classes = list(ck["classes"])
        input_wh = (int(ck["input_wh"][0]), int(ck["input_wh"][1]))
    except (KeyError, TypeError, RuntimeError, ValueError) as exc:
        raise WeightsError(f"{path}: weights do not fit the detector architecture: {str(exc)[:300]}") from None
    if len(classes) != spec.nc:
        raise WeightsError(f"{path}: {len(classes)} class names for a {spec.nc}-class head")
    return model, classes, input_wh, dict(ck.get("meta", {}))


class Detector:
    """The shipped detector. ``detect`` takes an (H, W, 3) uint8 image, RGB by default (``bgr=True`` for OpenCV)."""

    def __init__(
        self,
        model: YoloDetector,
        classes: list[str],
        input_wh: tuple[int, int],
        conf_thres: float = 0.25,
        iou_thres: float = 0.5,
        max_det: int = 50,
        min_std: float = 2.0,
        meta: dict[str, Any] | None = None,
    ) -> None:
        self.model = fuse_conv_bn(model.eval())
        self.spec = model.spec
        self.classes = classes
        self.input_wh = input_wh
        self.conf_thres = conf_thres
        self.iou_thres = iou_thres
        self.max_det = max_det
        self.min_std = min_std
        self.meta = meta or {}
        self._anchors = make_anchors(input_wh[1], input_wh[0], self.spec.strides)

    @classmethod
    def load(cls, path: str | Path | None = None, config: str = "default", **overrides: Any) -> "Detector":
        """Load weights (default: the shipped ``companion/perception/weights/detector.pt``) and thresholds from
        ``configs/detector/<config>.yaml``; keyword overrides (conf_thres, iou_thres, ...) win."""
        from configs.detector import load_detector_config

        cfg = load_detector_config(config)
        if path is None:
            p = Path(cfg.weights)
            path = p if p.is_absolute() else WEIGHTS_DIR / p
        model, classes, input_wh, meta = load_weights(path)
        inf = cfg.inference
        kw = dict(conf_thres=inf.conf_thres, iou_thres=inf.iou_thres, max_det=inf.max_det, min_std=inf.min_std)
        kw.update(overrides)
        return cls(model, classes, input_wh, meta=meta, **kw)

    def _valid(self, image: Any) -> bool:
        if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3:
            return False
        if image.shape[0] < 8 or image.shape[1] < 8 or image.dtype != np.uint8:
            return False
        return float(image[::4, ::4].std()) >= self.min_std

    @torch.inference_mode()
    def predict_raw(self, images_rgb: list[np.ndarray]) -> list[np.ndarray]:
        """Batch inference: per image an (K, 6) array (x1, y1, x2, y2, confidence, class) in image pixels."""
        w_in, h_in = self.input_wh
        boxed, maps = [], []
        for im in images_rgb:
            lb, m = letterbox(im, w_in, h_in)
            boxed.append(lb)
            maps.append(m)
        x = torch.from_numpy(np.stack(boxed)).permute(0, 3, 1, 2).float().div_(255.0)
        raw = self.model(x)
        boxes, probs = decode(raw, self.spec, h_in, w_in, self._anchors)
        out = []
        for b in range(len(images_rgb)):
            det = batched_nms(boxes[b], probs[b], self.conf_thres, self.iou_thres, self.max_det).numpy().astype(np.float64)
            if len(det):
                det[:, :4] = maps[b].to_image(det[:, :4])
                hh, ww = images_rgb[b].shape[:2]
                det[:, [0, 2]] = det[:, [0, 2]].clip(0, ww)
                det[:, [1, 3]] = det[:, [1, 3]].clip(0, hh)
            out.append(det)
        return out

    def detect(self, image: np.ndarray, bgr: bool = False) -> list[Detection]:
        """Detections in ``image`` (H, W, 3) uint8, highest confidence first; [] for blank/corrupt frames."""
        if not self._valid(image):
            return []
        rgb = image[..., ::-1] if bgr else image
        rgb = np.ascontiguousarray(rgb)
        det = self.predict_raw([rgb])[0]
        res = []
        for x1, y1, x2, y2, conf, c in det:
            w, h = x2 - x1, y2 - y1
            if w <= 0 or h <= 0:
                continue
            ci = int(c)
            res.append(Detection((x1 + x2) / 2, (y1 + y2) / 2, w, h, float(conf), ci, self.classes[ci]))
        return res
