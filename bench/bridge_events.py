"""Link-health timing against the PX4 SITL: how fast the bridge sees a pilot's mode change (and stops its
stream), and how fast it reports a heartbeat loss (SITL frozen with SIGSTOP) and its return.

    .venv/bin/python bench/bridge_events.py [--repeat 5]

The vehicle stays on the ground, disarmed (OFFBOARD is allowed there with a live stream). A second client on the
SITL's ground-station link switches to Hold, as a pilot would. Prints one table.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.ports import free_udp_port  # noqa: E402
from harness.sitl_process import connect_to_sitl, start_sitl, stop_process  # noqa: E402
from mavlink_bridge import PositionTarget  # noqa: E402
from mavlink_bridge.connection import mavutil  # noqa: E402
from mavlink_bridge.fake_autopilot import wait_until  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    port, gcs_port = free_udp_port(), free_udp_port()
    proc = start_sitl(port, "empty", extra=["--mavlink-out", f"udp:127.0.0.1:{gcs_port}:normal"])
    v = gcs = None
    detect, last_sp, lost, restored = [], [], [], []
    try:
        v = connect_to_sitl(proc, {"url": f"udpin:127.0.0.1:{port}"}, 60.0)
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255, source_component=190)
        assert gcs.wait_heartbeat(timeout=10) is not None
        v.wait_for(lambda s: np.isfinite(s.pos_ned_m).all(), 30)
        for _ in range(args.repeat):
            v.start_offboard(PositionTarget(v.state.pos_ned_m, yaw_rad=0.0))
            time.sleep(0.5)
            n_ev = len(v.events)
            gcs.mav.command_long_send(1, 1, 176, 0, 1, 4, 3, 0, 0, 0, 0)
            ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
            t_ack = time.monotonic()
            if ack is None or ack.result != 0:
                raise RuntimeError(f"hold refused: {ack}")
            wait_until(lambda: not v.streaming, 3.0, step_s=0.001)
            ev = [e for e in list(v.events)[n_ev:] if e.kind == "offboard_lost"]
            detect.append(ev[0].t_s - t_ack)
            last_sp.append(max(v.streamer.send_times) - t_ack)
        for _ in range(max(1, args.repeat // 2)):
            os.kill(proc.pid, signal.SIGSTOP)
            t0 = time.monotonic()
            try:
                wait_until(lambda: not v.link_ok, 6.0, step_s=0.001)
                lost.append(time.monotonic() - t0)
            finally:
                os.kill(proc.pid, signal.SIGCONT)
            t1 = time.monotonic()
            wait_until(lambda: v.link_ok, 6.0, step_s=0.001)
            restored.append(time.monotonic() - t1)
            time.sleep(1.0)
    finally:
        if gcs is not None:
            gcs.close()
        if v is not None:
            v.close()
        stop_process(proc)

    def row(name: str, xs: list[float]) -> str:
        a = np.array(xs) * 1e3
        return f"{name:<44}{len(a):>4d}{np.median(a):>10.0f}{a.max():>10.0f}"

    print(f"\n{'event (ms)':<44}{'n':>4}{'median':>10}{'max':>10}")
    print(row("pilot mode change: ACK -> offboard_lost event", detect))
    print(row("pilot mode change: ACK -> last setpoint sent", last_sp))
    print(row("SIGSTOP -> link_lost (timeout 3000 ms)", lost))
    print(row("SIGCONT -> link_restored", restored))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
