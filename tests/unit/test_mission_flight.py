"""AUTO.MISSION flown by the commander (sitl/autopilot/mission_flight.py) on an ideal vehicle that is where its
setpoint says: the inserted takeoff, waypoints reached within their acceptance radius and held for their hold
time, DO_CHANGE_SPEED, NAV_LOITER_TIME, NAV_LAND to the ground and auto-disarm, NAV_RETURN_TO_LAUNCH, the
MISSION_ITEM_REACHED / MISSION_CURRENT progress, and the refusal of an empty mission."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.autopilot.commander import FlightMode, LandedState, MavResult
from sitl.autopilot.types import EstimatedState, TrajectorySetpoint
from sitl.geo import NedFrame
from sitl.mavlink.mission import MissionItem
from tests.unit.test_commander import DT, cmd, make

HOME = (47.0, 8.0, 488.0)
FRAME = NedFrame(*HOME)
NAN = float("nan")


def at(ned, seq: int, cmd_id: int = 16, p1: float = 0.0, p2: float = 0.0, p4: float = NAN,
       frame: int = 6) -> MissionItem:
    lat, lon, alt = FRAME.ned_to_geodetic(np.asarray(ned, float))
    z = -ned[2] if frame in (3, 6) else alt
    return MissionItem(seq, frame, cmd_id, int(seq == 0), 1, p1, p2, 0.0, p4, round(lat * 1e7), round(lon * 1e7), z)


def do(seq: int, cmd_id: int, p1: float = 0.0, p2: float = 0.0) -> MissionItem:
    return MissionItem(seq, 2, cmd_id, 0, 1, p1, p2, -1.0, 0.0, 0, 0, 0.0)


class Ideal:
    """A vehicle that is where the setpoint puts it (velocity: the setpoint's, or the step's difference)."""

    def __init__(self) -> None:
        self.p = np.array([0.0, 0.0, 0.0])
        self.v = np.zeros(3)

    def est(self, t: float) -> EstimatedState:
        lat, lon, alt = FRAME.ned_to_geodetic(self.p)
        return EstimatedState(t, self.p.copy(), self.v.copy(), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3),
                              lat, lon, alt)

    def follow(self, sp, dt: float) -> None:
        if not isinstance(sp, TrajectorySetpoint):
            self.v = np.zeros(3)
            return
        new = self.p.copy()
        for i in range(3):
            if math.isfinite(sp.pos_ned_m[i]):
                new[i] = sp.pos_ned_m[i]
            elif math.isfinite(sp.vel_ned_mps[i]):
                new[i] = self.p[i] + sp.vel_ned_mps[i] * dt
        new[2] = min(new[2], 0.0)  # the ground
        self.v = (new - self.p) / dt
        self.p = new


def fly(c, v: Ideal, t: float, until, max_s: float, log=None) -> float:
    """Step commander and vehicle until ``until(c)`` (bounded by ``max_s`` of simulated time)."""
    t_end = t + max_s
    while t < t_end:
        seen, seq = v.p.copy(), c.mission_seq  # what this step's update judges the current item on
        sp = c.update(t, v.est(t), DT, thrust_norm=0.2 if v.p[2] > -0.05 else 0.5)
        v.follow(sp, DT)
        if log is not None:
            log.append((t, seen, seq))
        t += DT
        if until(c):
            return t
    raise AssertionError(f"not done within {max_s} s: mode {c.mode}, seq {c.mission_seq}, at {v.p}")


def start(items, **params):
    c, _, events = make(MIS_TAKEOFF_ALT=3.0, **params)
    c.home_lla = HOME
    v = Ideal()
    c.update(0.0, v.est(0.0), DT)
    c.set_mission(items)
    assert cmd(c, 0.0, 400, 1.0) == MavResult.ACCEPTED
    assert cmd(c, 0.0, 176, 1, 4, 4) == MavResult.ACCEPTED and c.mode == FlightMode.AUTO_MISSION
    return c, v, events


def test_empty_mission_refused_with_a_text():
    c, _, _ = make()
    c.update(0.0, Ideal().est(0.0), DT)
    assert cmd(c, 0.0, 176, 1, 4, 4) == MavResult.TEMPORARILY_REJECTED
    assert c.mode == FlightMode.AUTO_LOITER
    assert any("no valid mission" in t for _, t in c.pop_status_texts())


def test_three_waypoints_reached_within_their_radius_held_then_landed_and_disarmed():
    wps = [(10.0, 0.0, -5.0), (10.0, 10.0, -6.0), (0.0, 10.0, -5.0)]
    items = [at(wps[0], 0, p1=2.0, p2=0.5), do(1, 178, 1.0, 2.0), at(wps[1], 2, p2=1.5, p4=90.0),
             at(wps[2], 3, cmd_id=19, p1=3.0), at((0.0, 0.0, 0.0), 4, cmd_id=21)]
    c, v, events = start(items)
    log: list = []
    fly(c, v, 0.0, lambda c: not c.armed, 200.0, log)
    reached, seq = c.pop_mission_progress()
    assert reached == [0, 1, 2, 3, 4]
    # the inserted takeoff went straight up to the first waypoint's height (5 m > MIS_TAKEOFF_ALT 3 m)
    climb = [p for _, p, s in log if s == 0 and p[2] > -4.9]
    assert climb and max(math.hypot(p[0], p[1]) for p in climb) < 1e-6
    # each waypoint: reached within its radius horizontally (0.8 m vertically, PX4's NAV_MC_ALT_RAD); the item
    # moved on no later than that (the last position judged on the item is inside)
    for seq_i, wp, radius in ((0, wps[0], 0.5), (2, wps[1], 1.5), (3, wps[2], 2.0)):
        last = [p for _, p, s in log if s == seq_i][-1]
        assert math.hypot(last[0] - wp[0], last[1] - wp[1]) <= radius and abs(last[2] - wp[2]) <= 0.8, seq_i
    assert math.hypot(*([p for _, p, s in log if s == 2][-1][:2] - np.array(wps[1][:2]))) > 1.4  # not sooner
    near0 = [tt for tt, p, s in log if s == 0 and math.dist(p, wps[0]) <= 0.5]
    assert near0[-1] - near0[0] == pytest.approx(2.0, abs=0.05)
    # the loiter time counts from entering the default acceptance radius (2 m, PX4's NAV_ACC_RAD)
    near3 = [tt for tt, p, s in log if s == 3 and math.hypot(p[0] - wps[2][0], p[1] - wps[2][1]) <= 2.0]
    assert near3[-1] - near3[0] == pytest.approx(3.0, abs=0.05)
    # DO_CHANGE_SPEED 2 m/s: the leg from 0 to 1 (item 2) never faster than 2 m/s horizontally
    leg = [p for _, p, s in log if s == 2]
    speeds = [math.hypot(*(b[:2] - a[:2])) / DT for a, b in zip(leg, leg[1:])]
    assert max(speeds) == pytest.approx(2.0, abs=0.05)
    assert v.p[2] == pytest.approx(0.0, abs=1e-6) and math.hypot(v.p[0], v.p[1]) < 0.1  # landed at the point
    assert any("auto: landed" in e for e in events)
    assert seq == 0  # a mission flown to its end starts again at item 0


def test_return_to_launch_item_and_set_current():
    c, v, _ = start([at((8.0, 0.0, -4.0), 0), at((8.0, 8.0, -4.0), 1), do(2, 20)],
                    RTL_RETURN_ALT=6.0, RTL_DESCEND_ALT=3.0, RTL_LAND_DELAY=0.0)
    t = fly(c, v, 0.0, lambda c: c.mission_seq == 1, 60.0)
    c.set_mission_seq(2)  # skip the second waypoint
    t = fly(c, v, t, lambda c: not c.armed, 120.0)
    assert c.pop_mission_progress()[0] == [0, 2]
    assert math.hypot(v.p[0], v.p[1]) < 0.5 and v.p[2] == pytest.approx(0.0, abs=1e-6)


def test_mission_starting_with_a_takeoff_item_and_ending_in_hold():
    c, v, _ = start([at((0.0, 0.0, -4.0), 0, cmd_id=22, frame=3), at((5.0, 0.0, -4.0), 1)])
    t = fly(c, v, 0.0, lambda c: c._flight.finished, 60.0)
    assert c.pop_mission_progress()[0] == [0, 1]
    t_end = t + 3.0
    while t < t_end:  # finished: holds at the last waypoint, still in AUTO.MISSION
        v.follow(c.update(t, v.est(t), DT, thrust_norm=0.5), DT)
        t += DT
    assert c.mode == FlightMode.AUTO_MISSION and c.landed_state == LandedState.IN_AIR
    assert math.dist(v.p, (5.0, 0.0, -4.0)) < 0.05
