"""Inference wrapper: ``Detector.load(path) -> .detect(image) -> list[Detection]`` with boxes as paper eq. (1):
(u, v) the box centre and (w, h) its size, in pixels of the given image.

Weights file (torch.save of a dict): ``format`` = WEIGHTS_FORMAT, ``spec`` (ModelSpec as dict), ``classes``,
``input_wh``, ``state_dict``, ``meta`` (training command, seed, figures). A file that does not match raises
:class:`WeightsError` naming the file. A blank, constant or corrupted frame yields ``[]``.

Backends (``inference.backend`` in the config, or ``Detector.load(backend=...)``): ``torch`` runs the fused model,
``onnxruntime`` its ONNX export beside the weights (:mod:`onnx_backend`). An ONNX backend that cannot run falls
back to torch with one logged warning giving the reason; :attr:`Detector.backend` says which one runs.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import torch
from torch import nn

from companion.perception.detector.letterbox import LetterboxMap
from companion.perception.detector.model import ConvBnAct, ModelSpec, YoloDetector, make_anchors
from companion.perception.detector.prepost import Preprocessor, postprocess

if TYPE_CHECKING:
    from companion.perception.detector.onnx_backend import OnnxNetwork

WEIGHTS_FORMAT = "uav-yolo-detector/1"
WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
DEFAULT_WEIGHTS = WEIGHTS_DIR / "detector.pt"
BACKENDS = ("onnxruntime", "torch")

log = logging.getLogger(__name__)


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


def trained_resize(meta: dict[str, Any]) -> str:
    """The letterbox interpolation the weights were trained with (their ``meta["resize"]``; weights from before
    that field was written were trained with ``"area"``)."""
    return str(meta.get("resize", "area"))


def grey_std(image: np.ndarray) -> float:
    """The standard deviation of all of an (H, W, 3) image's values (``image.std()``), by OpenCV's per-channel
    means and deviations on a contiguous copy: a quarter of NumPy's time on a strided view."""
    mean, sd = cv2.meanStdDev(np.ascontiguousarray(image))
    return float(np.sqrt(np.mean(sd**2 + (mean - mean.mean()) ** 2)))


