"""The detector's inference backends and its pre/post-processing: ONNX Runtime and torch give the same boxes; the
buffered letterbox and the decode of the candidates only give what letterbox + decode + batched_nms on every
anchor gave; an ONNX file that cannot be used (onnxruntime missing, no file, corrupt, stale, unknown opset, wrong
outputs) falls back to torch with one warning and the same boxes."""

import logging
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from companion.perception.detector.boxes import box_iou_np
from companion.perception.detector.infer import DEFAULT_WEIGHTS, Detector, save_weights
from companion.perception.detector.letterbox import letterbox
from companion.perception.detector.model import ModelSpec, YoloDetector, decode
from companion.perception.detector.nms import batched_nms
from companion.perception.detector.onnx_backend import META_SOURCE_SHA256, onnx_path_for, sha256_file
from training.synthetic import draw_scene

torch.set_num_threads(1)
SHIPPED_ONNX = onnx_path_for(DEFAULT_WEIGHTS)
LOGGER = "companion.perception.detector.infer"


@pytest.fixture(scope="module")
def frames() -> list[np.ndarray]:
    """Fixed synthetic 640x480 scenes (seeds 0-7); several hold a turbine or a tower the detector finds."""
    return [draw_scene(np.random.default_rng(s))[0] for s in range(8)]


@pytest.fixture(scope="module")
def torch_det() -> Detector:
    return Detector.load(backend="torch")


@pytest.fixture(scope="module")
def ort_det() -> Detector:
    return Detector.load(backend="onnxruntime")


def reference_predict(det: Detector, img: np.ndarray) -> tuple[np.ndarray, int]:
    """The pre/post-processing before the fast path: letterbox, tensor, decode of every anchor, batched_nms, boxes
    to the frame. Returns the (K, 6) rows and how many (anchor, class) scores passed the threshold."""
    w, h = det.input_wh
    lb, m = letterbox(img, w, h, det.resize)
    x = torch.from_numpy(lb[None]).permute(0, 3, 1, 2).float().div_(255.0)
    with torch.inference_mode():
        boxes, probs = decode(det.model(x), det.spec, h, w, det._anchors)
        d = batched_nms(boxes[0], probs[0], det.conf_thres, det.iou_thres, det.max_det).numpy().astype(np.float64)
    if len(d):
        d[:, :4] = m.to_image(d[:, :4])
        d[:, [0, 2]] = d[:, [0, 2]].clip(0, img.shape[1])
        d[:, [1, 3]] = d[:, [1, 3]].clip(0, img.shape[0])
    return d, int((probs[0] > det.conf_thres).sum())


def test_shipped_onnx_is_exported_from_the_shipped_weights(ort_det):
    import onnxruntime as ort

    assert SHIPPED_ONNX.is_file(), "run: python -m companion.perception.detector.export"
    meta = ort.InferenceSession(str(SHIPPED_ONNX), providers=["CPUExecutionProvider"]).get_modelmeta().custom_metadata_map
    assert meta[META_SOURCE_SHA256] == sha256_file(DEFAULT_WEIGHTS), "stale: python -m companion.perception.detector.export"
    assert ort_det.backend == "onnxruntime" and ort_det.onnx.threads == torch.get_num_threads() == 1


def test_backends_give_the_same_boxes(frames, torch_det, ort_det):
    found = 0
    for img in frames:
        a, b = torch_det.detect(img), ort_det.detect(img)
        assert [d.cls for d in a] == [d.cls for d in b]
        if a:
            iou = box_iou_np(np.array([d.xyxy() for d in a]), np.array([d.xyxy() for d in b]))
            assert np.diag(iou).min() >= 0.99
            assert max(abs(p.confidence - q.confidence) for p, q in zip(a, b)) <= 1e-3
        found += len(a)
    assert found >= 4  # the frames do test something


@pytest.mark.parametrize("conf", [0.25, 1e-3, 1e-6])
def test_fast_prepost_equals_the_reference(frames, conf):
    det = Detector.load(backend="torch", conf_thres=conf, max_det=100)
    imgs = list(frames[:4])
    imgs.append(np.ascontiguousarray(frames[3][40:440]))  # 640x400: letterbox with bands
    imgs.append(np.ascontiguousarray(frames[0][:288, :384]))  # the input size: no resize
    many = 0
    for img in imgs:
        ref, n_scores = reference_predict(det, img)
        many = max(many, n_scores)
        for out in (det.predict_raw([img])[0], det.predict_raw([np.ascontiguousarray(img[..., ::-1])], bgr=True)[0]):
            assert out.shape == ref.shape
            assert np.array_equal(out[:, 5], ref[:, 5])  # same classes, same order
            assert np.abs(out[:, :4] - ref[:, :4]).max(initial=0) <= 1e-3
            assert np.abs(out[:, 4] - ref[:, 4]).max(initial=0) <= 1e-6
    assert conf > 1e-6 or many > 300  # at conf 1e-6 the 300-candidate cut is exercised
    for b, im in zip(det.predict_raw(imgs[:3]), imgs[:3]):  # a batch: as one by one (up to the convolutions' rounding)
        one = det.predict_raw([im])[0]
        assert b.shape == one.shape and np.array_equal(b[:, 5], one[:, 5]) and np.abs(b - one).max(initial=0) <= 1e-3


