"""Non-maximum suppression (pure torch; torchvision is not a dependency)."""

from __future__ import annotations

import torch

from companion.perception.detector.boxes import box_iou


def nms(boxes: torch.Tensor, scores: torch.Tensor, iou_thres: float) -> torch.Tensor:
    """Greedy NMS: indices of kept boxes (N, 4) xyxy, highest score first."""
    if boxes.numel() == 0:
        return torch.zeros(0, dtype=torch.long, device=boxes.device)
    order = scores.argsort(descending=True)
    boxes = boxes[order]
    iou = box_iou(boxes, boxes)
    n = boxes.shape[0]
    keep = torch.ones(n, dtype=torch.bool, device=boxes.device)
    iou_upper = iou.triu(1)
    for i in range(n):
        if keep[i]:
            keep &= ~(iou_upper[i] > iou_thres)
    return order[keep]


def batched_nms(
    boxes: torch.Tensor,
    probs: torch.Tensor,
    conf_thres: float = 0.25,
    iou_thres: float = 0.5,
    max_det: int = 50,
    max_candidates: int = 300,
) -> torch.Tensor:
    """Per-image, class-aware NMS of one image's decoded outputs.

    boxes (A, 4) xyxy, probs (A, nc) -> (K, 6) rows (x1, y1, x2, y2, confidence, class), K <= max_det, sorted by
    confidence. A box may appear for more than one class if both scores pass ``conf_thres``.
    """
    idx, cls = (probs > conf_thres).nonzero(as_tuple=True)
    if idx.numel() == 0:
        return torch.zeros(0, 6, device=boxes.device)
    sc = probs[idx, cls]
    if sc.numel() > max_candidates:
        top = sc.topk(max_candidates).indices
        idx, cls, sc = idx[top], cls[top], sc[top]
    b = boxes[idx]
    offset = cls.float()[:, None] * 1e5  # separate classes so one NMS pass is class-aware
    keep = nms(b + offset, sc, iou_thres)[:max_det]
    return torch.cat((b[keep], sc[keep, None], cls[keep, None].float()), 1)
