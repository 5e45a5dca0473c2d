"""A pymavlink ground station against the SITL: parameter protocol, mode changes in the heartbeat, command
ACKs (addressed, idempotent, refusals), REQUEST_MESSAGE, SET_MESSAGE_INTERVAL, PING, the mission protocol
(upload, download, clear, set current, refusals), bad input, signing, shutdown on SIGTERM."""

from __future__ import annotations

import math
import os
import socket
import struct
import time

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
import yaml  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from harness.sitl_process import REPO  # noqa: E402

pytestmark = pytest.mark.integration
GCS_SYS, GCS_COMP = 255, 190
NAN = float("nan")
TABLE = yaml.safe_load((REPO / "configs/autopilot/px4.yaml").read_text())["params"]
KEY = bytes(range(32))


def connect(port: int, signing_key: bytes | None = None, sysid: int = 1):
    """A ground-station link on ``port``.

    The socket gets a 4 MiB receive buffer: the SITL streams a few hundred datagrams a second to a ground station,
    and the kernel's default buffer (208 KiB, counted per datagram at ~1 KiB each) holds well under a second of
    them. A test that paused reading for a second (a sleep, a slow step on a busy machine) then lost the reply it
    was about to wait for, which arrived while the buffer was still full (``RcvbufErrors`` in /proc/net/snmp).
    """
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=GCS_SYS, source_component=GCS_COMP)
    m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    if signing_key is not None:
        m.setup_signing(signing_key, sign_outgoing=True)
    hb = m.wait_heartbeat(timeout=30)
    assert hb is not None, "no heartbeat from the SITL within 30 s"
    assert hb.get_srcSystem() == sysid and hb.get_srcComponent() == 1
    m.target_system, m.target_component = sysid, 1
    return m


def recv(m, mtype: str, pred=lambda msg: True, timeout_s: float = 3.0):
    """The first ``mtype`` message matching ``pred``, or None after ``timeout_s`` of wall time.

    The SITL answers within one loop (a few ms); 3 s of wall time leaves room for a loaded machine's scheduling.
    """
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        msg = m.recv_match(type=mtype, blocking=True, timeout=0.2)
        if msg is not None and pred(msg):
            return msg
    return None


def sim_time_s(m, timeout_s: float = 3.0) -> float:
    """The SITL's clock (SYSTEM_TIME.time_boot_ms, seconds since boot)."""
    msg = recv(m, "SYSTEM_TIME", timeout_s=timeout_s)
    assert msg is not None, "no SYSTEM_TIME from the SITL"
    return msg.time_boot_ms * 1e-3


def wait_sim(m, duration_s: float) -> None:
    """Let ``duration_s`` of simulator time pass, reading (and dropping) what arrives meanwhile, as a ground
    station does; bounded by 10x the duration in wall time plus 5 s (a SITL slowed to a tenth by a busy machine)."""
    t_end = sim_time_s(m) + duration_s
    t0 = time.monotonic()
    while time.monotonic() - t0 < 10 * duration_s + 5.0:
        msg = m.recv_match(type="SYSTEM_TIME", blocking=True, timeout=0.2)
        if msg is not None and msg.time_boot_ms * 1e-3 >= t_end:
            return
    raise AssertionError(f"the SITL's clock did not advance {duration_s} s")


def drain(m) -> None:
    """Read and drop every message already queued (bounded: a few thousand at most)."""
    for _ in range(10000):
        if m.recv_match(blocking=False) is None:
            return


def gather(m, types: list[str], duration_s: float = 1.0) -> list:
    out = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < duration_s:
        msg = m.recv_match(type=types, blocking=True, timeout=0.1)
        if msg is not None:
            out.append(msg)
    return out


def wait_msg(m, mtype: str, pred, timeout_s: float, setpoint: tuple[float, float, float] | None = None,
             send=None):
    """Wait for a message; meanwhile stream a position setpoint (or call ``send()``) at 20 Hz wall."""
    if setpoint is not None:
        def send() -> None:
            m.mav.set_position_target_local_ned_send(0, m.target_system, 1, 1, 2552, *setpoint,
                                                     0, 0, 0, 0, 0, 0, 0, 0)
    t0 = time.monotonic()
    next_sp = 0.0
    while time.monotonic() - t0 < timeout_s:
        if send is not None and time.monotonic() >= next_sp:
            next_sp = time.monotonic() + 0.05
            send()
        msg = m.recv_match(type=mtype, blocking=True, timeout=0.02)
        if msg is not None and pred(msg):
            return msg
    return None


def command(m, cmd: int, *params: float, confirmation: int = 0):
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(m.target_system, 1, cmd, confirmation, *p)
    return recv(m, "COMMAND_ACK", lambda a: a.command == cmd)


def bytewise(v: float) -> int:
    return struct.unpack("<i", struct.pack("<f", v))[0]


@pytest.fixture(scope="module")
def sitl(module_sitl_factory):
    return module_sitl_factory(speedup=1.0)


