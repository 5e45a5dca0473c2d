"""Masked Canny and the upper contour point (paper III.C climb stage, III.D seeding) on synthetic frames."""

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from synthetic_frames import textured_background  # noqa: E402

from companion.perception.edges import box_window, canny_thresholds, masked_canny, thin_points, upper_contour_point
from configs.perception import load_perception

CFG = load_perception().edges


def _scene():
    img = textured_background(480, 640, seed=3)
    cv2.rectangle(img, (250, 150), (349, 329), 240, -1)  # a bright object: columns 250..349, rows 150..329
    return img


def test_points_only_inside_the_box_and_on_the_object_outline():
    img = _scene()
    res = masked_canny(img, (300.0, 240.0, 120.0, 200.0), CFG)  # box 240..360 x 140..340
    assert res.window == (240, 140, 360, 340)
    assert 20 <= len(res.points) <= CFG.max_points
    u, v = res.points[:, 0], res.points[:, 1]
    assert u.min() >= 240 and u.max() < 360 and v.min() >= 140 and v.max() < 340
    assert not res.edges[:, :240].any() and not res.edges[:, 360:].any()
    assert not res.edges[:140].any() and not res.edges[340:].any()
    # the object's outline is found: nearly every outline pixel has an edge within 1 px, and lies on a contour
    band = cv2.dilate(res.edges, np.ones((3, 3), np.uint8))
    outline = np.zeros_like(res.edges)
    cv2.rectangle(outline, (250, 150), (349, 329), 255, 1)
    assert (band[outline > 0] > 0).mean() > 0.9
    cont = np.zeros_like(res.edges)
    cv2.drawContours(cont, [c.reshape(-1, 1, 2).astype(np.int32) for c in res.contours], -1, 255, 1)
    assert (cv2.dilate(cont, np.ones((3, 3), np.uint8))[outline > 0] > 0).mean() > 0.9


def test_masking_differs_from_full_frame_canny():
    img = _scene()
    small = masked_canny(img, (300.0, 240.0, 60.0, 60.0), CFG)
    full = masked_canny(img, (320.0, 240.0, 640.0, 480.0), CFG)
    assert small.edges.sum() < full.edges.sum()
    assert np.all(full.edges[small.edges > 0] > 0)  # same detector, restricted (interior crop: same gradients)


def test_thresholds_configured_or_median_derived():
    assert canny_thresholds(np.full((10, 10), 100, np.uint8), CFG) == (CFG.low_threshold, CFG.high_threshold)
    auto = CFG.model_copy(update={"low_threshold": None, "high_threshold": None})
    lo, hi = canny_thresholds(np.full((10, 10), 120, np.uint8), auto)
    assert hi == pytest.approx(1.33 * 120) and lo == pytest.approx(min(0.67 * 120, hi / 2))
    lo, hi = canny_thresholds(np.zeros((10, 10), np.uint8), auto)
    assert hi == auto.min_high_threshold and lo == 0.0
    res = masked_canny(_scene(), (300.0, 240.0, 120.0, 200.0), auto)
    assert len(res.points) > 20


@pytest.mark.parametrize("box", [None, (300, 240, 0, 50), (300, 240, -5, 50), (-500, -500, 40, 40),
                                 (2000, 240, 50, 50), (np.nan, 240, 50, 50), (1, 2, 3)])
def test_bad_boxes_give_no_points(box):
    res = masked_canny(_scene(), box, CFG)
    assert res.window is None and len(res.points) == 0 and res.contours == [] and not res.edges.any()


def test_box_window_clips_to_image():
    assert box_window((10.0, 10.0, 40.0, 40.0), 640, 480) == (0, 0, 30, 30)
    assert box_window((630.0, 470.0, 40.0, 40.0), 640, 480) == (610, 450, 640, 480)
    assert box_window((639.5, 100.0, 1.0, 10.0), 640, 480) is None  # under 2 px wide once clipped


def test_thin_points_one_per_cell_and_bounded():
    pts = np.array([[0, 0], [1, 1], [3, 3], [4, 0], [9, 9]], float)
    out = thin_points(pts, grid_px=4, max_points=10)
    assert len(out) == 3  # cells (0,0), (1,0), (2,2)
    many = np.random.default_rng(0).uniform(0, 400, (5000, 2))
    assert len(thin_points(many, 2, 50)) == 50


def test_upper_contour_point_tower_top():
    """A lattice-like tower: apex at (331, 101), a lower side peak; the top must be the apex."""
    img = np.full((480, 640), 200, np.uint8)
    cv2.fillConvexPoly(img, np.array([[331, 101], [371, 400], [291, 400]]), 40)
    cv2.fillConvexPoly(img, np.array([[420, 180], [440, 400], [400, 400]]), 40)  # a lower peak to the right
    res = masked_canny(img, (360.0, 250.0, 180.0, 320.0), CFG)
    top = upper_contour_point(res.contours, cx_px=320.0, tolerance_px=CFG.top_tolerance_px)
    assert top is not None and abs(top[0] - 331) <= 1.5 and abs(top[1] - 101) <= 1.5


def test_upper_contour_point_flat_top_nearest_column():
    """A flat top from column 200 to 400: among the uppermost points, the one nearest the principal column."""
    img = np.full((480, 640), 200, np.uint8)
    cv2.rectangle(img, (200, 120), (400, 400), 40, -1)
    res = masked_canny(img, (300.0, 260.0, 240.0, 320.0), CFG)
    top = upper_contour_point(res.contours, cx_px=333.0, tolerance_px=2.0)
    assert abs(top[1] - 120) <= 1.5 and abs(top[0] - 333) <= 1.0
    assert upper_contour_point([], 320.0, 2.0) is None


def test_perception_config_errors_name_file_key_and_range(tmp_path):
    """configs/perception/default.yaml is the single source of defaults; a bad value names file, key and range."""
    import yaml

    from configs.loader import ConfigError
    from configs.perception import load_perception as load

    data = yaml.safe_load(open(Path(__file__).resolve().parents[2] / "configs/perception/default.yaml"))
    cases = [(("tracker", "win_px"), 2, "tracker.win_px", "ge 5"),
             (("edges", "blur_ksize"), 4, "edges", "odd"),
             (("motion", "off_fraction"), 0.5, "motion", "hysteresis"),
             (("ekf", "parallax_full_mps"), 0.1, "ekf", "parallax_full_mps must exceed")]
    for (sec, key), bad, where, what in cases:
        d = yaml.safe_load(yaml.safe_dump(data))
        d[sec][key] = bad
        p = tmp_path / f"{sec}_{key}.yaml"
        p.write_text(yaml.safe_dump(d))
        with pytest.raises(ConfigError) as err:
            load(str(p))
        msg = str(err.value)
        assert str(p) in msg and where in msg and what in msg, msg
    d = yaml.safe_load(yaml.safe_dump(data))
    del d["ekf"]["gate_chi2"]  # no default hidden in code: a missing key is an error
    p = tmp_path / "missing.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(ConfigError, match="ekf.gate_chi2"):
        load(str(p))
