"""Tracker (paper III.D): Canny-seeded LK + 8-state constant-velocity Kalman filter, on synthetic sequences."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from synthetic_frames import polygon_frame, textured_background  # noqa: E402

from companion.perception.detector.boxes import box_iou_np, xywh_to_xyxy, xyxy_to_xywh
from companion.perception.tracker import BoxKalman, Tracker
from configs.perception import load_perception

CFG = load_perception()
BG = textured_background(480, 640, seed=1)
TEX = np.clip(textured_background(200, 200, seed=7, scale=4).astype(int) + 40, 0, 255).astype(np.uint8)
POLY = np.array([[-60, -80], [50, -90], [80, 20], [20, 90], [-70, 60]], float)


def _frame(t, noise_seed):
    centre = (200 + 12 * t, 220 + 4 * math.sin(t))
    img, box = polygon_frame(BG, TEX, POLY, centre, 0.8 + 0.04 * t)
    rng = np.random.default_rng(noise_seed)
    return np.clip(img + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8), box


def test_box_kalman_constant_velocity():
    kf = BoxKalman(CFG.tracker)
    rng = np.random.default_rng(0)
    dt = 0.08
    kf.init((100.0, 200.0, 40.0, 80.0))
    errs_meas, errs_filt = [], []
    for k in range(1, 100):
        truth = np.array([100 + 20 * k * dt, 200 - 5 * k * dt, 40.0 + 2 * k * dt, 80.0 + 4 * k * dt])
        meas = truth + rng.normal(0, 2.0, 4) * [1, 1, 0.5, 0.5]
        kf.predict(dt)
        kf.update(tuple(meas))
        if k > 30:
            errs_meas.append(np.abs(meas[:2] - truth[:2]))
            errs_filt.append(np.abs(np.array(kf.box[:2]) - truth[:2]))
    assert kf.kf.x[4, 0] == pytest.approx(20.0, abs=2.0) and kf.kf.x[5, 0] == pytest.approx(-5.0, abs=2.0)
    assert np.mean(errs_filt) < 0.7 * np.mean(errs_meas)  # smoother than the measurement
    u, v, w, h = kf.box
    assert w / h == pytest.approx(truth[2] / truth[3], rel=0.05) and w * h == pytest.approx(truth[2] * truth[3], rel=0.05)


def test_tracks_textured_polygon_for_10_s():
    tr = Tracker(CFG.tracker, CFG.edges)
    img, box = _frame(0.0, 0)
    st = tr.start(img, xyxy_to_xywh(box), 0.0)
    assert st.status == "tracking" and st.n_points >= CFG.tracker.min_points
    ious = []
    for k in range(1, 126):
        t = k * 0.08
        img, box = _frame(t, k)
        st = tr.update(img, t)
        assert st.status == "tracking" and st.uv is not None and all(map(math.isfinite, st.uv))
        ious.append(box_iou_np(xywh_to_xyxy(np.array(st.box)), box)[0, 0])
    assert min(ious) >= 0.9, min(ious)
    # the filtered centre moves at the truth speed: 12 px/s to the right
    assert tr.kalman.kf.x[4, 0] == pytest.approx(12.0, abs=3.0)


@pytest.mark.parametrize("box", [(0.0, 0.0, 0.0, 0.0), (200.0, 200.0, -5.0, 10.0), (-900.0, -900.0, 50.0, 50.0),
                                 (np.nan, 200.0, 50.0, 50.0), None])
def test_bad_start_box_is_lost_not_an_exception(box):
    tr = Tracker(CFG.tracker, CFG.edges)
    img, _ = _frame(0.0, 0)
    st = tr.start(img, box, 0.0)
    assert st.status == "lost" and st.uv is None and st.box is None and st.needs_detection
    st = tr.update(img, 0.08)
    assert st.status == "lost" and st.uv is None


def test_flat_box_without_edges_is_lost():
    tr = Tracker(CFG.tracker, CFG.edges)
    st = tr.start(np.full((480, 640), 128, np.uint8), (320.0, 240.0, 100.0, 100.0), 0.0)
    assert st.status == "lost"


def test_all_points_lost_coasts_then_is_lost_then_reseeds():
    tr = Tracker(CFG.tracker, CFG.edges)
    img, box = _frame(0.0, 0)
    tr.start(img, xyxy_to_xywh(box), 0.0)
    blank = np.full((480, 640), 128, np.uint8)  # the object vanishes: every point fails the checks
    statuses = []
    for k in range(1, CFG.tracker.max_coast_frames + 3):
        st = tr.update(blank, k * 0.08)
        statuses.append(st.status)
        assert st.needs_detection
        if st.uv is not None:
            assert all(map(math.isfinite, st.uv))
    assert statuses[:CFG.tracker.max_coast_frames] == ["coasting"] * CFG.tracker.max_coast_frames
    assert statuses[-1] == "lost"
    # the detector's box restarts the track
    t = (CFG.tracker.max_coast_frames + 3) * 0.08
    img, box = _frame(t, 99)
    st = tr.update(img, t, detection_box=xyxy_to_xywh(box))
    assert st.status == "tracking"
    assert box_iou_np(xywh_to_xyxy(np.array(st.box)), box)[0, 0] > 0.95


def test_bad_frames_and_stamps_do_not_raise():
    tr = Tracker(CFG.tracker, CFG.edges)
    img, box = _frame(0.0, 0)
    tr.start(img, xyxy_to_xywh(box), 0.0)
    assert tr.update(np.zeros((7,), np.uint8), 0.08).status == "coasting"  # not an image
    assert tr.update(np.zeros((240, 320), np.uint8), 0.16).status == "coasting"  # other size
    img, box = _frame(0.24, 3)
    st = tr.update(img, math.nan)  # no stamp: predicts (almost) nothing, still tracks
    assert st.status == "tracking" and all(map(math.isfinite, st.box))
    st = tr.update(img, 0.0)  # stamp going backwards
    assert st.status == "tracking" and all(map(math.isfinite, st.box))
    rgb = np.repeat(img[:, :, None], 3, axis=2)
    assert tr.update(rgb, 0.32).status == "tracking"  # RGB input
