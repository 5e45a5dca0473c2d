"""The mission microservice's state machine (sitl/mavlink/mission.py), no sockets: upload with lost and
out-of-order items, cancels and timeouts that keep the old list, each refusal with its MAV_MISSION_RESULT,
download, clear, set current, and the three lists kept apart."""

from __future__ import annotations

import math

import pytest

from sitl.mavlink import mission as m
from sitl.mavlink.mission import (
    MissionItem,
    MissionProtocol,
    SayText,
    SendAck,
    SendCount,
    SendCurrent,
    SendItem,
    SendRequest,
    float_xy,
    item_from_float,
)

GCS = (0, 255, 190)
OTHER = (1, 245, 190)
LAT, LON = 47.3977419, 8.5455939


def wp(seq: int, dn_deg: float = 0.0, cmd: int = m.NAV_WAYPOINT, frame: int = m.FRAME_GLOBAL_RELATIVE_ALT_INT,
       p1: float = 0.0, p2: float = 1.0, z: float = 10.0, mtype: int = m.MISSION, x: int | None = None,
       y: int | None = None) -> MissionItem:
    return MissionItem(seq, frame, cmd, int(seq == 0), 1, p1, p2, 0.0, math.nan,
                       round((LAT + dn_deg) * 1e7) if x is None else x, round(LON * 1e7) if y is None else y, z,
                       mtype)


def acks(out) -> list[SendAck]:
    return [o for o in out if isinstance(o, SendAck)]


def upload(p: MissionProtocol, items: list[MissionItem], mtype: int = m.MISSION, partner=GCS, t: float = 0.0):
    """Upload ``items`` answering each request; returns everything the protocol sent."""
    sent = list(p.on_count(partner, len(items), mtype, t))
    for _ in range(len(items) + 1):
        reqs = [o for o in sent if isinstance(o, SendRequest)]
        if not reqs or acks(sent):
            break
        sent += p.on_item(partner, items[reqs[-1].seq], True, t)
    return sent


def test_upload_requests_each_item_in_order_then_accepts_and_replaces():
    p = MissionProtocol()
    items = [wp(0), wp(1, 1e-4), wp(2, 2e-4)]
    out = p.on_count(GCS, 3, m.MISSION, 0.0)
    assert out == [SendRequest(GCS, 0, m.MISSION, True)]
    assert p.on_item(GCS, items[0], True, 0.1) == [SendRequest(GCS, 1, m.MISSION, True)]
    assert p.store.items(m.MISSION) == []  # nothing replaced before the last item
    assert p.on_item(GCS, items[1], True, 0.2) == [SendRequest(GCS, 2, m.MISSION, True)]
    out = p.on_item(GCS, items[2], True, 0.3)
    assert acks(out) == [SendAck(GCS, m.ACCEPTED, m.MISSION)]
    assert SendCurrent() in out
    assert p.store.items(m.MISSION) == items and not p.uploading
    assert p.deadline_s() == math.inf


def test_lost_item_is_re_requested_after_the_retry_time_then_the_upload_times_out_keeping_the_old_list():
    p = MissionProtocol(retry_s=0.5, max_retries=3)
    old = [wp(0)]
    upload(p, old)
    p.on_count(GCS, 2, m.MISSION, 10.0)
    p.on_item(GCS, wp(0, 1e-4), True, 10.0)
    assert p.deadline_s() == pytest.approx(10.5)
    assert p.tick(10.49) == []
    assert p.tick(10.5) == [SendRequest(GCS, 1, m.MISSION, True)]  # retry 1
    assert p.on_item(GCS, wp(1, 2e-4), True, 10.6)[0] == SendAck(GCS, m.ACCEPTED, m.MISSION)  # the retry answered
    # now lose every answer: 3 retries, 0.5 s apart, then cancelled
    p.on_count(GCS, 2, m.MISSION, 20.0)
    before = list(p.store.items(m.MISSION))
    sent = []
    t = 20.0
    for _ in range(10):
        t += 0.5
        sent += p.tick(t)
    assert [o for o in sent if isinstance(o, SendRequest)] == [SendRequest(GCS, 0, m.MISSION, True)] * 3
    assert acks(sent) == [SendAck(GCS, m.OPERATION_CANCELLED, m.MISSION)]
    assert any(isinstance(o, SayText) and "timed out" in o.text for o in sent)
    assert p.store.items(m.MISSION) == before and not p.uploading


