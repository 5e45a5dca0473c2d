"""The top point of the tracked box (companion/perception/pipeline.py ``top_point``): looking down on a tower top
below the horizon, the horizon's edge must not be taken for the top; while the top itself sits in the horizon's band
no top is given (``top_in_horizon_band``). Synthetic frames with known rows: sky above a horizon 3 px below the
centre row, ground below it, a light tower whose apex is drawn at a known row."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from companion.estimation.camera_model import PinholeCamera
from companion.estimation.pose import Pose
from companion.perception.pipeline import horizon_band, top_in_horizon_band, top_point
from configs.perception import load_perception

CAM = PinholeCamera(320.0, 320.0, 320.0, 240.0, 640, 480)
PCFG = load_perception()
LEVEL = np.eye(3)


def _frame(apex_row: int, horizon_row: int = 243) -> np.ndarray:
    g = np.full((480, 640), 200, np.uint8)  # sky
    g[horizon_row:, :] = 110  # ground
    tri = np.array([[320, apex_row], [290, apex_row + 120], [350, apex_row + 120]], np.int32)
    cv2.fillPoly(g, [tri], 160)  # the tower, lighter than the ground, darker than the sky
    return g


def _box(apex_row: int) -> tuple[float, float, float, float]:
    """A detector's box around the tower, its top 12 px above the apex (the search window reaches the horizon)."""
    return 320.0, apex_row - 12 + 70.0, 70.0, 140.0


@pytest.mark.parametrize("apex_row", [252, 258, 266])
def test_a_top_below_the_horizon_is_found_once_the_horizon_is_masked(apex_row) -> None:
    g = _frame(apex_row)
    fooled = top_point(g, _box(apex_row), CAM, PCFG)  # without the attitude: the horizon's edge is the top
    assert fooled is not None and abs(fooled[1] - 242.5) < 1.5
    got = top_point(g, _box(apex_row), CAM, PCFG, LEVEL)
    assert got is not None and got[1] == pytest.approx(apex_row - 0.5, abs=1.0)
    assert abs(got[0] - 320.0) <= 2.0


def test_a_top_above_the_horizon_is_unchanged_by_the_mask() -> None:
    g = np.full((480, 640), 200, np.uint8)
    g[243:, :] = 110
    tri = np.array([[320, 200], [290, 320], [350, 320]], np.int32)
    cv2.fillPoly(g, [tri], 90)
    box = (320.0, 258.0, 70.0, 140.0)
    assert top_point(g, box, CAM, PCFG, LEVEL)[1] == pytest.approx(top_point(g, box, CAM, PCFG)[1], abs=1e-9)
    assert top_point(g, box, CAM, PCFG, LEVEL)[1] == pytest.approx(199.5, abs=2.0)  # a 1 px wide apex


def test_the_band_follows_the_attitude() -> None:
    """Pitched nose down by 1 deg the level line sits 5.6 px higher in the image: a mask in raw rows would keep the
    horizon's edge; levelled, it is removed."""
    pitch = math.radians(-1.0)
    R = np.array([[math.cos(pitch), 0.0, math.sin(pitch)], [0.0, 1.0, 0.0], [-math.sin(pitch), 0.0, math.cos(pitch)]])
    shift = CAM.fy * math.tan(pitch)  # where a level row moves to (negative: up)
    horizon = int(round(243 + shift))
    g = _frame(262, horizon_row=horizon)
    got = top_point(g, _box(262), CAM, PCFG, R)
    assert got is not None and got[1] == pytest.approx(261.5, abs=1.0)


def test_no_top_while_the_measured_top_sits_in_the_horizons_band() -> None:
    lo, hi = horizon_band(CAM, PCFG)
    assert lo < CAM.cy < hi
    top = np.array([30.0, 0.0, -30.0])  # 30 m ahead, 30 m up
    for alt, inside in ((30.0, True), (30.5, True), (31.0, True), (33.0, False), (27.0, False)):
        pose = Pose(0.0, np.array([0.0, 0.0, -alt]), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))
        row = CAM.cy + CAM.fy * (alt - 30.0) / 30.0
        assert top_in_horizon_band(top, pose, CAM, PCFG) is inside, (alt, row)


def test_a_tree_behind_the_top_is_not_taken_once_the_top_is_expected() -> None:
    """Seen from above, a tree behind the tower stands higher in the image than its apex and within the search
    window: without the measured top's projection the tree's top is the top; with it (and the mission's gate
    radius), the apex."""
    g = np.full((480, 640), 110, np.uint8)  # ground all over: the camera looks down
    tri = np.array([[320, 300], [290, 420], [350, 420]], np.int32)
    cv2.fillPoly(g, [tri], 170)  # the tower, apex at row 300
    tree = np.array([[362, 292], [352, 312], [372, 312]], np.int32)
    cv2.fillPoly(g, [tree], 60)  # a tree 42 px to the side, its top 8 px higher
    box = (330.0, 362.0, 100.0, 130.0)
    fooled = top_point(g, box, CAM, PCFG, LEVEL)
    assert fooled is not None and abs(fooled[0] - 362.0) <= 2.0 and abs(fooled[1] - 291.5) <= 1.5
    got = top_point(g, box, CAM, PCFG, LEVEL, expect_uv=np.array([323.0, 304.0]), expect_radius_px=20.0)
    assert got is not None and abs(got[0] - 320.0) <= 2.0 and got[1] == pytest.approx(299.5, abs=1.0)
    # nothing near the expected top: no top, rather than the tree
    assert top_point(g, box, CAM, PCFG, LEVEL, expect_uv=np.array([250.0, 250.0]), expect_radius_px=20.0) is None