class Detector:
    """The shipped detector. ``detect`` takes an (H, W, 3) uint8 image, RGB by default (``bgr=True`` for OpenCV).
    ``onnx``: an ONNX Runtime network for the same (fused) model; None runs the torch model."""

    def __init__(
        self,
        model: YoloDetector,
        classes: list[str],
        input_wh: tuple[int, int],
        conf_thres: float = 0.25,
        iou_thres: float = 0.5,
        max_det: int = 50,
        min_std: float = 2.0,
        resize: str = "area",
        meta: dict[str, Any] | None = None,
        onnx: "OnnxNetwork | None" = None,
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
        self.onnx = onnx
        self._anchors = make_anchors(input_wh[1], input_wh[0], self.spec.strides)
        self._anchor_arrays = (self._anchors[0].numpy(), self._anchors[1].numpy())  # for postprocess
        self._pre = Preprocessor(*input_wh, resize=resize)
        self._lock = threading.Lock()  # the pre-processing buffers are shared between calls

    @property
    def resize(self) -> str:
        """The letterbox interpolation this detector runs (``inference.resize``: ``"area"`` or ``"linear"``)."""
        return self._pre.resize

    @property
    def backend(self) -> str:
        """The backend that runs the network: ``"onnxruntime"`` or ``"torch"``."""
        return "torch" if self.onnx is None else "onnxruntime"

    @classmethod
    def load(
        cls,
        path: str | Path | None = None,
        config: str = "default",
        backend: str | None = None,
        onnx_path: str | Path | None = None,
        threads: int | None = None,
        **overrides: Any,
    ) -> "Detector":
        """Load weights (default: the shipped ``companion/perception/weights/detector.pt``) and thresholds from
        ``configs/detector/<config>.yaml``; keyword overrides (conf_thres, iou_thres, ...) win. ``backend``
        (default ``inference.backend``): ``"onnxruntime"`` runs ``onnx_path`` (default: beside the weights,
        ``.onnx``) on ``threads`` intra-op threads (default ``torch.get_num_threads()`` now); if it cannot, one
        warning is logged and torch runs. ``"torch"``: the fused torch model."""
        from configs.detector import load_detector_config

        cfg = load_detector_config(config)
        if path is None:
            p = Path(cfg.weights)
            path = p if p.is_absolute() else WEIGHTS_DIR / p
        backend = backend or cfg.inference.backend
        if backend not in BACKENDS:
            raise ValueError(f"unknown detector backend {backend!r}; one of {BACKENDS}")
        model, classes, input_wh, meta = load_weights(path)
        inf = cfg.inference
        kw = dict(conf_thres=inf.conf_thres, iou_thres=inf.iou_thres, max_det=inf.max_det, min_std=inf.min_std,
                  resize=inf.resize)
        kw.update(overrides)
        trained = trained_resize(meta)
        if kw["resize"] != trained:
            log.warning("detector: %s was trained with the %s letterbox resize, run here with %s (inference.resize):"
                        " expect lower accuracy", path, trained, kw["resize"])
        det = cls(model, classes, input_wh, meta=meta, **kw)
        if backend == "onnxruntime":
            det.onnx = _open_onnx(det, Path(path), onnx_path, torch.get_num_threads() if threads is None else threads)
        return det

    def usable(self, image: Any) -> bool:
        """Whether :meth:`detect` runs the network on ``image``: (H, W, 3) uint8 of at least 8x8 pixels, not blank
        (grey standard deviation at least ``min_std``); otherwise it returns []."""
        if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3:
            return False
        if image.shape[0] < 8 or image.shape[1] < 8 or image.dtype != np.uint8:
            return False
        return grey_std(image[::8, ::8]) >= self.min_std  # 4800 samples of a 640x480 frame: 0.05 ms (0.16 at ::4)

    def network(self, x: np.ndarray) -> np.ndarray:
        """The network alone, by the backend in use: input (B, 3, H, W) float32 in [0, 1] -> raw head outputs
        (B, A, 4 * reg_max + nc) float32 (:meth:`model.YoloDetector.forward`)."""
        if self.onnx is None:
            with torch.inference_mode():
                return self.model(torch.from_numpy(x)).numpy()
        if len(x) == 1:
            return self.onnx(x)
        return np.concatenate([self.onnx(x[i : i + 1]) for i in range(len(x))])  # the export has batch 1

    @torch.inference_mode()
    def predict_raw(self, images_rgb: list[np.ndarray], bgr: bool = False) -> list[np.ndarray]:
        """Batch inference: per image an (K, 6) array (x1, y1, x2, y2, confidence, class) in image pixels. The
        three steps (:meth:`prepare`, :meth:`network`, :meth:`finish`) are what ``bench/detector_speed.py`` times."""
        with self._lock:
            x, maps = self.prepare(images_rgb, bgr)
            raw = self.network(x)
        return self.finish(raw, maps, [im.shape[:2] for im in images_rgb])

    def prepare(self, images_rgb: list[np.ndarray], bgr: bool = False) -> tuple[np.ndarray, list[LetterboxMap]]:
        """Pre-processing: the letterboxed network input (B, 3, H, W) float32 in [0, 1] (a reused buffer) and each
        image's letterbox map."""
        return self._pre(images_rgb, bgr)

    def finish(self, raw: np.ndarray, maps: list[LetterboxMap], shapes_hw: list[tuple[int, int]]) -> list[np.ndarray]:
        """Post-processing: raw outputs (B, A, C) -> per image (K, 6) rows in image pixels (decode, NMS, the
        letterbox undone, clipped to the image of shape (H, W))."""
        out = []
        for b, (m, (hh, ww)) in enumerate(zip(maps, shapes_hw)):
            det = postprocess(raw[b], self._anchor_arrays, self.spec.reg_max, self.conf_thres, self.iou_thres, self.max_det)
            det = det.astype(np.float64)
            if len(det):
                det[:, :4] = m.to_image(det[:, :4])
                det[:, [0, 2]] = det[:, [0, 2]].clip(0, ww)
                det[:, [1, 3]] = det[:, [1, 3]].clip(0, hh)
            out.append(det)
        return out

    def detect(self, image: np.ndarray, bgr: bool = False) -> list[Detection]:
        """Detections in ``image`` (H, W, 3) uint8, highest confidence first; [] for blank/corrupt frames."""
        if not self.usable(image):
            return []
        det = self.predict_raw([image], bgr=bgr)[0]
        res = []
        for x1, y1, x2, y2, conf, c in det:
            w, h = x2 - x1, y2 - y1
            if w <= 0 or h <= 0:
                continue
            ci = int(c)
            res.append(Detection((x1 + x2) / 2, (y1 + y2) / 2, w, h, float(conf), ci, self.classes[ci]))
        return res


def _open_onnx(det: Detector, weights: Path, onnx_path: str | Path | None, threads: int) -> "OnnxNetwork | None":
    """The ONNX Runtime network for ``det``'s weights, checked (hash, shapes, probe outputs); None, with one
    warning giving the reason, if it cannot run."""
    from companion.perception.detector.onnx_backend import BackendError, OnnxNetwork, onnx_path_for, sha256_file

    src = onnx_path_for(weights) if onnx_path is None else Path(onnx_path)
    try:
        n_anchors = int(det._anchors[0].shape[0])
        net = OnnxNetwork(src, sha256_file(weights), det.input_wh, (n_anchors, 4 * det.spec.reg_max + det.spec.nc), threads)
        net.verify(det.model, det.input_wh)
        return net
    except BackendError as exc:
        log.warning("detector: ONNX Runtime backend not used, running torch instead: %s", exc)
        return None
