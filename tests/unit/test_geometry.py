"""The paper's geometry: eqs. (2)-(6), (9)-(11), depth from height (eq. 4 solved for x_c)."""

import math

import numpy as np
import pytest

from companion.estimation import geometry as g
from companion.frames import matrix_from_euler_zyx
from companion.estimation.camera_model import PinholeCamera
from configs.camera import load_camera

CAM = PinholeCamera.from_config(load_camera())



def test_yaw_to_target_eq2():
    assert g.yaw_to_target([0, 0, 0], [10, 10, -5]) == pytest.approx(math.pi / 4)
    assert g.yaw_to_target([5, 5, 0], [5, -5, 0]) == pytest.approx(-math.pi / 2)
    assert g.yaw_to_target([0, 0, 0], [-10, 0, 0]) == pytest.approx(math.pi)


def test_eq3_eq4_eq5_eq6_chain():
    """A target seen from the calibrated pose (R = I): eq. (6) from its pixel equals eq. (2) from its position."""
    pos = np.array([3.0, -2.0, -20.0])
    target = np.array([103.0, 38.0, -45.0])
    p_c = g.camera_from_world(target, pos, np.eye(3))
    np.testing.assert_allclose(p_c, [100.0, 40.0, -25.0])
    uv, _ = CAM.project(p_c)
    np.testing.assert_allclose(uv, [320 + 320 * 0.4, 240 - 320 * 0.25])
    assert g.lateral_from_pixel(uv[0], 100.0, CAM.cx, CAM.fx) == pytest.approx(40.0)
    assert g.yaw_offset_from_pixel(uv[0], CAM.cx, CAM.fx) == pytest.approx(g.yaw_to_target(pos, target))
    # any attitude: eq. (3) and its inverse
    R = matrix_from_euler_zyx(0.1, -0.2, 2.0)
    np.testing.assert_allclose(g.world_from_camera(g.camera_from_world(target, pos, R), pos, R), target)


def test_depth_from_height():
    # a 77.48 m object at 150 m: the box spans f*H/x = 165.3 px
    h_px = 320 * 77.48 / 150.0
    assert g.depth_from_box_height(77.48, h_px, 320.0) == pytest.approx(150.0)
    assert math.isnan(g.depth_from_box_height(77.48, 0.0, 320.0))
    # camera 20 m up, top 31.88 m high, at 90 m: top row v = 240 - 320*11.88/90
    v_top = 240 - 320 * 11.88 / 90
    assert g.depth_from_top_row(31.88, 20.0, v_top, 240.0, 320.0) == pytest.approx(90.0)
    assert math.isnan(g.depth_from_top_row(31.88, 20.0, 250.0, 240.0, 320.0))  # top seen below the centre
    # along a pixel ray with a pitched-down camera
    R = matrix_from_euler_zyx(0.0, -0.3, 0.5)
    pos = np.array([0.0, 0.0, -30.0])
    target = pos + R @ np.array([40.0, 3.0, 2.0])
    uv, _ = CAM.project(g.camera_from_world(target, pos, R))
    assert g.depth_along_ray_to_altitude(CAM.ray(uv), pos, R, target[2]) == pytest.approx(40.0)


def test_depth_sigma_from_two_rows_matches_monte_carlo():
    """x^2/(f dz) sqrt 2 sigma: 0.365 m for a top 21 m away seen from 8 m apart with 1.5 px per row; the spread of
    eq. (4)'s depth over noisy rows agrees within 5 %."""
    assert g.depth_sigma_from_two_rows(21.0, 8.0, 320.0, 1.5) == pytest.approx(441 / 2560 * math.sqrt(2) * 1.5)
    assert g.depth_sigma_from_two_rows(21.0, -8.0, 320.0, 1.5) == g.depth_sigma_from_two_rows(21.0, 8.0, 320.0, 1.5)
    assert math.isinf(g.depth_sigma_from_two_rows(21.0, 0.0, 320.0, 1.5))
    rng = np.random.default_rng(0)
    H, x, a0, a1, f = 24.0, 21.0, 28.0, 36.0, 320.0
    r0 = f * (H - a0) / x + rng.normal(0.0, 1.5, 20000)
    r1 = f * (H - a1) / x + rng.normal(0.0, 1.5, 20000)
    xs = np.array([g.height_and_depth_from_two_rows(a0, p, a1, q, f)[1] for p, q in zip(r0, r1)])
    assert float(np.std(xs)) == pytest.approx(g.depth_sigma_from_two_rows(x, a1 - a0, f, 1.5), rel=0.05)


