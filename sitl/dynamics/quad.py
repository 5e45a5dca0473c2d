"""Quadrotor rigid-body dynamics on JSBSim: fixed-step stepping, state read-back in SI.

Units are converted at exactly one boundary, :meth:`QuadDynamics._read` (JSBSim's ft, lbf, fps in; SI out) and
the wind setter. Position is exact: JSBSim's ECEF position turned into NED about home by :mod:`sitl.geo`.
Attitude: the quaternion is built from JSBSim's Euler angles (JSBSim has no quaternion property, and its
``get_Tl2b()`` returns a deprecated ``numpy.matrix``).
"""

from __future__ import annotations

import math

from dataclasses import dataclass

import numpy as np

from configs.vehicle import VehicleConfig
from configs.world import Home
from sitl.dynamics.loader import create_fdm, write_root
from sitl.dynamics.model_xml import MOTOR_COUNT
from sitl.dynamics.rotation import quat_from_euler_f, wrap_pi
from sitl.geo import NedFrame, normal_gravity_mps2

FT_M = 0.3048
LBF_N = 4.4482216152605


@dataclass(slots=True)
class RigidBodyState:
    """Truth state of the vehicle after a step (treat as read-only: a new object every step; not frozen only
    because a frozen dataclass costs ~1.5 us more to build, at 400 Hz).

    ``pos_ned_m`` about home (home = ground at the home point), ``vel_ned_mps`` ground velocity,
    ``q_wxyz`` body(FRD)->NED, ``euler_rad`` (roll, pitch, yaw) ZYX with yaw in (-pi, pi],
    ``rates_frd_radps`` inertial body rates (what a gyro measures), ``specific_force_frd_mps2`` total
    non-gravitational force / mass in body FRD (what an accelerometer measures; z = -g at rest),
    ``alt_amsl_m`` height above the WGS84 ellipsoid, ``on_ground`` any foot touching,
    ``motor_out_norm`` the lagged motor outputs 0..1.
    """

    t_s: float
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    q_wxyz: np.ndarray
    euler_rad: np.ndarray
    rates_frd_radps: np.ndarray
    specific_force_frd_mps2: np.ndarray
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    on_ground: bool
    motor_out_norm: np.ndarray


class _ReadBack(RigidBodyState):
    """A :class:`RigidBodyState` read back from JSBSim whose position, velocity, attitude and motor outputs are
    converted to SI arrays on first access (most steps read only the time, the IMU quantities and ``on_ground``;
    the conversions are ~3 us a step at 400 Hz). Values are those of the step that produced it."""

    __slots__ = ("_raw", "_conv")

    @classmethod
    def make(cls, t_s: float, rates: tuple[float, float, float], sf: tuple[float, float, float], lat: float,
             lon: float, alt: float, on_ground: bool, raw: tuple[float, ...],
             conv: "QuadDynamics") -> "_ReadBack":
        st = cls.__new__(cls)
        st.t_s = t_s
        st.rates_frd_radps = np.array(rates)
        st.specific_force_frd_mps2 = np.array(sf)
        st.lat_deg, st.lon_deg, st.alt_amsl_m, st.on_ground = lat, lon, alt, on_ground
        st._raw, st._conv = raw, conv
        return st

    def __getattr__(self, name: str):  # called only for a field not set yet
        if name in ("_raw", "_conv"):
            raise AttributeError(name)
        (ex, ey, ez, vn, ve, vd, phi, theta, psi, o0, o1, o2, o3) = self._raw
        psi = wrap_pi(psi)
        ox, oy, oz = self._conv._origin_f
        dx, dy, dz = ex * FT_M - ox, ey * FT_M - oy, ez * FT_M - oz
        R = self._conv._r_e2n_f
        self.pos_ned_m = np.array((R[0] * dx + R[1] * dy + R[2] * dz, R[3] * dx + R[4] * dy + R[5] * dz,
                                   R[6] * dx + R[7] * dy + R[8] * dz))
        self.vel_ned_mps = np.array((vn * FT_M, ve * FT_M, vd * FT_M))
        self.q_wxyz = np.array(quat_from_euler_f(phi, theta, psi))
        self.euler_rad = np.array((phi, theta, psi))
        self.motor_out_norm = np.array((o0, o1, o2, o3))
        try:
            return object.__getattribute__(self, name)
        except AttributeError:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}") from None


