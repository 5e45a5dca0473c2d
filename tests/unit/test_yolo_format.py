"""YOLO label format: round trip, and clear errors naming the file for malformed or missing labels."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from training.detector_data import load_split
from training.yolo_format import (
    DatasetError, format_labels, label_path_for, list_split, parse_labels, read_data_yaml, write_data_yaml,
)


def test_round_trip_pixels():
    rng = np.random.default_rng(0)
    x1 = rng.uniform(0, 500, 20)
    y1 = rng.uniform(0, 400, 20)
    boxes = np.stack([x1, y1, x1 + rng.uniform(1, 140, 20), y1 + rng.uniform(1, 80, 20)], 1)
    cls = rng.integers(0, 2, 20)
    text = format_labels(cls, boxes, 640, 480)
    c2, b2 = parse_labels(text, 640, 480, 2)
    assert (c2 == cls).all()
    # 6 decimals of a normalised coordinate: <= 0.5e-6 * 640 px per number, 2 numbers per corner
    assert np.abs(b2 - boxes).max() < 1e-3


def test_known_line():
    c, b = parse_labels("1 0.5 0.25 0.1 0.2\n", 640, 480, 2)
    assert c.tolist() == [1]
    assert np.allclose(b, [[288, 72, 352, 168]])
    assert format_labels(c, b, 640, 480) == "1 0.500000 0.250000 0.100000 0.200000\n"


def test_boxes_clipped_to_image():
    text = format_labels(np.array([0]), np.array([[-10.0, -5, 100, 50]]), 640, 480)
    _, b = parse_labels(text, 640, 480, 2)
    assert np.allclose(b, [[0, 0, 100, 50]], atol=1e-3)


@pytest.mark.parametrize("line,what", [
    ("0 0.5 0.5 0.1", "expected"), ("x 0.5 0.5 0.1 0.1", "not numbers"), ("2 0.5 0.5 0.1 0.1", "class 2"),
    ("0 0.5 0.5 0 0.1", "w and h"), ("0 1.5 0.5 0.1 0.1", "in [0, 1]"), ("0 nan 0.5 0.1 0.1", "finite"),
])
def test_malformed_lines_name_file_and_line(line, what):
    with pytest.raises(DatasetError) as e:
        parse_labels("0 0.5 0.5 0.1 0.1\n" + line + "\n", 640, 480, 2, "labels/train/a.txt")
    assert "labels/train/a.txt:2" in str(e.value)
    assert what in str(e.value)


def _mini(tmp_path: Path, n: int = 2, size=(64, 48)) -> Path:
    for s in ("train", "val"):
        (tmp_path / "images" / s).mkdir(parents=True)
        (tmp_path / "labels" / s).mkdir(parents=True)
        for i in range(n):
            img = np.full((size[1], size[0], 3), 50 + 40 * i, np.uint8)
            cv2.imwrite(str(tmp_path / "images" / s / f"{i}.png"), img)
            (tmp_path / "labels" / s / f"{i}.txt").write_text("0 0.5 0.5 0.5 0.5\n")
    write_data_yaml(tmp_path, ["wind_turbine", "electric_tower"], {"image_size": list(size)})
    return tmp_path


def test_dataset_layout_and_loading(tmp_path):
    root = _mini(tmp_path)
    spec = read_data_yaml(root)
    assert spec.classes == ["wind_turbine", "electric_tower"]
    pairs = list_split(spec, "train")
    assert [p[0].name for p in pairs] == ["0.png", "1.png"]
    assert label_path_for(pairs[0][0]) == root / "labels" / "train" / "0.txt"
    imgs, labels, _, _ = load_split(root, "train", 64, 64)
    assert imgs.shape == (2, 64, 64, 3)
    # 64x48 letterboxed into 64x64: scale 1, 8 px of padding on top: box (16, 12)-(48, 36) -> (16, 20)-(48, 44)
    assert np.allclose(labels[0][1], [[16, 20, 48, 44]])


def test_missing_label_file_is_named(tmp_path):
    root = _mini(tmp_path)
    (root / "labels" / "train" / "1.txt").unlink()
    with pytest.raises(DatasetError, match=r"labels/train/1\.txt: missing label file"):
        list_split(read_data_yaml(root), "train")


def test_wrong_image_size_is_named(tmp_path):
    root = _mini(tmp_path)
    cv2.imwrite(str(root / "images" / "train" / "1.png"), np.zeros((30, 40, 3), np.uint8))
    with pytest.raises(DatasetError, match=r"images/train/1\.png: image is 40x30"):
        load_split(root, "train", 64, 64)


def test_corrupt_image_is_named(tmp_path):
    root = _mini(tmp_path)
    (root / "images" / "train" / "0.png").write_bytes(b"not a png")
    with pytest.raises(DatasetError, match=r"images/train/0\.png: cannot be read"):
        load_split(root, "train", 64, 64)


def test_missing_data_yaml(tmp_path):
    with pytest.raises(DatasetError, match="data.yaml: missing"):
        read_data_yaml(tmp_path)