def test_out_of_order_item_gets_the_expected_one_re_requested_and_a_duplicate_is_ignored():
    p = MissionProtocol()
    items = [wp(0), wp(1, 1e-4), wp(2, 2e-4)]
    p.on_count(GCS, 3, m.MISSION, 0.0)
    assert p.on_item(GCS, items[2], True, 0.0) == [SendRequest(GCS, 0, m.MISSION, True)]
    p.on_item(GCS, items[0], True, 0.0)
    assert p.on_item(GCS, items[0], True, 0.0) == []  # duplicate of a stored one
    p.on_item(GCS, items[1], True, 0.0)
    assert acks(p.on_item(GCS, items[2], True, 0.0)) == [SendAck(GCS, m.ACCEPTED, m.MISSION)]
    assert [i.seq for i in p.store.items(m.MISSION)] == [0, 1, 2]


def test_cancel_by_the_sender_keeps_the_old_list_and_a_second_partner_is_denied():
    p = MissionProtocol()
    old = [wp(0), wp(1, 1e-4)]
    upload(p, old)
    p.on_count(GCS, 3, m.MISSION, 0.0)
    p.on_item(GCS, wp(0, 5e-4), True, 0.0)
    out = p.on_count(OTHER, 1, m.MISSION, 0.0)
    assert acks(out) == [SendAck(OTHER, m.DENIED, m.MISSION)]
    assert any(isinstance(o, SayText) for o in out)
    assert p.uploading  # the first upload goes on
    assert any(isinstance(o, SayText) for o in p.on_ack(GCS, m.OPERATION_CANCELLED, m.MISSION))
    assert not p.uploading and p.store.items(m.MISSION) == old
    assert p.on_item(GCS, wp(1, 5e-4), True, 0.0) == []  # after the cancel: ignored


@pytest.mark.parametrize("item, result", [
    (wp(0, frame=10), m.UNSUPPORTED_FRAME),  # MAV_FRAME_GLOBAL_TERRAIN_ALT
    (wp(0, frame=1), m.UNSUPPORTED_FRAME),  # LOCAL_NED
    (wp(0, cmd=31), m.UNSUPPORTED),  # NAV_LOITER_TO_ALT
    (wp(0, cmd=m.RALLY_POINT), m.UNSUPPORTED),  # a rally point in the mission list
    (wp(0, x=910_000_000), m.INVALID_PARAM5_X),
    (wp(0, y=-1_800_000_001), m.INVALID_PARAM6_Y),
    (wp(0, z=math.nan), m.INVALID_PARAM7),
    (wp(0, p1=-1.0), m.INVALID_PARAM1),  # hold time
    (wp(0, p2=-0.5), m.INVALID_PARAM2),  # acceptance radius
    (wp(0, cmd=m.NAV_LOITER_TIME, p1=math.nan), m.INVALID_PARAM1),
    (MissionItem(0, m.FRAME_MISSION, m.DO_CHANGE_SPEED, 1, 1, 1.0, math.inf, -1, 0, 0, 0, 0.0), m.INVALID_PARAM2),
    (wp(0, mtype=m.FENCE), m.ERROR),  # an item of another type than the upload's
])
def test_bad_item_refused_with_its_result_and_a_text_old_list_kept(item, result):
    p = MissionProtocol()
    old = [wp(0), wp(1, 1e-4)]
    upload(p, old)
    p.on_count(GCS, 2, m.MISSION, 0.0)
    out = p.on_item(GCS, item, True, 0.0)
    assert acks(out) == [SendAck(GCS, result, m.MISSION)]
    assert [o for o in out if isinstance(o, SayText)]
    assert p.store.items(m.MISSION) == old and not p.uploading


def test_too_many_items_and_unknown_mission_type_refused():
    p = MissionProtocol(max_items={m.MISSION: 5, m.FENCE: 4, m.RALLY: 2})
    upload(p, [wp(0)])
    out = p.on_count(GCS, 6, m.MISSION, 0.0)
    assert acks(out) == [SendAck(GCS, m.NO_SPACE, m.MISSION)] and not p.uploading
    assert "at most 5" in [o for o in out if isinstance(o, SayText)][0].text
    assert acks(p.on_count(GCS, 3, m.RALLY, 0.0)) == [SendAck(GCS, m.NO_SPACE, m.RALLY)]
    assert acks(p.on_count(GCS, 1, 7, 0.0)) == [SendAck(GCS, m.UNSUPPORTED, 7)]
    assert acks(p.on_request_list(GCS, 7)) == [SendAck(GCS, m.UNSUPPORTED, 7)]
    assert len(p.store.items(m.MISSION)) == 1


