"""A pymavlink ground station flies a mission on the SITL's ArduPilot Copter personality as ArduPilot's own tools do
(MAVProxy's ``wp upload``: MISSION_COUNT, each MISSION_REQUEST_INT answered with MISSION_ITEM_INT, MISSION_ACK;
AUTO, arm, MAV_CMD_MISSION_START), scored against the simulator's truth: item 0 home and never flown, the takeoff
climbing straight up, each waypoint passed within its acceptance radius (WPNAV_RADIUS or param2), the
MISSION_ITEM_REACHED sequence (the final NAV_LAND not in it), MISSION_CURRENT's progress in the EXTENDED_STATUS
stream, the disarm on touchdown, a download answering item 0 with home, and a refused upload keeping the mission;
then an uploaded fence of two inclusion areas breached as ArduPilot judges it (inside all of them), FENCE_ACTION
land.

One SITL in this process for the module (its truth comes from a step hook), paced at up to 3x real time."""

from __future__ import annotations

import math
import os
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("JSBSIM_DEBUG", "0")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from harness.ports import free_udp_port  # noqa: E402
from sitl.geo import NedFrame  # noqa: E402
from tests.integration.test_ground_station import connect, download, drain, item_diff, recv, upload  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]
MAV = mavutil.mavlink
NAN = float("nan")
ALT_M = 10.0
# (north, east) m of the waypoints and their acceptance radius (param2 m; 0 = WPNAV_RADIUS 200 cm)
WAYPOINTS = [((18.0, 0.0), 0.0), ((18.0, 14.0), 0.0), ((0.0, 14.0), 3.0)]
WPNAV_RADIUS_M = 2.0
SPEED_MPS = 3.0  # DO_CHANGE_SPEED after the first waypoint


