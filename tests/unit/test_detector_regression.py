"""Regression guards of the shipped detector that can fail: its mAP on a small fixed held-out set (80 images of
16 worlds rendered from a seed no training set used) stays above a floor, and the project's mAP equals
pycocotools' COCOeval on the same predictions (on that set and on synthetic ones with known structure)."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

from training.metrics import evaluate

HELD_OUT_SEED = 7301  # its worlds are [7301, i]; the training set is dataset seed 1, worlds [1, i] (model card)
HELD_OUT_IMAGES = 80
# measured when set (torch 2.13.0, the shipped weights, ONNX Runtime): mAP@0.5 0.924, mAP@0.5:0.95 0.753;
# the floor is 0.03 under each, so a retrained or broken detector that loses more than 3 points fails here
FLOOR_MAP50 = 0.894
FLOOR_MAP50_95 = 0.723


def coco_map(preds: list[np.ndarray], gts: list[tuple[np.ndarray, np.ndarray]], n_classes: int) -> tuple[float, float, list]:
    """pycocotools' COCOeval (bbox, maxDets 100, area 'all') on the same predictions: (mAP@0.5, mAP@0.5:0.95,
    per-class (AP@0.5, AP@0.5:0.95) or None for a class without ground truth)."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    images, anns, dets = [], [], []
    for i, (p, (gc, gb)) in enumerate(zip(preds, gts)):
        images.append({"id": i, "width": 640, "height": 480})
        for c, b in zip(gc, gb):
            w, h = float(b[2] - b[0]), float(b[3] - b[1])
            anns.append({"id": len(anns) + 1, "image_id": i, "category_id": int(c), "bbox": [float(b[0]), float(b[1]), w, h],
                         "area": w * h, "iscrowd": 0})
        for x1, y1, x2, y2, conf, c in p:
            dets.append({"image_id": i, "category_id": int(c), "bbox": [x1, y1, x2 - x1, y2 - y1], "score": float(conf)})
    gt = COCO()
    gt.dataset = {"images": images, "annotations": anns, "categories": [{"id": c} for c in range(n_classes)]}
    with contextlib.redirect_stdout(io.StringIO()):
        gt.createIndex()
        dt = gt.loadRes(dets) if dets else COCO()
        ev = COCOeval(gt, dt, "bbox")
        ev.evaluate()
        ev.accumulate()
    prec = ev.eval["precision"][:, :, :, 0, -1]  # T x R x K, area all, maxDets 100
    per = []
    for k in range(n_classes):
        pk = prec[:, :, k]
        per.append(None if (pk < 0).all() else (float(pk[0].mean()), float(pk.mean())))
    present = [x for x in per if x is not None]
    return float(np.mean([x[0] for x in present])), float(np.mean([x[1] for x in present])), per


def _agree(preds, gts, n_classes: int = 2) -> tuple[dict, float, float]:
    per, ov = evaluate(preds, gts, [f"c{k}" for k in range(n_classes)])
    m50, m5095, cper = coco_map(preds, gts, n_classes)
    assert ov["map50"] == pytest.approx(m50, abs=1e-6) and ov["map50_95"] == pytest.approx(m5095, abs=1e-6)
    for m, c in zip(per, cper):
        if c is not None:
            assert (m.ap50, m.ap50_95) == pytest.approx(c, abs=1e-6), m.name
    return ov, m50, m5095


def test_map_equals_pycocotools_on_synthetic_detections() -> None:
    """Jittered truths with random confidences, duplicates, false positives and misses: every branch of the
    matching (a duplicate is a false positive, a miss lowers recall, a loose box counts only at low IoU)."""
    rng = np.random.default_rng(4)
    for trial in range(5):
        preds, gts = [], []
        for _ in range(30):
            n = int(rng.integers(0, 5))
            xy = rng.uniform(0, 500, (n, 2))
            wh = rng.uniform(8, 140, (n, 2))
            gb = np.hstack([xy, xy + wh])
            gc = rng.integers(0, 2, n)
            rows = []

            def box(b, jit):  # a jittered box, corners kept in order (a detector's boxes are; COCOeval would
                q = b + jit   # ignore an inverted one, area < 0, where this project counts a false positive)
                return [min(q[0], q[2]), min(q[1], q[3]), max(q[0], q[2]), max(q[1], q[3])]

            for b, c in zip(gb, gc):
                if rng.random() < 0.15:
                    continue  # missed
                jit = rng.normal(0, 0.08 * (b[2:] - b[:2]).mean(), 4)
                rows.append([*box(b, jit), rng.uniform(0.2, 1.0), c])
                if rng.random() < 0.2:  # a duplicate, lower confidence
                    rows.append([*box(b, 2 * jit), rng.uniform(0.01, 0.5), c])
            for _ in range(int(rng.integers(0, 3))):  # false positives
                x, y = rng.uniform(0, 500, 2)
                rows.append([x, y, x + rng.uniform(8, 80), y + rng.uniform(8, 80), rng.uniform(0.01, 0.9),
                             int(rng.integers(0, 2))])
            preds.append(np.array(rows, dtype=np.float64).reshape(-1, 6))
            gts.append((gc, gb))
        ov, _, _ = _agree(preds, gts)
        assert 0.2 < ov["map50_95"] < ov["map50"] < 1.0  # neither trivial nor perfect: the test can tell


@pytest.fixture(scope="module")
def held_out(tmp_path_factory):
    """The shipped detector's predictions and the truths on the fixed held-out set (rendered here, ~10 s)."""
    import torch

    from companion.perception.detector.infer import Detector
    from training.detector_dataset import generate_detector_dataset
    from training.detector_eval import predict_split
    from configs.detector import load_detector_config

    torch.set_num_threads(1)
    d = tmp_path_factory.mktemp("held_out")
    generate_detector_dataset(d, HELD_OUT_IMAGES, HELD_OUT_SEED, load_detector_config("default"))
    det = Detector.load(None, conf_thres=0.001, iou_thres=0.6, max_det=100, min_std=0.0)
    preds, gts = [], []
    for split in ("train", "val", "test"):  # every split of this set is held out
        p, g = predict_split(det, d, split)
        preds += p
        gts += g
    return preds, gts


def test_shipped_detector_map_floor_on_a_fixed_held_out_set(held_out) -> None:
    preds, gts = held_out
    assert len(preds) == HELD_OUT_IMAGES
    _, ov = evaluate(preds, gts, ["wind_turbine", "electric_tower"])
    assert ov["map50"] >= FLOOR_MAP50 and ov["map50_95"] >= FLOOR_MAP50_95, ov


def test_map_equals_pycocotools_on_the_detectors_predictions(held_out) -> None:
    preds, gts = held_out
    _agree(preds, gts)