def test_takeoff_and_land_may_leave_the_position_unset_a_waypoint_may_not():
    p = MissionProtocol()
    items = [wp(0, cmd=m.NAV_TAKEOFF, x=0, y=0), wp(1, 1e-4), wp(2, cmd=m.NAV_LAND, x=m.INT32_MAX, y=m.INT32_MAX,
                                                                z=math.nan)]
    assert acks(upload(p, items)) == [SendAck(GCS, m.ACCEPTED, m.MISSION)]
    p.on_count(GCS, 1, m.MISSION, 0.0)
    assert acks(p.on_item(GCS, wp(0, x=m.INT32_MAX), True, 0.0))[0].result == m.INVALID_PARAM5_X


def test_every_supported_mission_command_and_frame_is_stored():
    p = MissionProtocol()
    items = [wp(0, cmd=m.NAV_TAKEOFF, frame=m.FRAME_GLOBAL_RELATIVE_ALT),
             wp(1, 1e-4, frame=m.FRAME_GLOBAL, z=498.0),
             wp(2, 1e-4, frame=m.FRAME_GLOBAL_INT, z=498.0, p1=2.0, p2=0.5),
             MissionItem(3, m.FRAME_MISSION, m.DO_CHANGE_SPEED, 0, 1, 1.0, 3.0, -1.0, 0.0, 0, 0, 0.0),
             wp(4, 2e-4, cmd=m.NAV_LOITER_TIME, p1=5.0),
             MissionItem(5, m.FRAME_MISSION, m.NAV_RETURN_TO_LAUNCH, 0, 1, 0, 0, 0, 0, 0, 0, 0.0),
             wp(6, cmd=m.NAV_LAND)]
    assert acks(upload(p, items)) == [SendAck(GCS, m.ACCEPTED, m.MISSION)]
    assert p.store.items(m.MISSION) == items


def square(cmd: int, n: int = 4, first: int = 0, count: float | None = None) -> list[MissionItem]:
    return [MissionItem(first + i, m.FRAME_GLOBAL_INT, cmd, 0, 1, float(n if count is None else count), 0, 0, 0,
                        round((LAT + 1e-4 * (i in (1, 2))) * 1e7), round((LON + 1e-4 * (i in (2, 3))) * 1e7), 0.0,
                        m.FENCE) for i in range(n)]


def test_fence_rally_and_mission_are_stored_separately_and_download_back():
    p = MissionProtocol()
    mission = [wp(0), wp(1, 1e-4)]
    fence = (square(m.FENCE_POLYGON_INCLUSION)
             + [MissionItem(4, m.FRAME_GLOBAL_INT, m.FENCE_CIRCLE_EXCLUSION, 0, 1, 15.0, 0, 0, 0,
                            round(LAT * 1e7), round(LON * 1e7), 0.0, m.FENCE),
                MissionItem(5, m.FRAME_GLOBAL_INT, m.FENCE_RETURN_POINT, 0, 1, 0, 0, 0, 0,
                            round(LAT * 1e7), round(LON * 1e7), 5.0, m.FENCE)])
    rally = [MissionItem(0, m.FRAME_GLOBAL_RELATIVE_ALT_INT, m.RALLY_POINT, 0, 1, 0, 0, 0, 0,
                         round(LAT * 1e7), round(LON * 1e7), 20.0, m.RALLY)]
    for items, t in ((mission, m.MISSION), (fence, m.FENCE), (rally, m.RALLY)):
        assert acks(upload(p, items, t)) == [SendAck(GCS, m.ACCEPTED, t)]
    assert p.store.items(m.MISSION) == mission
    assert p.store.items(m.FENCE) == fence
    assert p.store.items(m.RALLY) == rally
    assert p.on_request_list(GCS, m.FENCE) == [SendCount(GCS, 6, m.FENCE)]
    assert p.on_request(GCS, 4, m.FENCE, True) == [SendItem(GCS, fence[4], True)]
    assert p.on_request(GCS, 0, m.RALLY, False) == [SendItem(GCS, rally[0], False)]
    out = p.on_request(GCS, 1, m.RALLY, True)
    assert acks(out) == [SendAck(GCS, m.INVALID_SEQUENCE, m.RALLY)]
    assert p.on_ack(GCS, m.ACCEPTED, m.MISSION) == []  # the download's end: nothing to do
    # clearing one type leaves the others
    out = p.on_clear_all(GCS, m.FENCE)
    assert out == [SendAck(GCS, m.ACCEPTED, m.FENCE)]
    assert p.store.items(m.FENCE) == [] and p.store.items(m.MISSION) == mission and p.store.items(m.RALLY) == rally
    assert p.on_clear_all(GCS, m.ALL_TYPES)[0] == SendAck(GCS, m.ACCEPTED, m.ALL_TYPES)
    assert all(p.store.items(t) == [] for t in (m.MISSION, m.FENCE, m.RALLY))