@pytest.fixture(scope="module")
def gcs(sitl):
    m = connect(sitl.port)
    yield m
    m.close()


def test_full_parameter_list(gcs):
    gcs.mav.param_request_list_send(1, 1)
    got: dict[int, object] = {}
    t0 = time.monotonic()
    while time.monotonic() - t0 < 10.0:
        msg = recv(gcs, "PARAM_VALUE", timeout_s=0.5)
        if msg is None:
            continue
        got[msg.param_index] = msg
        if len(got) == msg.param_count:
            break
    assert len(got) == len(TABLE)
    assert sorted(got) == list(range(len(TABLE)))
    names = {m.param_id: m for m in got.values()}
    assert set(names) == set(TABLE)
    for name, spec in TABLE.items():
        msg = names[name]
        if spec["type"] == "INT32":
            assert msg.param_type == 6 and bytewise(msg.param_value) == int(spec["default"]), name
        else:
            assert msg.param_type == 9 and msg.param_value == pytest.approx(spec["default"], rel=1e-6), name
    assert names["MIS_TAKEOFF_ALT"].param_value == pytest.approx(2.5)


def test_param_set_and_read_back(gcs):
    gcs.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 4.25, 9)
    v = recv(gcs, "PARAM_VALUE", lambda p: p.param_id == "MIS_TAKEOFF_ALT")
    assert v is not None and v.param_value == pytest.approx(4.25) and v.param_type == 9
    gcs.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
    v = recv(gcs, "PARAM_VALUE", lambda p: p.param_id == "MIS_TAKEOFF_ALT")
    assert v.param_value == pytest.approx(4.25)
    # INT32, PX4 bytewise, as MAVSDK sends it
    wire = struct.unpack("<f", struct.pack("<i", 4))[0]
    gcs.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", wire, 6)
    v = recv(gcs, "PARAM_VALUE", lambda p: p.param_id == "COM_OBL_RC_ACT")
    assert v.param_type == 6 and bytewise(v.param_value) == 4
    # by index
    idx = list(TABLE).index("COM_OBL_RC_ACT")
    gcs.mav.param_request_read_send(1, 1, b"", idx)
    v = recv(gcs, "PARAM_VALUE", lambda p: p.param_index == idx)
    assert v.param_id == "COM_OBL_RC_ACT" and bytewise(v.param_value) == 4
    # out of range: refused, the unchanged value comes back, with a STATUSTEXT
    gcs.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 500.0, 9)
    got = gather(gcs, ["PARAM_VALUE", "STATUSTEXT"])
    values = [g.param_value for g in got if g.get_type() == "PARAM_VALUE" and g.param_id == "MIS_TAKEOFF_ALT"]
    assert values and all(v == pytest.approx(4.25) for v in values)
    assert any(g.get_type() == "STATUSTEXT" and "refused" in g.text for g in got)
    # NaN: refused too
    gcs.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", NAN, 9)
    v = recv(gcs, "PARAM_VALUE", lambda p: p.param_id == "MIS_TAKEOFF_ALT")
    assert v.param_value == pytest.approx(4.25)


def test_unknown_parameter_gets_param_error_at_once(gcs):
    """As PX4: a read or write of a parameter the autopilot does not have is answered with PARAM_ERROR
    (DOES_NOT_EXIST) to the sender, so a client does not retry until it times out; nothing is created."""
    for name in (b"SYS_FAILURE_EN", b"NOT_A_PARAM", "N\u00e4me".encode(), b"P" * 16):  # 16: no terminator
        gcs.mav.param_set_send(1, 1, name, 1.0, 6)
        err = recv(gcs, "PARAM_ERROR", timeout_s=1.0)
        assert err is not None and err.error == 1 and err.param_index == -1, name
        assert (err.target_system, err.target_component) == (GCS_SYS, GCS_COMP)
        assert err.param_id.startswith(name[:1].decode())
    assert err.param_id == "P" * 16
    gcs.mav.param_request_read_send(1, 1, b"SYS_FAILURE_EN", -1)
    err = recv(gcs, "PARAM_ERROR", timeout_s=1.0)
    assert err is not None and err.error == 1 and err.param_id == "SYS_FAILURE_EN"
    gcs.mav.param_request_read_send(1, 1, b"", 10000)  # index past the end
    err = recv(gcs, "PARAM_ERROR", timeout_s=1.0)
    assert err is not None and err.error == 1 and err.param_index == 10000
    # the table is unchanged: the next full list has the same count
    gcs.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
    v = recv(gcs, "PARAM_VALUE", lambda p: p.param_id == "MIS_TAKEOFF_ALT")
    assert v is not None and v.param_count == len(TABLE)


