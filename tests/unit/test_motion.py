"""Motion detection, eq. (7), with hysteresis, on synthetic rotors (turning, still, still with hover jitter)."""

import math
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from synthetic_frames import rotor_frame  # noqa: E402

from companion.perception.motion import MotionDetector, frame_difference, register_shift
from configs.perception import load_perception

CFG = load_perception().motion
BG = np.clip(150 + np.random.default_rng(0).normal(0, 2, (480, 640)), 0, 255).astype(np.uint8)
HUB = (320.0, 200.0)
BOX = (320.0, 250.0, 200.0, 300.0)


def _shift(img, dx, dy):
    M = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def _run(omega_radps, n, jitter_px=0.0, seed=1):
    rng = np.random.default_rng(seed)
    det = MotionDetector(CFG)
    out = []
    for k in range(n):
        img, _ = rotor_frame(BG, HUB, 90.0, 0.3 + omega_radps * k * 0.08)
        if jitter_px:
            img = _shift(img, *rng.normal(0, jitter_px, 2))
        img = np.clip(img + rng.normal(0, 1.5, img.shape), 0, 255).astype(np.uint8)  # sensor noise
        out.append(det.update(img, BOX, k * 0.08))
    return det, out


def test_turning_rotor_is_rotating_after_on_frames():
    det, out = _run(1.5, 12)
    valid = [r for r in out if r.valid]
    assert len(valid) == 12 - CFG.frame_gap
    first = next(i for i, r in enumerate(valid) if r.rotating)
    assert first == CFG.on_frames - 1  # switches on exactly after on_frames moving frames
    assert all(r.moving_fraction >= CFG.on_fraction for r in valid)
    r = valid[-1]
    assert r.t1_s - r.t0_s == np.float64(CFG.frame_gap * 0.08) or abs(r.t1_s - r.t0_s - CFG.frame_gap * 0.08) < 1e-9
    # the moving region lies on the rotor disc
    u, v, w, h = r.region
    assert abs(u - HUB[0]) < 40 and abs(v - HUB[1]) < 40 and w <= 2 * 95 and h <= 2 * 95


def test_still_rotor_is_not_rotating_even_with_hover_jitter():
    for jitter in (0.0, 0.3):
        det, out = _run(0.0, 20, jitter_px=jitter)
        assert not any(r.rotating for r in out), jitter
        assert max(r.moving_fraction for r in out) < CFG.on_fraction


def test_hysteresis_switches_off_after_off_frames():
    det = MotionDetector(CFG)
    k = 0
    for _ in range(10):  # turning
        img, _ = rotor_frame(BG, HUB, 90.0, 1.5 * k * 0.08)
        det.update(img, BOX, k * 0.08)
        k += 1
    assert det.rotating
    beta = 1.5 * (k - 1) * 0.08
    states = []
    for _ in range(CFG.frame_gap + CFG.off_frames + 2):  # stopped
        img, _ = rotor_frame(BG, HUB, 90.0, beta)
        states.append(det.update(img, BOX, k * 0.08).rotating)
        k += 1
    # the first stopped frame shows the last turning pose, so frame_gap - 1 frames still difference against
    # other poses; then off_frames still frames switch the decision off
    first_off = states.index(False)
    assert first_off == (CFG.frame_gap - 1) + CFG.off_frames - 1


def test_register_shift_and_compensated_difference():
    img, _ = rotor_frame(BG, HUB, 90.0, 0.3)
    moved = _shift(img, 1.2, -0.8)
    x0, y0, x1, y1 = 220, 100, 420, 400
    dx, dy = register_shift(img[y0:y1, x0:x1], moved[y0:y1, x0:x1], CFG.max_shift_px)
    assert abs(dx - 1.2) < 0.3 and abs(dy + 0.8) < 0.3
    raw, clean = frame_difference(img, moved, (x0, y0, x1, y1), CFG)
    off = CFG.model_copy(update={"max_shift_px": 0.0, "jitter_px": 0.0, "min_blob_px": 1})
    raw0, _ = frame_difference(img, moved, (x0, y0, x1, y1), off)
    assert np.count_nonzero(clean) < 0.05 * max(np.count_nonzero(raw0), 1)
    assert np.count_nonzero(raw0) > 200  # without compensation the shift looks like motion


def test_bad_input_is_a_defined_result():
    det = MotionDetector(CFG)
    img, _ = rotor_frame(BG, HUB, 90.0, 0.0)
    for box in (None, (0, 0, 0, 0), (-900, -900, 50, 50), (math.nan, 1, 2, 3)):
        for _ in range(CFG.frame_gap + 1):
            r = det.update(img, box)
        assert not r.valid and r.moving_fraction == 0.0 and r.mask is None
    r = det.update(np.zeros((5,), np.uint8), BOX)  # not an image
    assert not r.valid
    r = det.update(np.zeros((240, 320, 3), np.uint8), BOX)  # a frame of another size: no difference formed
    assert not r.valid and not det.rotating
