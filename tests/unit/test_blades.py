"""Blade kinematics, eq. (8): fit from motion masks of a synthetic three-blade rotor and predict the tip."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from synthetic_frames import rotor_frame  # noqa: E402

from companion.perception.blades import BladeFitter, BladeModel, RotorPhase, blade_tip_point, fit_circle
from companion.perception.motion import MotionDetector
from configs.perception import load_perception

CFG = load_perception()
BG = np.clip(150 + np.random.default_rng(0).normal(0, 2, (480, 640)), 0, 255).astype(np.uint8)


def _upper(tips):
    return tips[np.argmin(tips[:, 1])]


def _fit(hub, l_b, omega, beta0, n_frames, dt=0.08):
    det, fitter = MotionDetector(CFG.motion), BladeFitter(CFG.blades)
    box = (hub[0], hub[1] + 40, 2 * l_b + 30, 2 * l_b + 110)
    for k in range(n_frames):
        t = k * dt
        img, _ = rotor_frame(BG, hub, l_b, beta0 + omega * t)
        r = det.update(img, box, t)
        if r.valid:
            fitter.add(r.t0_s, r.t1_s, r.raw_mask)
    return fitter.fit()


@pytest.mark.parametrize("omega", [1.6, -1.1])
def test_fit_recovers_eq8_parameters_and_predicts_tip_one_period_ahead(omega):
    hub, l_b, beta0 = (300.3, 210.7), 90.0, 0.4
    T = 2 * math.pi / abs(omega)
    n = int(round(T / 0.08)) + 4  # a bit more than one revolution of data
    m = _fit(hub, l_b, omega, beta0, n)
    assert m is not None
    assert m.x_bc == pytest.approx(hub[0], abs=1.0) and m.y_bc == pytest.approx(hub[1], abs=1.0)
    assert m.l_b == pytest.approx(l_b, abs=2.0)
    assert m.omega_radps == pytest.approx(omega, rel=0.005)
    assert m.period_s == pytest.approx(T, rel=0.005)
    t_end = (n - 1) * 0.08
    for t in (t_end, t_end + m.period_s):
        _, tips = rotor_frame(BG, hub, l_b, beta0 + omega * t)
        assert np.linalg.norm(m.upper_tip(t) - _upper(tips)) <= 3.0


def test_next_mercedes_time():
    m = BladeModel(x_bc=300, y_bc=200, l_b=80, beta0_rad=0.3, t0_s=1.0, omega_radps=0.5, n_blades=3,
                   rms_rad=0.0, n_samples=50)
    t = m.next_mercedes_s(1.0)
    # beta must reach 2 pi / 3 from 0.3 rad: (2.0944 - 0.3) / 0.5 s later
    assert t == pytest.approx(1.0 + (2 * math.pi / 3 - 0.3) / 0.5)
    np.testing.assert_allclose(m.upper_tip(t), [300.0, 120.0], atol=1e-9)  # a blade straight up
    assert m.next_mercedes_s(t) == pytest.approx(t)
    back = BladeModel(**{**m.__dict__, "omega_radps": -0.5})
    assert back.next_mercedes_s(1.0) == pytest.approx(1.0 + 0.3 / 0.5)
    still = BladeModel(**{**m.__dict__, "omega_radps": 0.0})
    assert still.next_mercedes_s(1.0) == math.inf and still.period_s == math.inf


def test_eq8_tip_convention():
    m = BladeModel(x_bc=100, y_bc=100, l_b=50, beta0_rad=0.0, t0_s=0.0, omega_radps=1.0, n_blades=3,
                   rms_rad=0.0, n_samples=10)
    np.testing.assert_allclose(m.tip(0.0), [100, 50])
    np.testing.assert_allclose(m.tip(math.pi / 2), [150, 100])  # clockwise on the image
    assert abs(m.upper_beta(2 * math.pi / 3 + 0.1) - 0.1) < 1e-12  # the next blade is now the upper one


def test_fit_circle_known_answer():
    a = np.linspace(0, 2 * math.pi, 40, endpoint=False)
    pts = np.column_stack([12.5 + 30 * np.cos(a), -4 + 30 * np.sin(a)])
    np.testing.assert_allclose(fit_circle(pts), (12.5, -4.0, 30.0), atol=1e-9)


def test_too_little_motion_gives_no_model():
    assert _fit((300, 200), 90.0, 1.6, 0.0, 5) is None  # fewer than min_frames
    assert _fit((300, 200), 90.0, 0.0, 0.0, 30) is None  # still: no motion at all
    f = BladeFitter(CFG.blades)
    f.add(0.0, 0.08, None)
    f.add(0.1, 0.05, np.ones((480, 640), np.uint8))  # time going backwards
    f.add(math.nan, 0.1, np.ones((480, 640), np.uint8))
    assert f.n_frames == 0 and f.fit() is None


def _sky_with_blade(tip_row: int, contrast: float, width: int = 2) -> np.ndarray:
    """A sky brightening by one grey level every 3 rows, a vertical blade of ``width`` columns from ``tip_row``
    down, ``contrast`` grey levels darker than the sky behind it."""
    rows = np.arange(200, dtype=np.float32)[:, None]
    img = np.repeat(170.0 + rows / 3.0, 200, axis=1)
    img[tip_row:, 100:100 + width] -= contrast
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("contrast", [5.0, 60.0])
def test_blade_tip_is_half_a_pixel_above_the_last_blade_row(contrast):
    """A blade 5 grey levels off a sky with a vertical gradient (as a lit blade against a bright sky) and a dark
    one: the tip edge at 79.5 from a prediction 6 px low (the motion masks' short blade)."""
    img = _sky_with_blade(80, contrast)
    tip = blade_tip_point(img, np.array([100.5, 86.0]), np.array([100.5, 160.0]))
    assert tip is not None
    assert tip[1] == pytest.approx(79.5, abs=1e-9) and abs(tip[0] - 100.5) <= 0.5


def test_blade_tip_not_given_without_a_blade_or_without_sky_above_it():
    assert blade_tip_point(_sky_with_blade(80, 2.0), np.array([100.5, 86.0]), np.array([100.5, 160.0])) is None
    # the blade runs past the window's top (the prediction 30 px low): no tip in the window
    assert blade_tip_point(_sky_with_blade(40, 30.0), np.array([100.5, 86.0]), np.array([100.5, 160.0])) is None
    # the window leaves the image
    assert blade_tip_point(_sky_with_blade(5, 30.0), np.array([100.5, 8.0]), np.array([100.5, 60.0])) is None


def _fit_at(t0: float, omega_true: float, omega_fit: float, beta_at_0: float = 0.3) -> BladeModel:
    """A fit centred at ``t0``: its angle exact (modulo the blade spacing, as a fit knows it), its speed off."""
    b = (beta_at_0 + omega_true * t0) % (2 * math.pi / 3)
    return BladeModel(300.0, 200.0, 80.0, b, t0, omega_fit, 3, 0.01, 20)


def test_rotor_phase_pins_the_speed_from_fits_far_apart():
    """Fits 2 to 10 s apart whose own speeds are 8-10 % off: chained, the speed is the true one to 1e-9 and the
    angle predicted a minute later is the true one (a 4 deg window would miss it after 1 s with one fit's speed)."""
    w = 1.466
    ph = RotorPhase()
    for t0, err in ((0.0, 0.1), (2.0, -0.08), (6.0, 0.09), (16.0, -0.1)):
        m, restarted = ph.add(_fit_at(t0, w, w * (1 + err)))
        assert not restarted
    assert m.omega_radps == pytest.approx(w, rel=1e-9)
    t = 75.0
    sector = 2 * math.pi / 3
    truth = (0.3 + w * t) % sector
    assert abs(math.remainder(m.beta(t) - truth, sector)) < 1e-6
    # one fit alone, 10 % off, is 0.15 rad (8 deg) off after a second
    one = _fit_at(0.0, w, w * 1.1)
    assert abs(math.remainder(one.beta(1.0) - (0.3 + w) % sector, sector)) > math.radians(8)


def test_rotor_phase_starts_again_when_the_rotor_speeds_up():
    ph = RotorPhase()
    ph.add(_fit_at(0.0, 1.466, 1.466))
    ph.add(_fit_at(5.0, 1.466, 1.466))
    m, restarted = ph.add(_fit_at(10.0, 2.2, 2.2))  # 50 % faster: off the line's speed
    assert restarted and m.omega_radps == pytest.approx(2.2) and ph.span_s == 0.0


def test_rotor_phase_takes_angles_measured_from_tips():
    """A minute after the last fit, a speed 0.3 % off has drifted 15 deg; three tips' angles (a blade straight up
    at the true instants) put the phase back."""
    w = 1.466
    ph = RotorPhase()
    ph.add(_fit_at(0.0, w, w * 1.003))
    ph.add(_fit_at(10.0, w, w * 1.003))
    ph._anchors[-1] = (10.0, ph._anchors[0][1] + w * 1.003 * 10.0)  # both fits agree on the wrong speed
    ph.model = ph._line(ph.model)
    sector = 2 * math.pi / 3
    t = 70.0
    assert abs(math.remainder(ph.model.beta(t) - (0.3 + w * t) % sector, sector)) > math.radians(1.5)
    for tk in (60.0, 62.0, 64.0):
        truth = (0.3 + w * tk) % sector
        ph.add_angle(tk, truth)
    assert abs(math.remainder(ph.model.beta(t) - (0.3 + w * t) % sector, sector)) < math.radians(0.5)