def test_setpoints_while_disarmed_on_the_ground_move_nothing(gcs):
    """PX4 takes setpoints in any mode, but a disarmed vehicle does not arm or lift off for them: after a second
    of a 5 m climb setpoint it is still disarmed, in Hold, on the ground."""
    assert wait_msg(gcs, "HEARTBEAT", lambda h: False, 1.0, setpoint=(0.0, 0.0, -5.0)) is None
    hb = recv(gcs, "HEARTBEAT", lambda h: h.get_srcComponent() == 1)
    assert hb is not None and not hb.base_mode & 128 and hb.custom_mode == 50593792  # disarmed, AUTO.LOITER
    pos = recv(gcs, "LOCAL_POSITION_NED")
    assert pos is not None and abs(pos.z) < 0.3 and abs(pos.vz) < 0.2
    wait_sim(gcs, 1.0)  # the stream goes stale (0.5 s) before the next test asks for OFFBOARD without one


def heartbeat_mode(m, custom_mode: int, timeout_s: float = 3.0):
    return recv(m, "HEARTBEAT", lambda h: h.get_srcComponent() == 1 and h.custom_mode == custom_mode, timeout_s)


def test_mode_changes_show_in_heartbeat(gcs):
    ack = command(gcs, 176, 1, 3, 0)  # POSCTL
    assert ack.result == 0 and ack.target_system == GCS_SYS and ack.target_component == GCS_COMP
    hb = heartbeat_mode(gcs, 196608)
    assert hb is not None and hb.base_mode & 1 and hb.autopilot == 12 and hb.type == 2
    assert mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) == "POSCTL"
    ack = command(gcs, 176, 1, 4, 6)  # AUTO.LAND
    assert ack.result == 0 and heartbeat_mode(gcs, 100925440) is not None
    gcs.mav.set_mode_send(1, 1, 50593792)  # SET_MODE message: AUTO.LOITER, acknowledged as DO_SET_MODE (PX4)
    ack = recv(gcs, "COMMAND_ACK", lambda a: a.command == 176)
    assert ack is not None and ack.result == 0 and ack.target_system == GCS_SYS and ack.target_component == GCS_COMP
    assert heartbeat_mode(gcs, 50593792) is not None
    gcs.mav.set_mode_send(1, 1, 393216)  # SET_MODE OFFBOARD without a stream: refused, and the ACK says so
    ack = recv(gcs, "COMMAND_ACK", lambda a: a.command == 176)
    assert ack is not None and ack.result == 1
    # OFFBOARD without a setpoint stream: refused, heartbeat unchanged, STATUSTEXT says why
    ack = command(gcs, 176, 1, 6, 0)
    assert ack.result == 1  # TEMPORARILY_REJECTED
    assert recv(gcs, "STATUSTEXT", lambda s: "Offboard" in s.text) is not None
    hb = recv(gcs, "HEARTBEAT", lambda h: h.get_srcComponent() == 1)
    assert hb.custom_mode == 50593792
    # with a stream running the switch is accepted (the stream goes on until the heartbeat shows it)
    sp = (0.0, 0.0, -2.0)
    wait_msg(gcs, "HEARTBEAT", lambda h: False, 0.3, setpoint=sp)
    gcs.mav.command_long_send(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
    assert wait_msg(gcs, "COMMAND_ACK", lambda a: a.command == 176, 3.0, setpoint=sp).result == 0
    assert wait_msg(gcs, "HEARTBEAT", lambda h: h.custom_mode == 393216, 3.0, setpoint=sp) is not None
    # stream stops -> COM_OF_LOSS_T later a failsafe (disarmed: back to hold)
    assert heartbeat_mode(gcs, 50593792, timeout_s=5.0) is not None
    command(gcs, 176, 1, 4, 3)


def test_command_acks_refusals_and_retransmission(gcs):
    ack = command(gcs, 22, *([NAN] * 7))  # takeoff while disarmed
    assert ack.result == 1 and ack.target_system == GCS_SYS
    ack = command(gcs, 400, 7.0)  # arm with a nonsense param1
    assert ack.result == 2  # DENIED
    ack = command(gcs, 31999, 1.0)  # unknown command
    assert ack.result == 3  # UNSUPPORTED
    # a retransmission (same frame twice) gets the same ACK each time and runs once
    a1 = command(gcs, 176, 1, 3, 0)
    a2 = command(gcs, 176, 1, 3, 0)
    assert a1.result == a2.result == 0
    # commands for another system are not ours: no ACK
    gcs.mav.command_long_send(42, 1, 176, 0, 1, 4, 3, 0, 0, 0, 0)
    assert recv(gcs, "COMMAND_ACK", lambda a: a.command == 176, timeout_s=1.0) is None
    command(gcs, 176, 1, 4, 3)


def test_request_message_autopilot_version_and_home(gcs):
    ack = command(gcs, 512, 148)
    assert ack.result == 0
    v = recv(gcs, "AUTOPILOT_VERSION")
    assert v is not None
    assert v.capabilities & 8192 and v.capabilities & 16 and v.capabilities & 8  # MAVLINK2, BYTEWISE, CMD_INT
    assert v.capabilities & 64 and v.capabilities & 128  # SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED
    assert v.flight_sw_version >> 24 == 1
    ack = command(gcs, 520, 1)  # legacy request
    assert ack.result == 0 and recv(gcs, "AUTOPILOT_VERSION") is not None
    ack = command(gcs, 512, 242)
    home = recv(gcs, "HOME_POSITION")
    world = yaml.safe_load((REPO / "configs/worlds/empty.yaml").read_text())["home"]
    assert home.latitude == round(world["lat_deg"] * 1e7) and home.longitude == round(world["lon_deg"] * 1e7)
    assert home.altitude == round(world["alt_amsl_m"] * 1e3)
    assert command(gcs, 512, 12345).result == 3


def test_repeated_requests_are_all_answered(gcs):
    """MAVSDK asks for AUTOPILOT_VERSION twice from two plugins; each request gets its ACK and its message, as
    PX4 answers them (the duplicate filter guards only commands with side effects)."""
    drain(gcs)  # what is queued now is older than both requests
    for _ in range(2):
        gcs.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
        time.sleep(0.05)  # the second request 50 ms after the first: well inside the 1.5 s duplicate window
    got = gather(gcs, ["AUTOPILOT_VERSION", "COMMAND_ACK"], duration_s=1.5)
    assert sum(1 for g in got if g.get_type() == "AUTOPILOT_VERSION") == 2
    assert [g.result for g in got if g.get_type() == "COMMAND_ACK" and g.command == 512] == [0, 0]
    # SET_MESSAGE_INTERVAL repeated: acknowledged and applied each time
    assert command(gcs, 511, 30, 500000).result == 0
    assert command(gcs, 511, 30, 500000).result == 0
    assert command(gcs, 511, 30, 0).result == 0


def test_set_message_interval(gcs):
    def rate(mtype: str, window_s: float = 2.0) -> float:
        stamps = []
        t0 = time.monotonic()
        while time.monotonic() - t0 < window_s:
            m = gcs.recv_match(type=mtype, blocking=True, timeout=0.2)
            if m is not None:
                stamps.append(m.time_boot_ms)
        if len(stamps) < 2:
            return 0.0
        return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-3)  # per second of simulator time

    assert command(gcs, 511, 30, 200000).result == 0  # ATTITUDE at 5 Hz
    gcs.recv_match(type="ATTITUDE", blocking=True, timeout=0.5)
    assert rate("ATTITUDE") == pytest.approx(5.0, rel=0.15)
    assert command(gcs, 511, 30, -1).result == 0  # stop
    time.sleep(0.3)
    while gcs.recv_match(type="ATTITUDE", blocking=False) is not None:
        pass
    assert recv(gcs, "ATTITUDE", timeout_s=1.0) is None
    assert command(gcs, 511, 30, 0).result == 0  # back to the default (50 Hz on the onboard profile)
    gcs.recv_match(type="ATTITUDE", blocking=True, timeout=0.5)
    assert rate("ATTITUDE") == pytest.approx(50.0, rel=0.15)
    assert command(gcs, 511, 99999, 1000).result == 3


