"""EKF localisation (eqs. 4, 12): Jacobians, convergence on a synthetic approach, bad input."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion.estimation.camera_model import PinholeCamera
from companion.estimation.ekf import (TargetEKF, measurement_jacobian, measurement_model, process_matrices,
                                      process_model)
from companion.estimation.geometry import camera_from_world
from companion.frames import matrix_from_euler_zyx, skew
from configs.camera import load_camera
from configs.perception import load_perception

CAM = PinholeCamera.from_config(load_camera())
CFG = load_perception().ekf


def _num_jac(f, x, eps=1e-6):
    x = np.asarray(x, float)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps
        cols.append((np.ravel(f(x + d)) - np.ravel(f(x - d))) / (2 * eps))
    return np.column_stack(cols)


@pytest.mark.parametrize("omega", [[0.0, 0.0, 0.0], [0.3, -0.2, 0.9], [1e-8, 0.0, 2e-8]])
def test_process_jacobian_and_discretisation(omega):
    """F is the Jacobian of the discrete eq. (12); (F, B) match a fine Euler integration of dx/dt = -Ωx - v."""
    x = np.array([40.0, -3.0, 5.0])
    v = np.array([2.0, 0.5, -0.3])
    dt = 0.08
    F, B = process_matrices(omega, dt)
    np.testing.assert_allclose(_num_jac(lambda s: process_model(s, omega, v, dt), x), F, atol=1e-7)
    np.testing.assert_allclose(_num_jac(lambda s: process_model(x, omega, s, dt), v), B, atol=1e-7)
    W = skew(omega)
    y = x.copy()
    n = 20000
    for _ in range(n):
        y = y + (dt / n) * (-W @ y - v)
    np.testing.assert_allclose(process_model(x, omega, v, dt), y, atol=1e-4)
    np.testing.assert_allclose(F.T @ F, np.eye(3), atol=1e-12)  # a rotation


def test_measurement_jacobian_numeric():
    for x in ([30.0, 2.0, -1.0], [5.0, -4.0, 3.0], [120.0, 0.0, 0.0]):
        H = measurement_jacobian(np.array(x), CAM)
        Hn = _num_jac(lambda s: measurement_model(s, CAM), x)
        np.testing.assert_allclose(H, Hn, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(measurement_model([10.0, 1.0, -2.0], CAM).ravel(), [352.0, 176.0])


def _approach(seed: int, cfg=CFG, duration_s: float = 15.0):
    """Camera approaching a known point (50 m ahead, 10 m right, 7.5 m up) at 2.5 m/s with a gentle attitude
    wobble; pixels +-1 px, gyro +-0.5 mrad/s, GPS velocity +-0.03 m/s (1 sigma). Starts 10 % long."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / 12.5
    target = np.array([50.0, 10.0, -7.5 - 20.0])
    pos = np.array([0.0, 0.0, -20.0])
    v = np.array([2.5, 0.0, 0.0])

    def att(t):
        return 0.03 * math.sin(0.7 * t), 0.02 * math.sin(0.5 * t), 0.1 * math.sin(0.3 * t)

    R = matrix_from_euler_zyx(*att(0.0))
    ekf = TargetEKF(CAM, cfg)
    x_true = camera_from_world(target, pos, R)
    uv = CAM.project(x_true)[0] + rng.normal(0, 1.0, 2)
    assert ekf.initialise(uv, 1.10 * x_true[0])
    errs = [(ekf.x_c_m[0] - x_true[0]) / x_true[0]]
    for k in range(1, int(round(duration_s / dt)) + 1):
        R_prev = R
        pos = pos + v * dt
        R = matrix_from_euler_zyx(*att(k * dt))
        omega = Rotation.from_matrix(R_prev.T @ R).as_rotvec() / dt
        x_true = camera_from_world(target, pos, R)
        uv = CAM.project(x_true)[0] + rng.normal(0, 1.0, 2)
        st = ekf.step(dt, omega + rng.normal(0, 5e-4, 3), v + rng.normal(0, 0.03, 3), R, uv)
        assert not st.reset
        errs.append((ekf.x_c_m[0] - x_true[0]) / x_true[0])
    return ekf, np.array(errs), pos, R, target


