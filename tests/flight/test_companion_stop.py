"""SIGINT in flight: the companion stops streaming and commands a hold at once, and the vehicle holds.

The SITL (camera on Zenoh, a second MAVLink output to this test's ground-station socket) and ``python -m companion
run --takeoff 5`` as two processes; in the middle of the planar approach (the companion's ``status`` says
``approach``) the test sends SIGINT to the companion and watches the autopilot's heartbeats and position.

Bounds, each on the wall clock with its reason: the hold mode shows in a heartbeat within 1 s of the signal plus
one heartbeat period (the SITL sends heartbeats at 1 Hz, so a mode change shows up to 1 s after it happened), plus
0.5 s for a busy machine; the companion exits within 5 s (it closes its Zenoh session and the bridge's threads);
the vehicle, flying at up to 3 m/s when stopped, brakes within 3 m and is still (below 0.3 m/s) 4 s later.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from pymavlink import mavutil

from configs.wire.companion import decode, key
from configs.wire.zenoh_session import open_session
from harness.ports import free_tcp_port, free_udp_port
from harness.sitl_process import REPO, start_sitl, stop_process
from mavlink_bridge.dialects import Px4Dialect

pytestmark = pytest.mark.flight


def test_sigint_mid_approach_holds_within_a_second(tmp_path) -> None:
    port, gcs_port, zp, zc = free_udp_port(), free_udp_port(), free_tcp_port(), free_tcp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=250, source_component=190)
    gcs.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)  # a few hundred datagrams a second
    sitl = start_sitl(port, "configs/worlds/paper.yaml", "px4", 1.0, ["--mavlink-out", f"udp:127.0.0.1:{gcs_port}"],
                      tmp_path / "sitl.log", camera=True, zenoh_listen=f"tcp/127.0.0.1:{zp}")
    session = open_session(connect=[f"tcp/127.0.0.1:{zp}"], listen=[f"tcp/127.0.0.1:{zc}"], multicast_scouting=False)
    state = {"step": ""}
    events: list[dict] = []
    lock = threading.Lock()

    def on_status(sample) -> None:
        state["step"] = decode(sample.payload.to_bytes())["step"]

    def on_event(sample) -> None:
        with lock:
            events.append(decode(sample.payload.to_bytes()))

    subs = [session.declare_subscriber(key("uav1", "status"), on_status),
            session.declare_subscriber(key("uav1", "event"), on_event)]
    log = open(tmp_path / "companion.log", "wb")
    comp = subprocess.Popen([sys.executable, "-m", "companion", "run", "--target", "electric_tower", "--mavlink",
                             f"udpin:127.0.0.1:{port}", "--zenoh-connect", f"tcp/127.0.0.1:{zp}", "--zenoh-connect",
                             f"tcp/127.0.0.1:{zc}", "--no-zenoh-scouting", "--takeoff", "5", "-v"], cwd=REPO,
                            stdout=log, stderr=subprocess.STDOUT, env={**os.environ, "OMP_NUM_THREADS": "1"})
    d = Px4Dialect()
    try:
        # start-up, take-off, hover, detect and align: about 25 s of simulated time at real-time speed
        t_end = time.monotonic() + 150.0
        while state["step"] != "approach":
            assert comp.poll() is None, f"the companion exited with {comp.returncode} (see {tmp_path})"
            assert time.monotonic() < t_end, f"no approach within 150 s (last step {state['step']!r})"
            gcs.recv_match(blocking=True, timeout=0.2)
        t_end = time.monotonic() + 3.0  # 3 s into the approach: flying between two steps or settling
        while time.monotonic() < t_end:
            gcs.recv_match(blocking=True, timeout=0.1)
        mode_before = None
        comp.send_signal(signal.SIGINT)
        t_sig = time.monotonic()
        t_hold = None
        pos: list[tuple[float, np.ndarray, np.ndarray]] = []
        while time.monotonic() < t_sig + 8.0:
            m = gcs.recv_match(type=["HEARTBEAT", "LOCAL_POSITION_NED"], blocking=True, timeout=0.2)
            if m is None:
                continue
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                mode = d.mode_name(m.custom_mode, m.base_mode)
                mode_before = mode_before or mode
                if mode == "AUTO.LOITER" and t_hold is None:
                    t_hold = time.monotonic()
            elif m.get_type() == "LOCAL_POSITION_NED":
                pos.append((time.monotonic(), np.array([m.x, m.y, m.z]), np.array([m.vx, m.vy, m.vz])))
        assert t_hold is not None, f"no hold within 8 s of SIGINT (mode before: {mode_before})"
        assert t_hold - t_sig <= 1.0 + 1.0 + 0.5
        comp.wait(timeout=5.0)
        assert comp.returncode == 1  # stopped before a report
        after = [(t, p, v) for t, p, v in pos if t >= t_hold]
        assert after, "no position after the hold"
        p0 = after[0][1]
        assert max(float(np.linalg.norm(p - p0)) for _, p, _ in after) < 3.0
        assert float(np.linalg.norm(after[-1][2])) < 0.3
        with lock:
            stops = [e for e in events if e["kind"] == "abort" and "SIGINT" in e["detail"]]
        assert stops, "no abort event naming SIGINT"
    finally:
        if comp.poll() is None:
            comp.kill()
            comp.wait(timeout=5.0)
        for s in subs:
            s.undeclare()
        session.close()
        stop_process(sitl)
        gcs.close()
