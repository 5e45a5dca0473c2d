"""Virtual sticks (MANUAL_CONTROL): PX4's field mapping, deadzone and expo, the POSCTL / ALTCTL setpoints from
sticks with their bounds, centred sticks holding, the loss of the stick stream, and one closed-loop stick flight
scored on the simulator's truth."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

os.environ.setdefault("JSBSIM_DEBUG", "0")

from sitl.autopilot import sticks as sk  # noqa: E402
from sitl.autopilot.commander import FlightMode  # noqa: E402
from tests.unit.test_commander import DT, airborne, est, fly_to, make  # noqa: E402
from tests.unit.test_orbit import hover  # noqa: E402

S = sk.StickSettings()


def test_manual_control_mapping_as_px4():
    st = sk.sticks_from_manual_control(500, -1000, 500, 250)  # MAVSDK: x 0.5, y -1, z 0.5 (centred), r 0.25
    assert (st.pitch, st.roll, st.throttle, st.yaw) == pytest.approx((0.5, -1.0, 0.0, 0.25))
    assert sk.sticks_from_manual_control(0, 0, 1000, 0).throttle == pytest.approx(1.0)
    assert sk.sticks_from_manual_control(0, 0, 0, 0).throttle == pytest.approx(-1.0)
    bad = sk.sticks_from_manual_control(32767, -5000, -200, 1001)  # out of range / "unused": read centred
    assert (bad.pitch, bad.roll, bad.throttle, bad.yaw) == (0.0, 0.0, 0.0, 0.0)


def test_expo_deadzone():
    assert sk.expo_deadzone(0.09, 0.6, 0.1) == 0.0
    assert sk.expo_deadzone(1.0, 0.6, 0.1) == pytest.approx(1.0)
    assert sk.expo_deadzone(-3.0, 0.6, 0.1) == pytest.approx(-1.0)  # clipped
    assert sk.expo_deadzone(0.55, 0.0, 0.1) == pytest.approx(0.5)  # rescaled past the deadzone
    assert sk.expo_deadzone(0.55, 1.0, 0.1) == pytest.approx(0.125)  # full expo: x^3
    assert sk.expo_deadzone(float("nan"), 0.6, 0.1) == 0.0


def _run(flight: sk.StickFlight, sticks: sk.Sticks, yaw: float, n: int, **kw):
    e = est(0.0, pos=(1.0, 2.0, -5.0), vel=(0.0, 0.0, 0.0))
    sp = None
    for _ in range(n):
        sp = flight.update(e, sticks, yaw, S, 0.01, **kw)
    return sp


def test_full_sticks_give_bounded_velocities_in_the_heading_frame():
    f = sk.StickFlight()
    sp = _run(f, sk.Sticks(pitch=1.0, roll=1.0, throttle=1.0, yaw=1.0), math.pi / 2, 400)  # facing east
    v = sp.vel_ned_mps
    assert math.hypot(v[0], v[1]) == pytest.approx(S.vel_manual_mps)  # the pair on the unit circle
    assert v[1] > 0 and v[0] < 0  # forward = east, right = south
    assert v[0] == pytest.approx(-v[1])
    assert v[2] == pytest.approx(-S.z_vel_up_mps)  # up
    assert sp.yawspeed_radps == pytest.approx(S.yaw_rate_max_radps) and math.isnan(sp.yaw_rad)
    assert np.isnan(sp.pos_ned_m).all()
    sp = _run(sk.StickFlight(), sk.Sticks(throttle=-1.0), 0.0, 400)
    assert sp.vel_ned_mps[2] == pytest.approx(S.z_vel_dn_mps)  # down, at the descent limit


def test_velocity_setpoint_ramps_at_the_acceleration_limit():
    f = sk.StickFlight()
    sp = _run(f, sk.Sticks(pitch=1.0), 0.0, 10)  # 0.1 s at 5 m/s^2
    assert sp.vel_ned_mps[0] == pytest.approx(0.5)


def test_released_sticks_brake_at_the_limit_then_lock():
    f = sk.StickFlight()
    _run(f, sk.Sticks(pitch=1.0), 0.0, 400)  # 10 m/s north
    e = est(0.0, pos=(1.0, 2.0, -5.0), vel=(10.0, 0.0, 0.0))
    sp = f.update(e, sk.Sticks(), 0.0, S, 0.1)
    assert sp.vel_ned_mps[0] == pytest.approx(9.5) and np.isnan(sp.pos_ned_m[:2]).all()  # 5 m/s^2
    for _ in range(18):
        sp = f.update(e, sk.Sticks(), 0.0, S, 0.1)
    assert np.isnan(sp.pos_ned_m[:2]).all()  # still braking after 1.9 s
    for _ in range(2):
        sp = f.update(e, sk.Sticks(), 0.0, S, 0.1)
    assert np.isfinite(sp.pos_ned_m[:2]).all()  # ramped to zero in 2 s: position locked


def test_centred_sticks_hold_position_altitude_and_heading():
    f = sk.StickFlight()
    e = est(0.0, pos=(1.0, 2.0, -5.0), vel=(2.0, 0.0, 0.0))
    sp = f.update(e, sk.Sticks(), 0.3, S, 0.01)
    assert sp.pos_ned_m == pytest.approx([1.0 + 2.0 * 2.0 / (2 * S.acc_hor_mps2), 2.0, -5.0])  # the stopping point
    assert sp.yaw_rad == pytest.approx(0.3) and np.isnan(sp.vel_ned_mps).all()
    e2 = est(1.0, pos=(3.0, 3.0, -6.0))
    sp2 = f.update(e2, sk.Sticks(), 0.5, S, 0.01)  # held, not re-captured
    assert sp2.pos_ned_m == pytest.approx(sp.pos_ned_m) and sp2.yaw_rad == pytest.approx(0.3)


def test_altctl_sticks_tilt_up_to_the_limit_and_hold_altitude():
    sp = _run(sk.StickFlight(), sk.Sticks(pitch=1.0), 0.0, 1, altitude_only=True)
    assert sp.acc_ned_mps2[0] == pytest.approx(sk.G * math.tan(S.tilt_max_rad))
    assert np.isnan(sp.pos_ned_m[:2]).all() and np.isnan(sp.vel_ned_mps[:2]).all()
    assert sp.pos_ned_m[2] == pytest.approx(-5.0)


# --- the commander -------------------------------------------------------------------------------------------
def test_sticks_fly_posctl_only_and_their_loss_holds():
    c, _, events = make(COM_RC_OVERRIDE=0)
    t = airborne(c, alt=5.0)
    assert c.mode == FlightMode.AUTO_TAKEOFF or c.mode == FlightMode.AUTO_LOITER
    c.manual_input(t, sk.Sticks(pitch=1.0))
    sp = c.update(t, est(t, (0.0, 0.0, -5.0)), DT)
    assert not np.isfinite(sp.vel_ned_mps[0]) or sp.vel_ned_mps[0] == 0.0  # AUTO: sticks ignored
    assert c.mode != FlightMode.POSCTL  # no override with COM_RC_OVERRIDE 0
    assert c.set_mode(t, FlightMode.POSCTL).ok
    for _ in range(40):
        c.manual_input(t, sk.Sticks(pitch=1.0))
        sp = c.update(t, est(t, (0.0, 0.0, -5.0)), DT)
        t += DT
    assert sp.vel_ned_mps[0] > 0.3  # flying forward (north)
    # the stream stops: after COM_RC_LOSS_T the vehicle holds where it is, and says so
    t = fly_to(c, t, (3.0, 0.0, -5.0), steps=int(0.6 / DT))
    sp = c.update(t, est(t, (3.0, 0.0, -5.0)), DT)
    assert c.mode == FlightMode.POSCTL and sp.pos_ned_m[:2] == pytest.approx([3.0, 0.0], abs=0.05)
    assert any("manual control lost" in e for e in events)
    assert any("Manual control lost" in text for _, text in c.pop_status_texts())


def test_stick_override_takes_auto_modes_over_as_com_rc_override():
    c, _, _ = make()  # COM_RC_OVERRIDE 1: auto modes only, COM_RC_STICK_OV 30 %
    t = airborne(c, alt=5.0)
    t = fly_to(c, t, (0.0, 0.0, -5.0), steps=5)
    assert c.hold(t).ok and c.mode == FlightMode.AUTO_LOITER
    c.manual_input(t, sk.Sticks(pitch=0.25, throttle=-0.2))  # under the threshold: still AUTO
    assert c.mode == FlightMode.AUTO_LOITER
    c.manual_input(t, sk.Sticks(roll=-0.4))
    assert c.mode == FlightMode.POSCTL and any("took over" in x for _, x in c.pop_status_texts())
    c2, _, _ = make(COM_RC_OVERRIDE=5)  # bit 2: the throttle stick does not count
    t = airborne(c2, alt=5.0)
    t = fly_to(c2, t, (0.0, 0.0, -5.0), steps=5)
    assert c2.hold(t).ok
    c2.manual_input(t, sk.Sticks(throttle=1.0))
    assert c2.mode == FlightMode.AUTO_LOITER


def test_stick_loss_runs_nav_rcl_act():
    c, _, _ = make(NAV_RCL_ACT=2)
    t = airborne(c, alt=5.0)
    t = fly_to(c, t, (0.0, 0.0, -5.0), steps=5)
    assert c.set_mode(t, FlightMode.POSCTL).ok
    c.manual_input(t, sk.Sticks())
    t = fly_to(c, t, (0.0, 0.0, -5.0), steps=int(0.6 / DT))
    assert c.mode == FlightMode.AUTO_RTL and c.failsafe == "manual control lost"


def test_manual_control_ignored_when_com_rc_in_mode_takes_no_joystick():
    from sitl.autopilot.px4 import Px4Personality

    class Msg:
        x, y, z, r = 1000, 0, 500, 0

    px4 = Px4Personality()
    params = px4.load_params()
    assert px4.decode_manual_control(Msg(), params).pitch == pytest.approx(1.0)  # default 3: joystick taken
    for mode in (0, 4):
        params.set("COM_RC_IN_MODE", mode)
        assert px4.decode_manual_control(Msg(), params) is None


# --- closed loop, on the simulator's truth -------------------------------------------------------------------
def test_stick_flight_on_truth_climbs_moves_and_holds():
    """POSCTL from sticks in the simulation: throttle up climbs, centred holds the altitude, pitch forward flies
    towards the heading at the stick's speed, centred stops and holds (drift under 0.3 m over 3 s)."""
    from configs.world import load_world
    from sitl.sim import Simulation

    sim = Simulation(load_world("empty"), on_log=lambda s: None)
    try:
        c = sim.commander

        def fly(sticks: sk.Sticks, seconds: float) -> None:
            for _ in range(int(seconds / 0.05)):
                c.manual_input(sim.t_s, sticks)
                sim.run_for(0.05)
        hover(sim)
        assert c.set_mode(sim.t_s, FlightMode.POSCTL).ok
        z0 = float(sim.state.pos_ned_m[2])
        fly(sk.Sticks(throttle=0.6), 3.0)
        z1 = float(sim.state.pos_ned_m[2])
        fly(sk.Sticks(), 2.0)
        z2 = float(sim.state.pos_ned_m[2])
        fly(sk.Sticks(), 3.0)
        assert abs(float(sim.state.pos_ned_m[2]) - z2) < 0.2  # altitude held
        yaw = float(sim.state.euler_rad[2])
        p0 = sim.state.pos_ned_m.copy()
        fly(sk.Sticks(pitch=0.5), 4.0)
        v = sim.state.vel_ned_mps.copy()
        p1 = sim.state.pos_ned_m.copy()
        fly(sk.Sticks(), 3.0)
        p2 = sim.state.pos_ned_m.copy()
        fly(sk.Sticks(), 3.0)
        p3 = sim.state.pos_ned_m.copy()
    finally:
        sim.close()
    want = sk.expo_deadzone(0.5, S.xy_expo, S.deadzone) * S.vel_manual_mps
    moved = p1[:2] - p0[:2]
    print(f"climbed {z0 - z1:.2f} m; forward speed {math.hypot(v[0], v[1]):.2f} m/s (stick asks {want:.2f}); "
          f"heading error of the move {math.degrees(math.atan2(moved[1], moved[0]) - yaw):.1f} deg; "
          f"drift after stopping {np.linalg.norm(p3 - p2):.3f} m")
    assert 2.2 < z0 - z1 < 3.4  # throttle 0.6: expo'd 0.325 * 3 m/s, over 3 s (2.9 m)
    assert math.hypot(v[0], v[1]) == pytest.approx(want, abs=0.25)
    assert abs(math.degrees(math.atan2(moved[1], moved[0]) - yaw)) < 5.0
    assert np.linalg.norm(p3 - p2) < 0.3


def test_throttle_up_lifts_off_in_posctl():
    """Armed on the ground in POSCTL: centred sticks keep the motors idle, throttle up lifts off (PX4's stick
    takeoff) and the land detector sees the vehicle in the air."""
    from configs.world import load_world
    from sitl.sim import Simulation

    sim = Simulation(load_world("empty"), on_log=lambda s: None)
    try:
        c = sim.commander
        sim.run_for(3.0)
        assert c.set_mode(sim.t_s, FlightMode.POSCTL).ok and c.arm(sim.t_s).ok
        for _ in range(20):  # 1 s centred: stays on the ground
            c.manual_input(sim.t_s, sk.Sticks())
            sim.run_for(0.05)
        assert not c.in_air and sim.state.pos_ned_m[2] > -0.1
        for _ in range(60):  # 3 s at throttle 0.8
            c.manual_input(sim.t_s, sk.Sticks(throttle=0.8))
            sim.run_for(0.05)
        height = -float(sim.state.pos_ned_m[2])
    finally:
        sim.close()
    print(f"lifted off to {height:.2f} m")
    assert c.in_air and height > 2.0
