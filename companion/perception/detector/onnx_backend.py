"""ONNX Runtime backend of the detector network: the fused (conv-BN folded) :class:`model.YoloDetector`, raw head
outputs before decode, run by ``onnxruntime`` on the CPU. Inference needs only ``onnxruntime``; making the file
needs ``onnx`` as well (:mod:`companion.perception.detector.export`).

The ONNX file carries in its ``metadata_props`` the sha256 of the torch weights file it was exported from
(:data:`META_SOURCE_SHA256`); :class:`OnnxNetwork` refuses a file whose hash is not that of the weights being
loaded (retrained weights, file not re-exported), of another format or shape, or whose outputs on a probe input
differ from the torch model's. Every refusal is a :class:`BackendError` whose message says why.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np
import torch
from torch import nn

INPUT_NAME = "images"  # (1, 3, H, W) float32 RGB in [0, 1]
OUTPUT_NAME = "raw"  # (1, A, 4 * reg_max + nc) float32, as YoloDetector.forward
ONNX_FORMAT = "uav-yolo-detector-onnx/1"
META_FORMAT = "uav.detector.format"
META_SOURCE_SHA256 = "uav.detector.source_sha256"
META_INPUT_WH = "uav.detector.input_wh"
EXPORT_HINT = "python -m companion.perception.detector.export --weights WEIGHTS"
PROBE_TOL = 1e-3  # largest raw-output difference to torch on the probe input, relative to max(1, |raw|)


class BackendError(RuntimeError):
    """A backend that cannot run; the message gives the reason (and the file)."""


def sha256_file(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def onnx_path_for(weights: str | Path) -> Path:
    """Where the ONNX export of a weights file lies: beside it, ``.onnx`` for ``.pt``."""
    return Path(weights).with_suffix(".onnx")


def _short(exc: Exception) -> str:
    """ONNX Runtime's error text without its error-code prefix and C++ source location, at most 300 characters."""
    msg = re.sub(r"^\[ONNXRuntimeError\] : \d+ : \w+ : ", "", " ".join(str(exc).split()))
    return re.sub(r"/onnxruntime_src/\S+ .*?\) ", "", msg)[:300]


class OnnxNetwork:
    """``net(x)``: (1, 3, H, W) float32 -> (1, A, C) float32 raw outputs, by an ONNX Runtime session (CPU, sequential
    execution, all graph optimisations, ``threads`` intra-op threads)."""

    def __init__(self, path: str | Path, source_sha256: str, input_wh: tuple[int, int], raw_shape: tuple[int, int], threads: int) -> None:
        try:
            import onnxruntime as ort
        except ImportError as exc:
            raise BackendError(f"onnxruntime is not installed ({exc})") from None
        path = Path(path)
        if not path.is_file():
            raise BackendError(f"{path}: no such ONNX file (make it with {EXPORT_HINT})")
        so = ort.SessionOptions()
        so.intra_op_num_threads = max(1, int(threads))
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        # the pool's threads sleep between runs instead of spinning: a frame comes every 80 ms and the cores are
        # shared (the SITL, torch, the other process of bench/detector_speed.py)
        so.add_session_config_entry("session.intra_op.allow_spinning", "0")
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.log_severity_level = 3  # errors only: a refusal is reported once, by the caller
        try:
            sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        except Exception as exc:  # noqa: BLE001 - corrupt file, unsupported opset, ...: all mean "cannot use it"
            raise BackendError(f"{path}: ONNX Runtime {ort.__version__} cannot load it ({type(exc).__name__}: {_short(exc)})") from None
        meta = sess.get_modelmeta().custom_metadata_map
        if meta.get(META_FORMAT) != ONNX_FORMAT:
            raise BackendError(f"{path}: format {meta.get(META_FORMAT)!r}, expected {ONNX_FORMAT!r}; re-export with {EXPORT_HINT}")
        got = meta.get(META_SOURCE_SHA256, "")
        if got != source_sha256:
            raise BackendError(f"{path}: stale, exported from weights with sha256 {got[:12] or '(none)'}..., the weights "
                               f"loaded have {source_sha256[:12]}...; re-export with {EXPORT_HINT}")
        w, h = input_wh
        ins, outs = sess.get_inputs(), sess.get_outputs()
        want_in, want_out = [1, 3, h, w], [1, *raw_shape]
        if [i.name for i in ins] != [INPUT_NAME] or list(ins[0].shape) != want_in:
            raise BackendError(f"{path}: input {[(i.name, i.shape) for i in ins]}, expected [{INPUT_NAME!r} {want_in}]")
        if [o.name for o in outs] != [OUTPUT_NAME] or list(outs[0].shape) != want_out:
            raise BackendError(f"{path}: output {[(o.name, o.shape) for o in outs]}, expected [{OUTPUT_NAME!r} {want_out}]")
        self.path = path
        self.threads = so.intra_op_num_threads
        self._sess = sess

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self._sess.run([OUTPUT_NAME], {INPUT_NAME: x})[0]

    @torch.inference_mode()
    def verify(self, model: nn.Module, input_wh: tuple[int, int], tol: float = PROBE_TOL) -> float:
        """Compare with the torch model on a fixed probe input; raises :class:`BackendError` past ``tol``.
        Returns the largest difference of the raw outputs."""
        w, h = input_wh
        x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
        ref = model(torch.from_numpy(x)).numpy()
        err = float(np.abs(self(x) - ref).max())
        if not err <= tol * max(1.0, float(np.abs(ref).max())):
            raise BackendError(f"{self.path}: outputs differ from the torch model's by {err:.3g} on the probe input")
        return err
