"""The standard YOLO dataset layout: ``images/<split>/*.jpg|png``, ``labels/<split>/*.txt`` with one line
``class cx cy w h`` per box (normalised to [0, 1] by the image width/height), ``data.yaml`` naming the splits and
classes. Real, hand-labelled images (e.g. from labelImg, CVAT, Roboflow exports) drop into the same folders.
A missing or malformed label file raises :class:`DatasetError` naming the file and line."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp")
SPLITS = ("train", "val", "test")


class DatasetError(ValueError):
    """A dataset that cannot be used; the message names the file (and line)."""


@dataclass(frozen=True)
class DataSpec:
    root: Path
    classes: list[str]
    splits: dict[str, Path]


def format_labels(cls: np.ndarray, xyxy_px: np.ndarray, width: int, height: int) -> str:
    """Boxes (N, 4) xyxy in pixels -> YOLO label text (``class cx cy w h`` normalised, 6 decimals)."""
    lines = []
    for c, (x1, y1, x2, y2) in zip(np.asarray(cls).reshape(-1), np.asarray(xyxy_px, dtype=np.float64).reshape(-1, 4)):
        x1, x2 = np.clip([x1, x2], 0, width)
        y1, y2 = np.clip([y1, y2], 0, height)
        cx, cy = (x1 + x2) / 2 / width, (y1 + y2) / 2 / height
        w, h = (x2 - x1) / width, (y2 - y1) / height
        lines.append(f"{int(c)} {cx:.6f} {cy:.6f} {w:.6f} {h:.6f}")
    return "\n".join(lines) + ("\n" if lines else "")


def parse_labels(text: str, width: int, height: int, nc: int, path: str | Path = "<labels>") -> tuple[np.ndarray, np.ndarray]:
    """YOLO label text -> (classes (N,) int64, boxes (N, 4) xyxy pixels). Malformed lines raise DatasetError."""
    cls, boxes = [], []
    for i, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 5:
            raise DatasetError(f"{path}:{i}: expected 'class cx cy w h', got {line!r}")
        try:
            c = int(parts[0])
            cx, cy, w, h = (float(v) for v in parts[1:])
        except ValueError:
            raise DatasetError(f"{path}:{i}: not numbers: {line!r}") from None
        if not 0 <= c < nc:
            raise DatasetError(f"{path}:{i}: class {c} outside 0..{nc - 1}")
        vals = np.array([cx, cy, w, h])
        if not np.isfinite(vals).all() or (vals < 0).any() or (vals > 1.0 + 1e-6).any() or w <= 0 or h <= 0:
            raise DatasetError(f"{path}:{i}: cx cy w h must be finite, in [0, 1], w and h > 0: {line!r}")
        cls.append(c)
        boxes.append([(cx - w / 2) * width, (cy - h / 2) * height, (cx + w / 2) * width, (cy + h / 2) * height])
    return np.array(cls, dtype=np.int64), np.array(boxes, dtype=np.float64).reshape(-1, 4)


def write_data_yaml(root: str | Path, classes: list[str], extra: dict | None = None) -> Path:
    """Write ``data.yaml`` (Ultralytics-compatible keys: path, train, val, test, nc, names)."""
    root = Path(root)
    d = {"path": ".", "train": "images/train", "val": "images/val", "test": "images/test", "nc": len(classes), "names": list(classes)}
    if extra:
        d.update(extra)
    p = root / "data.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


def read_data_yaml(root: str | Path) -> DataSpec:
    """Read ``<root>/data.yaml``; splits that are absent from disk are left out."""
    root = Path(root)
    p = root / "data.yaml"
    if not p.is_file():
        raise DatasetError(f"{p}: missing (a YOLO dataset needs data.yaml with names and splits)")
    try:
        d = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise DatasetError(f"{p}: not valid YAML: {exc}") from None
    if not isinstance(d, dict) or "names" not in d:
        raise DatasetError(f"{p}: needs a 'names' list of classes")
    names = d["names"]
    if isinstance(names, dict):
        names = [names[k] for k in sorted(names)]
    if not isinstance(names, list) or not names:
        raise DatasetError(f"{p}: 'names' must be a non-empty list")
    base = root / str(d.get("path", "."))
    splits = {}
    for s in SPLITS:
        if s in d and d[s]:
            sp = base / str(d[s])
            if sp.is_dir():
                splits[s] = sp
    return DataSpec(root, [str(n) for n in names], splits)


def label_path_for(image_path: Path) -> Path:
    """YOLO convention: replace the last ``images`` path component by ``labels`` and the suffix by ``.txt``."""
    parts = list(image_path.parts)
    idx = len(parts) - 1 - parts[::-1].index("images")
    parts[idx] = "labels"
    return Path(*parts).with_suffix(".txt")


def list_split(spec: DataSpec, split: str) -> list[tuple[Path, Path]]:
    """(image, label) pairs of a split, sorted by name. A missing label file raises DatasetError
    (an image with no objects must have an empty label file, so that a forgotten label is not a negative)."""
    if split not in spec.splits:
        raise DatasetError(f"{spec.root / 'data.yaml'}: split {split!r} missing or its folder does not exist")
    out = []
    for img in sorted(spec.splits[split].iterdir()):
        if img.suffix.lower() not in IMAGE_EXTS:
            continue
        lab = label_path_for(img)
        if not lab.is_file():
            raise DatasetError(f"{lab}: missing label file for {img} (write an empty file for an image without objects)")
        out.append((img, lab))
    if not out:
        raise DatasetError(f"{spec.splits[split]}: no images")
    return out