def test_log_protocol_with_no_logs_answers_at_once(gcs):
    """LOG_REQUEST_LIST: one LOG_ENTRY with num_logs 0 (PX4 with an empty log directory); LOG_REQUEST_DATA: the
    end of the log (LOG_DATA, count 0) at the offset asked; LOG_REQUEST_END: nothing to answer."""
    gcs.mav.log_request_list_send(1, 1, 0, 0xFFFF)
    entry = recv(gcs, "LOG_ENTRY")
    assert entry is not None and entry.num_logs == 0 and entry.last_log_num == 0 and entry.size == 0
    gcs.mav.log_request_data_send(1, 1, 0, 512, 90)
    data = recv(gcs, "LOG_DATA")
    assert data is not None and data.id == 0 and data.ofs == 512 and data.count == 0
    gcs.mav.log_request_end_send(1, 1)
    assert recv(gcs, "LOG_ENTRY", timeout_s=0.5) is None


def test_ping_echo(gcs):
    gcs.mav.ping_send(123456789, 77, 0, 0)
    p = recv(gcs, "PING", lambda p: p.seq == 77)
    assert p is not None and p.time_usec == 123456789
    assert p.target_system == GCS_SYS and p.target_component == GCS_COMP


def test_global_int_setpoints_are_proof_of_life(gcs):
    world = yaml.safe_load((REPO / "configs/worlds/empty.yaml").read_text())["home"]
    lat, lon = round(world["lat_deg"] * 1e7), round(world["lon_deg"] * 1e7)

    def send() -> None:
        gcs.mav.set_position_target_global_int_send(0, 1, 1, 6, 2552, lat, lon, 3.0, 0, 0, 0, 0, 0, 0, 0, 0)

    wait_msg(gcs, "HEARTBEAT", lambda h: False, 0.3, send=send)
    gcs.mav.command_long_send(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
    assert wait_msg(gcs, "COMMAND_ACK", lambda a: a.command == 176, 3.0, send=send).result == 0
    assert wait_msg(gcs, "HEARTBEAT", lambda h: h.custom_mode == 393216, 3.0, send=send) is not None
    assert command(gcs, 176, 1, 4, 3).result == 0


def test_timesync_answers_with_simulator_time(gcs):
    hb_t = recv(gcs, "SYSTEM_TIME").time_boot_ms * 1e-3
    gcs.mav.timesync_send(0, 987654321)
    ts = recv(gcs, "TIMESYNC", lambda x: x.ts1 == 987654321)
    assert ts is not None and ts.tc1 > 0
    assert ts.tc1 * 1e-9 == pytest.approx(hb_t, abs=2.0)  # simulator clock, not the wall clock


# --- mission protocol -------------------------------------------------------------------------------------
LAT0, LON0 = 47.3977419, 8.5455939


def mission_items(mtype: int = 0) -> list:
    """A takeoff, two waypoints (hold 2 s, acceptance 0.8 m), a speed change, a land: as a ground station builds
    them (MISSION_ITEM_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT; the speed in MAV_FRAME_MISSION)."""
    mav = mavutil.mavlink
    lat, lon = round(LAT0 * 1e7), round(LON0 * 1e7)
    rows = [(6, 22, 0, 0, 0, NAN, lat, lon, 10.0), (6, 16, 2.0, 0.8, 0, NAN, lat + 900, lon, 10.0),
            (2, 178, 1, 3.0, -1, 0, 0, 0, 0.0), (6, 16, 0, 0.8, 0, 90.0, lat + 900, lon + 1300, 12.5),
            (6, 21, 0, 0, 0, NAN, lat, lon, 0.0)]
    return [mav.MAVLink_mission_item_int_message(1, 1, seq, fr, cmd, int(seq == 0), 1, p1, p2, p3, p4, x, y, z,
                                                 mtype)
            for seq, (fr, cmd, p1, p2, p3, p4, x, y, z) in enumerate(rows)]


def fence_items() -> list:
    """A 4-vertex inclusion polygon (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, param1 = vertex count)."""
    mav = mavutil.mavlink
    lat, lon = round(LAT0 * 1e7), round(LON0 * 1e7)
    corners = [(-2000, -3000), (2000, -3000), (2000, 3000), (-2000, 3000)]
    return [mav.MAVLink_mission_item_int_message(1, 1, i, 5, 5001, 0, 1, 4, 0, 0, 0, lat + dn, lon + de, 0.0, 1)
            for i, (dn, de) in enumerate(corners)]


def upload(m, items: list, mtype: int = 0, skip_first_request: bool = False, timeout_s: float = 10.0):
    """Upload ``items`` as a ground station does: MISSION_COUNT, then each MISSION_REQUEST(_INT) answered.
    Returns (the MISSION_ACK or None, the seqs requested in order)."""
    drain(m)
    m.mav.mission_count_send(1, 1, len(items), mtype)
    asked: list[int] = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        msg = m.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True,
                           timeout=0.2)
        if msg is None or msg.mission_type != mtype:
            continue
        if msg.get_type() == "MISSION_ACK":
            return msg, asked
        asked.append(msg.seq)
        if skip_first_request and len(asked) == 1:
            continue  # "lost": the autopilot must ask again
        m.mav.send(items[msg.seq])
    return None, asked


