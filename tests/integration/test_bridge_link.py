"""The bridge against a scripted pymavlink autopilot on 127.0.0.1: discovery, acks and retries, refusals,
parameters, heartbeat, the setpoint stream, mode-change and link-loss detection, signing, the .tlog.

Integration, not unit: real UDP sockets and the bridge's own threads, and the behaviour under test (retry
intervals, stream rate, heartbeat timeout) is defined in wall time, as on a real link. Lower bounds check that a
timer is not shorter than specified (a busy machine only makes things later); upper bounds carry the margin a
loaded two-core machine needs, each with its reason.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from harness.ports import free_udp_port
from mavlink_bridge import (AttitudeTarget, CommandRefused, CommandTimeout, LinkError, NotReady, ParamFailure,
                            PositionTarget, SetpointError, UnsupportedAutopilot, Vehicle, VelocityTarget)
from mavlink_bridge.commands import CommandSender
from mavlink_bridge.fake_autopilot import FakeAutopilot, wait_until

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]



@pytest.fixture
def link(request, tmp_path):
    """A bridge Vehicle listening on udpin and a FakeAutopilot sending to it; params via indirect."""
    opts = getattr(request, "param", {}) or {}
    port = free_udp_port()
    fake = FakeAutopilot(f"udpout:127.0.0.1:{port}", autopilot=opts.get("autopilot", "px4"),
                         signing_key=opts.get("fake_key"), allow_unsigned=opts.get("fake_allow_unsigned", True))
    fake.params = {"MIS_TAKEOFF_ALT": (2.5, 9), "SYS_AUTOSTART": (4001.0, 6), "GUID_OPTIONS": (0.0, 6),
                   "GUID_TIMEOUT": (3.0, 9), "COM_OBL_RC_ACT": (0.0, 6)}
    overrides = {"url": f"udpin:127.0.0.1:{port}", "connect_timeout_s": 5.0, "tlog": str(tmp_path / "t.tlog")}
    overrides.update(opts.get("bridge", {}))
    v = Vehicle(**overrides)
    try:
        v.connect()
        if opts.get("ready", True):
            v.wait_ready(5.0)  # as an application does before a flight (home comes on the first request)
        yield v, fake
    finally:
        v.close()
        fake.close()


def test_discovery_px4_and_telemetry_requests(link):
    v, fake = link
    assert v.autopilot == "px4" and v.target == (1, 1)
    assert wait_until(lambda: v.state.mode == "AUTO.LOITER" and np.isfinite(v.state.pos_ned_m).all(), 2.0)
    # SET_MESSAGE_INTERVAL for each configured message, interval in µs
    reqs = {int(m.param1): m.param2 for _, m in fake.frames("COMMAND_LONG") if m.command == 511}
    assert reqs[30] == pytest.approx(1e6 / 50) and reqs[0] == pytest.approx(1e6 / 5)
    assert 105 in reqs  # HIGHRES_IMU on PX4
    # home is requested with REQUEST_MESSAGE(242) until it arrives
    assert wait_until(lambda: any(m.command == 512 and m.param1 == 242 for _, m in fake.frames("COMMAND_LONG")), 3)


@pytest.mark.parametrize("link", [{"autopilot": "ardupilot"}], indirect=True)
def test_discovery_ardupilot(link):
    v, fake = link
    assert v.autopilot == "ardupilot"
    assert v.dialect.guid_timeout_s == 3.0  # read from GUID_TIMEOUT
    reqs = {int(m.param1) for _, m in fake.frames("COMMAND_LONG") if m.command == 511}
    assert 26 in reqs  # SCALED_IMU on ArduPilot


def test_unsupported_autopilot_and_silence_and_bad_url():
    port = free_udp_port()
    fake = FakeAutopilot(f"udpout:127.0.0.1:{port}", autopilot="other")
    fake.autopilot_id = 4  # MAV_AUTOPILOT_OPENPILOT
    try:
        with pytest.raises(UnsupportedAutopilot, match="PX4.*ArduPilot"):
            Vehicle(url=f"udpin:127.0.0.1:{port}", connect_timeout_s=3.0).connect()
    finally:
        fake.close()
    t0 = time.monotonic()
    with pytest.raises(LinkError, match="no autopilot heartbeat"):
        Vehicle(url=f"udpin:127.0.0.1:{free_udp_port()}").connect(timeout_s=0.5)
    assert time.monotonic() - t0 < 3.0  # gives up after its 0.5 s timeout, not after the default 30 s
    with pytest.raises(LinkError, match="cannot open"):
        Vehicle(url="tcp:127.0.0.1:1").connect(timeout_s=0.5)  # nothing listens on port 1
    with pytest.raises(LinkError, match="cannot open"):
        Vehicle(url="/dev/does-not-exist,57600").connect(timeout_s=0.5)
    with pytest.raises(LinkError, match="bad URL"):
        Vehicle(url="udpin:localhost").connect(timeout_s=0.5)


def test_command_ack_retries_and_refusal(link):
    v, fake = link
    # first two transmissions lost: the third is answered; MAVSDK timing 0.5 s per try
    fake.drop_first[400] = 2
    t0 = time.monotonic()
    res = v.arm()
    # two 0.5 s waits before the third try; up to 1 s late on a loaded machine, still far from a 4th try's 1.5 s
    assert res.attempts == 3 and 0.95 < time.monotonic() - t0 < 2.0
    assert wait_until(lambda: v.state.armed, 2.0)  # the fake's heartbeat (1 Hz) shows it
    arms = [m for _, m in fake.frames("COMMAND_LONG") if m.command == 400]
    assert len(arms) == 3 and all(m.confirmation == 0 and m.param1 == 1.0 for m in arms)
    assert all(m.get_srcComponent() == 191 and m.target_component == 1 for m in arms)
    # refusal is final: one transmission, no retry
    fake.results[176] = 1  # TEMPORARILY_REJECTED
    n0 = len([1 for _, m in fake.frames("COMMAND_LONG") if m.command == 176])
    with pytest.raises(CommandRefused, match="TEMPORARILY_REJECTED"):
        v.set_mode("POSCTL")
    assert len([1 for _, m in fake.frames("COMMAND_LONG") if m.command == 176]) == n0 + 1
    # never answered: 4 transmissions (1 + 3 retries), then a timeout
    fake.results[21] = None
    t0 = time.monotonic()
    with pytest.raises(CommandTimeout, match="4 transmissions"):
        v.land()
    assert 1.9 < time.monotonic() - t0 < 3.5  # 4 x 0.5 s; the upper bound only rules out a 5th try or a hang
    assert len([1 for _, m in fake.frames("COMMAND_LONG") if m.command == 21]) == 4


def test_in_progress_extends_the_wait(link):
    v, fake = link
    fake.in_progress[22] = 1.2  # IN_PROGRESS acks for 1.2 s, then ACCEPTED
    fake.params["MIS_TAKEOFF_ALT"] = (2.5, 9)
    res = v.takeoff(7.0)
    assert res.result == 0 and res.attempts == 1 and res.rtt_s > 1.0
    assert fake.params["MIS_TAKEOFF_ALT"][0] == pytest.approx(7.0)
    tko = [m for _, m in fake.frames("COMMAND_LONG") if m.command == 22]
    assert len(tko) == 1 and all(np.isnan([tko[0].param1, tko[0].param4, tko[0].param7]))  # PX4: unset = NaN


def test_ack_for_someone_else_is_ignored(link):
    v, fake = link
    sender = CommandSender(v.conn, (1, 191), timeout_s=0.2, retries=0)
    v.conn.subscribe(sender.on_message)
    fake.results[512] = None  # fake stays silent; inject an ack addressed to a ground station (255/190)
    def inject():
        time.sleep(0.05)
        fake._send(fake.m.mav.command_ack_encode(512, 0, 0, 0, 255, 190))
    threading.Thread(target=inject).start()
    with pytest.raises(CommandTimeout):
        sender.command_long(512, [242.0] + [0.0] * 6, (1, 1))


@pytest.mark.parametrize("link", [{"autopilot": "ardupilot"}], indirect=True)
def test_ardupilot_takeoff_and_force_arm(link):
    v, fake = link
    v.arm(force=True)
    arm = [m for _, m in fake.frames("COMMAND_LONG") if m.command == 400][-1]
    assert (arm.param1, arm.param2, arm.param3) == (1.0, 2989.0, 0.0)
    v.takeoff(4.0)
    assert fake.mode == "GUIDED"
    tko = [m for _, m in fake.frames("COMMAND_LONG") if m.command == 22][-1]
    assert tko.param7 == 4.0 and tko.param1 == 0.0  # metres in param7, unset = 0


def test_params_get_set_bytewise_and_refused(link):
    v, fake = link
    assert v.get_param("SYS_AUTOSTART") == 4001.0  # INT32 decoded from the bytewise float
    assert v.set_param("SYS_AUTOSTART", 4010) == 4010.0 and fake.params["SYS_AUTOSTART"][0] == 4010.0
    sets = [m for _, m in fake.frames("PARAM_SET") if m.param_id == "SYS_AUTOSTART"]
    assert sets[-1].param_type == 6 and sets[-1].param_value < 1e-40  # int bits, not 4010.0
    fake.refuse_params.add("MIS_TAKEOFF_ALT")
    with pytest.raises(ParamFailure, match="refused"):
        v.set_param("MIS_TAKEOFF_ALT", 9.0)
    t0 = time.monotonic()
    with pytest.raises(ParamFailure, match="no PARAM_VALUE"):
        v.get_param("NO_SUCH_PARAM")
    assert 2.5 < time.monotonic() - t0 < 5.0  # 6 requests of 0.5 s; the upper bound rules out more requests
    with pytest.raises(ParamFailure, match="finite"):
        v.set_param("MIS_TAKEOFF_ALT", float("nan"))


def test_companion_heartbeat_rate_and_withhold(link):
    v, fake = link
    time.sleep(2.6)
    hbs = fake.frames("HEARTBEAT")
    assert 2 <= len(hbs) <= 4  # 1 Hz: a thread late on a busy machine sends fewer, never more
    m = hbs[-1][1]
    assert (m.type, m.autopilot, m.get_srcSystem(), m.get_srcComponent()) == (18, 8, 1, 191)
    v.withhold_heartbeat(True)
    n = len(fake.frames("HEARTBEAT"))
    time.sleep(1.5)  # more than the 1 s heartbeat period: one would have gone out
    assert len(fake.frames("HEARTBEAT")) == n
    v.withhold_heartbeat(False)
    assert wait_until(lambda: len(fake.frames("HEARTBEAT")) > n, 3.0)  # next 1 Hz tick, with room for load


def test_nan_setpoint_sends_nothing(link):
    v, fake = link
    with pytest.raises(SetpointError):
        v.set_setpoint(PositionTarget([0, 0, float("nan")]))
    with pytest.raises(SetpointError):
        v.start_offboard()  # nothing set yet
    with pytest.raises(SetpointError, match="exceeds"):
        v.set_setpoint(VelocityTarget([0, 0, 50]))
    time.sleep(0.2)  # ten 50 Hz ticks: a sent setpoint would have arrived
    assert fake.frames("SET_POSITION_TARGET_LOCAL_NED") == [] and fake.frames("SET_ATTITUDE_TARGET") == []


def test_offboard_entry_stream_rate_and_pilot_takeover(link):
    v, fake = link
    v.arm()
    sp = PositionTarget([0, 0, -5], yaw_rad=0.0)
    t_start = time.monotonic()
    v.start_offboard(sp)
    assert fake.mode == "OFFBOARD" and v.state.mode == "OFFBOARD"
    sps = fake.frames("SET_POSITION_TARGET_LOCAL_NED")
    mode_cmd_t = [t for t, m in fake.frames("COMMAND_LONG") if m.command == 176][-1]
    # PX4 rule: the stream ran (>= prestream time) before the switch was asked for
    assert sps[0][0] < mode_cmd_t - 0.9 and sps[0][0] >= t_start
    assert sps[0][1].type_mask == 2552 and sps[0][1].z == -5.0
    # rate: 50 Hz while the caller sleeps
    time.sleep(1.0)
    t_a = time.monotonic()
    n_a = len(fake.frames("SET_POSITION_TARGET_LOCAL_NED"))
    time.sleep(2.0)
    n_b = len(fake.frames("SET_POSITION_TARGET_LOCAL_NED"))
    rate = (n_b - n_a) / (time.monotonic() - t_a)
    # 50 Hz on absolute deadlines: load makes ticks late; a period behind, it resynchronises (no burst above 50)
    assert 35 < rate < 55
    # a new setpoint goes out at once and replaces the old one
    v.set_setpoint(PositionTarget([3, 0, -5]))
    # "at once": before the next 20 ms tick would have carried it; 0.5 s leaves room for a loaded machine
    assert wait_until(lambda: fake.frames("SET_POSITION_TARGET_LOCAL_NED")[-1][1].x == 3.0, 0.5)
    # the pilot switches to POSCTL: the stream stops within 0.5 s and does not come back by itself
    t_pilot = time.monotonic()
    fake.set_mode("POSCTL")
    assert wait_until(lambda: not v.streaming, 1.0)  # specified 0.5 s (bench: 107 ms median); 1.0 under load
    assert any(e.kind == "offboard_lost" for e in v.events)
    time.sleep(0.1)  # a frame in flight reaches the fake
    n_stop = len(fake.frames("SET_POSITION_TARGET_LOCAL_NED"))
    last_t = fake.frames("SET_POSITION_TARGET_LOCAL_NED")[-1][0]
    assert last_t - t_pilot < 1.0  # as the streaming flag above
    time.sleep(1.0)  # fifty ticks: a stream that came back would show
    assert len(fake.frames("SET_POSITION_TARGET_LOCAL_NED")) == n_stop
    assert fake.mode == "POSCTL"  # the bridge did not switch back
    # the application asks again: back in OFFBOARD
    v.start_offboard()
    assert fake.mode == "OFFBOARD" and v.streaming


@pytest.mark.parametrize("link", [{"autopilot": "ardupilot"}], indirect=True)
def test_ardupilot_guided_entry_and_one_shot_positions(link):
    v, fake = link
    v.arm()
    v.start_offboard(PositionTarget([0, 0, -5]))
    assert fake.mode == "GUIDED"
    mode_cmd_t = [t for t, m in fake.frames("COMMAND_LONG") if m.command == 176][-1]
    assert wait_until(lambda: len(fake.frames("SET_POSITION_TARGET_LOCAL_NED")) > 0, 1.0)  # sent at once
    sps = fake.frames("SET_POSITION_TARGET_LOCAL_NED")
    assert sps[0][0] >= mode_cmd_t  # GUIDED first, then targets
    time.sleep(2.0)
    n = len(fake.frames("SET_POSITION_TARGET_LOCAL_NED"))
    assert 2 <= n <= 5  # one-shot + 1 Hz re-send, not 50 Hz (a late thread sends fewer, never more)
    with pytest.raises(SetpointError, match="climb-rate"):
        v.set_setpoint(AttitudeTarget([1, 0, 0, 0], thrust_norm=0.5))
    v.set_setpoint(AttitudeTarget([1, 0, 0, 0], climb_norm=0.5))  # expiring targets: every tick
    time.sleep(1.0)
    att = fake.frames("SET_ATTITUDE_TARGET")
    # expiring targets go out every 50 Hz tick (>25 in a second even under load), not once a second
    assert len(att) > 25 and att[-1][1].thrust == pytest.approx(0.5) and att[-1][1].type_mask == 7


def test_heartbeat_loss_detected_and_restored(link):
    v, fake = link
    assert v.link_ok
    fake.silent = True
    t0 = time.monotonic()
    assert wait_until(lambda: not v.link_ok, 6.0)
    dt = time.monotonic() - t0
    # the 3 s heartbeat timeout: never before it (2.7 allows for the last heartbeat's age), and detected by the
    # supervisor's next check; 5 s leaves a loaded machine 2 s of scheduling delay
    assert 2.7 < dt < 5.0
    lost = [e for e in v.events if e.kind == "link_lost"]
    assert len(lost) == 1
    fake.silent = False
    assert wait_until(lambda: v.link_ok, 3.0)  # the fake's next 1 Hz heartbeat restores it
    assert any(e.kind == "link_restored" for e in v.events)


KEY = bytes(range(32))
WRONG = bytes(range(1, 33))


@pytest.mark.parametrize("link", [{"fake_key": KEY, "fake_allow_unsigned": False,
                                   "bridge": {"signing": {"key_hex": KEY.hex(), "incoming": "require"}}}],
                         indirect=True)
def test_signed_link_accepted(link):
    v, fake = link
    v.arm()
    arms = [m for _, m in fake.frames("COMMAND_LONG") if m.command == 400]
    assert arms and all(m.get_signed() for m in arms)
    assert fake.rejected == 0 and v.conn.stats.rx_bad_signature == 0


def test_wrong_key_refused_both_ways():
    port = free_udp_port()
    fake = FakeAutopilot(f"udpout:127.0.0.1:{port}", signing_key=WRONG, allow_unsigned=False)
    try:
        v = Vehicle(url=f"udpin:127.0.0.1:{port}", signing={"key_hex": KEY.hex(), "incoming": "require"})
        with pytest.raises(LinkError, match="no autopilot heartbeat"):
            v.connect(timeout_s=1.5)
        assert v.conn.stats.rx_bad_signature > 0 and v.conn.stats.rx_frames == 0
    finally:
        fake.close()
    # unsigned autopilot frames: refused under 'require', accepted under 'allow_unsigned'
    port = free_udp_port()
    fake = FakeAutopilot(f"udpout:127.0.0.1:{port}")
    try:
        with pytest.raises(LinkError):
            Vehicle(url=f"udpin:127.0.0.1:{port}", signing={"key_hex": KEY.hex()}).connect(timeout_s=1.0)
        v = Vehicle(url=f"udpin:127.0.0.1:{port}", signing={"key_hex": KEY.hex(), "incoming": "allow_unsigned"})
        v.connect(timeout_s=2.0)
        v.close()
    finally:
        fake.close()


def test_tlog_reads_back_with_mavlogdump(link, tmp_path):
    v, fake = link
    v.arm()
    path = v.config.tlog
    time.sleep(0.3)
    v.close()
    sent = [m for _, m in fake.frames("COMMAND_LONG")]
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "COMMAND_LONG,HEARTBEAT",
                           path], capture_output=True, text=True, timeout=60, env={**os.environ, "MAVLINK20": "1"})
    assert dump.returncode == 0, dump.stderr
    lines = dump.stdout.splitlines()
    cmd_lines = [ln for ln in lines if "COMMAND_LONG" in ln]
    assert len(cmd_lines) == len(sent) and any("command : 400" in ln for ln in cmd_lines)
    assert any("HEARTBEAT" in ln and "type : 18" in ln for ln in lines)  # ours (out)
    assert any("HEARTBEAT" in ln and "autopilot : 12" in ln for ln in lines)  # the autopilot's (in)


def test_serial_url_on_a_pty():
    """A serial link (pyserial on a pseudo-terminal): the autopilot's heartbeats are written to the master side."""
    from mavlink_bridge.connection import mavlink
    master, slave = os.openpty()
    name = os.ttyname(slave)
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    stop = threading.Event()

    def autopilot():
        while not stop.wait(0.1):
            os.write(master, enc.heartbeat_encode(2, 3, 1, 5, 3).pack(enc))

    th = threading.Thread(target=autopilot, daemon=True)
    th.start()
    v = Vehicle(url=f"{name},115200")
    try:
        v.connect(timeout_s=3.0)
        assert v.autopilot == "ardupilot" and wait_until(lambda: v.state.mode == "LOITER", 1.0)
        data = os.read(master, 4096)  # our heartbeat and requests went out on the serial side
        assert data[:1] == b"\xfd"
    finally:
        stop.set()
        th.join(timeout=1.0)
        v.close()
        os.close(master)
        os.close(slave)


