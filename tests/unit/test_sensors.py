"""Simulated sensors (sitl/sensors.py): exact with zero noise, configured rates, seeded noise statistics, ISA."""

from __future__ import annotations

import math

import numpy as np
import pytest

from configs.loader import ConfigError, validate
from configs.sensors import SensorConfig, load_sensors
from sitl.dynamics.quad import RigidBodyState
from sitl.dynamics.rotation import quat_from_euler, quat_to_dcm
from sitl.sensors import (
    SensorSuite,
    earth_field_ned_gauss,
    geometric_to_geopotential_m,
    geopotential_to_geometric_m,
    isa_pressure_pa,
    pressure_altitude_m,
)


def _state(t_s: float, rng: np.random.Generator | None = None) -> RigidBodyState:
    r = rng if rng is not None else np.random.default_rng(0)
    return RigidBodyState(
        t_s=t_s,
        pos_ned_m=r.normal(0, 5, 3),
        vel_ned_mps=r.normal(0, 2, 3),
        q_wxyz=quat_from_euler(*r.uniform(-0.5, 0.5, 3)),
        euler_rad=np.zeros(3),
        rates_frd_radps=r.normal(0, 0.5, 3),
        specific_force_frd_mps2=np.array([0.3, -0.2, -9.8]) + r.normal(0, 0.1, 3),
        lat_deg=47.4 + r.normal(0, 1e-4),
        lon_deg=8.5 + r.normal(0, 1e-4),
        alt_amsl_m=500.0 + r.normal(0, 3),
        on_ground=False,
        motor_out_norm=np.zeros(4),
    )


def test_zero_noise_equals_truth() -> None:
    cfg = load_sensors("zero_noise")
    suite = SensorSuite(cfg, seed=5)
    rng = np.random.default_rng(2)
    s = _state(0.0, rng)
    f = suite.sample(s)
    np.testing.assert_array_equal(f.imu.accel_frd_mps2, s.specific_force_frd_mps2)
    np.testing.assert_array_equal(f.imu.gyro_frd_radps, s.rates_frd_radps)
    assert f.gps is not None and f.baro is not None and f.mag is not None
    assert f.gps.lat_deg == s.lat_deg and f.gps.lon_deg == s.lon_deg and f.gps.alt_amsl_m == s.alt_amsl_m
    np.testing.assert_array_equal(f.gps.vel_ned_mps, s.vel_ned_mps)
    assert f.gps.fix_type == 3 and f.gps.satellites == cfg.gps.satellites
    assert abs(geopotential_to_geometric_m(f.baro.pressure_alt_m) - s.alt_amsl_m) < 1e-6
    field = earth_field_ned_gauss(cfg.mag.declination_deg, cfg.mag.inclination_deg, cfg.mag.strength_gauss)
    np.testing.assert_allclose(f.mag.field_frd_gauss, quat_to_dcm(s.q_wxyz).T @ field, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(f.mag.field_frd_gauss), cfg.mag.strength_gauss)


def test_sample_rates_follow_config() -> None:
    cfg = load_sensors("default")
    suite = SensorSuite(cfg, seed=1)
    frames = [suite.sample(_state(k / 400.0)) for k in range(800)]  # 2 s at 400 Hz
    assert sum(f.gps is not None for f in frames) == round(2 * cfg.gps.rate_hz)
    assert sum(f.baro is not None for f in frames) == round(2 * cfg.baro.rate_hz)
    assert sum(f.mag is not None for f in frames) == round(2 * cfg.mag.rate_hz)
    assert all(f.imu is not None for f in frames)
    gps_t = [f.t_s for f in frames if f.gps is not None]
    np.testing.assert_allclose(np.diff(gps_t), 1.0 / cfg.gps.rate_hz, atol=1e-9)


def test_noise_statistics_and_seeding() -> None:
    cfg = load_sensors("default")
    s = _state(0.0)
    a = SensorSuite(cfg, seed=11)
    acc = np.array([a.sample(s).imu.accel_frd_mps2 for _ in range(4000)]) - s.specific_force_frd_mps2
    gyr_suite = SensorSuite(cfg, seed=11)
    gyr = np.array([gyr_suite.sample(s).imu.gyro_frd_radps for _ in range(4000)]) - s.rates_frd_radps
    n = len(acc)
    sd = cfg.imu.accel_noise_mps2
    np.testing.assert_allclose(acc.std(axis=0), sd, rtol=0.06)
    np.testing.assert_allclose(acc.mean(axis=0), cfg.imu.accel_bias_mps2, atol=4 * sd / math.sqrt(n))
    np.testing.assert_allclose(gyr.std(axis=0), cfg.imu.gyro_noise_radps, rtol=0.06)
    np.testing.assert_allclose(gyr.mean(axis=0), cfg.imu.gyro_bias_radps,
                               atol=4 * cfg.imu.gyro_noise_radps / math.sqrt(n))
    # same seed -> same sequence; another seed -> another one; reset() restarts it
    b, c = SensorSuite(cfg, seed=11), SensorSuite(cfg, seed=12)
    fb, fc = b.sample(s), c.sample(s)
    a.reset()
    fa = a.sample(s)
    np.testing.assert_array_equal(fa.imu.accel_frd_mps2, fb.imu.accel_frd_mps2)
    assert not np.array_equal(fb.imu.accel_frd_mps2, fc.imu.accel_frd_mps2)
    # GPS horizontal noise in metres (lat offset times the meridian radius)
    g = SensorSuite(cfg, seed=3)
    dn = []
    for k in range(3000):
        f = g.sample(_state(k * 0.1))
        st = _state(k * 0.1)
        dn.append(math.radians(f.gps.lat_deg - st.lat_deg) * 6.3735e6)
    assert abs(np.std(dn) - cfg.gps.pos_noise_h_m) < 0.1 * cfg.gps.pos_noise_h_m


def test_isa_known_values() -> None:
    assert abs(isa_pressure_pa(0.0) - 101325.0) < 1e-9
    # ISA 1976 table at 1000 m geopotential: 89874.6 Pa, 281.65 K
    z = geopotential_to_geometric_m(1000.0)
    assert abs(isa_pressure_pa(z) - 89874.6) < 1.0
    assert abs(pressure_altitude_m(isa_pressure_pa(z)) - 1000.0) < 1e-6
    assert abs(geometric_to_geopotential_m(geopotential_to_geometric_m(2345.0)) - 2345.0) < 1e-9


def test_sensor_config_errors_name_key() -> None:
    data = load_sensors("default").model_dump()
    data["gps"]["rate_hz"] = 100.0
    with pytest.raises(ConfigError, match=r"gps\.rate_hz"):
        validate(SensorConfig, data, "default.yaml")


def test_magnetometer_can_be_disabled() -> None:
    data = load_sensors("default").model_dump()
    data["mag"]["enabled"] = False
    suite = SensorSuite(validate(SensorConfig, data, "no_mag.yaml"), seed=0)
    frames = [suite.sample(_state(k / 400.0)) for k in range(100)]
    assert all(f.mag is None for f in frames) and any(f.gps is not None for f in frames)
