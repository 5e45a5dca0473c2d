"""Closed loop: QuadDynamics + SensorSuite + Estimator + MulticopterController at 400 Hz in a plain loop.

No real-time pacing and no MAVLink: each step samples the sensors from the JSBSim truth, updates the estimator,
runs the controller and writes its motor commands into the next JSBSim step (:class:`harness.vehicle_loop.Loop`).
Figures are checked against the simulator's truth.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from harness.vehicle_loop import (DT, EATT, EPOS, HOVER_Z, PITCH, ROLL, TILT, VX, VY, YAW, T, X, Y, Z, Loop,
                                  hold)
from sitl.autopilot.types import AttitudeSetpoint, RatesSetpoint, TrajectorySetpoint
from sitl.dynamics.rotation import quat_from_euler


def test_takeoff_and_hover_holds_altitude_for_10s() -> None:
    loop = Loop()
    up = loop.take_off()
    assert up[:, TILT].max() < math.radians(2.0)
    log = loop.run(hold(), 10.0)
    assert np.abs(log[:, Z] - HOVER_Z).max() < 0.1
    assert np.hypot(log[:, X], log[:, Y]).max() < 0.05
    # the estimator with perfect sensors: < 1 cm and < 0.1 deg from the truth over the whole flight
    both = np.vstack([up, log])
    assert both[:, EPOS].max() < 0.01
    assert math.degrees(both[:, EATT].max()) < 0.1


def test_altitude_step_1m_settles_within_3s() -> None:
    loop = Loop()
    loop.take_off()
    log = loop.run(hold(z=HOVER_Z - 1.0), 6.0)
    t = log[:, T] - log[0, T]
    z_sp = HOVER_Z - 1.0
    overshoot = max(0.0, z_sp - log[:, Z].min())  # above the target = more negative
    assert overshoot < 0.1  # < 10 % of 1 m
    assert np.abs(log[t >= 3.0, Z] - z_sp).max() < 0.05  # settled to 5 % from 3 s on
    assert np.abs(log[:, Z] - z_sp)[0] > 0.9  # it really was a 1 m step


def test_horizontal_5m_step_no_overshoot_and_tilt_limit() -> None:
    loop = Loop()
    loop.take_off()
    log = loop.run(hold(x=5.0), 8.0)
    tilt_max = math.radians(loop.params.get("MPC_TILTMAX_AIR"))
    assert log[:, X].max() < 5.0 + 0.5  # overshoot < 10 %
    assert log[:, TILT].max() <= tilt_max
    assert log[:, TILT].max() > math.radians(15.0)  # a real manoeuvre, not a creep
    assert abs(log[-1, X] - 5.0) < 0.05
    assert np.abs(log[:, Y]).max() < 0.05 and np.abs(log[:, Z] - HOVER_Z).max() < 0.2
    assert log[:, EPOS].max() < 0.01 and math.degrees(log[:, EATT].max()) < 0.1


@pytest.mark.parametrize("vmax", [None, 4.0])
def test_50m_step_honours_velocity_limit(vmax: float | None) -> None:
    loop = Loop(params={"MPC_XY_VEL_MAX": vmax} if vmax else None)
    loop.take_off()
    limit = loop.params.get("MPC_XY_VEL_MAX")
    log = loop.run(hold(x=30.0, y=40.0), 20.0 if vmax is None else 25.0)
    speed = np.hypot(log[:, VX], log[:, VY])
    assert speed.max() <= limit + 0.5
    assert speed.max() > 0.8 * limit  # it did use the allowed speed
    assert math.hypot(log[-1, X] - 30.0, log[-1, Y] - 40.0) < 0.3


def test_attitude_setpoint_10deg_roll_within_half_a_second() -> None:
    loop = Loop()
    loop.take_off()
    roll = math.radians(10.0)
    thrust = loop.ctl.hover_thrust / math.cos(roll)
    log = loop.run(AttitudeSetpoint(q_wxyz=quat_from_euler(roll, 0.0, 0.0), thrust_norm=thrust), 1.0)
    t = log[:, T] - log[0, T]
    i = int(np.argmax(np.abs(log[:, ROLL] - roll) < math.radians(1.0)))
    assert abs(log[i, ROLL] - roll) < math.radians(1.0) and t[i] <= 0.5
    assert np.abs(log[t >= 0.5, ROLL] - roll).max() < math.radians(1.5)
    assert np.abs(log[:, PITCH]).max() < math.radians(1.0) and np.abs(log[:, YAW]).max() < math.radians(1.0)
    assert loop.last_out is not None and loop.last_out.att_sp_q_wxyz is not None


def test_rates_setpoint_and_yaw_setpoint() -> None:
    loop = Loop()
    loop.take_off()
    log = loop.run(RatesSetpoint(rates_frd_radps=np.array([0.0, 0.0, 0.5]), thrust_norm=loop.ctl.hover_thrust), 3.0)
    yaw_rate = np.gradient(np.unwrap(log[:, YAW]), DT)
    assert abs(yaw_rate[-200:].mean() - 0.5) < 0.05
    assert log[:, TILT].max() < math.radians(2.0)
    # back to position control (where it is now), then a 90 deg yaw step
    here = loop.dyn.state().pos_ned_m
    loop.run(hold(here[0], here[1], HOVER_Z, yaw=0.0), 4.0)
    log = loop.run(hold(here[0], here[1], HOVER_Z, yaw=math.pi / 2), 5.0)
    t = log[:, T] - log[0, T]
    assert log[:, YAW].max() < math.pi / 2 + math.radians(9.0)  # overshoot < 10 %
    assert np.abs(log[t >= 3.0, YAW] - math.pi / 2).max() < math.radians(2.0)  # settled within 3 s
    assert np.hypot(log[:, X] - here[0], log[:, Y] - here[1]).max() < 0.05


def test_velocity_setpoint_and_heading_hold() -> None:
    loop = Loop()
    loop.take_off()
    sp = TrajectorySetpoint(pos_ned_m=np.array([np.nan, np.nan, HOVER_Z]), vel_ned_mps=np.array([2.0, -1.0, np.nan]))
    log = loop.run(sp, 5.0)
    np.testing.assert_allclose(log[-400:, VX].mean(), 2.0, atol=0.1)  # PI tail of PX4's velocity loop: ~3 %
    np.testing.assert_allclose(log[-400:, VY].mean(), -1.0, atol=0.05)
    assert np.abs(log[:, Z] - HOVER_Z).max() < 0.15
    # yaw unset: heading held (PX4's weak yaw loop lets the manoeuvre's coupling move it a little)
    assert np.abs(log[:, YAW]).max() < math.radians(3.0)
    assert abs(log[-1, YAW]) < math.radians(1.0)


def test_acceleration_only_setpoint() -> None:
    loop = Loop()
    loop.take_off()
    sp = TrajectorySetpoint(pos_ned_m=np.array([np.nan, np.nan, HOVER_Z]), acc_ned_mps2=np.array([1.0, 0.0, np.nan]))
    log = loop.run(sp, 3.0)
    t = log[:, T] - log[0, T]
    acc = np.polyfit(t[t > 1.0], log[t > 1.0, VX], 1)[0]  # slope of the north speed
    assert abs(acc - 1.0) < 0.1
    assert np.abs(log[:, VY]).max() < 0.1 and np.abs(log[:, Z] - HOVER_Z).max() < 0.15


def test_bad_setpoints_stay_safe() -> None:
    loop = Loop()
    out = loop.ctl.update(loop.e, None, DT)
    np.testing.assert_array_equal(out.motor_cmd_norm, 0.0)  # disarmed
    loop.take_off()
    bad = AttitudeSetpoint(q_wxyz=np.array([np.nan, 0.0, 0.0, 0.0]), thrust_norm=float("nan"))
    log = loop.run(bad, 2.0)
    assert log[:, TILT].max() < math.radians(3.0)  # levelled at hover thrust instead
    assert np.abs(log[:, Z] - HOVER_Z).max() < 0.5
    x0 = loop.dyn.state().pos_ned_m[0]
    # inf / NaN = unset: x and z hold their velocity at zero, y goes to 1 m
    log = loop.run(TrajectorySetpoint(pos_ned_m=np.array([np.inf, 1.0, np.nan])), 4.0)
    assert np.all(np.isfinite(log)) and log[:, TILT].max() < math.radians(20.0)
    assert np.abs(log[:, X] - x0).max() < 0.3 and abs(log[-1, Y] - 1.0) < 0.1
    assert np.abs(log[:, Z] - HOVER_Z).max() < 0.5


def test_corrupted_sensor_samples_are_skipped() -> None:
    loop = Loop()
    loop.take_off()
    real = loop.sensors.sample
    count = [0]

    def corrupt(state):  # every 40th IMU sample NaN, a 100 m GPS glitch for 0.5 s, baro NaN at times
        f = real(state)
        count[0] += 1
        imu, gps, baro = f.imu, f.gps, f.baro
        if count[0] % 40 == 0:
            imu = replace(imu, accel_frd_mps2=np.full(3, np.nan), gyro_frd_radps=np.array([np.inf, 0.0, 0.0]))
        if gps is not None and 1.0 < state.t_s - t0 < 1.5:
            gps = replace(gps, lat_deg=gps.lat_deg + 0.001)
        if baro is not None and count[0] % 7 == 0:
            baro = replace(baro, pressure_alt_m=float("nan"))
        return replace(f, imu=imu, gps=gps, baro=baro)

    t0 = loop.dyn.state().t_s
    loop.sensors.sample = corrupt
    log = loop.run(hold(), 5.0)
    assert np.abs(log[:, Z] - HOVER_Z).max() < 0.1 and np.hypot(log[:, X], log[:, Y]).max() < 0.1
    assert log[:, EPOS].max() < 0.05
    faults = loop.est.faults
    assert faults["imu"] == 50 and faults["gps"] == 5 and faults["baro"] > 0
    # a non-finite estimate: the controller repeats its last commands instead of emitting NaN
    bad = replace(loop.e, q_wxyz=np.full(4, np.nan))
    out = loop.ctl.update(bad, hold(), DT)
    assert np.all(np.isfinite(out.motor_cmd_norm)) and loop.ctl.invalid_estimates == 1
    np.testing.assert_array_equal(out.motor_cmd_norm, loop.last_out.motor_cmd_norm)


def test_hover_thrust_estimator_corrects_a_wrong_hover_param() -> None:
    loop = Loop(params={"MPC_THR_HOVER": 0.6, "MPC_USE_HTE": 1})
    loop.take_off(duration_s=10.0)
    true_hover = loop.vehicle.hover_thrust_norm(loop.est.g_mps2)
    assert abs(loop.ctl.hover_thrust - true_hover) < 0.02
    log = loop.run(hold(), 5.0)
    assert np.abs(log[:, Z] - HOVER_Z).max() < 0.1


def test_noisy_sensors_still_hold_position() -> None:
    loop = Loop(sensors="default", seed=4)
    loop.take_off()
    log = loop.run(hold(), 10.0)
    assert np.abs(log[:, Z] - HOVER_Z).max() < 0.4
    assert np.hypot(log[:, X], log[:, Y]).max() < 0.4
    assert log[:, TILT].max() < math.radians(3.0)
    assert math.degrees(log[:, EATT].max()) < 2.0
