"""The ArduPilot personality's fence on the commander: FENCE_ENABLE / FENCE_TYPE choose the altitude limit, the
FENCE_RADIUS circle and the uploaded areas; inside every inclusion area as ArduPilot (FENCE_OPTIONS bit 1: any
of them); FENCE_ACTION's response once per breach."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.autopilot.commander import Commander, FlightMode
from sitl.autopilot.personality import CommandRequest, get_personality
from sitl.autopilot.types import TrajectorySetpoint
from sitl.geo import radii_of_curvature_m
from sitl.mavlink.mission import MissionItem
from tests.unit.test_commander import DT, est, fly_to

AP = get_personality("ardupilot")
HOME = (47.0, 8.0, 488.0)


def make(**params: float) -> Commander:
    store = AP.load_params()
    for k, v in params.items():
        store.set(k, v)
    c = Commander(AP.commander_settings(store))
    AP.attach(c)
    c.home_lla = HOME
    return c


def ll(n: float, e: float) -> tuple[int, int]:
    m_r, n_r = radii_of_curvature_m(HOME[0])
    return (round((HOME[0] + math.degrees(n / m_r)) * 1e7),
            round((HOME[1] + math.degrees(e / (n_r * math.cos(math.radians(HOME[0]))))) * 1e7))


def two_inclusions() -> list[MissionItem]:
    """A square n, e -20..20 and a circle of 15 m about (30, 0): both hold n 15..20 on e 0."""
    square = [(-20, -20), (20, -20), (20, 20), (-20, 20)]
    items = [MissionItem(i, 6, 5001, 0, 1, 4, 0.0, 0.0, 0.0, *ll(n, e), 0.0, 1) for i, (n, e) in enumerate(square)]
    return items + [MissionItem(4, 6, 5003, 0, 1, 15.0, 0.0, 0.0, 0.0, *ll(30.0, 0.0), 0.0, 1)]


def guided_at(c: Commander, pos) -> float:
    """Armed in GUIDED on the ground under ``pos`` (local NED m), then airborne there."""
    t = 3.0
    c.update(t, est(t, (pos[0], pos[1], -0.1)), DT)
    assert AP.handle_command(CommandRequest(176, (1, 4, 0, 0, 0, 0, 0)), c, t).ok
    assert AP.handle_command(CommandRequest(400, (1, 0, 0, 0, 0, 0, 0)), c, t).ok
    c.external_setpoint(t, TrajectorySetpoint(pos_ned_m=np.array(pos, float)))
    return fly_to(c, t, pos, steps=3)


@pytest.mark.parametrize("options, outside_at", [(0, (10.0, 0.0, -5.0)), (2, (50.0, 0.0, -5.0))])
def test_uploaded_areas_inside_all_inclusions_unless_fence_options_union(options, outside_at):
    c = make(FENCE_ENABLE=1, FENCE_ACTION=2, FENCE_OPTIONS=options)
    c.set_fence(two_inclusions())
    assert not c.outside_geofence(np.array([18.0, 0.0, -5.0]))  # in both
    assert c.outside_geofence(np.array(outside_at))  # intersection: only in the square; union: in neither
    t = guided_at(c, (18.0, 0.0, -5.0))
    assert c.mode == FlightMode.OFFBOARD and c.failsafe is None
    fly_to(c, t, outside_at, steps=3)
    assert c.mode == FlightMode.AUTO_LAND and c.failsafe == "geofence violated"  # FENCE_ACTION 2: land


def test_fence_type_and_enable_choose_what_is_enforced():
    far, high = np.array([10.0, 0.0, -5.0]), np.array([18.0, 0.0, -120.0])
    c = make(FENCE_ENABLE=0)
    c.set_fence(two_inclusions())
    assert not c.outside_geofence(far) and not c.outside_geofence(high)  # disabled
    c = make(FENCE_ENABLE=1, FENCE_TYPE=3)  # altitude and circle, not the uploaded areas
    c.set_fence(two_inclusions())
    assert not c.outside_geofence(far) and c.outside_geofence(high)  # FENCE_ALT_MAX 100 m
    assert c.outside_geofence(np.array([301.0, 0.0, -5.0]))  # FENCE_RADIUS 300 m
    c = make(FENCE_ENABLE=1, FENCE_TYPE=4)
    c.set_fence(two_inclusions())
    assert c.outside_geofence(far) and not c.outside_geofence(np.array([18.0, 0.0, -500.0]))