def _stale_weights(d: Path) -> Path:
    """The shipped weights saved again with other metadata: other bytes, same network (retrained, not exported)."""
    ck = torch.load(DEFAULT_WEIGHTS, map_location="cpu", weights_only=True)
    ck["meta"] = {**ck.get("meta", {}), "note": "saved again"}
    torch.save(ck, d / "detector.pt")
    return d / "detector.pt"


def _other_network_same_hash(pt: Path, onnx_file: Path) -> None:
    """An ONNX file of untrained weights that claims the hash of ``pt``: only the probe check can catch it."""
    onnx = pytest.importorskip("onnx")
    from companion.perception.detector.export import export_onnx

    ck = torch.load(pt, map_location="cpu", weights_only=True)
    other = onnx_file.with_name("other.pt")
    torch.manual_seed(0)
    save_weights(other, YoloDetector(ModelSpec.from_dict(ck["spec"])), ck["classes"], tuple(ck["input_wh"]), {})
    export_onnx(other, onnx_file)
    proto = onnx.load(str(onnx_file))
    for p in proto.metadata_props:
        if p.key == META_SOURCE_SHA256:
            p.value = sha256_file(pt)
    onnx.save(proto, str(onnx_file))


@pytest.mark.parametrize("case", ["missing", "corrupt", "stale", "opset", "no_onnxruntime", "wrong_outputs"])
def test_unusable_onnx_falls_back_to_torch_with_one_warning(case, tmp_path, frames, torch_det, caplog, monkeypatch):
    pt = tmp_path / "detector.pt"
    shutil.copy(DEFAULT_WEIGHTS, pt)
    onnx_file = onnx_path_for(pt)
    reason = {"missing": "no such ONNX file", "corrupt": "cannot load", "stale": "stale", "opset": "cannot load",
              "no_onnxruntime": "onnxruntime is not installed", "wrong_outputs": "differ from the torch model"}[case]
    if case == "corrupt":
        onnx_file.write_bytes(SHIPPED_ONNX.read_bytes()[:5000])
    elif case == "stale":
        pt = _stale_weights(tmp_path)
        shutil.copy(SHIPPED_ONNX, onnx_file)
    elif case == "opset":
        onnx = pytest.importorskip("onnx")
        proto = onnx.load(str(SHIPPED_ONNX))
        proto.opset_import[0].version = 99
        onnx.save(proto, str(onnx_file))
    elif case == "no_onnxruntime":
        shutil.copy(SHIPPED_ONNX, onnx_file)
        monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import fails as if not installed
    elif case == "wrong_outputs":
        _other_network_same_hash(pt, onnx_file)
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        det = Detector.load(pt, backend="onnxruntime")
    warnings = [r for r in caplog.records if r.name == LOGGER and r.levelno == logging.WARNING]
    assert det.backend == "torch" and det.onnx is None
    assert len(warnings) == 1 and reason in warnings[0].getMessage(), [r.getMessage() for r in warnings]
    for img in frames[:4]:  # still the right boxes
        a, b = det.predict_raw([img])[0], torch_det.predict_raw([img])[0]
        assert a.shape == b.shape and np.abs(a - b).max(initial=0) <= 1e-3


def test_blank_frames_give_nothing_on_both_backends(torch_det, ort_det):
    for det in (torch_det, ort_det):
        assert det.detect(np.zeros((480, 640, 3), np.uint8)) == []
        assert det.detect(np.full((480, 640, 3), 128, np.uint8)) == []
        assert det.detect(np.zeros((480, 640), np.uint8)) == []


def test_backend_choice_and_threads(tmp_path):
    from configs.detector import load_detector_config
    from configs.loader import ConfigError

    assert load_detector_config().inference.backend in ("onnxruntime", "torch")
    assert Detector.load(backend="onnxruntime", threads=2).onnx.threads == 2
    with pytest.raises(ValueError, match="unknown detector backend"):
        Detector.load(backend="tensorrt")
    text = (Path(__file__).resolve().parents[2] / "configs/detector/default.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("backend: onnxruntime", "backend: tensorrt").replace("backend: torch", "backend: tensorrt"))
    with pytest.raises(ConfigError, match="backend"):
        load_detector_config(str(bad))
