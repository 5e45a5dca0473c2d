"""The vehicle stack without MAVLink: QuadDynamics + SensorSuite + Estimator + MulticopterController at 400 Hz
in a plain loop, stepped as fast as it runs (control-loop tests and ``bench/vehicle_loop.py``).

Each step samples the sensors from the JSBSim truth, updates the estimator, runs the controller and writes its
motor commands into the next JSBSim step. :meth:`Loop.run` logs one row per step, columns :data:`T` .. :data:`TILT`
(NED metres and m/s, Euler ZYX radians; ``EPOS``: largest per-axis estimate error in m, ``EATT``: attitude
estimate error in rad, ``TILT``: angle of the body z axis from the vertical in rad).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from configs.sensors import load_sensors
from configs.vehicle import load_vehicle
from configs.world import Home
from sitl.autopilot.control import MulticopterController
from sitl.autopilot.estimator import Estimator
from sitl.autopilot.params import ParamStore
from sitl.autopilot.types import Setpoint, TrajectorySetpoint
from sitl.dynamics import QuadDynamics
from sitl.dynamics.rotation import quat_conj, quat_mul, quat_to_rotvec
from sitl.sensors import SensorSuite

HOME = Home(lat_deg=47.397742, lon_deg=8.545594, alt_amsl_m=488.0, yaw_deg=0.0)  # PX4 SITL default home
DT = 1.0 / 400.0  # s: one physics and control step
HOVER_Z = -3.0  # m, NED: 3 m above home
# log columns
T, X, Y, Z, VX, VY, VZ, ROLL, PITCH, YAW, EPOS, EATT, TILT = range(13)


class Loop:
    """The vehicle stack without MAVLink, stepped as fast as it runs."""

    def __init__(self, sensors: str = "zero_noise", params: dict[str, float] | None = None, seed: int = 0) -> None:
        self.vehicle = load_vehicle("quadx")
        self.dyn = QuadDynamics(self.vehicle, HOME, DT)
        cfg = load_sensors(sensors)
        self.sensors = SensorSuite(cfg, seed)
        self.est = Estimator(cfg, HOME)
        self.params = ParamStore.from_file("px4")
        for k, v in (params or {}).items():
            self.params.set(k, v)
        self.ctl = MulticopterController(self.vehicle, self.params)
        s = self.dyn.state()
        self.e = self.est.update(self.sensors.sample(s), s.t_s)
        self.dyn.set_hold_down(False)  # "armed"
        self.ctl.reset()
        self.last_out = None

    def run(self, sp: Setpoint | None | Callable[[float], Setpoint | None], duration_s: float) -> np.ndarray:
        """Step ``duration_s`` of simulated time with ``sp`` (or ``sp(t_s)`` each step); the (steps, 13) log."""
        n = int(round(duration_s / DT))
        log = np.empty((n, 13))
        for k in range(n):
            s = self.dyn.state()
            out = self.ctl.update(self.e, sp(s.t_s) if callable(sp) else sp, DT)
            self.last_out = out
            s = self.dyn.step(out.motor_cmd_norm)
            self.e = self.est.update(self.sensors.sample(s), s.t_s)
            att_err = float(np.linalg.norm(quat_to_rotvec(quat_mul(quat_conj(s.q_wxyz), self.e.q_wxyz))))
            r, p = s.euler_rad[0], s.euler_rad[1]
            log[k] = (s.t_s, *s.pos_ned_m, *s.vel_ned_mps, *s.euler_rad,
                      float(np.abs(self.e.pos_ned_m - s.pos_ned_m).max()), att_err,
                      math.acos(max(-1.0, min(1.0, math.cos(r) * math.cos(p)))))
        return log

    def take_off(self, z: float = HOVER_Z, duration_s: float = 8.0) -> np.ndarray:
        """Climb to NED ``z`` (m) above home and hold there for the rest of ``duration_s``."""
        return self.run(TrajectorySetpoint(pos_ned_m=np.array([0.0, 0.0, z]), yaw_rad=0.0), duration_s)


def hold(x: float = 0.0, y: float = 0.0, z: float = HOVER_Z, yaw: float = 0.0) -> TrajectorySetpoint:
    """Hold the NED position (m) with heading ``yaw`` (rad)."""
    return TrajectorySetpoint(pos_ned_m=np.array([x, y, z]), yaw_rad=yaw)
