"""The SITL autopilot's state estimate (the role of PX4's EKF2), from the simulated sensors only.

What it is (deliberately simple, exact with perfect sensors):

- **Attitude**: strapdown integration of the gyro, less the estimated gyro bias and the rotation of the local NED
  frame (Earth rate plus transport rate), with the sample of the previous step (JSBSim integrates attitude with
  the rates of the previous frame). Two slow corrections:
  - *GPS-aided tilt and heading*: over a window of ``att_window_s`` (between GPS fixes) the velocity change the
    IMU predicts, ``sum(R f dt)``, is compared with the one GPS measured less gravity, ``dv_gps - g dt``; the small
    rotation between the two vectors (NED) is removed by the share ``att_gain`` and feeds the gyro bias. Unlike
    an accelerometer-levelling filter it is unbiased while the vehicle accelerates.
  - *magnetometer heading*: the horizontal angle between the body field rotated to NED and the known declination
    is removed at ``mag_gain_per_s`` and feeds the gyro bias (``mag_bias_gain_per_s2``).
- **Velocity / position**: NED integration of ``R f + g`` (WGS84 normal gravity at the home), corrected at each
  GPS fix (horizontal position share ``gps_pos_gain``, velocity share ``gps_vel_gain``) and at each baro sample
  (height share ``baro_gain``; the baro is referred to the GPS height by the mean of the first 50 fixes,
  then followed with a 50 s time constant).

With ``configs/sensors/zero_noise.yaml`` it stays within a few millimetres and 0.01 deg of the truth (bench:
2.5 mm, 0.004 deg through a 5 m position step).
Frames: NED about home, body FRD, quaternion body->NED ``[w, x, y, z]``.
"""

from __future__ import annotations

import math

import numpy as np

from configs.sensors import SensorConfig
from configs.world import Home
from sitl.autopilot.types import EstimatedState
from sitl.dynamics.rotation import quat_from_euler, quat_from_rotvec, quat_mul, quat_to_dcm, wrap_pi
from sitl.geo import EARTH_RATE_RADPS, NedFrame, normal_gravity_mps2, radii_of_curvature_m
from sitl.sensors import SensorFrame, earth_field_ned_gauss, geopotential_to_geometric_m


def _finite(v: np.ndarray, n: int, limit: float) -> bool:
    """``v`` has ``n`` finite components, each within +-``limit``."""
    try:
        return len(v) == n and all(-limit <= c <= limit for c in v)  # NaN and inf fail the comparison
    except TypeError:
        return False


