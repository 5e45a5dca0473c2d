"""Quadrotor rigid-body dynamics on JSBSim: fixed-step stepping, state read-back in SI.

Units are converted at exactly one boundary, :meth:`QuadDynamics._read` (JSBSim's ft, lbf, fps in; SI out) and
the wind setter. Position is exact: JSBSim's ECEF position turned into NED about home by :mod:`sitl.geo`.
Attitude: the quaternion is built from JSBSim's Euler angles (JSBSim has no quaternion property, and its
``get_Tl2b()`` returns a deprecated ``numpy.matrix``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from configs.vehicle import VehicleConfig
from configs.world import Home
from sitl.dynamics.loader import create_fdm, write_root
from sitl.dynamics.model_xml import MOTOR_COUNT
from sitl.dynamics.rotation import quat_from_euler, wrap_pi
from sitl.geo import NedFrame, normal_gravity_mps2

FT_M = 0.3048
LBF_N = 4.4482216152605


@dataclass(frozen=True)
class RigidBodyState:
    """Truth state of the vehicle after a step.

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
        self._wind_ned_mps = np.zeros(3)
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
        for n, c in zip(self._n_cmd, motor_cmd_norm):
            c = float(c)
            n.set_double_value(c if 0.0 <= c <= 1.0 else (1.0 if c > 1.0 else 0.0))  # NaN and < 0 -> 0
        if not self._fdm.run():
            raise RuntimeError("JSBSim run() failed")
        self._state = self._read()
        return self._state

    def state(self) -> RigidBodyState:
        return self._state

    def set_hold_down(self, hold: bool) -> None:
        """Pin the vehicle to the ground (True, before arming) or release it (False)."""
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
        self._write_inputs(np.zeros(MOTOR_COUNT))
        self._state = self._read()

    # -- the unit boundary -----------------------------------------------------------------------------------
    def _read(self) -> RigidBodyState:
        ecef_m = np.array([n.get_double_value() for n in self._n_ecef]) * FT_M
        lat, lon, alt_ft = (n.get_double_value() for n in self._n_geod)  # JSBSim's own: within 0.1 mm of ECEF's
        euler = np.array([n.get_double_value() for n in self._n_euler])
        euler[2] = wrap_pi(euler[2])
        return RigidBodyState(
            t_s=self._n_time.get_double_value(),
            pos_ned_m=self.ned.ecef_to_ned(ecef_m),
            vel_ned_mps=np.array([n.get_double_value() for n in self._n_vel]) * FT_M,
            q_wxyz=quat_from_euler(euler[0], euler[1], euler[2]),
            euler_rad=euler,
            rates_frd_radps=np.array([n.get_double_value() for n in self._n_rate]),
            specific_force_frd_mps2=np.array([n.get_double_value() for n in self._n_force])
            * (LBF_N / self.vehicle.mass_kg),
            lat_deg=lat,
            lon_deg=lon,
            alt_amsl_m=alt_ft * FT_M,
            on_ground=any(n.get_double_value() > 0.5 for n in self._n_wow),
            motor_out_norm=np.array([n.get_double_value() for n in self._n_out]),
        )
