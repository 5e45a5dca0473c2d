"""Body-frame velocity offboard (MAV_FRAME_BODY_NED, as MAVSDK's ``set_velocity_body`` sends it) holds altitude
under a zero climb rate: the sequence of MAVSDK's ``offboard_velocity_body.py`` example (turns, a forward circle,
a sideways circle) flown through the PX4 personality's decoder, scored on the simulator's truth.

With no accelerometer-bias estimate the default sensors' 0.03 m/s^2 bias held the estimated climb rate 0.027 m/s
off, and the vehicle rose 1.6 m a minute while it believed it held its height.
"""

from __future__ import annotations

import math
import os

import numpy as np

os.environ.setdefault("JSBSIM_DEBUG", "0")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from configs.world import load_world  # noqa: E402
from sitl.autopilot.commander import FlightMode  # noqa: E402
from sitl.sim import Simulation  # noqa: E402

VEL_YAWRATE_MASK = 0b0000_0101_1100_0111  # velocity and yaw rate used (MAVSDK's body-velocity type mask)
STREAM_S = 0.05  # 20 Hz, MAVSDK's offboard rate


def _body_velocity(fwd: float, right: float, down: float, yawspeed_deg_s: float) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink.MAV_FRAME_BODY_NED, VEL_YAWRATE_MASK, 0, 0, 0, fwd, right, down, 0, 0, 0, 0,
        math.radians(yawspeed_deg_s))


def test_body_velocity_circles_hold_altitude_under_zero_climb() -> None:
    sim = Simulation(load_world("empty"), seed=5)
    c, px4 = sim.commander, sim.personality

    def fly(msg: mavlink.MAVLink_message, duration_s: float, track: list | None = None) -> None:
        t_end = sim.t_s + duration_s
        while sim.t_s < t_end:
            dec = px4.decode_position_target_local_ned(msg, sim.est.q_wxyz)
            assert dec.setpoint is not None, dec.error
            c.external_setpoint(sim.t_s, dec.setpoint)
            sim.run_for(STREAM_S)
            if track is not None:
                track.append((sim.t_s, float(sim.state.pos_ned_m[2])))

    try:
        sim.run_for(15.0)  # on the ground until the estimate is ready, as before any takeoff
        fly(_body_velocity(0, 0, -1.0, 0), 1.0)  # the stream runs before OFFBOARD is asked for
        assert c.arm(sim.t_s).ok and c.set_mode(sim.t_s, FlightMode.OFFBOARD).ok
        fly(_body_velocity(0, 0, -1.0, 0), 5.0)  # climb
        fly(_body_velocity(0, 0, 0, 0), 3.0)
        assert -sim.state.pos_ned_m[2] > 4.0
        track: list[tuple[float, float]] = []
        for args, dur in [((0, 0, 0, 60), 5), ((0, 0, 0, -60), 5), ((0, 0, 0, 0), 2), ((5, 0, 0, 30), 15),
                          ((0, 0, 0, 0), 5), ((0, -5, 0, 30), 15), ((0, 0, 0, 0), 13)]:
            fly(_body_velocity(*args), dur, track)
        t, z = np.array(track).T
        assert t[-1] - t[0] > 59.0
        slope_m_per_min = -np.polyfit(t, z, 1)[0] * 60.0
        assert abs(slope_m_per_min) < 0.2, slope_m_per_min
        assert np.ptp(z) < 0.4, np.ptp(z)  # no excursion either (the circles bank to 15 deg)
        assert abs(sim.estimator.accel_bias[2] - 0.03) < 0.01  # the default IMU's z bias, learnt
    finally:
        sim.close()
