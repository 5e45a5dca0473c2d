"""Detector training data: a YOLO-layout split loaded into memory, letterboxed to the network input, with
augmentations (random zoom/shift, left-right flip, HSV jitter, blur, noise); collation into padded tensors."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from companion.perception.detector.letterbox import PAD_VALUE, letterbox
from training.yolo_format import DataSpec, DatasetError, list_split, parse_labels, read_data_yaml


def read_image_rgb(path: Path, expect_wh: tuple[int, int] | None = None) -> np.ndarray:
    """Read an image file as RGB uint8; unreadable or wrongly sized images raise DatasetError naming the file."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise DatasetError(f"{path}: cannot be read as an image")
    h, w = img.shape[:2]
    if expect_wh is not None and (w, h) != tuple(expect_wh):
        raise DatasetError(f"{path}: image is {w}x{h}, data.yaml image_size says {expect_wh[0]}x{expect_wh[1]}")
    if w < 32 or h < 32:
        raise DatasetError(f"{path}: image {w}x{h} is too small (at least 32x32)")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def load_split(root: str | Path, split: str, in_w: int, in_h: int, nc: int | None = None, resize: str = "area"):
    """Load a split: letterboxed images (N, in_h, in_w, 3) uint8 (``resize``: the detector's ``inference.resize``),
    per image (classes, xyxy in input px), and per image (original image, classes, xyxy in image px) is not kept
    (memory); returns also the spec."""
    spec = read_data_yaml(root)
    import yaml

    d = yaml.safe_load((Path(root) / "data.yaml").read_text())
    expect = tuple(d["image_size"]) if isinstance(d, dict) and d.get("image_size") else None
    nc = nc or len(spec.classes)
    imgs, labels, paths = [], [], []
    for ip, lp in list_split(spec, split):
        rgb = read_image_rgb(ip, expect)
        h, w = rgb.shape[:2]
        cls, xyxy = parse_labels(lp.read_text(), w, h, nc, lp)
        lb, m = letterbox(rgb, in_w, in_h, resize)
        imgs.append(lb)
        labels.append((cls, m.to_input(xyxy)))
        paths.append(ip)
    return np.stack(imgs), labels, paths, spec


