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
- **Velocity / position**: NED integration of ``R (f - b_a) + g`` (WGS84 normal gravity at the home), corrected at
  each GPS fix (horizontal position share ``gps_pos_gain``, velocity share ``gps_vel_gain``) and at each baro sample
  (height share ``baro_gain``; the baro is referred to the GPS height by the mean of the first 50 fixes,
  then followed with a 50 s time constant).
- **Accelerometer bias** ``b_a`` (body FRD, z only), the integral term of the velocity loop: each GPS fix moves
  it by ``accel_bias_gain`` times the velocity error along body z (PX4's EKF2 estimates it likewise, as delta
  velocity bias). Without it a constant bias leaves the velocity off by ``b dt_gps / gps_vel_gain`` (0.027 m/s for
  0.03 m/s^2), and a vehicle under velocity control climbs or sinks by that much (1.6 m a minute). Horizontal
  biases are not estimated: without manoeuvres they cannot be told from a tilt, which the tilt correction takes.

With ``configs/sensors/zero_noise.yaml`` it stays within a few millimetres and 0.01 deg of the truth (bench:
2.5 mm, 0.004 deg through a 5 m position step).
Frames: NED about home, body FRD, quaternion body->NED ``[w, x, y, z]``.

Rates: the strapdown propagation and the output run at every IMU sample (the simulation step); GPS, baro and
magnetometer corrections run when their samples arrive. Plain floats inside (small-vector numpy costs ~1 us a
call at 400 Hz); the state is exposed as arrays (:attr:`q`, :attr:`pos_ned_m`, :attr:`vel_ned_mps`,
:attr:`gyro_bias`).
"""

from __future__ import annotations

import math

import numpy as np

from configs.sensors import SensorConfig
from configs.world import Home
from sitl.autopilot.types import EstimatedState
from sitl.dynamics.rotation import quat_from_euler, quat_to_dcm, wrap_pi
from sitl.geo import EARTH_RATE_RADPS, NedFrame, normal_gravity_mps2, radii_of_curvature_m
from sitl.sensors import SensorFrame, earth_field_ned_gauss, geopotential_to_geometric_m


def _finite(v: np.ndarray, n: int, limit: float) -> bool:
    """``v`` has ``n`` finite components, each within +-``limit``."""
    try:
        return len(v) == n and all(-limit <= c <= limit for c in v)  # NaN and inf fail the comparison
    except TypeError:
        return False


def _vec3(v, limit: float) -> list[float] | None:
    """A 3-vector as floats if it has 3 finite components within +-``limit``, else None."""
    try:
        f = v.tolist() if type(v) is np.ndarray else [float(c) for c in v]
    except (TypeError, ValueError):
        return None
    if len(f) != 3:
        return None
    a, b, c = f
    if -limit <= a <= limit and -limit <= b <= limit and -limit <= c <= limit:  # NaN and inf fail
        return f
    return None


def _qmul(a, b) -> list[float]:
    """Hamilton product a*b of two float 4-sequences."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw]


def _rotvec_quat(x: float, y: float, z: float) -> list[float]:
    """Rotation vector (rad) -> unit quaternion, floats (as :func:`sitl.dynamics.rotation.quat_from_rotvec`)."""
    a2 = x * x + y * y + z * z
    if a2 < 1e-24:
        n = math.sqrt(1.0 + 0.25 * a2)
        return [1.0 / n, 0.5 * x / n, 0.5 * y / n, 0.5 * z / n]
    a = math.sqrt(a2)
    s = math.sin(0.5 * a) / a
    return [math.cos(0.5 * a), x * s, y * s, z * s]


def _normalised(q: list[float]) -> list[float]:
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return [w / n, x / n, y / n, z / n]