def download(m, mtype: int = 0, timeout_s: float = 10.0) -> list:
    """MISSION_REQUEST_LIST, MISSION_COUNT, one MISSION_REQUEST_INT per item, then our MISSION_ACK."""
    drain(m)
    m.mav.mission_request_list_send(1, 1, mtype)
    count = recv(m, "MISSION_COUNT", lambda c: c.mission_type == mtype)
    assert count is not None, "no MISSION_COUNT"
    got = []
    for seq in range(count.count):
        m.mav.mission_request_int_send(1, 1, seq, mtype)
        item = recv(m, "MISSION_ITEM_INT", lambda i, s=seq: i.seq == s and i.mission_type == mtype,
                    timeout_s=timeout_s)
        assert item is not None, f"item {seq} not sent"
        got.append(item)
    m.mav.mission_ack_send(1, 1, 0, mtype)
    return got


FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4", "x", "y",
          "z", "mission_type")


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def item_diff(a, b) -> str | None:
    """The first field in which two MISSION_ITEM_INTs differ (floats as the wire's float32; NaN == NaN)."""
    for f in FIELDS:
        va, vb = getattr(a, f), getattr(b, f)
        if isinstance(va, float) or isinstance(vb, float):
            if not (math.isnan(va) and math.isnan(vb)) and f32(va) != f32(vb):
                return f"{f}: {va!r} != {vb!r}"
        elif va != vb:
            return f"{f}: {va!r} != {vb!r}"
    return None


def clear(m, mtype: int) -> None:
    drain(m)
    m.mav.mission_clear_all_send(1, 1, mtype)
    ack = recv(m, "MISSION_ACK", lambda a: a.mission_type == mtype)
    assert ack is not None and ack.type == 0


