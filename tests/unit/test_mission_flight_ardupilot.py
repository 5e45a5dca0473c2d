"""ArduCopter's AUTO flown by the commander with the ArduPilot personality's rules, on the ideal vehicle of
test_mission_flight: item 0 is home and never flown, the mission waits on the ground for MISSION_START, waypoints
reached within WPNAV_RADIUS (3-D) unless param2 says otherwise, a final NAV_LAND disarms on touchdown without being
reported reached, a mission ending at a waypoint holds in AUTO (COMPLETE), one ending in a return disarms; the
refusals (no mission, no takeoff first, arming in AUTO) and MISSION_CURRENT's numbering."""

from __future__ import annotations

import math

import pytest

from sitl.autopilot.commander import Commander, FlightMode, LandedState, MavResult
from sitl.autopilot.personality import (
    MISSION_MODE_IN_MISSION,
    MISSION_MODE_UNKNOWN,
    MISSION_STATE_ACTIVE,
    MISSION_STATE_COMPLETE,
    MISSION_STATE_NO_MISSION,
    MISSION_STATE_NOT_STARTED,
    CommandRequest,
    get_personality,
)
from tests.unit.test_commander import DT
from tests.unit.test_mission_flight import HOME, Ideal, at, do, fly

AP = get_personality("ardupilot")
GUIDED, AUTO = 4, 3
T0 = 3.0  # after the gyros settle (ArduPilotPersonality.GYRO_SETTLE_S)


def make(**params: float) -> tuple[Commander, list[str]]:
    store = AP.load_params()
    for k, v in params.items():
        store.set(k, v)
    events: list[str] = []
    c = Commander(AP.commander_settings(store), on_event=events.append)
    AP.attach(c)
    c.home_lla = HOME
    return c, events


def cmd(c: Commander, t: float, command: int, *p: float):
    """A COMMAND_LONG as ArduPilot's tools send it (unset params 0)."""
    out = AP.handle_command(CommandRequest(command, tuple(list(p) + [0.0] * (7 - len(p)))), c, t)
    assert out is not None
    return out


def armed_in_auto(items, **params):
    """Armed in GUIDED on the ground, then AUTO (as ArduPilot's autotest does): the mission not started yet."""
    c, events = make(**params)
    v = Ideal()
    c.update(T0, v.est(T0), DT)
    c.set_mission(items)
    assert cmd(c, T0, 176, 1, GUIDED).ok and cmd(c, T0, 400, 1).ok
    assert cmd(c, T0, 176, 1, AUTO).ok and c.mode == FlightMode.AUTO_MISSION
    return c, v, events


def home_item():
    return at((0.0, 0.0, 0.0), 0, frame=0)  # what the ground station sends as item 0: never flown


def test_waits_for_mission_start_flies_from_item_1_lands_and_disarms_without_reaching_the_land():
    wps = [(12.0, 0.0, -10.0), (12.0, 9.0, -10.0)]
    items = [home_item(), at((0.0, 0.0, -10.0), 1, cmd_id=22), at(wps[0], 2), do(3, 178, 1.0, 3.0),
             at(wps[1], 4, p2=1.0), at((12.0, 9.0, 0.0), 5, cmd_id=21)]
    c, v, events = armed_in_auto(items, LAND_ALT_LOW=300.0)
    t = T0
    for _ in range(int(1.5 / DT)):  # armed in AUTO on the ground: nothing happens before MISSION_START
        v.follow(c.update(t, v.est(t), DT, thrust_norm=0.2), DT)
        t += DT
    assert v.p[2] == 0.0 and c.armed and c.mission_seq == 1 and c.pop_mission_progress()[0] == []
    assert cmd(c, t, 300).ok  # MAV_CMD_MISSION_START
    log: list = []
    t = fly(c, v, t, lambda c: not c.armed, 200.0, log)
    reached, seq = c.pop_mission_progress()
    assert reached == [1, 2, 3, 4]  # item 0 never flown; the final NAV_LAND not reported reached (verify_land)
    assert seq == 0  # the disarm reset the mission to item 0
    assert min(s for _, _, s in log) == 1
    climb = [p for _, p, s in log if s == 1]
    assert max(math.hypot(p[0], p[1]) for p in climb) < 1e-6 and min(p[2] for p in climb) > -10.0 - 1e-6
    # item 2 (param2 0): WPNAV_RADIUS 200 cm of 3-D distance; item 4: its param2, 1 m (0.02 m: the items'
    # latitude / longitude in 1e-7 deg put the targets up to 1.1 cm off these points)
    for s_i, wp, radius in ((2, wps[0], 2.0), (4, wps[1], 1.0)):
        last = [p for _, p, s in log if s == s_i][-1]
        assert radius - 0.05 < math.dist(last, wp) <= radius + 0.02, (s_i, math.dist(last, wp))
    # DO_CHANGE_SPEED 3 m/s for the leg to item 4 (WPNAV_SPEED is 5 m/s)
    leg = [p for _, p, s in log if s == 4]
    assert max(math.hypot(*(b[:2] - a[:2])) / DT for a, b in zip(leg, leg[1:])) == pytest.approx(3.0, abs=0.05)
    # landed at the LAND item's point; disarmed by the mission on touchdown, not by DISARM_DELAY / the 2 s timer
    assert math.hypot(v.p[0] - 12.0, v.p[1] - 9.0) < 0.1 and v.p[2] == pytest.approx(0.0, abs=1e-6)
    assert any(e.startswith("disarmed (mission landed)") for e in events)
    touchdown = next(tt for tt, p, s in log if s == 5 and p[2] > -1e-6)
    assert t - touchdown < 1.5  # the land detector's 1 s, then the disarm at once
    assert c.mode == FlightMode.AUTO_MISSION  # ArduCopter stays in AUTO after the mission's disarm


