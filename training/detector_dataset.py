"""``dataset detector``: render randomised scenes with the SITL camera into a YOLO dataset.

Worlds come from :mod:`training.scene_sampler` (dimensions, colours, light, haze, distractors), several
camera views per world (``VIEWS_PER_WORLD``), then sensor effects (noise, blur, JPEG). Boxes are the renderer's
tight truth boxes of the visible pixels (``sitl.camera.labels``). With ``world_set='novel'`` every image
goes to the test split. The split is by world, in seed order: the first
70 % of the worlds are train, then 15 % val, 15 % test, so the test split comes from seeds never used in training.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from training.scene_sampler import sample_pose, sample_world
from training.yolo_format import format_labels, write_data_yaml

VIEWS_PER_WORLD = 5


def sensor_effects(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Camera noise and blur: Gaussian read noise (sigma 0-4 DN), sometimes defocus or motion blur."""
    img = rgb
    u = rng.random()
    if u < 0.15:
        img = cv2.GaussianBlur(img, (3, 3), rng.uniform(0.5, 1.2))
    elif u < 0.25:
        k = int(rng.integers(3, 7))
        ker = np.zeros((k, k), np.float32)
        ker[k // 2, :] = 1.0 / k
        M = cv2.getRotationMatrix2D((k / 2 - 0.5, k / 2 - 0.5), rng.uniform(0, 180), 1.0)
        ker = cv2.warpAffine(ker, M, (k, k))
        ker /= max(ker.sum(), 1e-6)
        img = cv2.filter2D(img, -1, ker)
    sigma = rng.uniform(0.0, 4.0)
    if sigma > 0.5:
        img = np.clip(img.astype(np.float32) + rng.normal(0, sigma, img.shape).astype(np.float32), 0, 255).astype(np.uint8)
    return img


def keep_label(lab, min_box_px: float) -> bool:
    """Targets only; a box needs min(w, h) >= 2 px and max(w, h) >= min_box_px."""
    if lab.cls not in ("wind_turbine", "electric_tower"):
        return False
    _, _, w, h = lab.box_cxcywh_px
    return min(w, h) >= 2.0 and max(w, h) >= min_box_px


def generate_detector_dataset(out: str | Path, n: int, seed: int, cfg, world_set: str = "train", camera: str = "default") -> dict:
    """Render ``n`` images into ``out`` (YOLO layout + data.yaml + meta.json); returns counts and timing."""
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    from configs.camera import load_camera
    from sitl.camera.renderer import Renderer

    out = Path(out)
    cam = load_camera(camera)
    classes = list(cfg.classes)
    ds = cfg.dataset
    n_worlds = max(3, int(np.ceil(n / VIEWS_PER_WORLD)))
    shares = np.cumsum(ds.split)
    for s in ("train", "val", "test"):
        (out / "images" / s).mkdir(parents=True, exist_ok=True)
        (out / "labels" / s).mkdir(parents=True, exist_ok=True)
    counts = {s: {"images": 0, "empty": 0, **{c: 0 for c in classes}} for s in ("train", "val", "test")}
    renderer = None
    t0 = time.time()
    k = 0
    with tqdm(total=n, desc="render", mininterval=5.0) as bar:
        for j in range(n_worlds):
            if k >= n:
                break
            f = (j + 0.5) / n_worlds
            split = "train" if f < shares[0] else ("val" if f < shares[1] else "test")
            if world_set == "novel":
                split = "test"  # a generalisation test set only: nothing of it is ever trained on
            rng = np.random.default_rng([seed, j])
            world = sample_world(rng, f"{world_set}_{seed}_{j}", world_set, ds.distance_min_m, ds.distance_max_m)
            if renderer is None:
                renderer = Renderer(world, cam)
            else:
                renderer.set_world(world)
            for v in range(VIEWS_PER_WORLD):
                if k >= n:
                    break
                empty = bool(rng.random() < ds.empty_share)
                pose = sample_pose(rng, world, empty, ds.distance_min_m, ds.distance_max_m)
                frame = renderer.render(pose.pos_ned_m, pose.q_wxyz, pose.t_s)
                img = sensor_effects(frame.rgb, rng)
                labs = [lab for lab in frame.labels if keep_label(lab, ds.min_box_px)]
                cls = np.array([classes.index(lab.cls) for lab in labs], dtype=np.int64)
                xyxy = np.array([lab.box_xyxy_px for lab in labs], dtype=np.float64).reshape(-1, 4)
                stem = f"{world_set}_{seed}_{j:05d}_{v}"
                q = int(rng.integers(80, 96))
                cv2.imwrite(str(out / "images" / split / f"{stem}.jpg"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, q])
                (out / "labels" / split / f"{stem}.txt").write_text(format_labels(cls, xyxy, cam.width, cam.height))
                c = counts[split]
                c["images"] += 1
                c["empty"] += int(len(labs) == 0)
                for lab in labs:
                    c[lab.cls] += 1
                k += 1
                bar.update(1)
    if renderer is not None:
        renderer.close()
    write_data_yaml(out, classes, {"image_size": [cam.width, cam.height], "generator": "training dataset detector",
                                   "seed": seed, "world_set": world_set})
    info = {"out": str(out), "n": k, "seed": seed, "world_set": world_set, "worlds": min(n_worlds, j + 1),
            "views_per_world": VIEWS_PER_WORLD, "counts": counts, "wall_s": round(time.time() - t0, 1)}
    (out / "meta.json").write_text(json.dumps(info, indent=1))
    return info
