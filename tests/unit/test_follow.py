"""Follow target (PX4 AUTO.FOLLOW_TARGET): the pure geometry, the commander's refusals and target loss, and a
closed-loop follow scored on the simulator's truth."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

os.environ.setdefault("JSBSIM_DEBUG", "0")

from sitl.autopilot import follow as fo  # noqa: E402
from sitl.autopilot.commander import FlightMode, MavResult  # noqa: E402
from tests.unit.test_commander import DT, airborne, est, fly_to, make  # noqa: E402
from tests.unit.test_orbit import hover  # noqa: E402

NAN = float("nan")


def test_course_from_velocity_kept_when_slow():
    assert fo.target_course(np.array([0.0, 2.0, 0.0]), 0.3) == pytest.approx(math.pi / 2)
    assert fo.target_course(np.array([0.1, 0.2, 0.0]), 0.3) == pytest.approx(0.3)
    assert fo.target_course(np.array([NAN, NAN, NAN]), 0.3) == pytest.approx(0.3)


def test_follow_point_behind_beside_and_altitude_modes():
    s = fo.FollowSettings(height_m=10.0, distance_m=8.0, angle_rad=math.pi)
    t = np.array([100.0, 50.0, -2.0])
    assert fo.follow_point(t, 0.0, s) == pytest.approx([92.0, 50.0, -10.0])  # behind a northbound target
    right = fo.FollowSettings(height_m=10.0, distance_m=8.0, angle_rad=math.pi / 2)
    assert fo.follow_point(t, 0.0, right) == pytest.approx([100.0, 58.0, -10.0])  # its right: east
    track = fo.FollowSettings(height_m=10.0, distance_m=8.0, angle_rad=math.pi, altitude_mode=2)
    assert fo.follow_point(t, 0.0, track)[2] == pytest.approx(-12.0)  # above the target itself


def test_step_toward_is_bounded():
    sp, v = fo.step_toward(np.zeros(3), np.array([30.0, 40.0, -100.0]), 5.0, 3.0, 1.5, 0.1)
    assert sp == pytest.approx([0.3, 0.4, -0.3]) and v == pytest.approx([3.0, 4.0, -3.0])
    sp, v = fo.step_toward(np.zeros(3), np.array([0.1, 0.0, 0.05]), 5.0, 3.0, 1.5, 0.1)
    assert sp == pytest.approx([0.1, 0.0, 0.05])  # reached, not passed


def test_follow_refused_on_the_ground_and_holds_without_a_target():
    c, _, _ = make()
    c.update(0.0, est(0.0), DT)
    out = c.set_mode(0.0, FlightMode.AUTO_FOLLOW_TARGET)
    assert out.result == MavResult.TEMPORARILY_REJECTED and "not flying" in out.text
    t = airborne(c, alt=5.0)
    t = fly_to(c, t, (0.0, 0.0, -5.0), steps=5)
    assert c.set_mode(t, FlightMode.AUTO_FOLLOW_TARGET).ok
    sp = c.update(t, est(t, (0.0, 0.0, -5.0)), DT)
    assert sp.pos_ned_m == pytest.approx([0.0, 0.0, -5.0])  # no target yet: hold
    c.follow_target(t, np.array([NAN, 0.0, 0.0]), np.zeros(3))  # bad input: ignored
    c.follow_target(t, np.array([1e6, 0.0, 0.0]), np.zeros(3))
    assert c._target is None
    c.follow_target(t, np.array([20.0, 0.0, 0.0]), np.zeros(3))
    sp = c.update(t, est(t, (0.0, 0.0, -5.0)), DT)
    assert sp.pos_ned_m[0] > 0.0  # moving towards it
    t = fly_to(c, t, (1.0, 0.0, -5.0), steps=int(3.2 / DT))  # the target not heard of for 3 s: lost, hold
    sp1 = c.update(t, est(t, (1.0, 0.0, -5.0)), DT)
    sp2 = c.update(t + DT, est(t + DT, (1.0, 0.0, -5.0)), DT)
    assert sp1.pos_ned_m == pytest.approx(sp2.pos_ned_m)


def test_follow_on_truth_keeps_distance_height_and_faces_the_target():
    """A target 15 m north, then moving east at 2 m/s: the vehicle settles 8 m from it on its own side at 8 m
    (FLW_TGT_HT default), then behind it (FLW_TGT_FA 180) while it moves, facing it."""
    from configs.world import load_world
    from sitl.sim import Simulation

    sim = Simulation(load_world("empty"), on_log=lambda s: None)
    try:
        c = sim.commander
        hover(sim)
        p0 = sim.state.pos_ned_m.copy()
        target = np.array([p0[0] + 15.0, p0[1], 0.0])
        c.follow_target(sim.t_s, target, np.zeros(3))
        assert c.set_mode(sim.t_s, FlightMode.AUTO_FOLLOW_TARGET).ok
        for _ in range(60):  # 15 s, the target repeated at 4 Hz
            c.follow_target(sim.t_s, target, np.zeros(3))
            sim.run_for(0.25)
        p = sim.state.pos_ned_m.copy()
        static_dist = float(np.hypot(*(p[:2] - target[:2])))
        static_bearing = math.degrees(math.atan2(p[1] - target[1], p[0] - target[0]))
        static_h = -float(p[2])
        for _ in range(60):  # 15 s moving east at 2 m/s
            target = target + np.array([0.0, 0.5, 0.0])
            c.follow_target(sim.t_s, target, np.array([0.0, 2.0, 0.0]))
            sim.run_for(0.25)
        p = sim.state.pos_ned_m.copy()
        yaw = float(sim.state.euler_rad[2])
    finally:
        sim.close()
    behind = target[:2] - np.array([0.0, 8.0])
    facing = math.atan2(target[1] - p[1], target[0] - p[0])
    yaw_err = math.degrees(abs((yaw - facing + math.pi) % (2 * math.pi) - math.pi))
    print(f"static: {static_dist:.2f} m at bearing {static_bearing:.0f} deg, {static_h:.2f} m up; moving: "
          f"{np.linalg.norm(p[:2] - behind):.2f} m from the point behind, yaw error {yaw_err:.1f} deg")
    assert static_dist == pytest.approx(8.0, abs=0.3) and abs(static_bearing) > 170.0  # south: its own side
    assert static_h == pytest.approx(8.0, abs=0.3)
    assert np.linalg.norm(p[:2] - behind) < 1.5  # trailing by the 0.25 s update and the tracking lag
    assert yaw_err < 10.0