def test_malformed_frames_are_dropped_not_fatal(link):
    v, fake = link
    port = int(v.config.url.rsplit(":", 1)[1])
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        rng = np.random.default_rng(1)
        good = fake.m.mav.heartbeat_encode(2, 12, 1, 0, 3).pack(fake.m.mav)
        for i in range(200):
            junk = bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8))
            if i % 3 == 0:  # a real frame with a flipped byte (bad CRC), and a truncated one
                junk = good[:10] + bytes([good[10] ^ 0xFF]) + good[11:]
            elif i % 3 == 1:
                junk = b"\xfd" + junk
            s.sendto(junk, ("127.0.0.1", port))
    finally:
        s.close()
    time.sleep(0.5)
    assert v.conn.stats.rx_bad > 10
    assert v.get_param("MIS_TAKEOFF_ALT") == pytest.approx(2.5)  # the link still works
    assert v.state.mode == "AUTO.LOITER"


def test_tcp_link_reconnects_after_the_peer_restarts():
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    fake = FakeAutopilot(f"tcpin:127.0.0.1:{port}")
    v = Vehicle(url=f"tcp:127.0.0.1:{port}")
    try:
        v.connect(timeout_s=5.0)
        assert v.link_ok
        fake.close()  # the autopilot goes away
        assert wait_until(lambda: not v.link_ok, 5.0)
        fake = FakeAutopilot(f"tcpin:127.0.0.1:{port}")  # and comes back on the same port
        assert wait_until(lambda: v.link_ok, 15.0)
        assert any(e.kind == "link_restored" for e in v.events)
    finally:
        v.close()
        fake.close()