class Estimator:
    """Complementary attitude / position filter; :meth:`update` once per sensor frame (every simulation step)."""

    GPS_GATE_M = 15.0  # a fix this far from the estimate is a glitch ...
    GPS_RESET_AFTER = 20  # ... unless this many in a row (2 s at 10 Hz) say so: then reset to GPS

    def __init__(self, cfg: SensorConfig, home: Home) -> None:
        self.cfg = cfg
        self.gains = cfg.estimator
        self.home = home
        self.ned = NedFrame(home.lat_deg, home.lon_deg, home.alt_amsl_m)
        self.g_mps2 = normal_gravity_mps2(home.lat_deg, home.alt_amsl_m)
        self._g_ned = np.array([0.0, 0.0, self.g_mps2])
        self._field_ned = earth_field_ned_gauss(cfg.mag.declination_deg, cfg.mag.inclination_deg,
                                                cfg.mag.strength_gauss)
        self._decl_rad = math.radians(cfg.mag.declination_deg)
        self._m_r, self._n_r = radii_of_curvature_m(home.lat_deg)
        self.reset()

    def reset(self) -> None:
        """Forget everything; the next frame re-initialises attitude (accel + mag) and position (GPS)."""
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self._R = np.eye(3)  # quat_to_dcm(q) as of the end of the last update
        self.gyro_bias = np.zeros(3)
        self.pos_ned_m = np.zeros(3)
        self.vel_ned_mps = np.zeros(3)
        self._t_s: float | None = None
        self._gyro_prev: np.ndarray | None = None
        self._acc_ned_prev = np.zeros(3)
        self._pos_init = False
        self._baro_offset_m: float | None = None
        self._baro_alt_last: float | None = None
        self._baro_t_last = 0.0
        self._baro_n = 0
        self._win_dv = np.zeros(3)
        self._win_t0: float | None = None
        self._win_v0 = np.zeros(3)
        self._t_mag: float | None = None
        self._anchor = (np.zeros(3), self.home.lat_deg, self.home.lon_deg, self.home.alt_amsl_m)
        self._last: EstimatedState | None = None
        self._f_prev = np.zeros(3)
        self._gps_rejects = 0
        self.faults = {"imu": 0, "gps": 0, "baro": 0, "mag": 0, "time": 0}

    # ------------------------------------------------------------------------------------------------------
    def _init_attitude(self, frame: SensorFrame) -> None:
        f = frame.imu.accel_frd_mps2
        roll = math.atan2(-f[1], -f[2])
        pitch = math.atan2(f[0], math.hypot(f[1], f[2]))
        yaw = math.radians(self.home.yaw_deg)
        if frame.mag is not None:
            m_level = quat_to_dcm(quat_from_euler(roll, pitch, 0.0)) @ frame.mag.field_frd_gauss
            yaw = self._decl_rad - math.atan2(m_level[1], m_level[0])
        self.q = quat_from_euler(roll, pitch, wrap_pi(yaw))

    def _frame_rate_body(self, R: np.ndarray) -> np.ndarray:
        """Rotation rate of local NED w.r.t. inertial space (Earth + transport rate), in body axes."""
        lat = math.radians(self._anchor[1])
        h = self._anchor[3]
        vn, ve = self.vel_ned_mps[0], self.vel_ned_mps[1]
        w_ned = np.array([
            EARTH_RATE_RADPS * math.cos(lat) + ve / (self._n_r + h),
            -vn / (self._m_r + h),
            -EARTH_RATE_RADPS * math.sin(lat) - ve * math.tan(lat) / (self._n_r + h),
        ])
        return R.T @ w_ned

    def update(self, frame: SensorFrame, t_s: float) -> EstimatedState:
        """Fuse one sensor frame taken at ``t_s``; returns the estimate.

        Unusable samples (non-finite, implausible, GPS/baro jumps beyond the gates) are skipped and counted in
        :attr:`faults` (``imu``, ``gps``, ``baro``, ``mag``, ``time``); an IMU dropout reuses the last good sample.
        """
        t_s = float(t_s)
        if not math.isfinite(t_s) or (self._t_s is not None and t_s < self._t_s):
            self.faults["time"] += 1
            t_s = self._t_s if self._t_s is not None else 0.0
        imu_ok = _finite(frame.imu.accel_frd_mps2, 3, 400.0) and _finite(frame.imu.gyro_frd_radps, 3, 50.0)
        if not imu_ok:
            self.faults["imu"] += 1
        R = self._R
        if self._t_s is None:
            if imu_ok:
                self._init_attitude(frame)
            R = quat_to_dcm(self.q)
            dt = 0.0
        else:
            dt = min(max(0.0, t_s - self._t_s), 0.1)
        self._t_s = t_s

        # -- propagation with the previous sample (the one that drove the simulator over this step) ----------
        if dt > 0.0 and self._gyro_prev is not None:
            w = self._gyro_prev - self.gyro_bias - self._frame_rate_body(R)
            self.q = quat_mul(self.q, quat_from_rotvec(w * dt))
            self.q /= math.sqrt(float(self.q @ self.q))
            dv = self._acc_ned_prev * dt
            self.pos_ned_m += (self.vel_ned_mps + 0.5 * dv) * dt  # trapezoid over the step
            self.vel_ned_mps += dv
            self._win_dv += dv
            self._win_dv[2] -= self.g_mps2 * dt

        # -- corrections ---------------------------------------------------------------------------------------
        if frame.baro is not None:
            if math.isfinite(frame.baro.pressure_alt_m) and -1000.0 < frame.baro.pressure_alt_m < 20000.0:
                self._baro_update(geopotential_to_geometric_m(frame.baro.pressure_alt_m), t_s)
            else:
                self.faults["baro"] += 1
        if frame.gps is not None and frame.gps.fix_type >= 3:
            gps = frame.gps
            if (math.isfinite(gps.lat_deg) and math.isfinite(gps.lon_deg) and math.isfinite(gps.alt_amsl_m)
                    and abs(gps.lat_deg) <= 90.0 and abs(gps.lon_deg) <= 180.0 and _finite(gps.vel_ned_mps, 3, 200.0)):
                self._gps_update(frame, t_s)
            else:
                self.faults["gps"] += 1
        if frame.mag is not None:
            if _finite(frame.mag.field_frd_gauss, 3, 10.0):
                self._mag_update(frame.mag.field_frd_gauss, t_s)
            else:
                self.faults["mag"] += 1
        R = self._R = quat_to_dcm(self.q)

        if imu_ok:
            self._gyro_prev = np.array(frame.imu.gyro_frd_radps, dtype=float)
            self._f_prev = np.array(frame.imu.accel_frd_mps2, dtype=float)
        elif self._gyro_prev is None:
            self._gyro_prev = np.zeros(3)
            self._f_prev = -self._g_ned.copy()
        f = self._f_prev
        self._acc_ned_prev = R @ f + self._g_ned
        self._last = EstimatedState(
            t_s=t_s,
            pos_ned_m=self.pos_ned_m.copy(),
            vel_ned_mps=self.vel_ned_mps.copy(),
            q_wxyz=self.q.copy(),
            rates_frd_radps=self._gyro_prev - self.gyro_bias,
            accel_frd_mps2=f.copy(),
            **self._geodetic(),
        )
        return self._last

    @property
    def last(self) -> EstimatedState | None:
        return self._last

    # ------------------------------------------------------------------------------------------------------
    def _gps_update(self, frame: SensorFrame, t_s: float) -> None:
        gps = frame.gps
        assert gps is not None
        g = self.gains
        p_gps = self.ned.geodetic_to_ned(gps.lat_deg, gps.lon_deg, gps.alt_amsl_m)
        v_gps = np.asarray(gps.vel_ned_mps, dtype=float)
        if not self._pos_init:
            self.pos_ned_m = p_gps.copy()
            self.vel_ned_mps = v_gps.copy()
            self._pos_init = True
            self._win_t0, self._win_v0, self._win_dv = t_s, v_gps.copy(), np.zeros(3)
        else:
            jump = float(np.linalg.norm(p_gps - self.pos_ned_m))
            if jump > self.GPS_GATE_M and self._gps_rejects < self.GPS_RESET_AFTER:
                self._gps_rejects += 1
                self.faults["gps"] += 1
                return
            if jump > self.GPS_GATE_M:  # GPS consistently elsewhere: trust it again (PX4 resets likewise)
                self.pos_ned_m = p_gps.copy()
                self.vel_ned_mps = v_gps.copy()
                self._win_t0, self._win_v0, self._win_dv = t_s, v_gps.copy(), np.zeros(3)
            self._gps_rejects = 0
            self.pos_ned_m[:2] += g.gps_pos_gain * (p_gps[:2] - self.pos_ned_m[:2])
            self._refer_baro(gps.alt_amsl_m, t_s)
            self.vel_ned_mps += g.gps_vel_gain * (v_gps - self.vel_ned_mps)
            if self._win_t0 is not None and t_s - self._win_t0 >= g.att_window_s - 1e-9:
                self._attitude_from_gps(v_gps - self._win_v0, t_s - self._win_t0)
                self._win_t0, self._win_v0, self._win_dv = t_s, v_gps.copy(), np.zeros(3)
        lat, lon, alt = self.ned.ned_to_geodetic(self.pos_ned_m)
        self._anchor = (self.pos_ned_m.copy(), lat, lon, alt)

    def _refer_baro(self, gps_alt_m: float, t_s: float) -> None:
        """Baro offset to GPS height: the running mean of the first 50 fixes, then a 50 s low-pass."""
        if self._baro_alt_last is None:
            return
        # the last baro sample brought forward to the fix's time with the estimated climb rate
        baro_now = self._baro_alt_last - float(self.vel_ned_mps[2]) * (t_s - self._baro_t_last)
        diff = baro_now - gps_alt_m
        self._baro_n += 1
        if self._baro_offset_m is None:
            self._baro_offset_m = diff
            return
        self._baro_offset_m += max(1.0 / self._baro_n, 0.002) * (diff - self._baro_offset_m)

    def _attitude_from_gps(self, dv_gps: np.ndarray, window_s: float) -> None:
        """Rotate the attitude so that the IMU's predicted specific-force integral matches GPS's (NED)."""
        meas = self._win_dv  # sum of R f dt
        ref = dv_gps - self._g_ned * window_s
        nm, nr = float(np.linalg.norm(meas)), float(np.linalg.norm(ref))
        if nm < 1e-6 or nr < 1e-6:
            return
        e = np.cross(meas, ref) / (nm * nr)  # ~ rotation (rad, NED) taking the estimate onto the reference
        if float(np.linalg.norm(e)) > 0.5:  # gross disagreement (e.g. a GPS glitch): ignore this window
            return
        self.q = quat_mul(quat_from_rotvec(self.gains.att_gain * e), self.q)
        self.q /= math.sqrt(float(self.q @ self.q))
        R = quat_to_dcm(self.q)
        self.gyro_bias -= self.gains.gyro_bias_gain * (R.T @ e) / window_s

    def _baro_update(self, baro_alt_m: float, t_s: float) -> None:
        self._baro_alt_last = baro_alt_m
        self._baro_t_last = t_s
        if self._baro_offset_m is None:
            return
        alt = baro_alt_m - self._baro_offset_m
        d_baro = -(alt - self.home.alt_amsl_m) + self._curvature_drop_m()
        self.pos_ned_m[2] += self.gains.baro_gain * (d_baro - self.pos_ned_m[2])

    def _curvature_drop_m(self) -> float:
        """NED down of the ellipsoid-parallel surface at the current horizontal offset (Earth curvature)."""
        n, e = self.pos_ned_m[0], self.pos_ned_m[1]
        return 0.5 * (n * n / self._m_r + e * e / self._n_r)

    def _mag_update(self, field_frd: np.ndarray, t_s: float) -> None:
        dt = 0.0 if self._t_mag is None else t_s - self._t_mag
        self._t_mag = t_s
        if dt <= 0.0:
            return
        m_ned = quat_to_dcm(self.q) @ field_frd
        if math.hypot(m_ned[0], m_ned[1]) < 1e-3:
            return
        err = wrap_pi(self._decl_rad - math.atan2(m_ned[1], m_ned[0]))
        k = min(1.0, self.gains.mag_gain_per_s * dt)
        self.q = quat_mul(quat_from_rotvec(np.array([0.0, 0.0, k * err])), self.q)
        self.q /= math.sqrt(float(self.q @ self.q))
        # a persistent heading error is the yaw gyro's bias (NED z rotation error -> body axes)
        self.gyro_bias -= self.gains.mag_bias_gain_per_s2 * dt * (quat_to_dcm(self.q).T @ np.array([0.0, 0.0, err]))

    def _geodetic(self) -> dict[str, float]:
        p_a, lat_a, lon_a, alt_a = self._anchor
        d = self.pos_ned_m - p_a
        lat = lat_a + math.degrees(d[0] / (self._m_r + alt_a))
        lon = lon_a + math.degrees(d[1] / ((self._n_r + alt_a) * math.cos(math.radians(lat_a))))
        return {"lat_deg": lat, "lon_deg": lon, "alt_amsl_m": alt_a - float(d[2])}
