"""PinholeCamera (eq. 4): known answers from configs/camera/default.yaml (f = 320, centre (320, 240))."""

import numpy as np
import pytest

from companion.estimation.camera_model import PinholeCamera
from configs.camera import CameraConfig, load_camera


@pytest.fixture()
def cam() -> PinholeCamera:
    return PinholeCamera.from_config(load_camera())


def test_intrinsics_from_config(cam):
    assert cam.fx == pytest.approx(320.0) and cam.fy == pytest.approx(320.0)
    assert (cam.cx, cam.cy, cam.width, cam.height) == (320.0, 240.0, 640, 480)
    narrow = PinholeCamera.from_config(CameraConfig(width=640, height=480, hfov_deg=60.0))
    assert narrow.fx == pytest.approx(320.0 / np.tan(np.radians(30.0)))


def test_project_known_points(cam):
    uv, ok = cam.project(np.array([[10.0, 0.0, 0.0], [10.0, 10.0, 0.0], [20.0, -5.0, 2.5]]))
    assert ok.all()
    np.testing.assert_allclose(uv, [[320, 240], [640, 240], [240, 280]])


def test_points_behind_camera_are_flagged(cam):
    uv, ok = cam.project(np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [5.0, 1.0, 1.0]]))
    assert list(ok) == [False, False, True]
    assert np.isnan(uv[:2]).all() and np.isfinite(uv[2]).all()


def test_back_project_inverts_project(cam):
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(1, 100, 50), rng.uniform(-50, 50, 50), rng.uniform(-40, 40, 50)])
    uv, _ = cam.project(p)
    np.testing.assert_allclose(cam.back_project(uv, p[:, 0]), p, rtol=1e-12, atol=1e-9)


def test_jacobian_matches_finite_differences(cam):
    p = np.array([17.0, -3.0, 4.5])
    J = cam.project_jacobian(p)
    Jn = np.zeros((2, 3))
    for i in range(3):
        d = np.zeros(3)
        d[i] = 1e-6
        Jn[:, i] = (cam.project(p + d)[0] - cam.project(p - d)[0]) / 2e-6
    np.testing.assert_allclose(J, Jn, rtol=1e-6)


def test_in_image(cam):
    ok = cam.in_image(np.array([[0.0, 0.0], [639.0, 479.0], [-1.0, 10.0], [10.0, 480.0], [np.nan, 5.0]]))
    assert list(ok) == [True, True, False, False, False]
