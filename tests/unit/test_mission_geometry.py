"""The mission's geometry: ``level_pixel``, ``height_and_depth_from_two_rows`` (companion/estimation/geometry.py) and
the sub-pixel top row ``refine_top_row`` (companion/perception/edges.py).

Independent answers: rotations built with scipy, pixels from ``PinholeCamera.project`` of known world points, an
image rendered by area coverage with a known edge row.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion.estimation.camera_model import PinholeCamera
from companion.estimation.geometry import camera_from_world, height_and_depth_from_two_rows, level_pixel
from companion.perception.edges import refine_top_row

CAM = PinholeCamera(320.0, 320.0, 320.0, 240.0, 640, 480)


def _project(p_ned, pos_ned, R) -> np.ndarray:
    uv, front = CAM.project(camera_from_world(np.asarray(p_ned, float), np.asarray(pos_ned, float), R))
    assert bool(front)
    return uv


def test_level_pixel_matches_a_level_camera_of_the_same_yaw():
    rng = np.random.default_rng(20240611)
    pos = np.array([3.0, -7.0, -12.0])
    n = 0
    for _ in range(60):
        yaw = rng.uniform(-math.pi, math.pi)
        pitch = rng.uniform(-0.35, 0.35)
        roll = rng.uniform(-0.35, 0.35)
        R_tilt = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()  # Rz(yaw) Ry(pitch) Rx(roll)
        R_level = Rotation.from_euler("Z", yaw).as_matrix()
        # a world point ahead of the level camera, within +-30 deg of its axis, 5..80 m away
        az, el, rng_m = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(5.0, 80.0)
        d_level = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        p = pos + R_level @ d_level * rng_m
        if camera_from_world(p, pos, R_tilt)[0] <= 0.5:
            continue
        uv_tilt = _project(p, pos, R_tilt)
        uv_level = _project(p, pos, R_level)
        got = level_pixel(uv_tilt, R_tilt, CAM.cx, CAM.cy, CAM.fx, CAM.fy)
        np.testing.assert_allclose(got, uv_level, atol=1e-7)
        n += 1
    assert n >= 50
    # a level attitude leaves the pixel where it is, whatever the yaw
    u, v = level_pixel((100.25, 400.5), Rotation.from_euler("Z", 2.5).as_matrix(), CAM.cx, CAM.cy, CAM.fx, CAM.fy)
    assert (u, v) == pytest.approx((100.25, 400.5), abs=1e-9)


def test_level_pixel_with_a_different_fy_and_a_pitch_only():
    cam = PinholeCamera(300.0, 360.0, 330.0, 250.0, 640, 480)
    pitch = math.radians(4.0)  # nose up 4 deg: the level image of the centre pixel lies f tan(4 deg) above cy
    R = Rotation.from_euler("ZYX", [0.8, pitch, 0.0]).as_matrix()
    u, v = level_pixel((cam.cx, cam.cy), R, cam.cx, cam.cy, cam.fx, cam.fy)
    assert u == pytest.approx(cam.cx, abs=1e-9)
    assert v == pytest.approx(cam.cy - cam.fy * math.tan(pitch), abs=1e-9)


def test_level_pixel_is_nan_for_a_ray_pointing_backwards():
    R = Rotation.from_euler("ZYX", [0.0, math.radians(80.0), 0.0]).as_matrix()  # looking nearly straight up
    u, v = level_pixel((320.0, 0.0), R, CAM.cx, CAM.cy, CAM.fx, CAM.fy)  # top row: beyond the zenith
    assert math.isnan(u) and math.isnan(v)


@pytest.mark.parametrize("H, x, a0, a1", [(31.88, 63.7, 5.0, 31.88), (31.88, 63.7, 5.0, 30.9),
                                           (48.0, 120.0, 5.0, 49.3), (12.0, 25.0, 20.0, 14.0)])
def test_height_and_depth_from_two_rows_recovers_h_and_x(H, x, a0, a1):
    top = np.array([x, 0.0, -H])  # camera on the north axis facing north, level
    R = np.eye(3)
    rows = [CAM.cy - _project(top, [0.0, 0.0, -a], R)[1] for a in (a0, a1)]
    assert rows[0] == pytest.approx(CAM.fy * (H - a0) / x)  # the pixel convention the function documents
    H_got, x_got = height_and_depth_from_two_rows(a0, rows[0], a1, rows[1], CAM.fy)
    assert H_got == pytest.approx(H, abs=1e-9)
    assert x_got == pytest.approx(x, rel=1e-12)


def test_height_and_depth_from_two_rows_degenerate_cases_are_nan():
    f = CAM.fy
    row0 = f * (31.88 - 5.0) / 60.0
    row1 = f * (31.88 - 20.0) / 60.0
    for args in [(5.0, row0, 20.0, row0),  # equal rows
                 (5.0, row1, 20.0, row0),  # climbing but the top went up in the image: the wrong way
                 (20.0, row0, 5.0, row1),  # descending but the top went down in the image
                 (5.0, row0, 5.0, row1),  # no altitude change
                 (5.0, math.nan, 20.0, row1)]:
        H, x = height_and_depth_from_two_rows(*args, f)
        assert math.isnan(H) and math.isnan(x), args
    # descending with the rows moving the right way is fine
    H, x = height_and_depth_from_two_rows(20.0, row1, 5.0, row0, f)
    assert (H, x) == pytest.approx((31.88, 60.0))


def _render_edge(edge_rows: np.ndarray, width: int = 200, height: int = 120, lo: float = 30.0,
                 hi: float = 230.0) -> np.ndarray:
    """Grey image, bright below ``edge_rows[u]`` (continuous row, pixel centres at integers: pixel ``r`` covers
    ``[r - 0.5, r + 0.5]``) in columns 60..139, each pixel's level the area share it covers (anti-aliased)."""
    img = np.full((height, width), lo)
    r = np.arange(height)[:, None]
    for u in range(60, 140):
        cover = np.clip(r[:, 0] + 0.5 - edge_rows[u], 0.0, 1.0)
        img[:, u] = lo + (hi - lo) * cover
    return np.round(img).astype(np.uint8)


