"""WGS84 geodetic <-> ECEF <-> NED: known answers and round trips (sitl/geo.py)."""

from __future__ import annotations

import numpy as np

from sitl.geo import (
    WGS84_A_M,
    WGS84_B_M,
    NedFrame,
    ecef_to_geodetic,
    geodetic_to_ecef,
    normal_gravity_mps2,
    radii_of_curvature_m,
)


def test_known_ecef_points() -> None:
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 0.0, 0.0), [WGS84_A_M, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 90.0, 100.0), [0.0, WGS84_A_M + 100.0, 0.0], atol=1e-8)
    np.testing.assert_allclose(geodetic_to_ecef(90.0, 0.0, 0.0), [0.0, 0.0, WGS84_B_M], atol=1e-8)
    # the textbook point 45 N 45 E on the ellipsoid
    np.testing.assert_allclose(geodetic_to_ecef(45.0, 45.0, 0.0), [3194419.145, 3194419.145, 4487348.409], atol=2e-3)


def test_geodetic_ecef_round_trip_below_1mm() -> None:
    rng = np.random.default_rng(7)
    lat = rng.uniform(-89.0, 89.0, 2000)
    lon = rng.uniform(-180.0, 180.0, 2000)
    alt = rng.uniform(-400.0, 20000.0, 2000)
    e = geodetic_to_ecef(lat, lon, alt)
    lat2, lon2, alt2 = ecef_to_geodetic(e)
    back = geodetic_to_ecef(lat2, lon2, alt2)
    assert np.max(np.linalg.norm(back - e, axis=-1)) < 1e-3
    assert np.max(np.abs(alt2 - alt)) < 1e-3
    m_r, _ = radii_of_curvature_m(45.0)
    assert np.max(np.abs(lat2 - lat)) * np.pi / 180.0 * m_r < 1e-3


def test_ned_round_trip_and_axes() -> None:
    f = NedFrame(47.397742, 8.545594, 488.0)
    rng = np.random.default_rng(3)
    for ned in rng.uniform(-10000.0, 10000.0, (200, 3)):
        lat, lon, alt = f.ned_to_geodetic(ned)
        assert np.linalg.norm(f.geodetic_to_ned(lat, lon, alt) - ned) < 1e-3
    np.testing.assert_allclose(f.geodetic_to_ned(47.397742, 8.545594, 488.0), 0.0, atol=1e-9)
    # 10 m up is -10 m down; a small latitude step is north with the meridian radius
    np.testing.assert_allclose(f.geodetic_to_ned(47.397742, 8.545594, 498.0), [0.0, 0.0, -10.0], atol=1e-9)
    m_r, n_r = radii_of_curvature_m(47.397742)
    dlat = np.degrees(100.0 / (m_r + 488.0))
    ned = f.geodetic_to_ned(47.397742 + dlat, 8.545594, 488.0)
    assert abs(ned[0] - 100.0) < 1e-3 and abs(ned[1]) < 1e-6
    assert 0.0 < ned[2] < 1.5e-3  # the ellipsoid falls away: 100^2 / (2 R) = 0.79 mm
    dlon = np.degrees(100.0 / ((n_r + 488.0) * np.cos(np.radians(47.397742))))
    ned = f.geodetic_to_ned(47.397742, 8.545594 + dlon, 488.0)
    assert abs(ned[1] - 100.0) < 1e-3 and abs(ned[0]) < 2e-3


def test_normal_gravity_known_values() -> None:
    assert abs(normal_gravity_mps2(0.0, 0.0) - 9.7803253359) < 1e-9
    assert abs(normal_gravity_mps2(90.0, 0.0) - 9.8321849378) < 1e-6
    # JSBSim's rotating WGS84 Earth at Zurich, 488 m (measured): 9.8069
    assert abs(normal_gravity_mps2(47.397742, 488.0) - 9.8069) < 2e-4
