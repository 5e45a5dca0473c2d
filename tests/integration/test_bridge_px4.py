"""mavlink_bridge against the SITL's PX4 personality on loopback: a whole flight (arm, take off, position square,
attitude hold, land), a pilot's mode change from a second client, heartbeat loss (SIGSTOP), signing, the .tlog.

Real time (speed-up 1): the bridge's timeouts are wall-clock, as on a drone.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from companion.square import FlightPlan, fly_square
from harness.ports import free_udp_port
from harness.sitl_process import connect_to_sitl
from mavlink_bridge import LinkError, PositionTarget, Vehicle
from mavlink_bridge.connection import mavutil
from mavlink_bridge.fake_autopilot import wait_until
from mavlink_bridge.state import LandedState

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]


def connect(sitl, **overrides) -> Vehicle:
    """A Vehicle on the SITL's companion link (waits for the SITL to boot; fails if it exits)."""
    return connect_to_sitl(sitl.proc, {"url": f"udpin:127.0.0.1:{sitl.port}", **overrides}, 60.0)


@pytest.fixture(scope="module")
def px4(module_sitl_factory):
    """One PX4 SITL with a second link (a ground station's) on ``gcs_port``."""
    gcs_port = free_udp_port()
    s = module_sitl_factory("--mavlink-out", f"udp:127.0.0.1:{gcs_port}:normal", name="px4")
    s.gcs_port = gcs_port
    yield s
    if s.proc.poll() is None:
        os.kill(s.proc.pid, signal.SIGCONT)


def test_flight_square_attitude_hold_and_tlog(px4, tmp_path):
    tlog = tmp_path / "flight.tlog"
    v = connect(px4, tlog=str(tlog))
    try:
        assert v.autopilot == "px4"
        sm = fly_square(v, FlightPlan(altitude_m=5.0, side_m=10.0, attitude_hold_s=2.0))
        sent = v.streamer.sent
    finally:
        v.close()
    assert sm.result == "ok", sm.error
    assert len(sm.legs) == 4
    for leg in sm.legs:
        assert leg.samples > 50  # 2 s of LOCAL_POSITION_NED at >= 25 Hz
        assert leg.hold_max_error_m < 0.5 and leg.time_s < 15.0
        assert leg.track_max_deviation_m < 1.5
    assert sm.rms_error_m < 0.35
    assert sm.attitude_hold["max_tilt_deg"] < 3.0 and sm.attitude_hold["max_altitude_change_m"] < 1.0
    assert sm.final_distance_to_home_m < 1.5
    # the .tlog reads back with pymavlink's mavlogdump: every setpoint we sent, the autopilot's telemetry
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                           "SET_POSITION_TARGET_LOCAL_NED,SET_ATTITUDE_TARGET,HEARTBEAT,LOCAL_POSITION_NED",
                           str(tlog)], capture_output=True, text=True, timeout=120)
    assert dump.returncode == 0, dump.stderr[-2000:]
    lines = dump.stdout.splitlines()
    n_sp = sum(1 for ln in lines if "SET_POSITION_TARGET_LOCAL_NED" in ln or "SET_ATTITUDE_TARGET" in ln)
    assert n_sp == sent
    assert sum(1 for ln in lines if "LOCAL_POSITION_NED" in ln and "SET_" not in ln) > 500
    assert any("autopilot : 12" in ln for ln in lines) and any("type : 18" in ln for ln in lines)


def test_pilot_mode_change_stops_the_stream(px4):
    v = connect(px4)
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{px4.gcs_port}", source_system=255, source_component=190)
    try:
        v.wait_ready(60.0)
        v.wait_for(lambda s: not s.armed and s.landed_state == LandedState.ON_GROUND, 60.0)
        v.arm()
        v.takeoff(4.0)
        v.wait_for(lambda s: -s.pos_ned_m[2] > 3.7, 30.0)
        here = v.state.pos_ned_m
        v.start_offboard(PositionTarget([here[0], here[1], -4.0], yaw_rad=0.0))
        time.sleep(1.0)
        assert v.streaming and v.state.mode == "OFFBOARD"
        # the ground station (second link) switches to Hold, as a pilot would
        assert gcs.wait_heartbeat(timeout=5) is not None
        gcs.mav.command_long_send(1, 1, 176, 0, 1 | 128, 4, 3, 0, 0, 0, 0)
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        t_ack = time.monotonic()
        assert ack is not None and ack.command == 176 and ack.result == 0
        # specified within 0.5 s of the change (bench/bridge_events.py: 107 ms median); the bounds here leave a
        # loaded machine room for scheduling the SITL's heartbeat and the bridge's reader thread
        assert wait_until(lambda: not v.streaming, 2.0)
        last_sent = max(v.streamer.send_times)
        assert last_sent - t_ack < 1.0, f"stream went on {last_sent - t_ack:.2f} s after the pilot's change"
        assert any(e.kind == "offboard_lost" for e in v.events)
        n = v.streamer.sent
        time.sleep(1.0)  # fifty stream ticks: a stream that came back would show
        assert v.streamer.sent == n and v.state.mode == "AUTO.LOITER"  # never fights the pilot
        v.land()
        v.wait_for(lambda s: not s.armed, 60.0)
    finally:
        gcs.close()
        v.close()