@pytest.mark.parametrize("bridge_kind,peer_kind", [("udpout", "udpin"), ("tcpin", "tcp")])
def test_udpout_and_tcpin_urls(bridge_kind, peer_kind):
    """The other two URL forms: the bridge sends first (udpout; heartbeats open the link) or listens on TCP."""
    if bridge_kind == "udpout":
        port = free_udp_port()
        fake = FakeAutopilot(f"{peer_kind}:127.0.0.1:{port}")
        v = Vehicle(url=f"{bridge_kind}:127.0.0.1:{port}")
        v.connect(timeout_s=5.0)
    else:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        v = Vehicle(url=f"{bridge_kind}:127.0.0.1:{port}")
        th = threading.Thread(target=lambda: v.connect(timeout_s=5.0))
        th.start()
        time.sleep(0.3)
        fake = FakeAutopilot(f"{peer_kind}:127.0.0.1:{port}")
        th.join(timeout=10)
    try:
        assert v.autopilot == "px4"
        assert v.arm().result == 0 and wait_until(lambda: v.state.armed, 1.0)
    finally:
        v.close()
        fake.close()


def test_telemetry_requested_again_after_the_link_returns(link):
    v, fake = link
    n0 = len([1 for _, m in fake.frames("COMMAND_LONG") if m.command == 511])
    fake.silent = True
    assert wait_until(lambda: not v.link_ok, 4.0)
    fake.silent = False
    assert wait_until(lambda: len([1 for _, m in fake.frames("COMMAND_LONG") if m.command == 511]) >= 2 * n0, 3.0)