class QuadDynamics:
    """One JSBSim quad-X, stepped at a fixed ``dt_s`` with four normalised motor commands (PX4 quad-X order).

    The vehicle spawns at rest on its feet at home (CG at foot depth less the static sink above the ground), heading
    ``home.yaw_deg``, held down (``forces/hold-down``) until :meth:`set_hold_down` (False) releases it.
    ``spawn_height_m`` > 0 starts it at rest with the feet that high above the ground instead (drop tests, air
    starts), not held down (hold-down freezes the vehicle wherever it is).
    """

    def __init__(self, vehicle: VehicleConfig, home: Home, dt_s: float = 1.0 / 400.0,
                 spawn_height_m: float = 0.0) -> None:
        if not (1e-4 <= dt_s <= 0.02):
            raise ValueError(f"dt_s {dt_s!r} outside [1e-4, 0.02] s")
        if not (0.0 <= spawn_height_m <= 10000.0):
            raise ValueError(f"spawn_height_m {spawn_height_m!r} outside [0, 10000] m")
        self.spawn_height_m = float(spawn_height_m)
        self.vehicle = vehicle
        self.home = home
        self.dt_s = float(dt_s)
        self.ned = NedFrame(home.lat_deg, home.lon_deg, home.alt_amsl_m)
        self._root = write_root(vehicle)
        self._fdm = create_fdm(self._root, vehicle.name, self.dt_s)
        pm = self._fdm.get_property_manager()
        node = pm.get_node
        self._n_cmd = [node(f"fcs/motor-cmd-norm[{i}]", False) for i in range(MOTOR_COUNT)]
        self._n_out = [node(f"fcs/motor-out-norm[{i}]", False) for i in range(MOTOR_COUNT)]
        self._n_ecef = [node(f"position/ecef-{a}-ft", False) for a in "xyz"]
        self._n_vel = [node(f"velocities/v-{a}-fps", False) for a in ("north", "east", "down")]
        self._n_rate = [node(f"velocities/{a}i-rad_sec", False) for a in "pqr"]
        self._n_force = [node(f"forces/fb{a}-total-lbs", False) for a in "xyz"]
        self._n_geod = [node("position/lat-geod-deg", False), node("position/long-gc-deg", False),
                        node("position/geod-alt-ft", False)]
        self._n_euler = [node(f"attitude/{a}-rad", False) for a in ("phi", "theta", "psi")]
        self._n_wow = [node(f"contact/unit[{i}]/WOW", False) for i in range(len(vehicle.foot_pos_frd_m))]
        self._n_wind = [node(f"atmosphere/wind-{a}-fps", False) for a in ("north", "east", "down")]
        self._n_hold = node("forces/hold-down", False)
        self._n_time = node("simulation/sim-time-sec", False)
        for n, path in zip([*self._n_cmd, *self._n_ecef, *self._n_rate, *self._n_wind, self._n_hold],
                           ["cmd"] * 4 + ["ecef"] * 3 + ["rates"] * 3 + ["wind"] * 3 + ["hold-down"]):
            if n is None:
                raise RuntimeError(f"JSBSim property for {path} missing in model {vehicle.name!r}")
        self._hold = self.spawn_height_m == 0.0
        self._g_held: float | None = None  # gravity where the vehicle is held down (it does not move meanwhile)
        self._wind_ned_mps = np.zeros(3)
        # read-back in one pass: bound getters in the order _read unpacks them
        read_nodes = [self._n_time, *self._n_ecef, *self._n_vel, *self._n_rate, *self._n_force, *self._n_geod,
                      *self._n_euler, *self._n_out]
        self._getters = [n.get_double_value for n in read_nodes]
        self._wow_getters = [n.get_double_value for n in self._n_wow]
        self._cmd_setters = [n.set_double_value for n in self._n_cmd]
        o = self.ned.origin_ecef_m
        self._origin_f = (float(o[0]), float(o[1]), float(o[2]))
        self._r_e2n_f = tuple(float(v) for v in self.ned.R_ecef2ned.reshape(9))
        self._sf_scale = LBF_N / vehicle.mass_kg
        self._apply_ic()
        self._state = self._read()

    # -- setup -----------------------------------------------------------------------------------------------
    def _apply_ic(self) -> None:
        f = self._fdm
        g = normal_gravity_mps2(self.home.lat_deg, self.home.alt_amsl_m)
        if self.spawn_height_m > 0.0:
            agl_m = self.vehicle.foot_depth_m + self.spawn_height_m
        else:
            agl_m = self.vehicle.foot_depth_m - self.vehicle.static_sink_m(g)  # feet compressed by the static sink
        f["ic/lat-geod-deg"] = self.home.lat_deg
        f["ic/long-gc-deg"] = self.home.lon_deg
        f["ic/terrain-elevation-ft"] = self.home.alt_amsl_m / FT_M
        f["ic/h-agl-ft"] = agl_m / FT_M
        f["ic/psi-true-deg"] = self.home.yaw_deg % 360.0
        f["ic/phi-deg"] = 0.0
        f["ic/theta-deg"] = 0.0
        for k in ("ic/u-fps", "ic/v-fps", "ic/w-fps", "ic/p-rad_sec", "ic/q-rad_sec", "ic/r-rad_sec"):
            f[k] = 0.0
        if not f.run_ic():
            raise RuntimeError("JSBSim run_ic() failed")
        self._write_inputs(np.zeros(MOTOR_COUNT))

    def _write_inputs(self, cmd: np.ndarray) -> None:
        for n, c in zip(self._n_cmd, cmd):
            n.set_double_value(float(c))
        self._n_hold.set_double_value(1.0 if self._hold else 0.0)
        for n, w in zip(self._n_wind, self._wind_ned_mps):
            n.set_double_value(float(w) / FT_M)

    # -- API -------------------------------------------------------------------------------------------------
    def step(self, motor_cmd_norm: np.ndarray) -> RigidBodyState:
        """Apply four motor commands (clipped to 0..1, NaN -> 0) for one ``dt_s`` and return the new state."""
        if len(motor_cmd_norm) != MOTOR_COUNT:
            raise ValueError(f"motor_cmd_norm must have {MOTOR_COUNT} values, got {len(motor_cmd_norm)}")
        for setter, c in zip(self._cmd_setters, motor_cmd_norm.tolist() if type(motor_cmd_norm) is np.ndarray
                             else motor_cmd_norm):
            c = float(c)
            setter(c if 0.0 <= c <= 1.0 else (1.0 if c > 1.0 else 0.0))  # NaN and < 0 -> 0
        if not self._fdm.run():
            raise RuntimeError("JSBSim run() failed")
        self._state = self._read()
        return self._state

    def state(self) -> RigidBodyState:
        return self._state

    def set_hold_down(self, hold: bool) -> None:
        """Pin the vehicle to the ground (True, before arming) or release it (False)."""
        if not hold:
            self._g_held = None
        self._hold = bool(hold)
        self._n_hold.set_double_value(1.0 if self._hold else 0.0)

    @property
    def hold_down(self) -> bool:
        return self._hold

    def set_wind_ned(self, wind_ned_mps: np.ndarray) -> None:
        """Steady wind in NED (m/s, the direction the air moves to)."""
        w = np.asarray(wind_ned_mps, dtype=float).reshape(3)
        if not np.all(np.isfinite(w)):
            raise ValueError(f"wind must be finite, got {w}")
        self._wind_ned_mps = w.copy()
        for n, c in zip(self._n_wind, w):
            n.set_double_value(float(c) / FT_M)

    def reset(self) -> None:
        """Back to the spawn state (t = 0, at rest on the feet, motors 0); keeps hold-down and wind settings."""
        self._fdm.reset_to_initial_conditions(0)
        self._g_held = None
        self._write_inputs(np.zeros(MOTOR_COUNT))
        self._state = self._read()

    # -- the unit boundary -----------------------------------------------------------------------------------
    def _on_ground(self) -> bool:
        for g in self._wow_getters:
            if g() > 0.5:
                return True
        return False

    def _read(self) -> RigidBodyState:
        (t, ex, ey, ez, vn, ve, vd, p, q, r, fx, fy, fz, lat, lon, alt_ft, phi, theta, psi,
         o0, o1, o2, o3) = [g() for g in self._getters]
        k = self._sf_scale
        if self._hold:
            # Held down, JSBSim freezes the body where it is and keeps the gear compression of that instant: held
            # while the motors still carried most of the weight (a landing under OFFBOARD that disarms at hover
            # thrust), the total force read -2.6 m/s^2 once the motors stopped, and the estimator fell through
            # the ground at 7 m/s. A body at rest on the ground measures the reaction to gravity, whatever the
            # gear's state: -R^T [0, 0, g].
            g = self._g_held
            if g is None:  # WGS84 normal gravity (gravitation + centrifugal): what an IMU at rest on Earth reads
                g = self._g_held = normal_gravity_mps2(lat, alt_ft * FT_M)
            ct = math.cos(theta)
            sf = (g * math.sin(theta), -g * math.sin(phi) * ct, -g * math.cos(phi) * ct)
        else:
            sf = (fx * k, fy * k, fz * k)
        # lat/lon/alt: JSBSim's own geodetic position (within 0.1 mm of the ECEF inversion)
        return _ReadBack.make(t, (p, q, r), sf, lat, lon, alt_ft * FT_M,
                              self._on_ground(),
                              (ex, ey, ez, vn, ve, vd, phi, theta, psi, o0, o1, o2, o3), self)
