"""Rotor timing and ActivePerceptionNet calibration on synthetic rotors with known period and peak phase."""

import math

import cv2
import numpy as np
import pytest
import torch

from companion.perception.active_perception_net import ActivePerception, ActivePerceptionNet
from companion.perception.apnet_calibration import calibrate_apnet, wrapped_error_s
from companion.perception.rotor_timing import (
    BLADE_PHASE_PERIOD_RAD, appearance_period_s, calibrate_timing, time_to_peak,
)

FPS = 12.5


def rotor_crops(psi_rad: np.ndarray, size: int = 32, rng: np.random.Generator | None = None) -> np.ndarray:
    """32x32 RGB pictures of a three-bladed rotor on a tower at rotor angles ``psi_rad`` (image plane, clockwise)."""
    out = []
    for psi in psi_rad:
        img = np.full((size * 4, size * 4, 3), (150, 180, 230), np.uint8)
        c = (size * 2, size * 2 - 10)
        cv2.line(img, c, (size * 2, size * 4), (200, 200, 200), 5)
        for k in range(3):
            a = psi + k * BLADE_PHASE_PERIOD_RAD
            tip = (int(c[0] + 55 * math.sin(a)), int(c[1] - 55 * math.cos(a)))
            cv2.line(img, c, tip, (240, 240, 240), 4)
        small = cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA)
        if rng is not None:
            small = np.clip(small + rng.normal(0, 2.0, small.shape), 0, 255).astype(np.uint8)
        out.append(small)
    return np.stack(out)


@pytest.mark.parametrize("rpm", [6.5, 12.0, 19.0])
def test_period_and_peak_from_a_hover(rpm):
    rng = np.random.default_rng(int(rpm * 10))
    omega = 2 * math.pi * rpm / 60
    tb = BLADE_PHASE_PERIOD_RAD / omega
    t = 40.0 + np.arange(int(7.0 * FPS)) / FPS
    psi = 0.7 + omega * t
    phi0 = math.radians(35.0)  # confidence peaks when psi mod 120 deg = 35 deg
    conf = 0.92 + 0.03 * np.cos(3 * (psi - phi0)) + rng.normal(0, 0.003, len(t))
    timing = calibrate_timing(t, rotor_crops(psi, rng=rng), conf, 0.5, 3.5)
    assert timing.period_s == pytest.approx(tb, rel=0.01)
    assert timing.contrast > 0.5
    assert timing.peak_to_trough == pytest.approx(0.06, abs=0.015)
    # waiting dt1 from any time in the 3 s after the hover lands on the peak phase (within 5 deg of 120)
    t_later = 47.0 + rng.uniform(0, 3, 40)
    land = np.mod(0.7 + omega * (t_later + timing.dt1_s(t_later)) - phi0 + math.pi / 3, BLADE_PHASE_PERIOD_RAD) - math.pi / 3
    assert np.max(np.abs(np.degrees(land))) < 5.0
    assert np.all((timing.dt1_s(t_later) >= 0) & (timing.dt1_s(t_later) < timing.period_s))


def test_period_refuses_too_short_or_uneven_series():
    crops = rotor_crops(np.linspace(0, 1, 7))
    with pytest.raises(ValueError, match="cannot show a period"):
        appearance_period_s(crops, 0.08, 0.5, 3.5)
    t = np.arange(40) / FPS
    t[20:] += 0.08  # a dropped frame
    with pytest.raises(ValueError, match="not uniformly sampled"):
        calibrate_timing(t, rotor_crops(np.linspace(0, 6, 40)), np.ones(40), 0.5, 1.5)
    with pytest.raises(ValueError, match="differ in length"):
        calibrate_timing(t[:10], crops, np.ones(9), 0.5, 3.5)


def test_a_still_rotor_shows_no_clear_period():
    rng = np.random.default_rng(3)
    crops = rotor_crops(np.full(60, 0.4), rng=rng)  # the same picture plus noise every frame
    _, contrast = appearance_period_s(crops, 1 / FPS, 0.5, 2.0)
    assert contrast < 0.2


def test_wrapped_error_ignores_whole_periods():
    e = wrapped_error_s(torch.tensor([0.05, 1.95, 1.0]), torch.tensor([1.95, 0.05, 0.2]), 2.0)
    assert torch.allclose(e, torch.tensor([0.1, -0.1, 0.8]), atol=1e-6)


def test_calibration_learns_a_viewpoints_time_to_peak():
    """Fine-tuned from the shipped weights on one hover's crops labelled by the measured timing, the network
    predicts dt1 for phases it has not seen (later times) to a few percent of the blade period."""
    torch.manual_seed(0)
    rng = np.random.default_rng(5)
    omega = 2 * math.pi * 14 / 60
    t = np.arange(int(7.0 * FPS)) / FPS
    psi = 0.2 + omega * t
    phi0 = math.radians(80.0)
    conf = 0.9 + 0.04 * np.cos(3 * (psi - phi0))
    crops = rotor_crops(psi, rng=rng)
    timing = calibrate_timing(t, crops, conf, 0.5, 3.5)
    ap = calibrate_apnet(ActivePerception.load().net, crops, timing.dt1_s(t), timing.period_s, steps=250, lr=1e-3, seed=0)
    t_new = 9.0 + rng.uniform(0, 4, 60)
    psi_new = 0.2 + omega * t_new
    pred = ap.predict_crops(rotor_crops(psi_new, rng=rng))
    true = time_to_peak(psi_new, phi0, omega)
    err = np.abs(pred - true)
    err = np.minimum(err, timing.period_s - err)  # a whole period later is the same phase
    assert np.all((pred >= 0) & (pred < timing.period_s))
    assert np.median(err) < 0.03 * timing.period_s, np.median(err)
    assert np.mean(err) < 0.08 * timing.period_s, np.mean(err)
    with pytest.raises(ValueError, match="need two or more"):
        calibrate_apnet(ActivePerceptionNet(), crops[:1], np.zeros(1), 1.0)