def _dcm(q: list[float]) -> tuple[float, ...]:
    """Body->NED matrix of a unit quaternion, row by row (9 floats)."""
    w, x, y, z = q
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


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
        self._q = [1.0, 0.0, 0.0, 0.0]
        self._R = _dcm(self._q)  # as of the end of the last update
        self._bias = [0.0, 0.0, 0.0]
        self._acc_bias = [0.0, 0.0, 0.0]
        self._p = [0.0, 0.0, 0.0]
        self._v = [0.0, 0.0, 0.0]
        self._t_s: float | None = None
        self._gyro_prev: list[float] | None = None
        self._acc_ned_prev = [0.0, 0.0, 0.0]
        self._pos_init = False
        self._baro_offset_m: float | None = None
        self._baro_alt_last: float | None = None
        self._baro_t_last = 0.0
        self._baro_n = 0
        self._win_dv = [0.0, 0.0, 0.0]
        self._win_t0: float | None = None
        self._win_v0 = [0.0, 0.0, 0.0]
        self._t_mag: float | None = None
        self._set_anchor(self.home.lat_deg, self.home.lon_deg, self.home.alt_amsl_m)
        self._last: EstimatedState | None = None
        self._f_prev = [0.0, 0.0, 0.0]
        self._gps_rejects = 0
        self.faults = {"imu": 0, "gps": 0, "baro": 0, "mag": 0, "time": 0}

    # --- the state as arrays --------------------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        """Attitude quaternion [w, x, y, z], body FRD -> NED."""
        return np.array(self._q)

    @property
    def pos_ned_m(self) -> np.ndarray:
        return np.array(self._p)

    @property
    def vel_ned_mps(self) -> np.ndarray:
        return np.array(self._v)

    @property
    def gyro_bias(self) -> np.ndarray:
        """Estimated gyro bias (rad/s, FRD)."""
        return np.array(self._bias)

    @property
    def accel_bias(self) -> np.ndarray:
        """Estimated accelerometer bias (m/s^2, FRD)."""
        return np.array(self._acc_bias)

    # ------------------------------------------------------------------------------------------------------
    def _set_anchor(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        """Geodetic anchor of the NED position (the last GPS fix's estimate) and its cached trigonometry."""
        self._anchor = (list(self._p), lat_deg, lon_deg, alt_m)
        lat = math.radians(lat_deg)
        self._anchor_trig = (math.cos(lat), math.sin(lat), math.tan(lat))

    def _init_attitude(self, f: list[float], frame: SensorFrame) -> None:
        roll = math.atan2(-f[1], -f[2])
        pitch = math.atan2(f[0], math.hypot(f[1], f[2]))
        yaw = math.radians(self.home.yaw_deg)
        if frame.mag is not None:
            m_level = quat_to_dcm(quat_from_euler(roll, pitch, 0.0)) @ frame.mag.field_frd_gauss
            yaw = self._decl_rad - math.atan2(m_level[1], m_level[0])
        self._q = quat_from_euler(roll, pitch, wrap_pi(yaw)).tolist()

    def _frame_rate_body(self, R: tuple[float, ...]) -> tuple[float, float, float]:
        """Rotation rate of local NED w.r.t. inertial space (Earth + transport rate), in body axes (R^T w)."""
        cl, sl, tl = self._anchor_trig
        h = self._anchor[3]
        vn, ve = self._v[0], self._v[1]
        rn = self._n_r + h
        wn = EARTH_RATE_RADPS * cl + ve / rn
        we = -vn / (self._m_r + h)
        wd = -EARTH_RATE_RADPS * sl - ve * tl / rn
        return (R[0] * wn + R[3] * we + R[6] * wd, R[1] * wn + R[4] * we + R[7] * wd,
                R[2] * wn + R[5] * we + R[8] * wd)

    def update(self, frame: SensorFrame, t_s: float) -> EstimatedState:
        """Fuse one sensor frame taken at ``t_s``; returns the estimate.

        Unusable samples (non-finite, implausible, GPS/baro jumps beyond the gates) are skipped and counted in
        :attr:`faults` (``imu``, ``gps``, ``baro``, ``mag``, ``time``); an IMU dropout reuses the last good sample.
        """
        t_s = float(t_s)
        if not math.isfinite(t_s) or (self._t_s is not None and t_s < self._t_s):
            self.faults["time"] += 1
            t_s = self._t_s if self._t_s is not None else 0.0
        acc = _vec3(frame.imu.accel_frd_mps2, 400.0)
        gyr = _vec3(frame.imu.gyro_frd_radps, 50.0)
        imu_ok = acc is not None and gyr is not None
        if not imu_ok:
            self.faults["imu"] += 1
        R = self._R
        if self._t_s is None:
            if imu_ok:
                self._init_attitude(acc, frame)
            R = _dcm(self._q)
            dt = 0.0
        else:
            dt = t_s - self._t_s
            dt = 0.0 if dt < 0.0 else (0.1 if dt > 0.1 else dt)
        self._t_s = t_s

        # -- propagation with the previous sample (the one that drove the simulator over this step) ----------
        if dt > 0.0 and self._gyro_prev is not None:
            g0, g1, g2 = self._gyro_prev
            b0, b1, b2 = self._bias
            e0, e1, e2 = self._frame_rate_body(R)
            # q <- q * exp((w - bias - frame rate) dt / 2), inlined (this runs at the IMU rate)
            x, y, z = (g0 - b0 - e0) * dt, (g1 - b1 - e1) * dt, (g2 - b2 - e2) * dt
            a2 = x * x + y * y + z * z
            if a2 < 1e-24:
                n = 1.0 / math.sqrt(1.0 + 0.25 * a2)
                rw, rs = n, 0.5 * n
            else:
                ang = math.sqrt(a2)
                rw, rs = math.cos(0.5 * ang), math.sin(0.5 * ang) / ang
            rx, ry, rz = x * rs, y * rs, z * rs
            qw, qx, qy, qz = self._q
            w_ = qw * rw - qx * rx - qy * ry - qz * rz
            x_ = qw * rx + qx * rw + qy * rz - qz * ry
            y_ = qw * ry - qx * rz + qy * rw + qz * rx
            z_ = qw * rz + qx * ry - qy * rx + qz * rw
            n = 1.0 / math.sqrt(w_ * w_ + x_ * x_ + y_ * y_ + z_ * z_)
            self._q = [w_ * n, x_ * n, y_ * n, z_ * n]
            a0, a1, a2 = self._acc_ned_prev
            p, v, w = self._p, self._v, self._win_dv
            d0, d1, d2 = a0 * dt, a1 * dt, a2 * dt
            p[0] += (v[0] + 0.5 * d0) * dt  # trapezoid over the step
            p[1] += (v[1] + 0.5 * d1) * dt
            p[2] += (v[2] + 0.5 * d2) * dt
            v[0] += d0
            v[1] += d1
            v[2] += d2
            w[0] += d0
            w[1] += d1
            w[2] += d2 - self.g_mps2 * dt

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
            m = _vec3(frame.mag.field_frd_gauss, 10.0)
            if m is not None:
                self._mag_update(m, t_s)
            else:
                self.faults["mag"] += 1
        R = self._R = _dcm(self._q)

        if imu_ok:
            self._gyro_prev = gyr
            ab = self._acc_bias
            self._f_prev = [acc[0] - ab[0], acc[1] - ab[1], acc[2] - ab[2]]
        elif self._gyro_prev is None:
            self._gyro_prev = [0.0, 0.0, 0.0]
            self._f_prev = [0.0, 0.0, -self.g_mps2]
        f0, f1, f2 = self._f_prev
        self._acc_ned_prev = [R[0] * f0 + R[1] * f1 + R[2] * f2, R[3] * f0 + R[4] * f1 + R[5] * f2,
                              R[6] * f0 + R[7] * f1 + R[8] * f2 + self.g_mps2]
        g0, g1, g2 = self._gyro_prev
        b0, b1, b2 = self._bias
        lat, lon, alt = self._geodetic()
        self._last = EstimatedState(
            t_s=t_s,
            pos_ned_m=np.array(self._p),
            vel_ned_mps=np.array(self._v),
            q_wxyz=np.array(self._q),
            rates_frd_radps=np.array((g0 - b0, g1 - b1, g2 - b2)),
            accel_frd_mps2=np.array(self._f_prev),
            lat_deg=lat, lon_deg=lon, alt_amsl_m=alt,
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
        p_gps = self.ned.geodetic_to_ned(gps.lat_deg, gps.lon_deg, gps.alt_amsl_m).tolist()
        v_gps = [float(c) for c in gps.vel_ned_mps]
        if not self._pos_init:
            self._p = list(p_gps)
            self._v = list(v_gps)
            self._pos_init = True
            self._win_t0, self._win_v0, self._win_dv = t_s, list(v_gps), [0.0, 0.0, 0.0]
        else:
            p = self._p
            jump = math.sqrt(sum((a - b) ** 2 for a, b in zip(p_gps, p)))
            if jump > self.GPS_GATE_M and self._gps_rejects < self.GPS_RESET_AFTER:
                self._gps_rejects += 1
                self.faults["gps"] += 1
                return
            if jump > self.GPS_GATE_M:  # GPS consistently elsewhere: trust it again (PX4 resets likewise)
                self._p = p = list(p_gps)
                self._v = list(v_gps)
                self._win_t0, self._win_v0, self._win_dv = t_s, list(v_gps), [0.0, 0.0, 0.0]
            self._gps_rejects = 0
            p[0] += g.gps_pos_gain * (p_gps[0] - p[0])
            p[1] += g.gps_pos_gain * (p_gps[1] - p[1])
            self._refer_baro(gps.alt_amsl_m, t_s)
            v = self._v
            e0, e1, e2 = v_gps[0] - v[0], v_gps[1] - v[1], v_gps[2] - v[2]
            for i, e in enumerate((e0, e1, e2)):
                v[i] += g.gps_vel_gain * e
            # a velocity that runs ahead of GPS's (e < 0) is a specific force read too high: b_z -= k (R^T e)_z.
            # Body z only: a horizontal bias looks like a tilt while the vehicle does not manoeuvre, and
            # estimating both let them wander together; the GPS-aided tilt correction absorbs it instead.
            R = self._R
            self._acc_bias[2] -= g.accel_bias_gain * (R[2] * e0 + R[5] * e1 + R[8] * e2)
            if self._win_t0 is not None and t_s - self._win_t0 >= g.att_window_s - 1e-9:
                self._attitude_from_gps([a - b for a, b in zip(v_gps, self._win_v0)], t_s - self._win_t0)
                self._win_t0, self._win_v0, self._win_dv = t_s, list(v_gps), [0.0, 0.0, 0.0]
        lat, lon, alt = self.ned.ned_to_geodetic(np.array(self._p))
        self._set_anchor(lat, lon, alt)

    def _refer_baro(self, gps_alt_m: float, t_s: float) -> None:
        """Baro offset to GPS height: the running mean of the first 50 fixes, then a 50 s low-pass."""
        if self._baro_alt_last is None:
            return
        # the last baro sample brought forward to the fix's time with the estimated climb rate
        baro_now = self._baro_alt_last - self._v[2] * (t_s - self._baro_t_last)
        diff = baro_now - gps_alt_m
        self._baro_n += 1
        if self._baro_offset_m is None:
            self._baro_offset_m = diff
            return
        self._baro_offset_m += max(1.0 / self._baro_n, 0.002) * (diff - self._baro_offset_m)

    def _attitude_from_gps(self, dv_gps: list[float], window_s: float) -> None:
        """Rotate the attitude so that the IMU's predicted specific-force integral matches GPS's (NED)."""
        m0, m1, m2 = self._win_dv  # sum of R f dt
        r0, r1, r2 = dv_gps[0], dv_gps[1], dv_gps[2] - self.g_mps2 * window_s
        nm, nr = math.sqrt(m0 * m0 + m1 * m1 + m2 * m2), math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        if nm < 1e-6 or nr < 1e-6:
            return
        k = 1.0 / (nm * nr)  # e ~ rotation (rad, NED) taking the estimate onto the reference
        e0, e1, e2 = (m1 * r2 - m2 * r1) * k, (m2 * r0 - m0 * r2) * k, (m0 * r1 - m1 * r0) * k
        if math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) > 0.5:  # gross disagreement (e.g. a GPS glitch): ignore
            return
        ga = self.gains.att_gain
        self._q = _normalised(_qmul(_rotvec_quat(ga * e0, ga * e1, ga * e2), self._q))
        R = _dcm(self._q)
        kb = self.gains.gyro_bias_gain / window_s
        b = self._bias
        b[0] -= kb * (R[0] * e0 + R[3] * e1 + R[6] * e2)
        b[1] -= kb * (R[1] * e0 + R[4] * e1 + R[7] * e2)
        b[2] -= kb * (R[2] * e0 + R[5] * e1 + R[8] * e2)

    def _baro_update(self, baro_alt_m: float, t_s: float) -> None:
        self._baro_alt_last = baro_alt_m
        self._baro_t_last = t_s
        if self._baro_offset_m is None:
            return
        alt = baro_alt_m - self._baro_offset_m
        d_baro = -(alt - self.home.alt_amsl_m) + self._curvature_drop_m()
        self._p[2] += self.gains.baro_gain * (d_baro - self._p[2])

    def _curvature_drop_m(self) -> float:
        """NED down of the ellipsoid-parallel surface at the current horizontal offset (Earth curvature)."""
        n, e = self._p[0], self._p[1]
        return 0.5 * (n * n / self._m_r + e * e / self._n_r)

    def _mag_update(self, field_frd: list[float], t_s: float) -> None:
        dt = 0.0 if self._t_mag is None else t_s - self._t_mag
        self._t_mag = t_s
        if dt <= 0.0:
            return
        R = _dcm(self._q)
        f0, f1, f2 = field_frd
        mn = R[0] * f0 + R[1] * f1 + R[2] * f2
        me = R[3] * f0 + R[4] * f1 + R[5] * f2
        if math.hypot(mn, me) < 1e-3:
            return
        err = wrap_pi(self._decl_rad - math.atan2(me, mn))
        k = min(1.0, self.gains.mag_gain_per_s * dt)
        self._q = _normalised(_qmul(_rotvec_quat(0.0, 0.0, k * err), self._q))
        # a persistent heading error is the yaw gyro's bias (NED z rotation error -> body axes: R^T [0, 0, err])
        R = _dcm(self._q)
        kb = self.gains.mag_bias_gain_per_s2 * dt * err
        b = self._bias
        b[0] -= kb * R[6]
        b[1] -= kb * R[7]
        b[2] -= kb * R[8]

    def _geodetic(self) -> tuple[float, float, float]:
        p_a, lat_a, lon_a, alt_a = self._anchor
        d0, d1, d2 = self._p[0] - p_a[0], self._p[1] - p_a[1], self._p[2] - p_a[2]
        lat = lat_a + math.degrees(d0 / (self._m_r + alt_a))
        lon = lon_a + math.degrees(d1 / ((self._n_r + alt_a) * self._anchor_trig[0]))
        return lat, lon, alt_a - d2
