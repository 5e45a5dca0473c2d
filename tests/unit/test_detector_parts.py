"""Detector parts with known answers: CIoU, DFL, task-aligned assignment, NMS, letterbox, decode, metrics,
weights checks and bad frames."""

import logging

import cv2
import numpy as np
import pytest
import torch

from companion.perception.detector.boxes import box_iou, ciou
from companion.perception.detector.infer import Detector, WeightsError, grey_std, load_weights, save_weights
from companion.perception.detector.letterbox import interpolation, letterbox
from companion.perception.detector.loss import DetectionLoss, assign_task_aligned, dfl_loss
from companion.perception.detector.model import ModelSpec, YoloDetector, decode, dfl_expect, make_anchors
from companion.perception.detector.nms import batched_nms, nms
from training.metrics import average_precision, evaluate

SMALL = ModelSpec(nc=2, reg_max=8, widths=(8, 8, 16, 16, 16), depths=(1, 1, 1, 1), neck_width=8, head_width=8)


def test_iou_and_ciou_known_values():
    a = torch.tensor([[0.0, 0, 10, 10]])
    b = torch.tensor([[5.0, 0, 15, 10]])
    assert box_iou(a, b).item() == pytest.approx(50 / 150)
    assert ciou(a[0], a[0]).item() == pytest.approx(1.0, abs=1e-6)
    # same shape, centres 5 px apart, enclosing box 15x10: CIoU = IoU - 25/325
    assert ciou(a[0], b[0]).item() == pytest.approx(50 / 150 - 25 / 325, abs=1e-5)
    far = torch.tensor([100.0, 100, 110, 110])
    assert ciou(a[0], far).item() < 0


def test_dfl_loss_is_smallest_at_the_target():
    R = 8
    target = torch.tensor([[2.3, 0.5, 6.0, 4.75]])
    best = torch.full((1, 4, R), -20.0)
    for s, t in enumerate(target[0].tolist()):
        lo = int(t)
        best[0, s, lo] = float(np.log(lo + 1 - t + 1e-9))
        if lo + 1 < R:
            best[0, s, lo + 1] = float(np.log(t - lo + 1e-9))
    l_best = dfl_loss(best.reshape(1, -1), target, R).item()
    l_rand = dfl_loss(torch.randn(1, 4 * R), target, R).item()
    assert l_best < l_rand
    # the integral of that distribution is the target itself
    assert torch.allclose(dfl_expect(best.reshape(1, -1), R), target.clamp(max=R - 1 - 0.01), atol=0.02)


def test_anchors_and_assigner():
    anchors, strides = make_anchors(64, 64, (8, 16, 32))
    assert anchors.shape == (64 + 16 + 4, 2)
    assert anchors[0].tolist() == [4.0, 4.0] and strides[-1].item() == 32
    A = anchors.shape[0]
    gt = torch.tensor([[[8.0, 8, 40, 40]]])
    boxes = gt.expand(1, A, 4).clone()  # every prediction is perfect, so alignment = score^0.5
    scores = torch.full((1, A, 2), 0.5)
    tb, ts, fg = assign_task_aligned(scores, boxes, anchors, strides, torch.tensor([[1]]), gt, torch.tensor([[True]]), topk=5)
    assert int(fg.sum()) == 5
    inside = ((anchors >= 8) & (anchors <= 40)).all(1)
    assert bool((fg[0] <= inside).all())  # positives lie inside the truth box
    assert torch.allclose(tb[0, fg[0]], gt[0, 0].expand(5, 4))
    assert (ts[0, fg[0], 0] == 0).all() and torch.allclose(ts[0, fg[0], 1], torch.ones(5))  # best IoU = 1


def test_tiny_box_still_gets_a_positive():
    anchors, strides = make_anchors(64, 64, (8, 16, 32))
    A = anchors.shape[0]
    gt = torch.tensor([[[17.0, 17, 19, 20]]])  # 2x3 px, between cell centres 12 and 20
    tb, ts, fg = assign_task_aligned(torch.full((1, A, 2), 0.5), gt.expand(1, A, 4).clone(), anchors, strides,
                                     torch.tensor([[0]]), gt, torch.tensor([[True]]))
    assert int(fg.sum()) >= 1


