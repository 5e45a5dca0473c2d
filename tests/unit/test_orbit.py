"""Orbit (PX4 FlightTaskOrbit): the pure geometry and limits, the PX4 command decoding, and one closed-loop lap
scored on the simulator's truth."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

os.environ.setdefault("JSBSIM_DEBUG", "0")

from sitl.autopilot.commander import Commander, FlightMode, MavResult  # noqa: E402
from sitl.autopilot import orbit as ob  # noqa: E402
from sitl.autopilot.personality import CommandRequest  # noqa: E402
from sitl.autopilot.px4 import Px4Personality  # noqa: E402
from tests.unit.test_commander import airborne, est, make  # noqa: E402

NAN = float("nan")


@pytest.mark.parametrize("r_in,v_in,r_out,v_out", [
    (10.0, 2.0, 10.0, 2.0),  # feasible: unchanged
    (0.2, 0.5, 1.0, 0.5),  # radius below 1 m: 1 m
    (5000.0, 3.0, 1000.0, 3.0),  # above MC_ORBIT_RAD_MAX: clipped
    (10.0, 25.0, 10.0, math.sqrt(20.0)),  # 10 m/s cap, then v^2 < 2 m/s^2 * r: sqrt(20)
    (2.0, -5.0, 2.0, -2.0),  # the speed comes down, the direction stays
    (100.0, 30.0, 100.0, 10.0),  # only the 10 m/s cap binds
])
def test_sanitize_bounds_radius_speed_and_centripetal_acceleration(r_in, v_in, r_out, v_out):
    r, v = ob.sanitize_orbit(r_in, v_in, 1000.0)
    assert r == pytest.approx(r_out) and v == pytest.approx(v_out)
    assert v * v <= ob.ACCEL_MAX_MPS2 * r + 1e-9


def test_circle_setpoint_is_tangential_on_the_circle_and_corrects_radially():
    c = np.array([0.0, 0.0])
    vel, acc = ob.circle_setpoint(np.array([5.0, 0.0]), c, 5.0, 2.0)  # north of the centre, clockwise
    assert vel == pytest.approx([0.0, 2.0])  # clockwise from above: north point -> heading east
    assert acc == pytest.approx([-0.8, 0.0])  # v^2 / r towards the centre
    vel, _ = ob.circle_setpoint(np.array([5.0, 0.0]), c, 5.0, -2.0)
    assert vel == pytest.approx([0.0, -2.0])  # counter-clockwise
    vel, _ = ob.circle_setpoint(np.array([0.0, 7.0]), c, 5.0, 2.0)  # 2 m outside, east of the centre
    assert vel == pytest.approx([-2.0, -2.0])  # tangent south plus 2 m * 1/s back in
    vel, _ = ob.circle_setpoint(np.array([0.0, 0.0]), c, 5.0, 2.0)  # at the centre: leaves northwards, bounded
    assert np.all(np.isfinite(vel)) and vel[0] == pytest.approx(5.0)


def test_closest_point_and_on_circle():
    c = np.array([10.0, -5.0, -8.0])
    assert ob.closest_point_on_circle(np.array([10.0, 5.0]), c, 4.0) == pytest.approx([10.0, -1.0])
    assert ob.on_circle(np.array([10.0, -1.5, -8.3]), c, 4.0, 0.8)
    assert not ob.on_circle(np.array([10.0, 2.0, -8.0]), c, 4.0, 0.8)  # 3 m outside the radius
    assert not ob.on_circle(np.array([10.0, -1.0, -9.0]), c, 4.0, 0.8)  # 1 m above


def test_yaw_behaviours():
    c, p = np.zeros(2), np.array([0.0, 5.0])  # east of the centre
    yaw, rate = ob.orbit_yaw(ob.OrbitYaw.HOLD_FRONT_TO_CIRCLE_CENTER, p, c, 5.0, 2.0, 0.3)
    assert yaw == pytest.approx(-math.pi / 2) and rate == pytest.approx(0.4)  # facing west, to the centre
    assert ob.orbit_yaw(ob.OrbitYaw.HOLD_INITIAL_HEADING, p, c, 5.0, 2.0, 0.3)[0] == pytest.approx(0.3)
    assert all(math.isnan(v) for v in ob.orbit_yaw(ob.OrbitYaw.UNCONTROLLED, p, c, 5.0, 2.0, 0.3))
    yaw, _ = ob.orbit_yaw(ob.OrbitYaw.HOLD_FRONT_TANGENT_TO_CIRCLE, p, c, 5.0, 2.0, 0.3)
    assert yaw == pytest.approx(math.pi) or yaw == pytest.approx(-math.pi)  # clockwise at east: flying south
    yaw, _ = ob.orbit_yaw(ob.OrbitYaw.HOLD_FRONT_TANGENT_TO_CIRCLE, p, c, 5.0, -2.0, 0.3)
    assert yaw == pytest.approx(0.0)  # counter-clockwise at east: flying north


def test_slew_yaw_limits_the_rate_and_goes_the_short_way():
    assert ob.slew_yaw(0.0, 1.0, 0.5, 0.1) == pytest.approx(0.05)
    assert ob.slew_yaw(3.1, -3.1, 1.0, 0.01) == pytest.approx(3.11)  # across +-pi, not the long way
    assert ob.slew_yaw(0.0, 0.01, 1.0, 0.1) == pytest.approx(0.01)


# --- the PX4 command -------------------------------------------------------------------------------------------
def _flying_commander() -> Commander:
    c, _, _ = make()
    c.home_lla = (47.0, 8.0, 488.0)
    airborne(c, alt=10.0)
    return c


def test_do_orbit_command_decoding_and_refusals():
    px4 = Px4Personality()
    c = _flying_commander()
    lat_n = 47.0 + 20.0 / 111_195.0  # 20 m north of home
    out = px4.handle_command(CommandRequest(34, (-8.0, 3.0, 1.0, NAN, int(lat_n * 1e7), int(8.0 * 1e7), 500.0),
                                            True, 0), c, 1.0)
    assert out.ok and c.mode == FlightMode.ORBIT
    st = c.orbit_status()
    assert st.radius_m == pytest.approx(-8.0) and st.yaw_behaviour == ob.OrbitYaw.HOLD_INITIAL_HEADING
    assert st.center_ned_m[0] == pytest.approx(20.0, abs=0.05) and st.center_ned_m[1] == pytest.approx(0.0, abs=0.05)
    assert st.center_ned_m[2] == pytest.approx(-12.0, abs=0.01)  # 500 m AMSL = 12 m above home
    # NaN keeps what is flown; a radius of 3 m with 3 m/s would pull 3 m/s^2: the speed comes down to sqrt(6)
    assert px4.handle_command(CommandRequest(34, (3.0, NAN, NAN, NAN, NAN, NAN, NAN)), c, 2.0).ok
    st = c.orbit_status()
    assert st.radius_m == pytest.approx(3.0) and st.yaw_behaviour == ob.OrbitYaw.HOLD_INITIAL_HEADING
    assert c.nav._orbit_v == pytest.approx(math.sqrt(6.0))
    assert st.center_ned_m[0] == pytest.approx(20.0, abs=0.05)
    # bad input: off the globe, refused with a reason; nothing changes
    out = px4.handle_command(CommandRequest(34, (5.0, 2.0, 0.0, NAN, 95.0, 8.0, NAN)), c, 3.0)
    assert out.result == MavResult.DENIED and "coordinates" in out.text and c.orbit_status().radius_m == 3.0
    # any other mode ends it
    assert c.hold(4.0).ok and c.orbit_status() is None
    # a fresh orbit with everything NaN: 1 m, 1 m/s clockwise about here, front to the centre
    assert px4.handle_command(CommandRequest(34, (NAN,) * 7), c, 5.0).ok
    st = c.orbit_status()
    assert st.radius_m == pytest.approx(1.0) and st.yaw_behaviour == ob.OrbitYaw.HOLD_FRONT_TO_CIRCLE_CENTER
    assert st.center_ned_m == pytest.approx(c._est.pos_ned_m)


def test_do_orbit_refused_on_the_ground():
    px4 = Px4Personality()
    c, _, _ = make()
    c.home_lla = (47.0, 8.0, 488.0)
    c.update(0.0, est(0.0), 0.01)
    out = px4.handle_command(CommandRequest(34, (5.0, 2.0, 0.0, NAN, NAN, NAN, NAN)), c, 1.0)
    assert out.result == MavResult.TEMPORARILY_REJECTED and "not flying" in out.text
    assert c.mode == FlightMode.AUTO_LOITER


def test_orbit_mode_in_the_heartbeat_is_posctl_sub_orbit():
    px4 = Px4Personality()
    assert px4.custom_mode(FlightMode.ORBIT) == (3 << 16) | (1 << 24)
    assert px4.base_mode(FlightMode.ORBIT, True) == 1 | 8 | 16 | 64 | 128  # as PX4: manual input, stabilize, guided


# --- closed loop, on the simulator's truth -------------------------------------------------------------------
def hover(sim) -> None:
    """Arm and take off (MIS_TAKEOFF_ALT) in an in-process simulation; return hovering in AUTO.LOITER (bounded:
    20 s of simulator time)."""
    c = sim.commander
    sim.run_for(3.0)
    assert c.arm(sim.t_s).ok and c.takeoff(sim.t_s).ok
    for _ in range(80):
        sim.run_for(0.25)
        if c.mode == FlightMode.AUTO_LOITER:
            return
    raise AssertionError("takeoff did not end in AUTO.LOITER within 20 s")


def test_orbit_flown_on_truth_radius_speed_direction():
    """Take off, orbit 5 m east of the vehicle at 5 m radius, 2 m/s, clockwise, 8 m up, facing the centre: over
    the lap after the approach the true radius stays within 0.4 m of 5 m (measured: 5.04-5.29 m, the velocity
    loop's lag pushes outwards), the ground speed within 0.25 m/s of 2 m/s, the altitude within 0.3 m, the
    heading within 15 deg of the centre (measured lag 8 deg), the angle swept is clockwise."""
    from configs.world import load_world
    from sitl.sim import Simulation

    sim = Simulation(load_world("empty"), on_log=lambda s: None)
    try:
        c = sim.commander
        hover(sim)
        center = sim.state.pos_ned_m[:2] + np.array([0.0, 5.0])
        assert c.orbit(sim.t_s, center, -8.0, 5.0, 2.0, ob.OrbitYaw.HOLD_FRONT_TO_CIRCLE_CENTER).ok
        sim.run_for(8.0)  # climb to 8 m and speed up
        rec: list[tuple[np.ndarray, np.ndarray, float]] = []
        sim.add_step_hook(lambda t, st: rec.append((st.pos_ned_m.copy(), st.vel_ned_mps.copy(),
                                                    float(st.euler_rad[2]))))
        sim.run_for(16.0)  # one lap at 2 m/s is 15.7 s
        assert c.mode == FlightMode.ORBIT
    finally:
        sim.close()
    p = np.array([r[0] for r in rec])
    v = np.array([r[1] for r in rec])
    d = p[:, :2] - center
    radius = np.hypot(d[:, 0], d[:, 1])
    speed = np.hypot(v[:, 0], v[:, 1])
    swept = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    facing = np.array([math.atan2(-y, -x) for x, y in d])
    yaw_err = np.degrees(np.abs((np.array([r[2] for r in rec]) - facing + math.pi) % (2 * math.pi) - math.pi))
    print(f"radius {radius.min():.2f}..{radius.max():.2f} m, speed {speed.min():.2f}..{speed.max():.2f} m/s, "
          f"swept {math.degrees(swept[-1] - swept[0]):.0f} deg, yaw error max {yaw_err.max():.1f} deg")
    assert np.all(np.abs(radius - 5.0) < 0.4), (radius.min(), radius.max())
    assert np.all(np.abs(speed - 2.0) < 0.25), (speed.min(), speed.max())
    assert np.all(np.abs(p[:, 2] + 8.0) < 0.3)
    assert math.degrees(swept[-1] - swept[0]) > 330.0  # clockwise (north -> east), most of a lap
    assert yaw_err.max() < 15.0