def test_mission_ending_at_a_waypoint_holds_in_auto_complete_one_ending_in_a_return_disarms():
    c, v, _ = armed_in_auto([home_item(), at((0.0, 0.0, -5.0), 1, cmd_id=22), at((6.0, 0.0, -5.0), 2)],
                            WPNAV_RADIUS=50.0)
    assert cmd(c, T0, 300).ok
    t = fly(c, v, T0, lambda c: c.mission_complete, 60.0)
    assert c.pop_mission_progress()[0] == [1, 2] and c.mission_seq == 2
    for _ in range(int(3.0 / DT)):
        v.follow(c.update(t, v.est(t), DT, thrust_norm=0.5), DT)
        t += DT
    assert c.mode == FlightMode.AUTO_MISSION and c.landed_state == LandedState.IN_AIR and c.armed
    assert math.dist(v.p, (6.0, 0.0, -5.0)) < 0.05
    cur = AP.mission_current(c.mission_seq, 3, True, c.mission_complete)
    assert (cur.seq, cur.total, cur.state, cur.mode) == (2, 2, MISSION_STATE_COMPLETE, MISSION_MODE_IN_MISSION)

    c, v, events = armed_in_auto([home_item(), at((0.0, 0.0, -4.0), 1, cmd_id=22), at((6.0, 0.0, -4.0), 2),
                                  do(3, 20)], RTL_ALT=600.0, RTL_LOIT_TIME=0.0, LAND_ALT_LOW=200.0)
    assert cmd(c, T0, 300).ok
    fly(c, v, T0, lambda c: not c.armed, 120.0)
    assert c.pop_mission_progress()[0] == [1, 2, 3]  # the return is reported reached (verify_RTL), then disarm
    assert math.hypot(v.p[0], v.p[1]) < 0.5 and any("mission landed" in e for e in events)


def test_refusals_no_mission_no_takeoff_first_arming_in_auto_mission_start_params():
    c, _ = make()
    v = Ideal()
    c.update(T0, v.est(T0), DT)
    c.set_mission([home_item()])  # home alone: no mission
    out = cmd(c, T0, 176, 1, AUTO)
    assert out.result == MavResult.FAILED and c.mode == FlightMode.STABILIZED
    c.set_mission([home_item(), at((5.0, 0.0, -5.0), 1), at((0.0, 0.0, -5.0), 2, cmd_id=22)])
    assert cmd(c, T0, 176, 1, GUIDED).ok and cmd(c, T0, 400, 1).ok
    out = cmd(c, T0, 176, 1, AUTO)  # armed on the ground, item 1 is not a takeoff
    assert (out.result, out.text) == (MavResult.FAILED, "Auto: Missing Takeoff Cmd")
    assert cmd(c, T0, 300).result == MavResult.FAILED and c.mode == FlightMode.OFFBOARD  # nor by MISSION_START
    assert cmd(c, T0, 300, 1).result == MavResult.DENIED  # first item given
    # disarmed, AUTO may be entered (MISSION_START switches to it too), but arming in AUTO needs AUTO_OPTIONS 1
    assert cmd(c, T0, 400, 0).ok
    assert cmd(c, T0, 300).ok and c.mode == FlightMode.AUTO_MISSION
    out = cmd(c, T0, 400, 1)
    assert out.result == MavResult.FAILED and not c.armed
    c2, _ = make(AUTO_OPTIONS=1)
    c2.update(T0, v.est(T0), DT)
    c2.set_mission([home_item(), at((0.0, 0.0, -5.0), 1, cmd_id=22)])
    assert cmd(c2, T0, 176, 1, AUTO).ok and cmd(c2, T0, 400, 1).ok and c2.armed


def test_mission_current_numbering_leaves_home_out():
    def fields(seq, n, in_mission, complete):
        cur = AP.mission_current(seq, n, in_mission, complete)
        return cur.seq, cur.total, cur.state, cur.mode
    assert fields(0, 0, False, False) == (0, 0, MISSION_STATE_NO_MISSION, MISSION_MODE_UNKNOWN)
    assert fields(0, 1, True, False) == (0, 0, MISSION_STATE_NO_MISSION, MISSION_MODE_IN_MISSION)  # home alone
    assert fields(0, 5, False, False) == (0, 4, MISSION_STATE_NOT_STARTED, MISSION_MODE_UNKNOWN)
    assert fields(3, 5, True, False) == (3, 4, MISSION_STATE_ACTIVE, MISSION_MODE_IN_MISSION)
    px4 = get_personality("px4").mission_current(3, 5, False, False)
    assert (px4.total, px4.state, px4.mode) == (5, MISSION_STATE_NOT_STARTED, 2)  # PX4: all items, "suspended"


def test_set_current_0_flies_from_item_1():
    c, v, _ = armed_in_auto([home_item(), at((0.0, 0.0, -4.0), 1, cmd_id=22), at((5.0, 0.0, -4.0), 2)])
    assert cmd(c, T0, 300).ok
    t = fly(c, v, T0, lambda c: c.mission_seq == 2, 60.0)
    c.set_mission_seq(0)
    assert c.mission_seq == 1  # item 0 is home: the flight goes back to item 1
    fly(c, v, t, lambda c: c.mission_complete, 60.0)
    assert c.pop_mission_progress()[0] == [1, 1, 2]
    assert math.dist(v.p, (5.0, 0.0, -4.0)) <= 2.02  # item 2 reached: within WPNAV_RADIUS
