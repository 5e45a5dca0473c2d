"""Active inference at a calibrated viewpoint on rendered frames (paper Fig. 9): after a 7 s hover the measured
blade period matches the simulator's, and waiting the calibrated network's dt1 gives a confidence closer to the
viewpoint's peak than looking at an arbitrary time. Scored against the simulator (truth), never fed to the
companion's code."""

import math
import os

import numpy as np
import pytest

os.environ.setdefault("JSBSIM_DEBUG", "0")

from companion.perception.active_perception_net import ActivePerception  # noqa: E402
from companion.perception.apnet_calibration import calibrate_apnet  # noqa: E402
from companion.perception.detector.infer import Detector  # noqa: E402
from companion.perception.rotor_timing import calibrate_timing  # noqa: E402
from training.apnet_data import FPS, best_turbine_detection, record_viewpoint, sample_viewpoint  # noqa: E402
from configs.camera import load_camera  # noqa: E402
from configs.detector import load_detector_config  # noqa: E402
from configs.world import World  # noqa: E402
from sitl.camera.renderer import Renderer  # noqa: E402


@pytest.fixture(scope="module")
def viewpoint():
    wd, pos, q = sample_viewpoint(np.random.default_rng([4242, 3]), "calib_test")
    world = World.model_validate(wd)
    r = Renderer(world, load_camera())
    yield world, pos, q, r
    r.close()


def test_calibrated_active_inference_gets_near_the_peak(viewpoint):
    world, pos, q, renderer = viewpoint
    ac = load_detector_config().apnet
    det = Detector.load()
    tur = world.turbines[0]
    true_period = 2 * math.pi / 3 / abs(tur.omega_radps)
    n_cal = int(round(ac.calib_window_s * FPS))
    t_cal = 20.0 + np.arange(n_cal) / FPS
    crops, conf, _ = record_viewpoint(renderer, det, world, pos, q, float(t_cal[0]), n_cal)
    assert np.all(conf > 0), "the turbine must be detected in every calibration frame"
    timing = calibrate_timing(t_cal, crops, conf, ac.min_period_s, ac.max_period_s)
    assert timing.period_s == pytest.approx(true_period, rel=0.01)
    ap = calibrate_apnet(ActivePerception.load().net, crops, timing.dt1_s(t_cal), timing.period_s, ac.calib_steps,
                         ac.calib_lr, ac.calib_batch, seed=0)
    # the viewpoint's peak: the best of 2.5 blade periods right after the hover
    t_ref0 = float(t_cal[-1]) + 1 / FPS
    n_ref = int(math.ceil(2.5 * true_period * FPS)) + 1
    _, conf_ref, _ = record_viewpoint(renderer, det, world, pos, q, t_ref0, n_ref)
    peak = float(conf_ref.max())
    rng = np.random.default_rng(0)
    std, act = [], []
    for t0 in t_ref0 + rng.uniform(0, 2.5 * true_period, 8):
        fr = renderer.render(pos, q, t0, with_labels=False)
        d0 = best_turbine_detection(det.detect(fr.rgb), None)
        assert d0 is not None
        dt = ap.predict_dt(fr.rgb, d0.u, d0.v, d0.w, d0.h)
        assert 0.0 <= dt < timing.period_s
        d1 = best_turbine_detection(det.detect(renderer.render(pos, q, t0 + dt, with_labels=False).rgb), None)
        std.append(d0.confidence / peak)
        act.append((d1.confidence if d1 else 0.0) / peak)
    assert np.mean(act) >= 0.98, (np.mean(act), np.mean(std))
    assert np.mean(act) > np.mean(std) + 0.01, (np.mean(act), np.mean(std))