def test_mission_upload_download_field_by_field_and_clear(gcs):
    clear(gcs, 255)
    items = mission_items()
    ack, asked = upload(gcs, items)
    assert ack is not None and ack.type == 0 and (ack.target_system, ack.target_component) == (GCS_SYS, GCS_COMP)
    assert asked == [0, 1, 2, 3, 4]
    cur = recv(gcs, "MISSION_CURRENT", lambda c: c.total == 5)  # streamed (1 Hz) with the new count
    assert cur is not None and cur.seq == 0 and cur.mission_state == 2  # NOT_STARTED
    got = download(gcs)
    assert len(got) == 5
    for sent, back in zip(items, got):
        assert item_diff(sent, back) is None, (sent.seq, item_diff(sent, back))
    # legacy MISSION_REQUEST: MISSION_ITEM with lat/lon in degrees
    gcs.mav.mission_request_send(1, 1, 3, 0)
    legacy = recv(gcs, "MISSION_ITEM", lambda i: i.seq == 3)
    assert legacy is not None and legacy.command == 16
    assert legacy.x == pytest.approx((round(LAT0 * 1e7) + 900) * 1e-7, abs=5e-6)  # float32: 4e-6 deg steps
    assert legacy.y == pytest.approx((round(LON0 * 1e7) + 1300) * 1e-7, abs=1e-6)
    assert legacy.z == pytest.approx(12.5)
    # set current: MISSION_SET_CURRENT and MAV_CMD_DO_SET_MISSION_CURRENT, then REQUEST_MESSAGE(MISSION_CURRENT)
    gcs.mav.mission_set_current_send(1, 1, 3)
    assert recv(gcs, "MISSION_CURRENT", lambda c: c.seq == 3 and c.total == 5) is not None
    assert command(gcs, 224, 1).result == 0
    assert recv(gcs, "MISSION_CURRENT", lambda c: c.seq == 1) is not None
    assert command(gcs, 224, 9).result == 2  # no item 9: DENIED
    assert command(gcs, 512, 42).result == 0
    assert recv(gcs, "MISSION_CURRENT", lambda c: c.seq == 1 and c.total == 5) is not None
    # the fence is a list of its own
    ack, _ = upload(gcs, fence_items(), mtype=1)
    assert ack is not None and ack.type == 0 and ack.mission_type == 1
    assert [(i.command, i.param1) for i in download(gcs, 1)] == [(5001, 4.0)] * 4
    assert len(download(gcs, 0)) == 5
    clear(gcs, 0)
    assert download(gcs, 0) == [] and len(download(gcs, 1)) == 4
    assert recv(gcs, "MISSION_CURRENT", lambda c: c.total == 0) is not None
    clear(gcs, 1)
    assert download(gcs, 1) == []


def test_mission_upload_lost_request_is_repeated(gcs):
    clear(gcs, 0)
    ack, asked = upload(gcs, mission_items()[:2], skip_first_request=True)
    assert ack is not None and ack.type == 0
    assert asked == [0, 0, 1]  # seq 0 asked again after the retry time (0.5 s)
    assert len(download(gcs)) == 2


def test_mission_upload_refusals_keep_the_previous_list(gcs):
    clear(gcs, 0)
    good = mission_items()
    assert upload(gcs, good)[0].type == 0
    mav = mavutil.mavlink
    lat, lon = round(LAT0 * 1e7), round(LON0 * 1e7)
    bad = [
        (mav.MAVLink_mission_item_int_message(1, 1, 0, 10, 16, 1, 1, 0, 1, 0, NAN, lat, lon, 10.0, 0), 2, "frame"),
        (mav.MAVLink_mission_item_int_message(1, 1, 0, 6, 31, 1, 1, 0, 1, 0, NAN, lat, lon, 10.0, 0), 3, "command"),
        (mav.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 1, 1, 0, 1, 0, NAN, 950_000_000, lon, 10.0, 0), 10,
         "latitude"),
        (mav.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 1, 1, -3, 1, 0, NAN, lat, lon, 10.0, 0), 6, "hold"),
    ]
    for item, result, word in bad:
        drain(gcs)
        ack, _ = upload(gcs, [item])
        assert ack is not None and ack.type == result, word
        assert recv(gcs, "STATUSTEXT", lambda s, w=word: w in s.text) is not None, word
    # too many items: MAV_MISSION_NO_SPACE at once
    gcs.mav.mission_count_send(1, 1, 1000, 0)  # the SITL holds 500
    ack = recv(gcs, "MISSION_ACK", lambda a: a.mission_type == 0)
    assert ack is not None and ack.type == 4
    # a polygon announcing 5 vertices with 4 sent: MAV_MISSION_INVALID, no fence stored
    clear(gcs, 1)
    wrong = [mav.MAVLink_mission_item_int_message(1, 1, i.seq, i.frame, i.command, 0, 1, 5, 0, 0, 0, i.x, i.y, 0.0,
                                                  1) for i in fence_items()]
    assert upload(gcs, wrong, mtype=1)[0].type == 5
    assert download(gcs, 1) == []
    # a fence the vehicle is outside of (an inclusion square 1 km north): MAV_MISSION_ERROR, the fence in force kept
    assert upload(gcs, fence_items(), mtype=1)[0].type == 0
    drain(gcs)
    far = [mav.MAVLink_mission_item_int_message(1, 1, i.seq, i.frame, i.command, 0, 1, 4, 0, 0, 0, i.x + 90_000, i.y,
                                                0.0, 1) for i in fence_items()]
    assert upload(gcs, far, mtype=1)[0].type == 1
    assert recv(gcs, "STATUSTEXT", lambda s: "fence refused: the vehicle is outside it" in s.text) is not None
    assert [i.x for i in download(gcs, 1)] == [i.x for i in fence_items()]
    clear(gcs, 1)
    # an upload from a second ground station while one is running: DENIED; the first completes
    drain(gcs)
    gcs.mav.mission_count_send(1, 1, 2, 0)
    assert recv(gcs, "MISSION_REQUEST_INT", lambda r: r.seq == 0) is not None
    gcs.mav.srcSystem = 254
    try:
        gcs.mav.mission_count_send(1, 1, 1, 0)
        ack = recv(gcs, "MISSION_ACK", lambda a: a.target_system == 254)
    finally:
        gcs.mav.srcSystem = GCS_SYS
    assert ack is not None and ack.type == 14
    gcs.mav.mission_ack_send(1, 1, 15, 0)  # the first one cancels its own
    got = download(gcs)
    assert len(got) == len(good) and all(item_diff(a, b) is None for a, b in zip(good, got))