@pytest.mark.parametrize("fence, why", [
    (square(m.FENCE_POLYGON_INCLUSION, 4, count=5), "5 announced, 4 sent"),
    (square(m.FENCE_POLYGON_INCLUSION, 3)[:2] + square(m.FENCE_POLYGON_EXCLUSION, 3, first=2), "types mixed"),
    (square(m.FENCE_POLYGON_INCLUSION, 4)[:3] + square(m.FENCE_POLYGON_INCLUSION, 4, count=3)[3:], "counts mixed"),
])
def test_fence_polygon_with_an_inconsistent_vertex_count_is_invalid(fence, why):
    p = MissionProtocol()
    fence = [MissionItem(i, *(f.frame, f.command, f.current, f.autocontinue, f.param1, f.param2, f.param3, f.param4,
                              f.x, f.y, f.z, f.mission_type)) for i, f in enumerate(fence)]
    old = square(m.FENCE_POLYGON_EXCLUSION, 3)
    upload(p, old, m.FENCE)
    assert acks(upload(p, fence, m.FENCE)) == [SendAck(GCS, m.INVALID, m.FENCE)], why
    assert p.store.items(m.FENCE) == old


def test_fence_polygon_of_two_vertices_and_circle_of_zero_radius_refused():
    p = MissionProtocol()
    assert acks(upload(p, square(m.FENCE_POLYGON_INCLUSION, 2), m.FENCE))[0].result == m.INVALID_PARAM1
    circle = [MissionItem(0, m.FRAME_GLOBAL_INT, m.FENCE_CIRCLE_INCLUSION, 0, 1, 0.0, 0, 0, 0, 1, 1, 0.0, m.FENCE)]
    assert acks(upload(p, circle, m.FENCE))[0].result == m.INVALID_PARAM1


def test_a_fence_the_vehicle_is_outside_of_is_refused_and_the_old_one_kept():
    """The caller's ``fence_check`` says why a complete fence cannot be taken (the vehicle outside it): MISSION_ACK
    ERROR with the reason in a STATUSTEXT, the fence in force kept; a fence it passes is taken."""
    p = MissionProtocol()
    old = square(m.FENCE_POLYGON_EXCLUSION, 3)
    upload(p, old, m.FENCE)
    p.fence_check = lambda items: "the vehicle is outside it" if items[0].command == m.FENCE_POLYGON_INCLUSION \
        else None
    out = upload(p, square(m.FENCE_POLYGON_INCLUSION), m.FENCE)
    assert acks(out) == [SendAck(GCS, m.ERROR, m.FENCE)]
    assert any(isinstance(o, SayText) and "fence refused: the vehicle is outside it" in o.text for o in out)
    assert p.store.items(m.FENCE) == old and not p.uploading
    new = square(m.FENCE_POLYGON_EXCLUSION, 4)
    assert acks(upload(p, new, m.FENCE)) == [SendAck(GCS, m.ACCEPTED, m.FENCE)] and p.store.items(m.FENCE) == new


def test_count_zero_clears_and_set_current_within_range():
    p = MissionProtocol()
    upload(p, [wp(0), wp(1, 1e-4), wp(2, 2e-4)])
    ok, out = p.set_current(2)
    assert ok and out == [SendCurrent()]  # the range checked; the flight keeps the item
    ok, out = p.set_current(3)
    assert not ok and out[-1] == SendCurrent() and isinstance(out[0], SayText)
    out = p.on_count(GCS, 0, m.MISSION, 0.0)
    assert out == [SendAck(GCS, m.ACCEPTED, m.MISSION), SendCurrent()]
    assert p.store.items(m.MISSION) == []