@pytest.mark.parametrize("seed", range(5))
def test_longitudinal_error_falls_from_10_to_1_percent_in_15_s(seed):
    # the filter tuned to this simulation's noise (1 px, 0.03 m/s); the shipped velocity_sigma 0.2 m/s also covers the
    # attitude estimate's error in flight, which this simulation does not have
    cfg = CFG.model_copy(update={"pixel_sigma_px": 1.0, "velocity_sigma_mps": 0.05})
    ekf, errs, pos, R, target = _approach(seed, cfg)
    assert errs[0] == pytest.approx(0.10, abs=1e-9)
    assert abs(errs[-1]) <= 0.01
    assert np.all(np.isfinite(errs))
    # world-frame output and its covariance: truth inside 3 sigma, covariance symmetric positive definite
    p_w, P_w = ekf.world(pos, R)
    d = p_w - target
    assert float(d @ np.linalg.solve(P_w, d)) < 14.2  # chi2(3 dof) p = 0.997
    assert np.all(np.linalg.eigvalsh(P_w) > 0)


def test_gating_rejects_outliers_and_resets_after_many():
    ekf = TargetEKF(CAM, CFG)
    assert ekf.initialise([330.0, 250.0], 50.0)
    x0 = ekf.x_c_m
    st = ekf.update([600.0, 20.0])  # far outlier
    assert st.gated and not st.updated and st.mahalanobis2 > CFG.gate_chi2
    np.testing.assert_array_equal(ekf.x_c_m, x0)
    st = ekf.update([331.0, 250.5])
    assert st.updated and not st.gated and st.mahalanobis2 < CFG.gate_chi2
    for _ in range(CFG.reset_after_gated):
        st = ekf.update([600.0, 20.0])
    assert st.reset and st.reason == "reset_gated" and not ekf.initialised


def test_bad_input_gives_defined_result_never_nan():
    ekf = TargetEKF(CAM, CFG)
    assert ekf.step(0.08, [0, 0, 0], [0, 0, 0], np.eye(3), [320, 240]).reason == "not_initialised"
    assert not ekf.initialise([np.nan, 240.0], 50.0)
    assert not ekf.initialise([320.0, 240.0], -5.0)
    assert ekf.initialise([320.0, 240.0], 50.0)
    st = ekf.update([np.nan, 240.0])
    assert st.gated and st.reason == "nan_pixel" and np.all(np.isfinite(ekf.x_c_m))
    assert ekf.predict(0.08, [np.nan, 0, 0], [0, 0, 0], np.eye(3)).reason == "bad_input"
    assert ekf.predict(-0.1, [0, 0, 0], [0, 0, 0], np.eye(3)).reason == "no_time"
    assert ekf.initialised and np.all(np.isfinite(ekf.x_c_m))
    # singular / broken covariance -> reset, not an exception
    ekf.kf.P = np.zeros((3, 3))
    ekf.kf.R = np.zeros((2, 2))
    st = ekf.update([321.0, 240.0])
    assert st.reset and not ekf.initialised
    ekf.kf.R = np.eye(2) * CFG.pixel_sigma_px ** 2
    assert ekf.initialise([320.0, 240.0], 50.0)
    ekf.kf.P[0, 0] = np.nan
    assert ekf.predict(0.08, [0, 0, 0], [0, 0, 0], np.eye(3)).reset
    # flying through the point: depth below min_depth_m resets
    assert ekf.initialise([320.0, 240.0], 2.0)
    st = ekf.step(0.5, [0, 0, 0], [10.0, 0, 0], np.eye(3), None)
    assert st.reset and st.reason == "reset_depth"
    # a long data gap resets; a long dt below the gap is split into sub-steps (same result as small steps)
    assert ekf.initialise([320.0, 240.0], 50.0)
    assert ekf.predict(CFG.max_gap_s + 1.0, [0, 0, 0], [0, 0, 0], np.eye(3)).reason == "reset_gap"
    a, b = TargetEKF(CAM, CFG), TargetEKF(CAM, CFG)
    a.initialise([350.0, 240.0], 50.0)
    b.initialise([350.0, 240.0], 50.0)
    a.predict(2.0, [0, 0, 0.2], [1.0, 0, 0], np.eye(3))
    for _ in range(4):
        b.predict(0.5, [0, 0, 0.2], [1.0, 0, 0], np.eye(3))
    np.testing.assert_allclose(a.x_c_m, b.x_c_m)
    np.testing.assert_allclose(a.P_c, b.P_c)


def test_initialisation_covariance_along_ray():
    ekf = TargetEKF(CAM, CFG)
    ekf.initialise([400.0, 200.0], 80.0)
    ray = CAM.ray(np.array([400.0, 200.0]))
    np.testing.assert_allclose(ekf.x_c_m, ray * 80.0)
    # the largest axis of P0 lies along the ray with std depth_sigma_rel * depth * |ray|
    w, V = np.linalg.eigh(ekf.P_c)
    assert abs(V[:, -1] @ ray / np.linalg.norm(ray)) > 0.999
    assert math.sqrt(w[-1]) == pytest.approx(CFG.depth_sigma_rel * 80.0 * np.linalg.norm(ray), rel=0.01)