def test_bad_input_never_crashes(sitl, gcs):
    """Garbage, truncated and corrupted frames, unknown ids, NaN/absurd setpoints: ignored or refused."""
    wait_sim(gcs, 1.0)  # valid setpoints of earlier tests are older than the 0.5 s freshness rule by now
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = next(iter(gcs.clients))  # where the SITL's frames come from
    good = gcs.mav.command_long_encode(1, 1, 176, 0, 1, 3, 0, 0, 0, 0, 0).pack(gcs.mav)
    frames = [b"\x00" * 50, os.urandom(300), good[:7], good[:-2] + b"\x00\x00",  # bad CRC
              b"\xfd\x09\x00\x00\x00\xff\xbe\x39\x30\x00" + b"\x01" * 11,  # unknown message id 12345
              b"\xfd\xff" + os.urandom(40)]
    for f in frames * 5:
        raw.sendto(f, addr)
    raw.close()
    # NaN and absurd offboard setpoints are refused with a STATUSTEXT
    gcs.mav.set_position_target_local_ned_send(0, 1, 1, 1, 2552, NAN, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0)
    assert recv(gcs, "STATUSTEXT", lambda s: "Offboard" in s.text and "non-finite" in s.text) is not None
    gcs.mav.set_position_target_local_ned_send(0, 1, 1, 1, 2552, 1e7, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0)
    assert recv(gcs, "STATUSTEXT", lambda s: "Offboard" in s.text and "position" in s.text) is not None
    gcs.mav.set_attitude_target_send(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 7.5)
    assert recv(gcs, "STATUSTEXT", lambda s: "thrust" in s.text) is not None
    # only refused setpoints arrived: OFFBOARD stays unavailable
    assert command(gcs, 176, 1, 6, 0).result == 1
    # still alive and answering
    assert sitl.proc.poll() is None
    assert command(gcs, 176, 1, 4, 3).result == 0
    assert recv(gcs, "HEARTBEAT") is not None


def test_signing(sitl_factory):
    s = sitl_factory("--signing-key", KEY.hex(), name="signed")
    m = connect(s.port, signing_key=KEY)
    try:
        hb = recv(m, "HEARTBEAT")
        assert hb._signed and m.mav.signing.goodsig_count > 0  # the SITL signs what it sends
        assert command(m, 176, 1, 3, 0).result == 0  # signed command
        m.mav.signing.sign_outgoing = False
        assert command(m, 176, 1, 4, 3).result == 0  # unsigned accepted by default
        m.mav.signing.sign_outgoing = True
        m.mav.signing.secret_key = bytes(32)  # wrong key: dropped, no ACK
        m.mav.command_long_send(1, 1, 176, 0, 1, 3, 0, 0, 0, 0, 0)
        assert recv(m, "COMMAND_ACK", lambda a: a.command == 176, timeout_s=1.5) is None
    finally:
        m.close()
    s2 = sitl_factory("--signing-key", KEY.hex(), "--require-signing", name="strict")
    m = connect(s2.port, signing_key=KEY)
    try:
        assert command(m, 176, 1, 3, 0).result == 0
        m.mav.signing.sign_outgoing = False
        m.mav.command_long_send(1, 1, 176, 0, 1, 4, 3, 0, 0, 0, 0)
        assert recv(m, "COMMAND_ACK", lambda a: a.command == 176, timeout_s=1.5) is None
    finally:
        m.close()


