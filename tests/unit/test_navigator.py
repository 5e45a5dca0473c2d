"""Navigator trajectories: the segment speed profile (known answers) and takeoff / land / reposition flown in a
plain stepped Simulation (no MAVLink), scored against the simulator's truth."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

os.environ.setdefault("JSBSIM_DEBUG", "0")

from configs.sensors import load_sensors  # noqa: E402
from configs.world import load_world  # noqa: E402
from sitl.autopilot.commander import FlightMode  # noqa: E402
from sitl.autopilot.navigator import NavSettings, Segment  # noqa: E402
from sitl.sim import Simulation  # noqa: E402


def fly(seg: Segment, dt: float, max_s: float) -> np.ndarray:
    """Rows (t, s, v, a) until the segment is done (bounded by ``max_s``)."""
    rows = []
    t = 0.0
    while not seg.done and t < max_s:
        seg.step(dt)
        t += dt
        rows.append((t, seg.s_m, seg.v_mps, seg.a_mps2))
    return np.array(rows)


@pytest.mark.parametrize("length, v_max, a_max, t_trapezoid", [
    (10.0, 2.0, 1.0, 7.0),  # trapezoid: 2 s up, 3 s cruise, 2 s down
    (1.0, 5.0, 1.0, 2.0),  # triangle: 2 sqrt(L / a), peak sqrt(a L)
])
def test_segment_profile_limits_and_end(length, v_max, a_max, t_trapezoid):
    dt = 0.005
    seg = Segment(np.zeros(3), np.array([length, 0.0, 0.0]), v_max, a_max)
    log = fly(seg, dt, 30.0)
    assert seg.done
    np.testing.assert_array_equal(seg.pos_ned_m, [length, 0.0, 0.0])  # ends exactly at the end point
    # the smoothing lags the trapezoid by about 2 / SMOOTH_RADPS and settles to 1 mm within a few seconds
    assert t_trapezoid + 1.0 / Segment.SMOOTH_RADPS < log[-1, 0] < t_trapezoid + 3.0
    assert log[:, 2].max() <= v_max + 1e-9
    assert log[:, 2].max() > 0.6 * min(v_max, math.sqrt(a_max * length))
    assert np.abs(log[:, 3]).max() <= a_max * 1.001
    assert np.all(np.diff(log[:, 1]) >= -1e-12) and log[:, 1].max() <= length  # monotone, never past the end
    # continuous acceleration: per step it changes by at most the filter's bound 2 w a_max dt (no jumps)
    assert np.abs(np.diff(log[:, 3])).max() <= 2.0 * Segment.SMOOTH_RADPS * a_max * dt * 1.05


def test_unsmoothed_segment_is_the_exact_trapezoid():
    seg = Segment(np.zeros(3), np.array([0.0, 0.0, -10.0]), 2.0, 1.0, smooth_radps=0.0)
    log = fly(seg, 0.005, 30.0)
    assert seg.done and log[-1, 0] == pytest.approx(7.0, abs=0.01)  # 2 s up, 3 s at 2 m/s, 2 s down
    assert log[:, 2].max() == pytest.approx(2.0) and np.abs(log[:-1, 3]).max() == pytest.approx(1.0, rel=0.02)
    np.testing.assert_array_equal(seg.pos_ned_m, [0.0, 0.0, -10.0])


def test_segment_limits_per_axis_and_start_speed():
    s = NavSettings(acc_hor_mps2=3.0, acc_up_mps2=4.0, acc_down_mps2=2.0)
    climb = Segment.between(np.zeros(3), np.array([0.0, 0.0, -10.0]), 5.0, 1.5, 1.0, s)
    assert (climb.v_max, climb.a_max) == (1.5, 4.0)
    descend = Segment.between(np.zeros(3), np.array([0.0, 0.0, 10.0]), 5.0, 1.5, 1.0, s)
    assert (descend.v_max, descend.a_max) == (1.0, 2.0)
    diag = Segment.between(np.zeros(3), np.array([3.0, 4.0, -5.0]), 5.0, 1.5, 1.0, s)
    u = diag.dir
    assert math.hypot(u[0], u[1]) * diag.v_max <= 5.0 + 1e-9 and abs(u[2]) * diag.v_max == pytest.approx(1.5)
    assert abs(u[2]) * diag.a_max <= 4.0 + 1e-9 and math.hypot(u[0], u[1]) * diag.a_max <= 3.0 + 1e-9
    moving = Segment.between(np.zeros(3), np.array([20.0, 0.0, 0.0]), 5.0, 1.5, 1.0, s,
                             vel_ned_mps=np.array([3.0, 1.0, 0.0]))
    assert moving.v_mps == pytest.approx(3.0)  # starts from the velocity along the line
    moving.step(0.01)
    assert moving.v_mps == pytest.approx(3.0, abs=0.05)  # and keeps it (no dip from the smoothing)
    log = fly(moving, 0.01, 30.0)
    assert moving.done and log[:, 2].max() <= 5.0 + 1e-9


def _sim() -> Simulation:
    sim = Simulation(load_world("empty"), sensors=load_sensors("zero_noise"), seed=0)
    sim.run_for(1.0)
    assert sim.commander.arm(sim.t_s).ok
    return sim


def test_takeoff_ends_at_the_altitude_without_overshoot():
    sim = _sim()
    alt = sim.params.get("MIS_TAKEOFF_ALT")
    assert sim.commander.takeoff(sim.t_s).ok
    heights, done_t, t_cmd = [], None, sim.t_s
    while sim.t_s < 20.0:
        sim.run_for(0.01)
        heights.append(-float(sim.state.pos_ned_m[2]))
        if done_t is None and sim.commander.mode == FlightMode.AUTO_LOITER:
            done_t, done_h = sim.t_s, heights[-1]
        if done_t is not None and sim.t_s > done_t + 3.0:
            break
    assert done_t is not None, "takeoff did not complete"
    heights = np.array(heights)
    assert heights.max() - alt < 0.1, f"overshoot {heights.max() - alt:.3f} m"
    assert abs(done_h - alt) < 0.05, f"takeoff ended {done_h - alt:+.3f} m from the target"
    assert done_t - t_cmd < alt / sim.params.get("MPC_TKO_SPEED") + 1.5  # the profile's time, plus spool-up
    assert abs(heights[-1] - alt) < 0.05, f"3 s later {heights[-1] - alt:+.3f} m from the target"


def test_land_descent_rate_changes_smoothly_and_touches_down():
    sim = _sim()
    sim.commander.takeoff(sim.t_s, 12.0)
    while sim.t_s < 25.0 and sim.commander.mode != FlightMode.AUTO_LOITER:
        sim.run_for(0.1)
    sim.run_for(2.0)
    assert sim.commander.land(sim.t_s).ok
    acc_down = sim.params.get("MPC_ACC_DOWN_MAX")
    vz_sp, vz = [], []
    while sim.t_s < 60.0 and sim.commander.armed:
        sim.run_for(0.02)
        sp = sim.setpoint
        if sp is not None and math.isfinite(sp.vel_ned_mps[2]):
            vz_sp.append(float(sp.vel_ned_mps[2]))
            vz.append(float(sim.state.vel_ned_mps[2]))
    assert not sim.commander.armed, "did not land and disarm"
    vz_sp = np.array(vz_sp)
    assert np.abs(np.diff(vz_sp)).max() <= acc_down * 0.02 + 1e-9  # setpoint rate of change within the limit
    assert vz_sp.max() == pytest.approx(sim.params.get("MPC_Z_VEL_MAX_DN"), rel=0.01)  # fast above MPC_LAND_ALT1
    assert max(vz) < sim.params.get("MPC_Z_VEL_MAX_DN") + 0.2
    assert abs(float(sim.state.pos_ned_m[2])) < 0.15  # on the ground


def test_reposition_flies_a_smooth_profile_and_stops_at_the_target():
    sim = _sim()
    sim.commander.takeoff(sim.t_s)
    while sim.t_s < 15.0 and sim.commander.mode != FlightMode.AUTO_LOITER:
        sim.run_for(0.1)
    z = float(sim.state.pos_ned_m[2])
    target = np.array([20.0, 0.0, z])
    assert sim.commander.reposition(sim.t_s, target).ok
    cruise = min(sim.params.get("MPC_XY_CRUISE"), sim.params.get("MPC_XY_VEL_MAX"))
    north, speed, t0 = [], [], sim.t_s
    while sim.t_s < t0 + 20.0:
        sim.run_for(0.02)
        north.append(float(sim.state.pos_ned_m[0]))
        speed.append(float(np.hypot(*sim.state.vel_ned_mps[:2])))
    north = np.array(north)
    assert max(speed) < cruise + 0.3
    assert north.max() - 20.0 < 0.25, f"overshoot {north.max() - 20.0:.3f} m"  # 0.21 m with the former carrot
    assert abs(north[-1] - 20.0) < 0.05
    # a smooth start: the speed rises at about MPC_ACC_HOR, not in one step
    acc = np.diff(np.array(speed)) / 0.02
    assert acc[:50].max() < sim.params.get("MPC_ACC_HOR") * 1.5