def test_ardupilot_falls_back_to_request_data_stream():
    port = free_udp_port()
    fake = FakeAutopilot(f"udpout:127.0.0.1:{port}", autopilot="ardupilot")
    fake.results[511] = 3  # an older ArduPilot: SET_MESSAGE_INTERVAL unsupported
    fake.params = {"GUID_OPTIONS": (0.0, 6), "GUID_TIMEOUT": (3.0, 9)}
    v = Vehicle(url=f"udpin:127.0.0.1:{port}")
    try:
        v.connect(timeout_s=5.0)
        assert wait_until(lambda: len(fake.frames("REQUEST_DATA_STREAM")) >= 6, 2.0)
        groups = {m.req_stream_id for _, m in fake.frames("REQUEST_DATA_STREAM")}
        assert groups == {1, 2, 6, 10, 11, 12}
        assert all(m.req_message_rate == 10 and m.start_stop == 1 for _, m in fake.frames("REQUEST_DATA_STREAM"))
        assert "ATTITUDE" in v.unavailable_streams
    finally:
        v.close()
        fake.close()
    # PX4 never gets REQUEST_DATA_STREAM, even when intervals are refused
    port = free_udp_port()
    fake = FakeAutopilot(f"udpout:127.0.0.1:{port}")
    fake.results[511] = 3
    v = Vehicle(url=f"udpin:127.0.0.1:{port}")
    try:
        v.connect(timeout_s=5.0)
        time.sleep(0.3)
        assert fake.frames("REQUEST_DATA_STREAM") == []
    finally:
        v.close()
        fake.close()