def augment(img: np.ndarray, cls: np.ndarray, xyxy: np.ndarray, rng: np.random.Generator, a) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One augmented sample (image in input size, boxes xyxy input px). ``a`` is configs.detector.AugmentCfg."""
    h, w = img.shape[:2]
    s = rng.uniform(1 - a.scale, 1 + a.scale)
    tx, ty = rng.uniform(-a.translate, a.translate) * w, rng.uniform(-a.translate, a.translate) * h
    M = np.array([[s, 0, (1 - s) * w / 2 + tx], [0, s, (1 - s) * h / 2 + ty]], dtype=np.float64)
    img = cv2.warpAffine(img, M, (w, h), flags=cv2.INTER_LINEAR, borderValue=(PAD_VALUE,) * 3)
    b = xyxy.copy()
    if len(b):
        b[:, [0, 2]] = b[:, [0, 2]] * s + M[0, 2]
        b[:, [1, 3]] = b[:, [1, 3]] * s + M[1, 2]
        area0 = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
        b[:, [0, 2]] = b[:, [0, 2]].clip(0, w)
        b[:, [1, 3]] = b[:, [1, 3]].clip(0, h)
        area1 = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
        keep = (area1 > 0.35 * area0) & (b[:, 2] - b[:, 0] >= 2) & (b[:, 3] - b[:, 1] >= 2)
        b, cls = b[keep], cls[keep]
    if rng.random() < a.flip_lr:
        img = img[:, ::-1].copy()
        if len(b):
            b[:, [0, 2]] = w - b[:, [2, 0]]
    if a.hsv_h or a.hsv_s or a.hsv_v:
        gain = rng.uniform(-1, 1, 3) * np.array([a.hsv_h, a.hsv_s, a.hsv_v]) + 1
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
        x = np.arange(256, dtype=np.float64)
        lut_h = ((x * gain[0]) % 180).astype(np.uint8)
        lut_s = np.clip(x * gain[1], 0, 255).astype(np.uint8)
        lut_v = np.clip(x * gain[2], 0, 255).astype(np.uint8)
        hsv = cv2.merge((cv2.LUT(hsv[..., 0], lut_h), cv2.LUT(hsv[..., 1], lut_s), cv2.LUT(hsv[..., 2], lut_v)))
        img = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    if rng.random() < a.blur:
        k = int(rng.choice([3, 5]))
        img = cv2.GaussianBlur(img, (k, k), 0)
    if rng.random() < a.noise:
        img = np.clip(img.astype(np.int16) + rng.normal(0, rng.uniform(2, 8), img.shape).astype(np.int16), 0, 255).astype(np.uint8)
    return img, cls, b


def random_crop(img: np.ndarray, cls: np.ndarray, xyxy: np.ndarray, cw: int, ch: int, rng: np.random.Generator,
                p_object: float = 0.7) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A (ch, cw) window of ``img``, placed on a random object's centre with probability ``p_object``.
    Boxes are clipped to the window; a box keeping under 35 % of its area or under 2 px a side is dropped.
    (Training on windows keeps the objects' pixel scale at a quarter of the compute.)"""
    h, w = img.shape[:2]
    if len(xyxy) and rng.random() < p_object:
        b = xyxy[int(rng.integers(0, len(xyxy)))]
        cx, cy = (b[0] + b[2]) / 2 + rng.uniform(-0.3, 0.3) * cw, (b[1] + b[3]) / 2 + rng.uniform(-0.3, 0.3) * ch
        x0, y0 = int(np.clip(cx - cw / 2, 0, w - cw)), int(np.clip(cy - ch / 2, 0, h - ch))
    else:
        x0, y0 = int(rng.integers(0, w - cw + 1)), int(rng.integers(0, h - ch + 1))
    out = img[y0 : y0 + ch, x0 : x0 + cw]
    if not len(xyxy):
        return np.ascontiguousarray(out), cls, xyxy
    bb = xyxy - np.array([x0, y0, x0, y0], dtype=np.float64)
    area0 = (bb[:, 2] - bb[:, 0]) * (bb[:, 3] - bb[:, 1])
    bb[:, [0, 2]] = bb[:, [0, 2]].clip(0, cw)
    bb[:, [1, 3]] = bb[:, [1, 3]].clip(0, ch)
    area1 = (bb[:, 2] - bb[:, 0]) * (bb[:, 3] - bb[:, 1])
    keep = (area1 > 0.35 * area0) & (bb[:, 2] - bb[:, 0] >= 2) & (bb[:, 3] - bb[:, 1] >= 2)
    return np.ascontiguousarray(out), cls[keep], bb[keep]


def collate(batch: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """-> images (B, 3, H, W) float [0, 1], gt_cls (B, M) long, gt_boxes (B, M, 4), gt_mask (B, M) bool."""
    B = len(batch)
    M = max(1, max(len(c) for _, c, _ in batch))
    x = torch.from_numpy(np.stack([im for im, _, _ in batch])).permute(0, 3, 1, 2).float().div_(255.0)
    gc = torch.zeros(B, M, dtype=torch.long)
    gb = torch.zeros(B, M, 4)
    gm = torch.zeros(B, M, dtype=torch.bool)
    for i, (_, c, b) in enumerate(batch):
        n = len(c)
        if n:
            gc[i, :n] = torch.from_numpy(np.asarray(c, dtype=np.int64))
            gb[i, :n] = torch.from_numpy(np.asarray(b, dtype=np.float32))
            gm[i, :n] = True
    return x, gc, gb, gm


__all__ = ["DataSpec", "augment", "collate", "load_split", "read_image_rgb"]