def test_nms_known_answer():
    b = torch.tensor([[0.0, 0, 10, 10], [1, 1, 11, 11], [50, 50, 60, 60], [0, 0, 10, 9]])
    s = torch.tensor([0.9, 0.8, 0.7, 0.95])
    assert nms(b, s, 0.5).tolist() == [3, 2]
    probs = torch.tensor([[0.9, 0.0], [0.0, 0.85], [0.1, 0.0]])
    boxes = torch.tensor([[0.0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 10, 10]])
    out = batched_nms(boxes, probs, conf_thres=0.25, iou_thres=0.5)
    assert out[:, 5].tolist() == [0.0, 1.0]  # class-aware: the same box survives once per class


def test_letterbox_round_trip():
    img = np.zeros((480, 640, 3), np.uint8)
    out, m = letterbox(img, 320, 256)
    assert out.shape == (256, 320, 3) and m.scale == 0.5 and m.pad_y == 8 and m.pad_x == 0
    b = np.array([[100.0, 50, 300, 400]])
    assert np.allclose(m.to_image(m.to_input(b)), b)
    assert np.allclose(m.to_input(b), [[50, 33, 150, 208]])


def test_letterbox_resizes_by_name():
    """'area' averages blocks where the image shrinks, 'linear' samples bilinearly: on a 1-px stripe pattern halved,
    area gives the stripes' mean everywhere, bilinear at the pixel centres does too; at 0.6 bilinear aliases."""
    img = np.zeros((480, 640, 3), np.uint8)
    img[:, ::2] = 200  # vertical 1-px stripes, mean 100
    area, _ = letterbox(img, 384, 288, "area")
    lin, _ = letterbox(img, 384, 288, "linear")
    assert abs(float(area.mean()) - 100) < 1 and float(area.std()) < 45  # averaged: 2/3 of a stripe or more each
    assert float(lin.std()) > float(area.std())  # bilinear keeps more of the stripes (aliased)
    assert interpolation(0.6, "area") == cv2.INTER_AREA and interpolation(1.5, "area") == cv2.INTER_LINEAR
    assert interpolation(0.6, "linear") == cv2.INTER_LINEAR
    with pytest.raises(ValueError, match="nearest"):
        letterbox(img, 384, 288, "nearest")


def test_grey_std_is_numpys():
    rng = np.random.default_rng(3)
    for shape in [(480, 640, 3), (9, 8, 3)]:
        img = (rng.random(shape) * rng.uniform(1, 255)).astype(np.uint8)
        assert grey_std(img[::4, ::4]) == pytest.approx(float(img[::4, ::4].std()), rel=1e-9, abs=1e-9)
    assert grey_std(np.full((20, 20, 3), 7, np.uint8)) == 0.0


def test_decode_shapes_and_loss_backward():
    torch.manual_seed(0)
    m = YoloDetector(SMALL)
    x = torch.rand(2, 3, 64, 96)
    raw = m(x)
    assert raw.shape == (2, 8 * 12 + 4 * 6 + 2 * 3, 4 * 8 + 2)
    boxes, probs = decode(raw, SMALL, 64, 96)
    assert boxes.shape == (2, raw.shape[1], 4) and bool(((probs >= 0) & (probs <= 1)).all())
    loss, parts = DetectionLoss(SMALL)(raw, torch.tensor([[0], [1]]), torch.tensor([[[10.0, 10, 40, 50]], [[0, 0, 0, 0]]]),
                                       torch.tensor([[True], [False]]), 64, 96)
    loss.backward()
    assert torch.isfinite(loss) and parts["box"] > 0
    assert m.cls_head[0][-1].weight.grad.abs().sum() > 0