def test_setpoint_forgotten_after_disarm_and_takeoff(link):
    v, fake = link
    v.arm()
    v.start_offboard(PositionTarget([0, 0, -5]))
    v.disarm()
    assert wait_until(lambda: v.streamer.target is None, 1.0)
    with pytest.raises(SetpointError, match="set a setpoint"):
        v.start_offboard()  # nothing stale to resume
    v.arm()
    v.set_setpoint(PositionTarget([0, 0, -9]))
    v.takeoff(3.0)
    assert v.streamer.target is None and not v.streaming


# --- readiness, refusal reasons, never armed on the ground -----------------------------------------------
@pytest.mark.parametrize("link", [{"ready": False}], indirect=True)
def test_wait_ready_names_what_is_missing(link):
    v, fake = link
    fake.ready = False  # before the estimator has a position: no LOCAL_POSITION_NED, no fix, no home
    time.sleep(1.3)  # the last LOCAL_POSITION_NED grows older than 1 s of autopilot time
    with pytest.raises(NotReady) as err:
        v.wait_ready(0.5)
    text = str(err.value)
    assert "GPS 3D fix" in text and "home position" in text and "position estimate" in text
    fake.ready = True
    s = v.wait_ready(5.0)  # home comes with the next request (every 2 s)
    assert s.readiness.ok and s.readiness.missing == ()


