"""Detector loss as the paper names it (section IV): binary cross-entropy for classes, Complete IoU and
distribution focal loss (DFL) for boxes, with YOLOv8's task-aligned assigner (TOOD, Feng et al. 2021).

All boxes are xyxy in input pixels; distances for DFL are in units of the anchor's stride.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from companion.perception.detector.boxes import box_iou, ciou
from companion.perception.detector.model import ModelSpec, dfl_expect, dist2bbox, make_anchors


@dataclass(frozen=True)
class LossGains:
    box: float = 7.5
    cls: float = 0.5
    dfl: float = 1.5


def assign_task_aligned(
    scores: torch.Tensor,
    boxes: torch.Tensor,
    anchors: torch.Tensor,
    strides: torch.Tensor,
    gt_cls: torch.Tensor,
    gt_boxes: torch.Tensor,
    gt_mask: torch.Tensor,
    topk: int = 10,
    alpha: float = 0.5,
    beta: float = 6.0,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Task-aligned assignment: metric t = s^alpha * IoU^beta over anchors whose centre lies in the truth box
    (a box smaller than a cell is widened to one stride about its centre, so every truth gets candidates);
    the top-k per truth are positives; an anchor claimed twice goes to the truth of higher IoU.

    scores (B, A, nc) sigmoid, boxes (B, A, 4), anchors (A, 2), strides (A, 1), gt_cls (B, M) long,
    gt_boxes (B, M, 4), gt_mask (B, M) bool. Returns target boxes (B, A, 4), target scores (B, A, nc) (soft,
    normalised alignment) and the foreground mask (B, A).
    """
    B, A, nc = scores.shape
    M = gt_boxes.shape[1]
    dev = scores.device
    if M == 0:
        return torch.zeros(B, A, 4, device=dev), torch.zeros(B, A, nc, device=dev), torch.zeros(B, A, dtype=torch.bool, device=dev)
    # candidates: anchor centre inside the (widened) truth box
    c = (gt_boxes[..., :2] + gt_boxes[..., 2:]) / 2  # (B, M, 2)
    half = (gt_boxes[..., 2:] - gt_boxes[..., :2]) / 2  # (B, M, 2)
    half = torch.maximum(half[:, :, None, :], strides[None, None, :, :] / 2)  # (B, M, A, 2)
    d = (anchors[None, None] - c[:, :, None, :]).abs()
    in_gt = (d <= half).all(-1) & gt_mask[:, :, None]  # (B, M, A)
    # alignment metric
    cls_idx = gt_cls.clamp(min=0, max=nc - 1)
    s = scores.gather(2, cls_idx[:, None, :].expand(B, A, M)).permute(0, 2, 1)  # (B, M, A)
    ious = torch.zeros(B, M, A, device=dev)
    for b in range(B):
        ious[b] = box_iou(gt_boxes[b], boxes[b]).clamp(min=0)
    ious = ious * in_gt
    metric = s.pow(alpha) * ious.pow(beta) * in_gt
    k = min(topk, A)
    top_idx = metric.topk(k, dim=-1).indices  # (B, M, k)
    top_mask = torch.zeros_like(in_gt).scatter_(-1, top_idx, True)
    pos = top_mask & in_gt  # (B, M, A)
    # resolve anchors claimed by several truths: keep the max IoU one
    multi = pos.sum(1) > 1  # (B, A)
    if multi.any():
        best = ious.argmax(1)  # (B, A)
        onehot = F.one_hot(best, M).permute(0, 2, 1).bool()
        pos = torch.where(multi[:, None, :], onehot & pos.any(1, keepdim=True), pos)
    fg = pos.any(1)  # (B, A)
    gt_idx = pos.float().argmax(1)  # (B, A)
    tb = gt_boxes.gather(1, gt_idx[..., None].expand(B, A, 4))
    tc = gt_cls.gather(1, gt_idx)
    ts = F.one_hot(tc.clamp(min=0, max=nc - 1), nc).float() * fg[..., None]
    # normalise: each truth's best-aligned anchor gets its best IoU as target score
    metric = metric * pos
    max_metric = metric.amax(-1, keepdim=True)
    max_iou = (ious * pos).amax(-1, keepdim=True)
    norm = (metric * max_iou / (max_metric + 1e-9)).amax(1)  # (B, A)
    ts = ts * norm[..., None]
    return tb, ts, fg


def dfl_loss(reg: torch.Tensor, target: torch.Tensor, reg_max: int) -> torch.Tensor:
    """Distribution focal loss (Li et al. 2020): cross-entropy against the two bins around the continuous
    target distance, weighted linearly. reg (N, 4*R), target (N, 4) in bins -> (N,) mean over the 4 sides."""
    target = target.clamp(0, reg_max - 1 - 0.01)
    tl = target.long()
    tr = tl + 1
    wl = tr.float() - target
    wr = 1 - wl
    logits = reg.reshape(-1, reg_max)
    l = F.cross_entropy(logits, tl.reshape(-1), reduction="none").view(tl.shape) * wl
    r = F.cross_entropy(logits, tr.reshape(-1), reduction="none").view(tl.shape) * wr
    return (l + r).mean(-1)


class DetectionLoss:
    """Total loss = box*(1-CIoU) + cls*BCE + dfl*DFL, each normalised by the sum of target scores (YOLOv8)."""

    def __init__(self, spec: ModelSpec, gains: LossGains = LossGains(), topk: int = 10) -> None:
        self.spec = spec
        self.gains = gains
        self.topk = topk

    def __call__(
        self, raw: torch.Tensor, gt_cls: torch.Tensor, gt_boxes: torch.Tensor, gt_mask: torch.Tensor, h: int, w: int
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """raw (B, A, 4R+nc) from the model; truths padded to M per image (gt_mask marks real ones), xyxy px."""
        R, nc = self.spec.reg_max, self.spec.nc
        anchors, strides = make_anchors(h, w, self.spec.strides, raw.device)
        reg, logits = raw[..., : 4 * R], raw[..., 4 * R :]
        dist = dfl_expect(reg, R)
        pboxes = dist2bbox(dist * strides, anchors)
        with torch.no_grad():
            tb, ts, fg = assign_task_aligned(
                logits.detach().sigmoid(), pboxes.detach(), anchors, strides, gt_cls, gt_boxes, gt_mask, self.topk
            )
        ts_sum = ts.sum().clamp(min=1.0)
        l_cls = F.binary_cross_entropy_with_logits(logits, ts, reduction="sum") / ts_sum
        if fg.any():
            wgt = ts.sum(-1)[fg]
            l_box = ((1.0 - ciou(pboxes[fg], tb[fg])) * wgt).sum() / ts_sum
            anc = anchors[None].expand_as(pboxes[..., :2])[fg]
            st = strides[None].expand(fg.shape[0], -1, -1)[fg]
            t_dist = torch.cat((anc - tb[fg][:, :2], tb[fg][:, 2:] - anc), -1) / st
            l_dfl = (dfl_loss(reg[fg], t_dist, R) * wgt).sum() / ts_sum
        else:
            l_box = raw.sum() * 0.0
            l_dfl = raw.sum() * 0.0
        g = self.gains
        total = g.box * l_box + g.cls * l_cls + g.dfl * l_dfl
        parts = {"box": float(l_box.detach()), "cls": float(l_cls.detach()), "dfl": float(l_dfl.detach())}
        return total * raw.shape[0], parts
