"""Simulated sensors: IMU, GPS, barometer, magnetometer, sampled from the truth state with seeded noise.

- IMU (every step): accelerometer = specific force in body FRD (m/s^2, z = -g at rest), gyro = inertial body rates
  (rad/s); white noise (std per sample) plus a constant bias. Its noise comes from its own generator (seeded from
  ``seed``), drawn in blocks of :attr:`SensorSuite.IMU_BLOCK` samples.
- GPS (``rate_hz``): geodetic lat/lon (deg), height above the ellipsoid (m), NED velocity (m/s), reported
  eph/epv, fix type, satellites; white noise.
- Barometer (``rate_hz``): ISA 1976 troposphere: pressure (hPa) and temperature (degC) at the vehicle's height,
  pressure altitude (m, geopotential as a real baro computes it) with noise and bias.
- Magnetometer (``rate_hz``, optional): a constant Earth field (declination, inclination, strength) rotated into
  body FRD, gauss.

With ``configs/sensors/zero_noise.yaml`` every sample equals the truth exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from configs.sensors import SensorConfig
from sitl.dynamics.quad import RigidBodyState
from sitl.dynamics.rotation import quat_to_dcm
from sitl.geo import radii_of_curvature_m

ISA_P0_PA = 101325.0
ISA_T0_K = 288.15
ISA_LAPSE_KPM = 0.0065
ISA_EXP = 5.255876  # g0 M / (R L)
EARTH_RADIUS_GEOPOT_M = 6356766.0


def geometric_to_geopotential_m(z_m: float) -> float:
    return EARTH_RADIUS_GEOPOT_M * z_m / (EARTH_RADIUS_GEOPOT_M + z_m)


def geopotential_to_geometric_m(h_m: float) -> float:
    return EARTH_RADIUS_GEOPOT_M * h_m / (EARTH_RADIUS_GEOPOT_M - h_m)


def isa_pressure_pa(alt_m: float) -> float:
    """ISA troposphere pressure (Pa) at geometric altitude ``alt_m`` (valid below 11 km)."""
    t = ISA_T0_K - ISA_LAPSE_KPM * geometric_to_geopotential_m(alt_m)
    return ISA_P0_PA * (t / ISA_T0_K) ** ISA_EXP


def isa_temperature_k(alt_m: float) -> float:
    return ISA_T0_K - ISA_LAPSE_KPM * geometric_to_geopotential_m(alt_m)


def pressure_altitude_m(pressure_pa: float) -> float:
    """ISA pressure altitude (geopotential m) of a static pressure: the inverse of :func:`isa_pressure_pa`."""
    return ISA_T0_K / ISA_LAPSE_KPM * (1.0 - (pressure_pa / ISA_P0_PA) ** (1.0 / ISA_EXP))


def earth_field_ned_gauss(declination_deg: float, inclination_deg: float, strength_gauss: float) -> np.ndarray:
    d, i = math.radians(declination_deg), math.radians(inclination_deg)
    return strength_gauss * np.array([math.cos(i) * math.cos(d), math.cos(i) * math.sin(d), math.sin(i)])


@dataclass(slots=True)
class ImuSample:
    """Accelerometer (m/s^2) and gyro (rad/s), body FRD. Read-only by convention (slots, not frozen: it is built
    every step and a frozen dataclass costs several times more to build)."""

    accel_frd_mps2: np.ndarray
    gyro_frd_radps: np.ndarray


@dataclass(frozen=True)
class GpsSample:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vel_ned_mps: np.ndarray
    eph_m: float
    epv_m: float
    fix_type: int
    satellites: int


@dataclass(frozen=True)
class BaroSample:
    pressure_hpa: float
    temperature_degc: float
    pressure_alt_m: float


@dataclass(frozen=True)
class MagSample:
    field_frd_gauss: np.ndarray


@dataclass(slots=True)
class SensorFrame:
    """All sensor outputs at one simulation step; ``gps``/``baro``/``mag`` are None when not due (read-only by
    convention, as :class:`ImuSample`)."""

    t_s: float
    imu: ImuSample
    gps: GpsSample | None = None
    baro: BaroSample | None = None
    mag: MagSample | None = None


class _Schedule:
    """Fires at a fixed rate on the simulation clock (first sample at the first call)."""

    def __init__(self, rate_hz: float) -> None:
        self.period_s = 1.0 / rate_hz
        self.next_s: float | None = None

    def due(self, t_s: float) -> bool:
        if self.next_s is None or t_s >= self.next_s - 1e-9:
            # advance on the grid; if we fell behind by more than a period, restart from now
            self.next_s = t_s + self.period_s if self.next_s is None or t_s - self.next_s > self.period_s \
                else self.next_s + self.period_s
            return True
        return False


class SensorSuite:
    """Samples the sensors from :class:`RigidBodyState`; noise from ``numpy.random.default_rng(seed)``."""

    def __init__(self, cfg: SensorConfig, seed: int = 0) -> None:
        self.cfg = cfg
        self.seed = int(seed)
        self.reset()

    IMU_BLOCK = 2048  # IMU noise is drawn this many samples at a time (one numpy call instead of two per step)

    def reset(self) -> None:
        """Restart the schedules and the noise sequence (same seed -> same samples)."""
        c = self.cfg
        self._rng = np.random.default_rng(self.seed)
        self._imu_rng = np.random.default_rng((self.seed, 0x494D55))  # the IMU's own stream, drawn in blocks
        self._imu_i = self.IMU_BLOCK
        self._gps = _Schedule(c.gps.rate_hz)
        self._baro = _Schedule(c.baro.rate_hz)
        self._mag = _Schedule(c.mag.rate_hz)
        self._accel_bias = np.array(c.imu.accel_bias_mps2, dtype=float)
        self._gyro_bias = np.array(c.imu.gyro_bias_radps, dtype=float)
        self._mag_bias = np.array(c.mag.bias_gauss, dtype=float)
        self._field_ned = earth_field_ned_gauss(c.mag.declination_deg, c.mag.inclination_deg, c.mag.strength_gauss)
        self._next_any_s = -math.inf

    def _noise(self, std: float, n: int = 3) -> np.ndarray | float:
        if std <= 0.0:
            return np.zeros(n) if n > 1 else 0.0
        return self._rng.normal(0.0, std, n) if n > 1 else float(self._rng.normal(0.0, std))

    def _refill_imu(self) -> None:
        """The next block of IMU errors (bias + white noise), rows = samples, columns accel xyz, gyro xyz."""
        c, n = self.cfg.imu, self.IMU_BLOCK
        err = np.empty((n, 6))
        err[:, :3] = self._accel_bias
        err[:, 3:] = self._gyro_bias
        if c.accel_noise_mps2 > 0.0:
            err[:, :3] += self._imu_rng.normal(0.0, c.accel_noise_mps2, (n, 3))
        if c.gyro_noise_radps > 0.0:
            err[:, 3:] += self._imu_rng.normal(0.0, c.gyro_noise_radps, (n, 3))
        self._imu_acc_err, self._imu_gyro_err = err[:, :3].copy(), err[:, 3:].copy()
        self._imu_i = 0

    def sample(self, state: RigidBodyState) -> SensorFrame:
        c = self.cfg
        t = state.t_s
        if self._imu_i >= self.IMU_BLOCK:
            self._refill_imu()
        i = self._imu_i
        self._imu_i = i + 1
        imu = ImuSample(accel_frd_mps2=state.specific_force_frd_mps2 + self._imu_acc_err[i],
                        gyro_frd_radps=state.rates_frd_radps + self._imu_gyro_err[i])
        if t < self._next_any_s:  # no GPS, baro or magnetometer sample due (most steps)
            return SensorFrame(t, imu)
        gps = baro = mag = None
        if self._gps.due(t):
            m_r, n_r = radii_of_curvature_m(state.lat_deg)
            dn, de = self._noise(c.gps.pos_noise_h_m, 1), self._noise(c.gps.pos_noise_h_m, 1)
            gps = GpsSample(
                lat_deg=state.lat_deg + math.degrees(dn / (m_r + state.alt_amsl_m)),
                lon_deg=state.lon_deg
                + math.degrees(de / ((n_r + state.alt_amsl_m) * math.cos(math.radians(state.lat_deg)))),
                alt_amsl_m=state.alt_amsl_m + self._noise(c.gps.pos_noise_v_m, 1),
                vel_ned_mps=state.vel_ned_mps + self._noise(c.gps.vel_noise_mps),
                eph_m=c.gps.eph_m,
                epv_m=c.gps.epv_m,
                fix_type=c.gps.fix_type,
                satellites=c.gps.satellites,
            )
        if self._baro.due(t):
            alt = state.alt_amsl_m + c.baro.alt_bias_m + self._noise(c.baro.alt_noise_m, 1)
            p_pa = isa_pressure_pa(alt)
            baro = BaroSample(pressure_hpa=p_pa / 100.0, temperature_degc=isa_temperature_k(alt) - 273.15,
                              pressure_alt_m=pressure_altitude_m(p_pa))
        if c.mag.enabled and self._mag.due(t):
            R = quat_to_dcm(state.q_wxyz)
            mag = MagSample(field_frd_gauss=R.T @ self._field_ned + self._mag_bias + self._noise(c.mag.noise_gauss))
        self._next_any_s = self._next_due_s()
        return SensorFrame(t_s=t, imu=imu, gps=gps, baro=baro, mag=mag)

    def _next_due_s(self) -> float:
        """The earliest time (less the schedules' tolerance) at which any of GPS, baro, mag is due."""
        sched = [self._gps, self._baro] + ([self._mag] if self.cfg.mag.enabled else [])
        return min(s.next_s for s in sched) - 1e-9
