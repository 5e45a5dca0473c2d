"""Detection metrics: precision, recall, AP at IoU 0.5 and mean AP over IoU 0.50:0.05:0.95 (COCO's 101-point
interpolated precision envelope). Pure NumPy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.perception.detector.boxes import box_iou_np

IOU_THRESHOLDS = np.linspace(0.5, 0.95, 10)


@dataclass
class ClassMetrics:
    name: str
    n_gt: int
    precision: float  # at the operating confidence
    recall: float
    ap50: float
    ap50_95: float
    curve_recall: np.ndarray  # PR curve at IoU 0.5 (for plots)
    curve_precision: np.ndarray


def match_detections(pred: np.ndarray, gt_cls: np.ndarray, gt_xyxy: np.ndarray, cls: int, iou_thresholds: np.ndarray = IOU_THRESHOLDS) -> tuple[np.ndarray, np.ndarray]:
    """Greedy matching in one image for one class. pred (K, 6) rows (x1, y1, x2, y2, conf, class).
    Returns confidences (k,) and true-positive flags (k, T) per IoU threshold."""
    p = pred[pred[:, 5].astype(int) == cls] if len(pred) else np.zeros((0, 6))
    p = p[np.argsort(-p[:, 4], kind="stable")]
    g = gt_xyxy[gt_cls == cls]
    tp = np.zeros((len(p), len(iou_thresholds)), dtype=bool)
    if len(p) and len(g):
        iou = box_iou_np(p[:, :4], g)
        for t, thr in enumerate(iou_thresholds):
            taken = np.zeros(len(g), dtype=bool)
            for i in range(len(p)):
                cand = np.where(~taken & (iou[i] >= thr))[0]
                if len(cand):
                    j = cand[np.argmax(iou[i, cand])]
                    taken[j] = True
                    tp[i, t] = True
    return p[:, 4], tp


def average_precision(recall: np.ndarray, precision: np.ndarray) -> float:
    """Area under the monotone precision envelope, sampled at 101 recall points (COCO)."""
    if len(recall) == 0:
        return 0.0
    mpre = np.concatenate(([0.0], precision, [0.0]))
    mrec = np.concatenate(([0.0], recall, [1.0]))
    mpre = np.flip(np.maximum.accumulate(np.flip(mpre)))
    x = np.linspace(0, 1, 101)
    idx = np.searchsorted(mrec, x, side="left")
    return float(np.mean(np.where(idx < len(mpre), mpre[np.minimum(idx, len(mpre) - 1)], 0.0)))


def evaluate(
    preds: list[np.ndarray], gts: list[tuple[np.ndarray, np.ndarray]], classes: list[str], conf_op: float = 0.25
) -> tuple[list[ClassMetrics], dict[str, float]]:
    """Per-class and overall metrics. preds: per image (K, 6); gts: per image (classes (N,), xyxy (N, 4)).
    Precision and recall are reported at confidence ``conf_op``; AP over all confidences."""
    out = []
    for c, name in enumerate(classes):
        confs, tps, n_gt = [], [], 0
        for p, (gc, gb) in zip(preds, gts):
            cf, tp = match_detections(p, gc, gb, c)
            confs.append(cf)
            tps.append(tp)
            n_gt += int((gc == c).sum())
        conf = np.concatenate(confs) if confs else np.zeros(0)
        tp = np.concatenate(tps) if tps else np.zeros((0, len(IOU_THRESHOLDS)), dtype=bool)
        order = np.argsort(-conf, kind="stable")
        conf, tp = conf[order], tp[order]
        ctp = np.cumsum(tp, 0)
        cfp = np.cumsum(~tp, 0)
        rec = ctp / max(n_gt, 1)
        prec = ctp / np.maximum(ctp + cfp, 1)
        aps = [average_precision(rec[:, t], prec[:, t]) for t in range(len(IOU_THRESHOLDS))] if len(conf) else [0.0] * 10
        k = int((conf >= conf_op).sum())
        p_op = float(prec[k - 1, 0]) if k else 0.0
        r_op = float(rec[k - 1, 0]) if k else 0.0
        out.append(
            ClassMetrics(name, n_gt, p_op, r_op, aps[0], float(np.mean(aps)), rec[:, 0] if len(conf) else np.zeros(0), prec[:, 0] if len(conf) else np.zeros(0))
        )
    present = [m for m in out if m.n_gt > 0] or out
    overall = {
        "precision": float(np.mean([m.precision for m in present])),
        "recall": float(np.mean([m.recall for m in present])),
        "map50": float(np.mean([m.ap50 for m in present])),
        "map50_95": float(np.mean([m.ap50_95 for m in present])),
    }
    return out, overall