def test_heartbeat_loss_detected_within_3_5_s(px4):
    v = connect(px4)
    try:
        assert v.link_ok
        os.kill(px4.proc.pid, signal.SIGSTOP)
        t0 = time.monotonic()
        try:
            assert wait_until(lambda: not v.link_ok, 6.0)
            dt = time.monotonic() - t0
        finally:
            os.kill(px4.proc.pid, signal.SIGCONT)
        # the 3 s heartbeat timeout plus the supervisor's check (bench/bridge_events.py: 2.87-3.04 s); 4.5 s
        # leaves a loaded machine 1 s of scheduling delay, and still fails a bridge that waits for a 4th beat
        assert dt < 4.5, f"loss reported after {dt:.2f} s"
        assert [e.kind for e in v.events].count("link_lost") == 1
        assert wait_until(lambda: v.link_ok, 5.0)  # reconnects by itself
        assert any(e.kind == "link_restored" for e in v.events)
        assert v.get_param("MIS_TAKEOFF_ALT") > 0  # and works again
    finally:
        v.close()


KEY = "42" * 32
WRONG = "17" * 32


def test_signed_link_accepted_and_wrong_key_refused(module_sitl_factory):
    other = free_udp_port()
    s = module_sitl_factory("--signing-key", KEY, "--require-signing",
                            "--mavlink-out", f"udp:127.0.0.1:{other}:normal", name="signed")
    v = connect(s, signing={"key_hex": KEY, "incoming": "require"})
    try:
        assert v.set_param("MIS_TAKEOFF_ALT", 3.0) == pytest.approx(3.0)
        assert v.conn.stats.rx_bad_signature == 0 and v.conn.stats.rx_frames > 50
        # a client with the wrong key: the autopilot's frames fail its check, and its commands are refused
        bad = mavutil.mavlink_connection(f"udpin:127.0.0.1:{other}", source_system=1, source_component=192)
        bad.setup_signing(bytes.fromhex(WRONG), sign_outgoing=True)
        try:
            assert bad.recv_match(type="HEARTBEAT", blocking=True, timeout=2.5) is None
            assert bad.mav.signing.badsig_count > 0
            for _ in range(5):
                bad.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 7.0, 9)
                time.sleep(0.1)
        finally:
            bad.close()
        time.sleep(0.5)
        assert v.get_param("MIS_TAKEOFF_ALT") == pytest.approx(3.0)
        # and the bridge itself refuses a wrongly signed link
        w = Vehicle(url=f"udpin:127.0.0.1:{other}", signing={"key_hex": WRONG, "incoming": "require"})
        with pytest.raises(LinkError, match="no autopilot heartbeat"):
            w.connect(timeout_s=2.5)
        assert w.conn.stats.rx_bad_signature > 0
    finally:
        v.close()


def test_demo_command_end_to_end(tmp_path):
    """The README's job: ``python -m companion square`` flies the square and prints one JSON summary."""
    import json

    tlog = tmp_path / "demo.tlog"
    r = subprocess.run([sys.executable, "-m", "companion", "square", "--tlog", str(tlog)], cwd=Path(__file__).parents[2],
                       capture_output=True, text=True, timeout=200, env={**os.environ, "JSBSIM_DEBUG": "0"})
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-2000:])
    sm = json.loads(r.stdout.strip().splitlines()[-1])
    assert sm["result"] == "ok" and sm["autopilot"] == "px4" and len(sm["legs"]) == 4
    assert [leg["corner_ned_m"][2] for leg in sm["legs"]] == [-5.0] * 4
    side = np.linalg.norm(np.subtract(sm["legs"][0]["corner_ned_m"], sm["legs"][1]["corner_ned_m"]))
    assert side == pytest.approx(10.0)
    assert sm["max_error_m"] < 0.5 and sm["rms_error_m"] < 0.35 and sm["final_distance_to_home_m"] < 1.5
    assert set(sm["times_s"]) >= {"takeoff", "square", "land", "total"}
    assert tlog.stat().st_size > 10_000


def test_flight_against_simulator_truth():
    """The same flight with the SITL in this process, so its truth state (never seen by the bridge) scores it:
    a frame or sign error in the bridge would fly the square elsewhere while telemetry still looked right."""
    import threading

    from configs.world import load_world
    from sitl.mavlink.link import parse_link_url
    from sitl.sim import Simulation

    os.environ.setdefault("JSBSIM_DEBUG", "0")
    port = free_udp_port()
    sim = Simulation(load_world("empty"), outs=[parse_link_url(f"udp:127.0.0.1:{port}:onboard")])
    truth: list = [None]
    sim.add_step_hook(lambda t, st: truth.__setitem__(0, st))
    stop = threading.Event()
    th = threading.Thread(target=sim.run, args=(stop,), daemon=True)
    th.start()
    at_corner: list[tuple[list[float], np.ndarray, float]] = []

    def record(leg) -> None:
        st = truth[0]
        at_corner.append((leg.corner_ned_m, np.array(st.pos_ned_m), float(st.euler_rad[2])))

    v = Vehicle(url=f"udpin:127.0.0.1:{port}")
    try:
        v.connect(timeout_s=30.0)
        sm = fly_square(v, FlightPlan(altitude_m=4.0, side_m=8.0), on_leg=record)
        final = truth[0]
    finally:
        v.close()
        stop.set()
        th.join(timeout=10)
        sim.close()
    assert sm.result == "ok", sm.error
    assert len(at_corner) == 4
    for corner, pos, yaw in at_corner:
        assert np.linalg.norm(pos - np.array(corner)) < 0.6, (corner, pos.tolist())  # truth, not telemetry
        assert abs(math.degrees(yaw)) < 5.0  # yaw 0 = north
    c = np.array([c for c, _, _ in at_corner])
    assert c[0][0] - c[3][0] == pytest.approx(8.0) and c[1][1] - c[0][1] == pytest.approx(8.0)  # north, then east
    assert final.on_ground and np.linalg.norm(final.pos_ned_m[:2]) < 1.5
