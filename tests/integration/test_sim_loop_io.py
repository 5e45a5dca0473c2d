"""The Simulation loop where it meets the wall clock and a socket: pacing to ``speedup``, and the MAVLink endpoint
building telemetry only when a stream is due.

Integration, not unit: the pacing test reads the wall clock (only as a lower bound: a busy machine makes the loop
slower, never faster than asked) and the endpoint test sends to a real UDP socket on 127.0.0.1 (rates are counted
in simulator time, so load does not change them).
"""

from __future__ import annotations

import os
import threading
import time

import pytest

os.environ.setdefault("JSBSIM_DEBUG", "0")

from configs.sensors import load_sensors  # noqa: E402
from configs.world import load_world  # noqa: E402
from sitl.sim import Simulation  # noqa: E402

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def sim():
    s = Simulation(load_world("empty"), sensors=load_sensors("zero_noise"))
    yield s
    s.close()


def test_run_is_paced_to_the_speedup(sim):
    stop = threading.Event()
    t0 = time.monotonic()
    rtf = sim.run(stop, speedup=4.0, max_sim_s=1.0)
    wall = time.monotonic() - t0
    assert wall >= 1.0 / 4.0 * 0.95  # never faster than asked
    assert rtf <= 4.0 * 1.05
    stop.set()
    t_sim = sim.t_s
    sim.run(stop, speedup=4.0)  # a set event: returns at once, no step taken
    assert sim.t_s == t_sim


def test_endpoint_builds_telemetry_only_when_due_and_keeps_stream_rates():
    """The MAVLink endpoint, polled at 100 Hz of simulator time, builds a snapshot only when a stream or the
    heartbeat is due (or a frame arrived), and every stream still goes out at its PX4 onboard rate."""
    import socket

    from pymavlink.dialects.v20 import common as mavlink

    from sitl.autopilot.px4 import ONBOARD_STREAMS
    from sitl.mavlink.link import LinkSpec

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sink.settimeout(0.0)
    s = Simulation(load_world("empty"), sensors=load_sensors("zero_noise"),
                   outs=[LinkSpec("127.0.0.1", sink.getsockname()[1], "onboard")])
    builds = {"n": 0}
    real = s.snapshot

    def counted():
        builds["n"] += 1
        return real()

    s.snapshot = counted
    parser = mavlink.MAVLink(None)
    counts: dict[str, int] = {}
    try:
        s.run_for(1.0)  # warm-up: first messages of every stream
        while True:  # drain
            try:
                sink.recvfrom(65535)
            except BlockingIOError:
                break
        b0, t0 = builds["n"], s.t_s
        for _ in range(20):  # 2 s in 0.1 s chunks, draining as we go
            s.run_for(0.1)
            while True:
                try:
                    data, _ = sink.recvfrom(65535)
                except BlockingIOError:
                    break
                for m in parser.parse_buffer(data) or []:
                    counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
        polls = round((s.t_s - t0) * 100)
    finally:
        s.close()
        sink.close()
    built = builds["n"] - b0
    # idle polls skipped: the 50 Hz streams are due at every other poll, the 30 Hz ones at others (~61 % in all)
    assert 0 < built <= polls * 0.7
    for name in ("ATTITUDE", "LOCAL_POSITION_NED", "GPS_RAW_INT", "SYS_STATUS"):
        assert counts.get(name, 0) == pytest.approx(2.0 * ONBOARD_STREAMS[name], abs=1.5), name
    assert counts.get("HEARTBEAT", 0) in (2, 3)