class Truth:
    """The vehicle's true position (local NED about home, m) sampled at 50 Hz of simulator time, from the
    simulation thread; read under a lock."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.samples: list[tuple[float, np.ndarray, bool]] = []
        self._next_t = 0.0

    def hook(self, t: float, st) -> None:
        if t >= self._next_t:
            self._next_t = t + 0.02
            with self.lock:
                self.samples.append((t, np.array(st.pos_ned_m, float), bool(st.on_ground)))

    def last(self) -> tuple[float, np.ndarray, bool]:
        with self.lock:
            return self.samples[-1]

    def since(self, t0: float) -> list[tuple[float, np.ndarray, bool]]:
        with self.lock:
            return [s for s in self.samples if s[0] >= t0]


@pytest.fixture(scope="module")
def ap():
    from configs.world import load_world
    from sitl.mavlink.link import parse_link_url
    from sitl.sim import Simulation

    port = free_udp_port()
    sim = Simulation(load_world("empty"), personality="ardupilot",
                     outs=[parse_link_url(f"udp:127.0.0.1:{port}:normal")])
    truth = Truth()
    sim.add_step_hook(truth.hook)
    stop = threading.Event()
    th = threading.Thread(target=sim.run, args=(stop,), kwargs={"speedup": 3.0}, daemon=True)
    th.start()
    m = connect(port)
    try:
        st = recv(m, "STATUSTEXT", lambda s: "is using GPS" in s.text, timeout_s=60.0)  # GUIDED / AUTO need it
        assert st is not None, "no 'EKF3 IMU0 is using GPS' within 60 s"
        yield sim, truth, m
    finally:
        m.close()
        stop.set()
        th.join(timeout=10)
        sim.close()


def mission(home: NedFrame) -> list:
    """Home (item 0, as MAVProxy's files carry it: MAV_FRAME_GLOBAL, AMSL), takeoff to 10 m, three waypoints with
    a speed change after the first, a land at the last: MISSION_ITEM_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT."""
    def ll(n: float, e: float) -> tuple[int, int]:
        lat, lon, _ = home.ned_to_geodetic(np.array([n, e, 0.0]))
        return round(lat * 1e7), round(lon * 1e7)
    (hlat, hlon), rows = ll(0.0, 0.0), []
    rows.append((0, 16, 0, 0, hlat, hlon, home.alt_m))
    rows.append((3, 22, 0, 0, hlat, hlon, ALT_M))
    for i, ((n, e), radius) in enumerate(WAYPOINTS):
        rows.append((3, 16, 0, radius, *ll(n, e), ALT_M))
        if i == 0:
            rows.append((2, 178, 1, SPEED_MPS, 0, 0, 0.0))
    rows.append((3, 21, 0, 0, *ll(*WAYPOINTS[-1][0]), 0.0))
    return [MAV.MAVLink_mission_item_int_message(1, 1, seq, fr, cmd, int(seq == 0), 1, p1, p2, 0, 0, x, y, z, 0)
            for seq, (fr, cmd, p1, p2, x, y, z) in enumerate(rows)]


def command(m, cmd: int, *params: float):
    """COMMAND_LONG (unset params 0, as ArduPilot's tools send them) -> its COMMAND_ACK."""
    drain(m)
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(1, 1, cmd, 0, *p)
    ack = recv(m, "COMMAND_ACK", lambda a: a.command == cmd)
    assert ack is not None, f"no COMMAND_ACK for {cmd}"
    return ack


def param_set(m, name: str, value: float) -> None:
    drain(m)
    m.mav.param_set_send(1, 1, name.encode(), value, MAV.MAV_PARAM_TYPE_REAL32)
    pv = recv(m, "PARAM_VALUE", lambda p: p.param_id == name)
    assert pv is not None and pv.param_value == value


def test_mission_flown_as_arducopter(ap):
    sim, truth, m = ap
    home = NedFrame(sim.home.lat_deg, sim.home.lon_deg, sim.home.alt_amsl_m)
    m.mav.request_data_stream_send(1, 1, 2, 4, 1)  # EXTENDED_STATUS (MISSION_CURRENT among it) at 4 Hz
    param_set(m, "LAND_ALT_LOW", 300.0)  # the slow final descent from 3 m, not 10 m: a shorter test
    items = mission(home)
    ack, asked = upload(m, items)
    assert ack is not None and ack.type == MAV.MAV_MISSION_ACCEPTED and asked == list(range(len(items)))
    cur = recv(m, "MISSION_CURRENT", lambda c: c.total == len(items) - 1)  # home left out of the total
    assert cur is not None and cur.mission_state == 2  # NOT_STARTED
    # AUTO while disarmed; arming there needs AUTO_OPTIONS bit 0, as ArduCopter
    assert command(m, 176, 1, 3).result == MAV.MAV_RESULT_ACCEPTED
    assert command(m, 400, 1).result == MAV.MAV_RESULT_FAILED
    param_set(m, "AUTO_OPTIONS", 1.0)
    assert command(m, 400, 1).result == MAV.MAV_RESULT_ACCEPTED
    t_armed, t_wall = truth.last()[0], time.monotonic()
    while truth.last()[0] < t_armed + 2.0:  # armed in AUTO: the mission waits on the ground for MISSION_START
        assert time.monotonic() - t_wall < 20.0, "the simulator's clock stopped"
        m.recv_match(blocking=True, timeout=0.1)
    z_rest = truth.since(t_armed)[0][1][2]  # the body's centre on its feet: 0.1 m above home's ground
    assert max(abs(p[2] - z_rest) for _, p, _ in truth.since(t_armed)) < 0.02
    assert command(m, 300).result == MAV.MAV_RESULT_ACCEPTED  # MAV_CMD_MISSION_START
    t_start = truth.last()[0]

    reached: list[tuple[int, float, np.ndarray]] = []
    currents: list[int] = []
    disarmed_t = None
    t_wall = time.monotonic()
    while time.monotonic() - t_wall < 120.0 and disarmed_t is None:
        msg = m.recv_match(type=["MISSION_ITEM_REACHED", "MISSION_CURRENT", "HEARTBEAT"], blocking=True,
                           timeout=0.2)
        if msg is None:
            continue
        t_now, p_now, _ = truth.last()
        if msg.get_type() == "MISSION_ITEM_REACHED":
            reached.append((msg.seq, t_now, p_now))
        elif msg.get_type() == "MISSION_CURRENT":
            assert msg.total == len(items) - 1
            if not currents or currents[-1] != msg.seq:
                currents.append(msg.seq)
        elif msg.get_srcComponent() == 1 and not msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED:
            disarmed_t = t_now
    assert disarmed_t is not None, f"not disarmed within 120 s; reached {[r[0] for r in reached]}"
    flight = truth.since(t_start)
    # MISSION_ITEM_REACHED: takeoff 1, waypoints 2, 4, 5 and the speed change 3; the final NAV_LAND (6) is not
    # reported (ArduCopter's verify_land disarms instead)
    assert [r[0] for r in reached] == [1, 2, 3, 4, 5]
    # MISSION_CURRENT: the navigation items in order (the speed change passes within one step), then item 0
    # after the disarm resets the mission
    assert [s for s in currents if s != 0] == [1, 2, 4, 5, 6] and currents[-1] == 0
    # the takeoff went straight up over home to ~10 m before the first waypoint
    climb = [p for t, p, _ in flight if t <= reached[0][1]]
    assert max(math.hypot(p[0], p[1]) for p in climb) < 0.5
    assert -reached[0][2][2] == pytest.approx(ALT_M, abs=1.0)
    # each waypoint passed within its acceptance radius (truth, 3-D); the item reported reached there
    wp_seq = {2: WAYPOINTS[0], 4: WAYPOINTS[1], 5: WAYPOINTS[2]}
    misses = {}
    for seq, ((n, e), radius) in wp_seq.items():
        target = np.array([n, e, -ALT_M])
        r = radius or WPNAV_RADIUS_M
        misses[seq] = min(float(np.linalg.norm(p - target)) for _, p, _ in flight)
        at_reached = next(p for s, _, p in reached if s == seq)
        assert misses[seq] <= r, (seq, misses[seq])
        assert float(np.linalg.norm(at_reached - target)) <= r + 0.5, (seq, at_reached.tolist())
    # DO_CHANGE_SPEED 3 m/s for the legs after the first waypoint (WPNAV_SPEED 5 m/s before it)
    t2, t4 = reached[1][1], next(t for s, t, _ in reached if s == 4)
    leg = [(t, p) for t, p, _ in flight if t2 + 0.5 < t < t4]
    speeds = [math.hypot(*(b[1][:2] - a[1][:2])) / (b[0] - a[0]) for a, b in zip(leg, leg[1:])]
    assert max(speeds) == pytest.approx(SPEED_MPS, abs=0.4)
    # landed at the last waypoint and disarmed on touchdown (the land detector, not DISARM_DELAY's 10 s)
    t_land, p_land, _ = next(s for s in flight if s[2] and s[0] > t4)
    n, e = WAYPOINTS[-1][0]
    assert math.hypot(p_land[0] - n, p_land[1] - e) < 1.0
    assert disarmed_t - t_land < 3.0, disarmed_t - t_land
    print(f"\nclosest approach (m) {', '.join(f'item {k}: {v:.2f}' for k, v in misses.items())}; leg speed max "
          f"{max(speeds):.2f} m/s; touchdown {math.hypot(p_land[0] - n, p_land[1] - e):.2f} m from the point, "
          f"disarmed {disarmed_t - t_land:.2f} s later; mission {disarmed_t - t_start:.1f} s of simulator time")
    # a download answers item 0 with home (MAV_FRAME_GLOBAL, AMSL) and the rest as uploaded
    got = download(m)
    assert len(got) == len(items)
    h = got[0]
    assert (h.frame, h.command, h.x, h.y) == (0, 16, round(home.lat_deg * 1e7), round(home.lon_deg * 1e7))
    assert h.z == pytest.approx(home.alt_m, abs=0.01)
    assert [item_diff(a, b) for a, b in zip(got[1:], items[1:])] == [None] * (len(items) - 1)
    # an item in a local frame is refused with UNSUPPORTED_FRAME and the flown mission is kept
    bad = list(items)
    bad[3] = MAV.MAVLink_mission_item_int_message(1, 1, 3, MAV.MAV_FRAME_LOCAL_NED, 16, 0, 1, 0, 0, 0, 0, 5, 5,
                                                  -10.0, 0)
    ack, _ = upload(m, bad)
    assert ack is not None and ack.type == MAV.MAV_MISSION_UNSUPPORTED_FRAME
    assert [item_diff(a, b) for a, b in zip(download(m)[1:], items[1:])] == [None] * (len(items) - 1)


def test_uploaded_fence_breach_lands_inside_every_inclusion_area_required(ap):
    """FENCE_ENABLE 1, FENCE_ACTION 2 (land) and a fence of two inclusion areas uploaded as
    MAV_MISSION_TYPE_FENCE, about where the vehicle stands (n0, e0): a square (n -10..40, e -10..10) and a circle
    of 15 m. A GUIDED target 25 m north is inside the square only: ArduPilot's rule (inside all inclusions)
    breaches on the way, PX4's union would not. The fence download has no home item."""
    sim, truth, m = ap
    home = NedFrame(sim.home.lat_deg, sim.home.lon_deg, sim.home.alt_amsl_m)
    n0, e0, _ = truth.last()[1]

    def ll(n: float, e: float) -> tuple[int, int]:
        lat, lon, _ = home.ned_to_geodetic(np.array([n0 + n, e0 + e, 0.0]))
        return round(lat * 1e7), round(lon * 1e7)
    square = [(-10.0, -10.0), (40.0, -10.0), (40.0, 10.0), (-10.0, 10.0)]
    fence = [MAV.MAVLink_mission_item_int_message(1, 1, i, 5, 5001, 0, 1, 4, 0, 0, 0, *ll(n, e), 0.0, 1)
             for i, (n, e) in enumerate(square)]
    fence.append(MAV.MAVLink_mission_item_int_message(1, 1, 4, 5, 5003, 0, 1, 15.0, 0, 0, 0, *ll(0.0, 0.0), 0.0, 1))
    ack, _ = upload(m, fence, mtype=1)
    assert ack is not None and ack.type == MAV.MAV_MISSION_ACCEPTED
    assert [item_diff(a, b) for a, b in zip(download(m, mtype=1), fence)] == [None] * len(fence)
    for name, value in (("FENCE_ENABLE", 1.0), ("FENCE_ACTION", 2.0), ("LAND_ALT_LOW", 300.0)):
        param_set(m, name, value)
    assert command(m, 176, 1, 4).result == MAV.MAV_RESULT_ACCEPTED  # GUIDED
    assert command(m, 400, 1).result == MAV.MAV_RESULT_ACCEPTED
    assert command(m, 22, 0, 0, 0, 0, 0, 0, 5.0).result == MAV.MAV_RESULT_ACCEPTED
    t_wall = time.monotonic()
    while -truth.last()[1][2] < 4.5:
        assert time.monotonic() - t_wall < 30.0, "no takeoff to 5 m"
        m.recv_match(blocking=True, timeout=0.1)
    m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 0b110111111000, n0 + 25.0, e0,
                                             -5.0, 0, 0, 0, 0, 0, 0, 0, 0)
    hb = recv(m, "HEARTBEAT", lambda h: h.get_srcComponent() == 1 and h.custom_mode == 9, timeout_s=30.0)
    assert hb is not None, "no LAND after the breach"
    _, p, _ = truth.last()
    out = math.hypot(p[0] - n0, p[1] - e0)
    assert 14.5 <= out < 20.0, p.tolist()  # at the circle (the estimate crossed it), well inside the square
    print(f"\nfence breach: LAND {out - 15.0:+.2f} m from the 15 m circle (truth)")