def test_initialisation_with_the_depth_measurements_own_std():
    """Given the depth's std (m, of x_c), P0 carries it along the ray instead of depth_sigma_rel * depth; a std that
    is not finite or not positive falls back to the relative one."""
    ekf = TargetEKF(CAM, CFG)
    assert ekf.initialise([400.0, 200.0], 80.0, 0.3)
    assert math.sqrt(ekf.P_c[0, 0]) == pytest.approx(0.3, rel=1e-6)  # x_c's std: the ray's x component is 1
    for bad in (math.nan, math.inf, 0.0, -1.0, None):
        assert ekf.initialise([400.0, 200.0], 80.0, bad)
        assert math.sqrt(ekf.P_c[0, 0]) == pytest.approx(CFG.depth_sigma_rel * 80.0, rel=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_head_on_approach_does_not_drift_in_depth(seed):
    """Flying straight at the point (no parallax) the depth is unobservable: the estimate keeps the initial depth
    error (5 m here) instead of drifting with the noise (a plain EKF: +10..+20 m), and says it is uncertain."""
    rng = np.random.default_rng(seed)
    target = np.array([50.0, 0.0, -20.0])
    pos = np.array([0.0, 0.0, -20.0])
    v = np.array([2.5, 0.0, 0.0])
    ekf = TargetEKF(CAM, CFG.model_copy(update={"pixel_sigma_px": 1.0}))
    ekf.initialise(CAM.project(camera_from_world(target, pos, np.eye(3)))[0], 55.0)
    for _ in range(187):
        pos = pos + v / 12.5
        x_true = camera_from_world(target, pos, np.eye(3))
        uv = CAM.project(x_true)[0] + rng.normal(0, 1.0, 2)
        st = ekf.step(1 / 12.5, rng.normal(0, 5e-4, 3), v + rng.normal(0, 0.03, 3), np.eye(3), uv)
        assert not st.reset
    assert ekf.parallax_weight == 0.0
    assert ekf.x_c_m[0] - x_true[0] == pytest.approx(5.0, abs=0.3)
    assert math.sqrt(ekf.P_c[0, 0]) > 5.0  # honest: still about as uncertain as at the start
    assert abs(ekf.x_c_m[1]) < 0.1 and abs(ekf.x_c_m[2]) < 0.1  # the bearing is still tracked


def test_parallax_gate_weight_and_psd():
    ekf = TargetEKF(CAM, CFG)
    ekf.initialise([400.0, 300.0], 40.0)
    ray = CAM.ray(np.array([400.0, 300.0]))
    r = ray / np.linalg.norm(ray)
    perp = np.cross(r, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    mid = 0.5 * (CFG.parallax_min_mps + CFG.parallax_full_mps)
    for speed, w in ((0.0, 0.0), (mid, 0.5), (CFG.parallax_full_mps + 1.0, 1.0)):
        ekf._v_c = 3.0 * r + speed * perp  # along-ray speed gives no parallax
        P0 = ekf.kf.P.copy()
        ekf._parallax_gate()
        assert ekf.parallax_weight == pytest.approx(w)
        assert np.all(np.linalg.eigvalsh(ekf.kf.P) > 0)
        assert r @ ekf.kf.P @ r == pytest.approx(r @ P0 @ r)  # the depth variance itself is kept


def test_a_depth_measurement_pulls_the_along_ray_state_by_the_kalman_gain():
    """update_longitudinal: a linear update of x_c; with equal variances the state moves half way, the variance
    halves, and bad input changes nothing."""
    ekf = TargetEKF(CAM, CFG)
    assert ekf.initialise(np.array([320.0, 240.0]), 20.0)  # on the optical axis: x_c along the ray
    var0 = float(ekf.P_c[0, 0])
    sigma = math.sqrt(var0)
    st = ekf.update_longitudinal(21.0, sigma)
    assert st.updated and not st.reset
    assert ekf.x_c_m[0] == pytest.approx(20.5, abs=1e-9)
    assert ekf.P_c[0, 0] == pytest.approx(var0 / 2.0, rel=1e-9)
    x, P = ekf.x_c_m, ekf.P_c
    for bad in ((math.nan, 1.0), (21.0, 0.0), (-3.0, 1.0)):
        assert not ekf.update_longitudinal(*bad).updated
    np.testing.assert_array_equal(ekf.x_c_m, x)
    np.testing.assert_array_equal(ekf.P_c, P)
    assert not TargetEKF(CAM, CFG).update_longitudinal(20.0, 1.0).updated  # not initialised