def test_legacy_mission_item_converted_and_answered_in_kind():
    p = MissionProtocol()
    legacy = item_from_float(0, m.FRAME_GLOBAL_RELATIVE_ALT, m.NAV_WAYPOINT, 1, 1, 0.0, 2.0, 0.0, math.nan,
                             LAT, LON, 12.5)
    assert (legacy.x, legacy.y) == (round(LAT * 1e7), round(LON * 1e7))
    assert float_xy(legacy) == pytest.approx((LAT, LON), abs=1e-7)
    p.on_count(GCS, 2, m.MISSION, 0.0)
    assert p.on_item(GCS, legacy, False, 0.0) == [SendRequest(GCS, 1, m.MISSION, False)]  # MISSION_REQUEST now
    unset = item_from_float(1, m.FRAME_GLOBAL_RELATIVE_ALT, m.NAV_LAND, 0, 1, 0, 0, 0, math.nan, math.nan, math.nan,
                            0.0)
    assert unset.x == m.INT32_MAX and all(math.isnan(v) for v in float_xy(unset))
    assert acks(p.on_item(GCS, unset, False, 0.0)) == [SendAck(GCS, m.ACCEPTED, m.MISSION)]
    # a mission-frame item keeps its raw x/y
    do = item_from_float(0, m.FRAME_MISSION, m.DO_CHANGE_SPEED, 0, 1, 1, 3, -1, 0, 7.0, 0.0, 0.0)
    assert (do.x, do.y) == (7, 0) and float_xy(do) == (7.0, 0.0)


# --- ArduPilot's numbering: item 0 is home ------------------------------------------------------------------
HOME = (47.39, 8.54, 488.25)


def test_home_first_download_answers_item_0_with_home_the_rest_as_uploaded():
    p = MissionProtocol(home_first=True)
    items = [wp(0, 0.5, z=0.0), wp(1, 1e-4, cmd=m.NAV_TAKEOFF), wp(2, 2e-4)]  # item 0: whatever the sender had
    assert acks(upload(p, items)) == [SendAck(GCS, m.ACCEPTED, m.MISSION)]
    assert p.on_request_list(GCS, m.MISSION) == [SendCount(GCS, 3, m.MISSION)]
    assert p.on_request(GCS, 0, m.MISSION, True) == [SendItem(GCS, items[0], True)]  # home not known yet
    p.home_lla = HOME
    (got,) = p.on_request(GCS, 0, m.MISSION, True)
    h = got.item
    assert (h.seq, h.frame, h.command, h.x, h.y, h.z) == (0, m.FRAME_GLOBAL, m.NAV_WAYPOINT, 473900000, 85400000,
                                                         488.25)  # AMSL, as ArduPilot's home
    assert [p.on_request(GCS, s, m.MISSION, True)[0].item for s in (1, 2)] == items[1:]
    assert p.store.items(m.MISSION) == items  # stored as uploaded: the flight skips item 0
    # the other lists have no home item
    fence = [MissionItem(i, 5, 5001, 0, 1, 3, 0, 0, 0, 473900000 + i * 100, 85400000 + (i % 2) * 100, 0.0, m.FENCE)
             for i in range(3)]
    upload(p, fence, m.FENCE)
    assert p.on_request(GCS, 0, m.FENCE, True) == [SendItem(GCS, fence[0], True)]


@pytest.mark.parametrize("bad, result", [
    (wp(1, frame=1), m.UNSUPPORTED_FRAME),  # LOCAL_NED
    (wp(0, frame=1), m.UNSUPPORTED_FRAME),  # item 0 is validated like any other (ArduPilot converts it too)
    (wp(2, cmd=31), m.UNSUPPORTED),
])
def test_home_first_bad_item_refused_previous_mission_kept(bad, result):
    p = MissionProtocol(home_first=True)
    old = [wp(0), wp(1, 1e-4, cmd=m.NAV_TAKEOFF), wp(2, 2e-4)]
    upload(p, old)
    new = [wp(0), wp(1, 3e-4, cmd=m.NAV_TAKEOFF), wp(2, 4e-4)]
    new[bad.seq] = bad
    out = upload(p, new)
    assert acks(out) == [SendAck(GCS, result, m.MISSION)]
    assert p.store.items(m.MISSION) == old
    too_long = MissionProtocol(home_first=True, max_items={m.MISSION: 3, m.FENCE: 1, m.RALLY: 1})
    assert acks(too_long.on_count(GCS, 4, m.MISSION, 0.0)) == [SendAck(GCS, m.NO_SPACE, m.MISSION)]
