"""The SITL's ArduPilot Copter personality: GUIDED decoding rules, GUIDED stream semantics
(one-shot positions, GUID_TIMEOUT expiry, climb-rate thrust), modes, takeoff, parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavlink_bridge.connection import mavlink
from sitl.autopilot.ardupilot import GuidedAttitude, GuidedPosVel, GuidedStop, GuidedStream
from sitl.autopilot.commander import Commander, FlightMode, MavResult
from sitl.autopilot.personality import CommandRequest, get_personality
from sitl.autopilot.types import AttitudeSetpoint, EstimatedState, TrajectorySetpoint

MAV = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)


def est(pos=(1.0, 2.0, -5.0), vel=(0.0, 0.0, 0.0), yaw=0.0) -> EstimatedState:
    q = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
    return EstimatedState(0.0, np.array(pos, float), np.array(vel, float), q, np.zeros(3), np.zeros(3),
                          47.0, 8.0, 500.0)


@pytest.fixture
def ap():
    p = get_personality("ardupilot")
    params = p.load_params()
    c = Commander(p.commander_settings(params))
    p.attach(c)
    c._est = est()
    return p, c, params


def pos_msg(mask, frame=1, pos=(0, 0, 0), vel=(0, 0, 0), acc=(0, 0, 0), yaw=0.0, yaw_rate=0.0):
    return MAV.set_position_target_local_ned_encode(0, 1, 1, frame, mask, *pos, *vel, *acc, yaw, yaw_rate)


def test_identity_modes_params(ap):
    p, c, params = ap
    assert p.autopilot_type == 3 and p.custom_mode(FlightMode.OFFBOARD) == 4
    assert p.custom_mode(FlightMode.AUTO_LAND) == 9 and p.custom_mode(FlightMode.AUTO_LOITER) == 5
    assert p.mode_from_do_set_mode(1, 4, 0) == FlightMode.OFFBOARD
    assert p.mode_from_do_set_mode(1, 17, 0) is None  # BRAKE: not simulated, refused
    assert p.encode_param(10, 6) == 10.0 and p.decode_param(10.0, 6) == 10.0  # numeric cast, not bytewise
    assert "GUID_TIMEOUT" in params and "MPC_XY_P" in params  # inner-loop tuning merged from px4.yaml
    assert p.default_streams("onboard") == {} and "ATTITUDE" in p.data_stream_messages(10)
    assert c.settings.offboard_loss_timeout_s > 1e6  # no stream-loss failsafe in GUIDED


def test_position_target_rules(ap):
    p, _, _ = ap
    d = p.decode_position_target_local_ned(pos_msg(0b110111111000 & ~0, pos=(1, 2, -3)), None).setpoint
    assert isinstance(d, GuidedPosVel) and d.pos.tolist() == [1, 2, -3] and d.vel is None
    # one ignored axis ignores the whole vector: position dropped, velocity used
    d = p.decode_position_target_local_ned(pos_msg(0b110111000001, vel=(1, 0, 0)), None).setpoint
    assert isinstance(d, GuidedPosVel) and d.pos is None and d.vel.tolist() == [1, 0, 0]
    for msg in (pos_msg(0b110111111000, frame=5),  # global frame: not here
                pos_msg(0b110000111000),  # pos + acc without vel
                pos_msg(0b111000000111 & ~(1 << 9) | (1 << 9)),  # FORCE with acceleration
                pos_msg(0b110111111111),  # nothing but yaw
                pos_msg(0b110111000111, vel=(float("nan"), 0, 0))):
        assert isinstance(p.decode_position_target_local_ned(msg, None).setpoint, GuidedStop)


def test_attitude_target_rules_and_climb_rate(ap):
    p, _, params = ap
    q = [1.0, 0.0, 0.0, 0.0]
    att = lambda mask, thrust=0.5, qq=q: MAV.set_attitude_target_encode(0, 1, 1, mask, qq, 0, 0, 0, thrust)
    for m in (att(7 | 64), att(1), att(7, qq=[1.0, 0.1, 0, 0]), att(7 | 128)):
        assert isinstance(p.decode_attitude_target(m).setpoint, GuidedStop)
    d = p.decode_attitude_target(att(7, 0.75)).setpoint
    assert isinstance(d, GuidedAttitude) and d.climb_mps == pytest.approx(0.5 * 2.5)  # WPNAV_SPEED_UP 250 cm/s
    assert p.decode_attitude_target(att(7, 0.0)).setpoint.climb_mps == pytest.approx(-1.5)
    params.set("GUID_OPTIONS", 8)
    p.commander_settings(params)
    d = p.decode_attitude_target(att(7, 0.4)).setpoint
    assert d.thrust_norm == pytest.approx(0.4) and d.climb_mps is None


def test_guided_stream_one_shot_position_and_timeouts(ap):
    p, c, _ = ap
    s = c.stream
    assert isinstance(s, GuidedStream)
    s.on_setpoint(10.0, p.decode_position_target_local_ned(pos_msg(0b110111111000, pos=(5, 0, -5)), None).setpoint)
    s.alive(100.0, 1.0)
    assert s.setpoint.pos_ned_m.tolist() == [5, 0, -5]  # position targets never expire
    s.on_setpoint(100.0, p.decode_position_target_local_ned(pos_msg(0b110111000111, vel=(2, 0, 0)), None).setpoint)
    s.alive(102.9, 1.0)
    assert s.setpoint.vel_ned_mps.tolist() == [2, 0, 0]
    s.alive(103.1, 1.0)  # GUID_TIMEOUT 3 s: stop
    assert s.setpoint.vel_ned_mps.tolist() == [0, 0, 0] and s.expired
    # body offset frame: rotated by the heading and added to the current position
    c._est = est(pos=(1, 2, -5), yaw=math.pi / 2)
    s.on_setpoint(110.0, p.decode_position_target_local_ned(pos_msg(0b110111111000, frame=9, pos=(3, 0, 0)),
                                                            None).setpoint)
    assert s.setpoint.pos_ned_m == pytest.approx([1, 5, -5])
    # a refused target: hold here
    s.on_setpoint(111.0, GuidedStop("test"))
    assert s.setpoint.pos_ned_m == pytest.approx([1, 2, -5])


def test_guided_climb_rate_thrust_and_level_on_timeout(ap):
    p, c, _ = ap
    s = c.stream
    hover = c.settings.hover_thrust
    s.on_setpoint(0.0, GuidedAttitude(np.array([1.0, 0, 0, 0]), None, 0.0, None))
    s.alive(0.01, 1.0)
    sp = s.setpoint
    assert isinstance(sp, AttitudeSetpoint) and sp.thrust_norm == pytest.approx(hover, abs=0.01)
    c._est = est(vel=(0, 0, 1.0))  # sinking at 1 m/s while the demand is hold: more thrust
    s.alive(0.02, 1.0)
    assert s.setpoint.thrust_norm > hover + 0.1
    roll = 0.2
    s.on_setpoint(1.0, GuidedAttitude(np.array([math.cos(roll / 2), math.sin(roll / 2), 0, 0]), None, 0.0, None))
    s.alive(4.5, 1.0)  # 3.5 s without an update: level
    sp = s.setpoint
    assert sp.q_wxyz[1] == pytest.approx(0.0) and s.expired


def test_takeoff_rules(ap):
    p, c, _ = ap
    c._est = est(pos=(0, 0, 0))
    tko = CommandRequest(22, (0, 0, 0, 0, 0, 0, 5.0))
    assert p.handle_command(tko, c, 1.0).result == MavResult.TEMPORARILY_REJECTED  # not GUIDED
    assert p.handle_command(CommandRequest(176, (1, 4, 0, 0, 0, 0, 0)), c, 1.0).ok and c.mode == FlightMode.OFFBOARD
    assert p.handle_command(tko, c, 1.0).result == MavResult.TEMPORARILY_REJECTED  # not armed
    c.health = c.health  # healthy by default
    assert p.handle_command(CommandRequest(400, (1, 2989, 0, 0, 0, 0, 0)), c, 1.0).ok and c.armed  # force-arm
    assert p.handle_command(tko, c, 1.0).ok
    sp = c.stream.setpoint
    assert isinstance(sp, TrajectorySetpoint) and sp.pos_ned_m.tolist() == [0, 0, -5.0]  # metres above home
    bad = CommandRequest(22, (0, 0, 0, 0, 0, 0, float("nan")))
    assert p.handle_command(bad, c, 1.0).result == MavResult.DENIED


def test_boot_timeline_as_real_arducopter():
    """In simulator time: STABILIZE after boot; arming refused while the gyros settle (FAILED), then accepted in
    STABILIZE before any position; "origin set" (home) before "using GPS"; GUIDED refused with FAILED and
    "requires position" until then; LOCAL_POSITION_NED built only from then on."""
    import os

    os.environ.setdefault("JSBSIM_DEBUG", "0")
    from configs.world import load_world
    from sitl.mavlink.telemetry import local_position_ned
    from sitl.sim import Simulation

    sim = Simulation(load_world("empty"), personality="ardupilot")
    c, p = sim.commander, sim.personality
    texts: list[tuple[float, str]] = []

    def run(t_end: float) -> None:
        while sim.t_s < t_end:
            sim.run_for(0.1)
            texts.extend((sim.t_s, t) for _, t in c.pop_status_texts())

    try:
        assert c.mode == FlightMode.STABILIZED
        run(1.0)
        out = p.handle_command(CommandRequest(400, (1, 0, 0, 0, 0, 0, 0)), c, sim.t_s)
        assert out.result == MavResult.FAILED and "Gyros" in out.text and not c.armed
        run(2.0 + p.origin_delay_s)
        assert not sim.health().local_position and sim.health().global_position  # origin set, no position yet
        assert local_position_ned(sim.snapshot(), MAV) is None
        out = p.handle_command(CommandRequest(176, (1, 4, 0, 0, 0, 0, 0)), c, sim.t_s)  # GUIDED
        assert (out.result, out.text) == (MavResult.FAILED, "Mode change to GUIDED failed: requires position")
        assert p.handle_command(CommandRequest(400, (1, 0, 0, 0, 0, 0, 0)), c, sim.t_s).ok and c.armed
        assert p.handle_command(CommandRequest(400, (0, 0, 0, 0, 0, 0, 0)), c, sim.t_s).ok and not c.armed
        run(p.position_delay_s + 1.0)
        assert sim.health().local_position and local_position_ned(sim.snapshot(), MAV) is not None
        said = [t for _, t in texts]
        assert said.index("EKF3 IMU0 origin set") < said.index("EKF3 IMU0 is using GPS")
        t_gps = next(t for t, s in texts if s == "EKF3 IMU0 is using GPS")
        assert p.position_delay_s <= t_gps <= p.position_delay_s + 0.5  # after the first fix (~0.1 s)
        assert p.handle_command(CommandRequest(176, (1, 4, 0, 0, 0, 0, 0)), c, sim.t_s).ok
        assert c.mode == FlightMode.OFFBOARD  # GUIDED
    finally:
        sim.close()