def test_average_precision_known():
    assert average_precision(np.array([0.5, 1.0]), np.array([1.0, 1.0])) == pytest.approx(1.0)
    # half the objects found at precision 1, never the rest: 51 of 101 recall points
    assert average_precision(np.array([0.5]), np.array([1.0])) == pytest.approx(51 / 101)
    g = [(np.array([0, 1]), np.array([[0, 0, 10, 10], [20, 20, 40, 40.0]]))]
    p = [np.array([[0, 0, 10, 10, 0.9, 0], [50, 50, 60, 60, 0.8, 1], [20, 20, 40, 40, 0.3, 1]])]
    per, ov = evaluate(p, g, ["a", "b"])
    assert per[0].ap50 == pytest.approx(1.0) and per[1].ap50 == pytest.approx(0.5, abs=0.01)
    assert per[1].precision == pytest.approx(0.5) and per[1].recall == pytest.approx(1.0)


def test_weights_round_trip_and_wrong_architecture(tmp_path):
    m = YoloDetector(SMALL).eval()
    p = tmp_path / "w.pt"
    save_weights(p, m, ["wind_turbine", "electric_tower"], (96, 64), {"seed": 1})
    m2, classes, wh, meta = load_weights(p)
    assert classes == ["wind_turbine", "electric_tower"] and wh == (96, 64) and meta["seed"] == 1
    x = torch.rand(1, 3, 64, 96)
    assert torch.allclose(m2.eval()(x), m(x), atol=0.05)  # half-precision storage
    ck = torch.load(p, weights_only=True)
    ck["spec"]["neck_width"] = 16  # weights of another architecture
    bad = tmp_path / "other_arch.pt"
    torch.save(ck, bad)
    with pytest.raises(WeightsError, match="other_arch.pt: weights do not fit"):
        load_weights(bad)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00garbage")
    with pytest.raises(WeightsError, match="junk.pt"):
        load_weights(junk)
    torch.save({"state_dict": {}}, tmp_path / "noformat.pt")
    with pytest.raises(WeightsError, match="noformat.pt: wrong weights format"):
        load_weights(tmp_path / "noformat.pt")


def test_load_warns_when_run_with_another_resize_than_trained(tmp_path, caplog):
    m = YoloDetector(SMALL).eval()
    lin, old = tmp_path / "lin.pt", tmp_path / "old.pt"
    save_weights(lin, m, ["wind_turbine", "electric_tower"], (96, 64), {"resize": "linear"})
    save_weights(old, m, ["wind_turbine", "electric_tower"], (96, 64), {})  # before the field: trained with area
    with caplog.at_level(logging.WARNING, logger="companion.perception.detector.infer"):
        Detector.load(lin, backend="torch", resize="linear")
        Detector.load(old, backend="torch", resize="area")
        assert not caplog.records
        det = Detector.load(lin, backend="torch", resize="area")
    assert det.resize == "area"  # the caller's choice runs, with one warning naming the file and both resizes
    assert len(caplog.records) == 1 and "lin.pt was trained with the linear" in caplog.text and "with area" in caplog.text


def test_blank_and_corrupt_frames_give_no_detection(tmp_path):
    m = YoloDetector(SMALL).eval()
    det = Detector(m, ["wind_turbine", "electric_tower"], (96, 64), conf_thres=0.0001)
    assert det.detect(np.zeros((480, 640, 3), np.uint8)) == []
    assert det.detect(np.full((480, 640, 3), 255, np.uint8)) == []
    assert det.detect(np.zeros((480, 640), np.uint8)) == []
    assert det.detect(np.zeros((0, 0, 3), np.uint8)) == []
    assert det.detect(None) == []  # type: ignore[arg-type]
    assert det.detect(np.random.default_rng(0).random((480, 640, 3))) == []  # float, not a uint8 frame
    noise = np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    out = det.detect(noise)  # a valid frame runs; boxes (if any) lie inside it
    assert all(0 <= d.u <= 640 and 0 <= d.v <= 480 and d.w > 0 and d.h > 0 for d in out)