@pytest.mark.parametrize("link", [{"ready": False}], indirect=True)
def test_takeoff_when_not_ready_disarms_what_it_armed(link):
    v, fake = link
    fake.ready = False
    time.sleep(0.3)
    v.arm()
    assert wait_until(lambda: v.state.armed, 2.0)
    with pytest.raises(NotReady, match="disarmed the vehicle on the ground"):
        v.takeoff(5.0)
    assert not fake.armed and wait_until(lambda: not v.state.armed, 2.0)
    assert any(e.kind == "disarmed_on_ground" for e in v.events)
    assert not [m for _, m in fake.frames("COMMAND_LONG") if m.command == 22]  # no takeoff was sent


@pytest.mark.parametrize("link", [{"autopilot": "ardupilot"}], indirect=True)
def test_refusal_carries_the_autopilots_reason_and_nothing_stays_armed(link):
    """Real ArduCopter before its EKF uses GPS: arming in STABILIZE accepted, GUIDED refused with FAILED and a
    STATUSTEXT. The bridge raises with the reason and disarms the vehicle it armed."""
    v, fake = link
    fake.set_mode("STABILIZE")
    assert wait_until(lambda: v.state.mode == "STABILIZE", 2.0)
    fake.results[176] = 4  # FAILED
    fake.texts[176] = "Mode change to GUIDED failed: requires position"
    v.arm()
    assert wait_until(lambda: v.state.armed, 2.0)
    with pytest.raises(CommandRefused) as err:
        v.takeoff(5.0)
    e = err.value
    assert e.result == 4 and e.result_name == "FAILED"
    assert e.reasons == ("Mode change to GUIDED failed: requires position",)
    assert "requires position" in str(e)
    assert any("disarmed the vehicle on the ground" in n for n in getattr(e, "__notes__", []))
    assert not fake.armed
    texts = [ev for ev in v.events if ev.kind == "statustext"]
    assert texts and texts[-1].detail.startswith("Mode change to GUIDED") and texts[-1].severity == 4