def test_sigterm_exits_within_2_s(sitl_factory):
    s = sitl_factory(name="term")
    m = connect(s.port)
    m.close()
    took = s.stop()
    assert s.proc.returncode == 0, s.log()[-2000:]
    assert took < 2.0
    log = s.log()
    assert "signal 15" in log and "stopped at t=" in log


def test_offboard_loss_in_flight_lands_per_com_obl_rc_act(sitl_factory):
    """Take off, fly OFFBOARD on a pymavlink stream, stop the stream: COM_OF_LOSS_T later COM_OBL_RC_ACT = 4
    (Land) shows in the heartbeat, the vehicle lands and auto-disarms. Also runs under --sysid 7."""
    s = sitl_factory("--sysid", "7", "--param", "COM_OBL_RC_ACT=4", "--param", "COM_OF_LOSS_T=0.5",
                     speedup=2.0, name="loss")
    m = connect(s.port, sysid=7)
    try:
        assert wait_msg(m, "SYS_STATUS", lambda x: x.onboard_control_sensors_health & 0x10000000, 20.0)
        assert command(m, 400, 1.0).result == 0
        assert command(m, 22, *([NAN] * 7)).result == 0
        assert wait_msg(m, "HEARTBEAT", lambda h: h.custom_mode == 33816576, 5.0)  # AUTO.TAKEOFF
        assert wait_msg(m, "HEARTBEAT", lambda h: h.custom_mode == 50593792 and h.base_mode & 128, 20.0)
        assert wait_msg(m, "LOCAL_POSITION_NED", lambda p: abs(p.z + 2.5) < 0.3, 5.0)
        sp = (1.0, 0.0, -3.0)
        wait_msg(m, "HEARTBEAT", lambda h: False, 0.5, setpoint=sp)  # stream first
        m.mav.command_long_send(7, 1, 176, 0, 129, 6, 0, 0, 0, 0, 0)
        assert wait_msg(m, "COMMAND_ACK", lambda a: a.command == 176, 2.0, setpoint=sp).result == 0
        assert wait_msg(m, "HEARTBEAT", lambda h: h.custom_mode == 393216, 3.0, setpoint=sp)
        near = wait_msg(m, "LOCAL_POSITION_NED", lambda p: math.dist((p.x, p.y, p.z), sp) < 0.3, 10.0, setpoint=sp)
        assert near is not None, "offboard setpoint not reached"
        t_stop = near.time_boot_ms
        hb = wait_msg(m, "HEARTBEAT", lambda h: h.custom_mode != 393216, 5.0)
        assert hb is not None and hb.custom_mode == 100925440  # AUTO.LAND
        assert hb.system_status == 5  # CRITICAL: armed in failsafe
        pos = wait_msg(m, "LOCAL_POSITION_NED", lambda p: True, 1.0)
        assert pos.time_boot_ms - t_stop < 2000  # within COM_OF_LOSS_T (+ the stream's last period)
        assert wait_msg(m, "EXTENDED_SYS_STATE", lambda e: e.landed_state == 1, 30.0)
        assert wait_msg(m, "HEARTBEAT", lambda h: not h.base_mode & 128, 10.0), "not auto-disarmed"
        pos = wait_msg(m, "LOCAL_POSITION_NED", lambda p: True, 1.0)
        assert math.hypot(pos.x - 1.0, pos.y) < 1.0 and abs(pos.z) < 0.3  # landed where it lost the stream
    finally:
        m.close()


def test_geofence_altitude_breach_in_flight_lands(sitl_factory):
    """GF_MAX_VER_DIST = 4 m, GF_ACTION = 5 (Land), takeoff to 6 m: the breach near 4 m switches to AUTO.LAND."""
    s = sitl_factory("--param", "GF_MAX_VER_DIST=4", "--param", "GF_ACTION=5", "--param", "MIS_TAKEOFF_ALT=6",
                     speedup=2.0, name="fence")
    m = connect(s.port)
    try:
        assert wait_msg(m, "SYS_STATUS", lambda x: x.onboard_control_sensors_health & 0x10000000, 20.0)
        assert command(m, 400, 1.0).result == 0
        assert command(m, 22, *([NAN] * 7)).result == 0
        assert wait_msg(m, "HEARTBEAT", lambda h: h.custom_mode == 33816576, 5.0)  # AUTO.TAKEOFF
        hb = wait_msg(m, "HEARTBEAT", lambda h: h.custom_mode != 33816576, 20.0)  # leaves it
        assert hb is not None and hb.custom_mode == 100925440, "geofence did not switch to AUTO.LAND"
        pos = wait_msg(m, "GLOBAL_POSITION_INT", lambda p: True, 1.0)
        assert 3.8 < pos.relative_alt * 1e-3 < 5.0  # breached just above 4 m, never reached 6 m
        assert wait_msg(m, "EXTENDED_SYS_STATE", lambda e: e.landed_state == 1, 30.0)
        assert wait_msg(m, "HEARTBEAT", lambda h: not h.base_mode & 128, 10.0), "not auto-disarmed"
    finally:
        m.close()
