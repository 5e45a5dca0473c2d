"""Tiny synthetic YOLO datasets drawn with OpenCV, for tests and smoke runs (not for the shipped weights):
class 0 is a tall thin 'turbine' (pole + three blades), class 1 a trapezoid 'lattice tower' with cross-bracing."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from training.yolo_format import format_labels, write_data_yaml

CLASSES = ["wind_turbine", "electric_tower"]


def draw_scene(rng: np.random.Generator, w: int = 640, h: int = 480, max_objects: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One synthetic RGB image with its truth (classes (N,), xyxy (N, 4) in pixels)."""
    sky = rng.uniform(120, 230, 3)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = sky.astype(np.uint8)
    horizon = int(rng.uniform(0.55, 0.8) * h)
    img[horizon:] = rng.uniform(40, 120, 3).astype(np.uint8)
    cls, boxes = [], []
    for _ in range(int(rng.integers(0, max_objects + 1))):
        c = int(rng.integers(0, 2))
        hh = rng.uniform(60, 300)
        base_y = horizon + rng.uniform(0, 0.15 * h)
        cx = rng.uniform(0.15, 0.85) * w
        color = tuple(int(v) for v in rng.uniform(200, 255, 3)) if c == 0 else tuple(int(v) for v in rng.uniform(20, 90, 3))
        if c == 0:
            top = base_y - hh
            cv2.line(img, (int(cx), int(base_y)), (int(cx), int(top)), color, max(2, int(hh / 60)))
            L = hh * 0.45
            ang0 = rng.uniform(0, 2 * np.pi)
            pts = [(cx, top)]
            for k in range(3):
                a = ang0 + k * 2 * np.pi / 3
                p = (cx + L * np.cos(a), top + L * np.sin(a))
                cv2.line(img, (int(cx), int(top)), (int(p[0]), int(p[1])), color, max(2, int(hh / 80)))
                pts.append(p)
            pts.append((cx, base_y))
            pts = np.array(pts)
            x1, y1 = pts.min(0)
            x2, y2 = pts.max(0)
        else:
            bw = hh * 0.35
            top = base_y - hh
            pl = np.array([[cx - bw / 2, base_y], [cx - bw / 8, top], [cx + bw / 8, top], [cx + bw / 2, base_y]])
            cv2.polylines(img, [pl.astype(np.int32)], True, color, 2)
            for f in np.linspace(0.1, 0.9, 5):
                y = top + f * hh
                half = bw / 8 + (bw / 2 - bw / 8) * f
                cv2.line(img, (int(cx - half), int(y)), (int(cx + half), int(y)), color, 1)
            x1, y1, x2, y2 = cx - bw / 2, top, cx + bw / 2, base_y
        cls.append(c)
        boxes.append([x1, y1, x2, y2])
    noise = rng.normal(0, 3, img.shape)
    img = np.clip(img + noise, 0, 255).astype(np.uint8)
    b = np.array(boxes, dtype=np.float64).reshape(-1, 4)
    b[:, [0, 2]] = b[:, [0, 2]].clip(0, w)
    b[:, [1, 3]] = b[:, [1, 3]].clip(0, h)
    return img, np.array(cls, dtype=np.int64), b


def write_synthetic_dataset(out: str | Path, n: int, seed: int = 0, w: int = 640, h: int = 480) -> Path:
    """Write ``n`` synthetic images as a YOLO dataset (70/15/15 split by index, different seeds per image)."""
    out = Path(out)
    n_tr, n_va = int(round(0.7 * n)), int(round(0.15 * n))
    for i in range(n):
        split = "train" if i < n_tr else ("val" if i < n_tr + n_va else "test")
        rng = np.random.default_rng([seed, i])
        img, cls, b = draw_scene(rng, w, h)
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(out / "images" / split / f"{i:06d}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        (out / "labels" / split / f"{i:06d}.txt").write_text(format_labels(cls, b, w, h))
    write_data_yaml(out, CLASSES, {"image_size": [w, h], "generator": "synthetic", "seed": seed})
    return out