@pytest.mark.parametrize("edge", [50.0, 50.3, 50.5, 50.77, 51.1])
def test_refine_top_row_recovers_a_sub_pixel_edge(edge):
    img = _render_edge(np.full(200, edge))
    for v0 in (int(math.floor(edge)) - 1, int(round(edge)), int(math.floor(edge)) + 2):  # the contour point's row
        got = refine_top_row(img, np.array([100.0, float(v0)]))
        assert abs(got - edge) < 0.15, (edge, v0, got)


def test_refine_top_row_on_rgb_and_a_slightly_sloped_edge():
    rows = 70.0 + 0.02 * (np.arange(200) - 100)  # 0.02 px per column: 70.0 at column 100
    g = _render_edge(rows)
    rgb = np.repeat(g[:, :, None], 3, axis=2)
    got = refine_top_row(rgb, np.array([100.0, 70.0]), half_cols=2)
    assert abs(got - 70.0) < 0.15


def test_refine_top_row_on_a_blank_image_is_nan():
    assert math.isnan(refine_top_row(np.full((120, 200), 90, np.uint8), np.array([100.0, 50.0])))


def test_height_and_depth_from_rows_fits_a_climb_and_drops_outliers() -> None:
    from companion.estimation.geometry import height_and_depth_from_rows

    rng = np.random.default_rng(3)
    a = np.linspace(36.0, 44.0, 120)
    r = 320.0 * (31.88 - a) / 21.3 + rng.normal(0.0, 1.0, a.size)  # 1 px of noise on every frame
    r[[7, 50, 90]] += [25.0, -40.0, 12.0]  # the horizon or a cross-arm taken for the top
    H, x, n = height_and_depth_from_rows(a, r, 320.0)
    assert n == pytest.approx(117, abs=3)
    assert H == pytest.approx(31.88, abs=0.05) and x == pytest.approx(21.3, rel=0.01)
    # two frames of the same data give what the two-row formula gives
    H2, x2 = height_and_depth_from_two_rows(a[0], 320.0 * (31.88 - a[0]) / 21.3, a[-1], 320.0 * (31.88 - a[-1]) / 21.3,
                                            320.0)
    assert (H2, x2) == pytest.approx((31.88, 21.3))


def test_height_and_depth_from_rows_refuses_what_cannot_be_fitted() -> None:
    from companion.estimation.geometry import height_and_depth_from_rows

    assert math.isnan(height_and_depth_from_rows([10.0, 10.2, 10.4, 10.6], [5, 4, 3, 2], 320.0)[0])  # 0.6 m span
    assert math.isnan(height_and_depth_from_rows([10.0, 12.0], [5.0, 1.0], 320.0)[0])  # two pairs
    rising = height_and_depth_from_rows(np.linspace(10, 14, 20), np.linspace(0, 20, 20), 320.0)
    assert math.isnan(rising[0]) and rising[2] == 0  # rows rising with the altitude: not a point ahead
    assert math.isnan(height_and_depth_from_rows([np.nan] * 30, [1.0] * 30, 320.0)[0])
