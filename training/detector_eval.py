"""Detector evaluation on a YOLO split: P, R (at the configured confidence), AP@0.5 and AP@0.5:0.95 per class
and overall, and precision-recall curves as a PNG (paper Fig. 8)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from companion.perception.detector.infer import Detector
from training.detector_data import read_image_rgb
from training.metrics import ClassMetrics, evaluate
from training.yolo_format import list_split, parse_labels, read_data_yaml


def predict_split(det: Detector, data: str | Path, split: str, batch: int = 16):
    """Run ``det`` (thresholds as set on it) on a split; returns per-image predictions and truths (image px)."""
    spec = read_data_yaml(data)
    if spec.classes != det.classes:
        raise ValueError(f"{Path(data) / 'data.yaml'}: classes {spec.classes} differ from the weights' {det.classes}")
    pairs = list_split(spec, split)
    preds, gts = [], []
    for i in range(0, len(pairs), batch):
        chunk = pairs[i : i + batch]
        imgs = [read_image_rgb(ip) for ip, _ in chunk]
        for (ip, lp), im in zip(chunk, imgs):
            gts.append(parse_labels(lp.read_text(), im.shape[1], im.shape[0], len(spec.classes), lp))
        preds.extend(det.predict_raw(imgs))
    return preds, gts


def pr_curves_png(metrics: list[ClassMetrics], path: str | Path, title: str = "") -> Path:
    """Draw one precision-recall panel per class (IoU 0.5), like the paper's Fig. 8; returns the path."""
    W, H, m = 420, 380, 50
    panels = []
    for cm in metrics:
        img = np.full((H, W, 3), 255, np.uint8)
        x0, y0, x1, y1 = m, 20, W - 20, H - m
        cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 0), 1)
        for t in np.linspace(0, 1, 6):
            xx = int(x0 + t * (x1 - x0))
            yy = int(y1 - t * (y1 - y0))
            cv2.line(img, (xx, y1), (xx, y1 + 4), (0, 0, 0), 1)
            cv2.putText(img, f"{t:.1f}", (xx - 10, y1 + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
            cv2.line(img, (x0 - 4, yy), (x0, yy), (0, 0, 0), 1)
            cv2.putText(img, f"{t:.1f}", (x0 - 34, yy + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
        if len(cm.curve_recall):
            r = np.concatenate(([0.0], cm.curve_recall))
            p = np.concatenate(([cm.curve_precision[0]], cm.curve_precision))
            p = np.flip(np.maximum.accumulate(np.flip(p)))
            pts = np.stack([x0 + r * (x1 - x0), y1 - p * (y1 - y0)], 1).astype(np.int32)
            cv2.polylines(img, [pts], False, (200, 80, 0), 2)
        cv2.putText(img, f"{cm.name}  AP50 {cm.ap50:.3f}  AP50-95 {cm.ap50_95:.3f}", (x0, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1)
        cv2.putText(img, "recall", (W // 2 - 20, H - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
        cv2.putText(img, "precision", (2, y0 + 10), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1)
        panels.append(img)
    out = np.concatenate(panels, 1)
    if title:
        band = np.full((24, out.shape[1], 3), 255, np.uint8)
        cv2.putText(band, title, (8, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
        out = np.concatenate([band, out], 0)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), out)
    return path


def eval_detector(data: str | Path, weights: str | Path | None = None, split: str = "test", png: str | Path | None = None, config: str = "default") -> dict:
    """Evaluate weights on ``data``'s split. Returns the JSON-able report (map50, map50_95, per-class)."""
    det = Detector.load(weights, config=config, conf_thres=0.001, iou_thres=0.6, max_det=100, min_std=0.0)
    from configs.detector import load_detector_config

    conf_op = load_detector_config(config).inference.conf_thres
    preds, gts = predict_split(det, data, split)
    per, ov = evaluate(preds, gts, det.classes, conf_op)
    rep = {
        "data": str(data),
        "split": split,
        "images": len(preds),
        "weights": str(weights) if weights else "shipped",
        "conf_for_pr": conf_op,
        "precision": ov["precision"],
        "recall": ov["recall"],
        "map50": ov["map50"],
        "map50_95": ov["map50_95"],
        "classes": {m.name: {"n_gt": m.n_gt, "precision": m.precision, "recall": m.recall, "map50": m.ap50, "map50_95": m.ap50_95} for m in per},
    }
    if png is None:
        png = Path(data) / f"pr_curves_{split}.png"
    rep["pr_png"] = str(pr_curves_png(per, png, f"{Path(data).name} / {split}: mAP50 {ov['map50']:.3f}, mAP50-95 {ov['map50_95']:.3f}"))
    return rep


def format_table(rep: dict) -> str:
    lines = [f"{'class':<16}{'n_gt':>6}{'P':>8}{'R':>8}{'mAP50':>8}{'mAP50-95':>10}"]
    for name, c in rep["classes"].items():
        lines.append(f"{name:<16}{c['n_gt']:>6}{c['precision']:>8.3f}{c['recall']:>8.3f}{c['map50']:>8.3f}{c['map50_95']:>10.3f}")
    lines.append(f"{'all':<16}{'':>6}{rep['precision']:>8.3f}{rep['recall']:>8.3f}{rep['map50']:>8.3f}{rep['map50_95']:>10.3f}")
    lines.append(f"({rep['images']} images, split {rep['split']}, P/R at confidence {rep['conf_for_pr']}; PR curves: {rep['pr_png']})")
    return "\n".join(lines)