def test_longitudinal_of_point_ahead():
    """A point 21 m ahead along the heading, 3 m above the camera: 21 m along a level optical axis looking that way;
    pitched up by 10 deg the axis meets it at 21 cos 10 + 3 sin 10; a heading 90 deg off the camera's yaw puts it
    beside the camera (0 m along the axis)."""
    pos = np.array([5.0, -4.0, -30.0])
    yaw = math.radians(35.0)
    level = matrix_from_euler_zyx(0.0, 0.0, yaw)
    assert g.longitudinal_of_point_ahead(pos, level, yaw, 21.0, 33.0) == pytest.approx(21.0)
    up = matrix_from_euler_zyx(0.0, math.radians(10.0), yaw)
    assert g.longitudinal_of_point_ahead(pos, up, yaw, 21.0, 33.0) == pytest.approx(
        21.0 * math.cos(math.radians(10.0)) + 3.0 * math.sin(math.radians(10.0)))
    assert g.longitudinal_of_point_ahead(pos, level, yaw + math.pi / 2, 21.0, 30.0) == pytest.approx(0.0, abs=1e-9)


def test_lambda_servo_eqs_9_to_11():
    """A level camera x_c = 80 m from the blade tip: lambda = f/x_c = 4 px/m; eq. (11) lands on the tip."""
    x_c, f, cy = 80.0, 320.0, 240.0
    z_tip = -77.48
    est = g.LambdaEstimator(m=3, rel_tol=0.02, min_dz_m=0.2)
    z = -60.0
    est.add(cy + f * (z_tip - z) / x_c, z)
    for _ in range(2):  # a repeated altitude is not a step (eq. 10 counts non-zero differences)
        est.add(cy + f * (z_tip - z) / x_c, z)
    assert est.n_steps == 0
    for _ in range(6):
        z -= 1.0
        est.add(cy + f * (z_tip - z) / x_c + 0.0, z)
    assert est.converged and est.lam == pytest.approx(4.0)
    assert g.lambda_from_step(-4.0 * 12.0, -12.0) == pytest.approx(4.0)
    y_p = cy + f * (z_tip - z) / x_c
    z_des = g.servo_setpoint_z(z, y_p, cy, est.lam, max_step_m=50.0)
    assert z_des == pytest.approx(z_tip)
    assert g.servo_setpoint_z(z, y_p, cy, est.lam, max_step_m=2.0) == pytest.approx(z - 2.0)  # bounded
    assert g.servo_setpoint_z(z, float("nan"), cy, est.lam, 2.0) == z  # hold
    assert g.servo_setpoint_z(z, y_p, cy, -1.0, 2.0) == z


def test_lambda_estimator_needs_m_steady_steps_with_noise():
    rng = np.random.default_rng(3)
    est = g.LambdaEstimator(m=3, rel_tol=0.05, min_dz_m=0.2)
    z = -50.0
    steps = 0
    while not est.converged and steps < 50:
        est.add(240 + 320 * (-70 - z) / 60.0 + rng.normal(0, 0.5), z)
        z -= 1.0
        steps += 1
    assert est.converged and steps >= 4
    assert est.lam == pytest.approx(320 / 60.0, rel=0.05)
