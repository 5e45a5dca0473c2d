"""Sensor models and the SITL estimator's tuning (``configs/sensors/*.yaml``).

Noise figures are standard deviations of white noise per sample; biases are constant offsets (body FRD for the
IMU and magnetometer). ``zero_noise.yaml`` sets them all to zero: the sensors then equal the truth exactly.
The ``estimator`` block tunes :class:`sitl.autopilot.estimator.Estimator` for these sensors.
"""

from __future__ import annotations

from pydantic import Field

from configs.loader import Strict, load_model

Vec3 = tuple[float, float, float]




class ImuConfig(Strict):
    accel_noise_mps2: float = Field(ge=0.0, le=5.0)
    accel_bias_mps2: Vec3 = (0.0, 0.0, 0.0)
    gyro_noise_radps: float = Field(ge=0.0, le=1.0)
    gyro_bias_radps: Vec3 = (0.0, 0.0, 0.0)


class GpsConfig(Strict):
    rate_hz: float = Field(ge=1.0, le=20.0)
    pos_noise_h_m: float = Field(ge=0.0, le=20.0)
    pos_noise_v_m: float = Field(ge=0.0, le=30.0)
    vel_noise_mps: float = Field(ge=0.0, le=5.0)
    eph_m: float = Field(gt=0.0, le=100.0, description="reported horizontal accuracy")
    epv_m: float = Field(gt=0.0, le=100.0, description="reported vertical accuracy")
    satellites: int = Field(ge=0, le=64)
    fix_type: int = Field(3, ge=0, le=6, description="MAVLink GPS_FIX_TYPE (3 = 3D fix)")


class BaroConfig(Strict):
    rate_hz: float = Field(ge=1.0, le=200.0)
    alt_noise_m: float = Field(ge=0.0, le=10.0, description="white noise on pressure altitude")
    alt_bias_m: float = Field(0.0, ge=-100.0, le=100.0)


class MagConfig(Strict):
    enabled: bool = True
    rate_hz: float = Field(ge=1.0, le=400.0)
    declination_deg: float = Field(ge=-180.0, le=180.0)
    inclination_deg: float = Field(ge=-90.0, le=90.0)
    strength_gauss: float = Field(gt=0.1, le=1.0)
    noise_gauss: float = Field(ge=0.0, le=0.5)
    bias_gauss: Vec3 = (0.0, 0.0, 0.0)


class EstimatorGains(Strict):
    """Complementary-filter gains (see sitl/autopilot/estimator.py for what each does)."""

    att_window_s: float = Field(ge=0.05, le=5.0, description="GPS-aided tilt/heading correction window")
    att_gain: float = Field(ge=0.0, le=1.0, description="share of the measured attitude error removed per window")
    gyro_bias_gain: float = Field(ge=0.0, le=1.0, description="gyro bias update per window (1/s per rad)")
    mag_gain_per_s: float = Field(ge=0.0, le=10.0, description="heading correction rate from the magnetometer")
    mag_bias_gain_per_s2: float = Field(ge=0.0, le=1.0, description="yaw gyro bias update from the heading error")
    gps_pos_gain: float = Field(ge=0.0, le=1.0, description="share of the horizontal GPS position error per fix")
    gps_vel_gain: float = Field(ge=0.0, le=1.0, description="share of the GPS velocity error per fix")
    baro_gain: float = Field(ge=0.0, le=1.0, description="share of the baro height error per sample")
    accel_bias_gain: float = Field(ge=0.0, le=0.1, description="accelerometer bias update per GPS fix, body axes "
                                   "(m/s^2 per m/s of GPS velocity error)")


class SensorConfig(Strict):
    imu: ImuConfig
    gps: GpsConfig
    baro: BaroConfig
    mag: MagConfig
    estimator: EstimatorGains


def load_sensors(name: str = "default") -> SensorConfig:
    """Load ``configs/sensors/<name>.yaml`` (or a file path)."""
    return load_model(SensorConfig, name, kind="sensors")