def test_land_and_hold_return_once_the_heartbeat_shows_the_mode(link):
    v, fake = link
    v.arm()
    v.land()
    assert v.state.mode == "AUTO.LAND"  # no waiting needed by the caller
    v.hold()
    assert v.state.mode == "AUTO.LOITER"
    v.return_to_launch()
    assert v.state.mode == "AUTO.RTL"


def test_statustext_events_long_texts_and_a_flood(link):
    v, fake = link
    long_text = "Preflight Fail: " + "x" * 90  # 106 characters: three chunks of one id
    for i in range(0, len(long_text), 50):
        fake._send(fake.m.mav.statustext_encode(3, long_text[i:i + 50].encode(), 7, i // 50))
    assert wait_until(lambda: any(e.kind == "statustext" and e.detail == long_text for e in v.events), 2.0)
    for i in range(500):  # a flood (1 kHz): every text an event, memory bounded by the deques
        fake._send(fake.m.mav.statustext_encode(6, f"flood {i}".encode()))
        time.sleep(0.001)
    assert wait_until(lambda: any(e.detail == "flood 499" for e in v.events), 5.0)
    assert len(v.texts.recent) <= 64 and len(v.events) <= 1000
    floods = {e.detail for e in v.events if e.kind == "statustext" and e.detail.startswith("flood")}
    assert len(floods) == 500  # none lost: the link's 4 MiB receive buffer holds a stalled reader's backlog
    assert v.link_ok and v.conn.stats.rx_errors == 0


def test_a_failing_listener_is_counted_and_logged_once(link, caplog):
    v, fake = link

    def bad(ev):
        raise RuntimeError("listener bug")

    v.on_event(bad)
    with caplog.at_level("WARNING", logger="mavlink_bridge.link"):
        for i in range(3):
            fake._send(fake.m.mav.statustext_encode(6, f"hello {i}".encode()))
        assert wait_until(lambda: v.conn.errors.by_kind.get("event listener: RuntimeError", 0) >= 3, 2.0)
    logged = [r for r in caplog.records if "event listener: RuntimeError" in r.getMessage()]
    assert len(logged) == 1 and logged[0].exc_info is not None  # the first with its traceback, then counted
    assert v.link_ok


def test_tcp_link_reopened_during_a_silence_counts_no_error(caplog):
    """A TCP autopilot silent for longer than the reopen interval (real ArduCopter under SIGSTOP): the bridge
    reports the loss, re-opens the link and recovers. The reopen used to close the socket under the reader's
    recv (EBADF), which the link counted as an error: the ``rx_errors=1`` seen against real ArduCopter."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    fake = FakeAutopilot(f"tcpin:127.0.0.1:{port}")
    v = Vehicle(url=f"tcp:127.0.0.1:{port}", connect_timeout_s=10.0)
    try:
        v.connect()
        fake.silent = True
        time.sleep(8.0)  # > 3 s heartbeat timeout, and the reopen (every 6 s while lost) happens meanwhile
        assert any(e.kind == "link_lost" for e in v.events)
        fake.silent = False
        assert wait_until(lambda: v.link_ok, 10.0)  # heartbeats at 5 Hz on the re-opened link
        assert v.conn.stats.rx_errors == 0 and v.conn.errors.by_kind == {}, v.conn.errors.by_kind
        assert not [r for r in caplog.records if r.name == "mavlink_bridge.link"]
    finally:
        v.close()
        fake.close()
