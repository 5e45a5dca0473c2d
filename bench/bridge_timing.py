"""Bridge timing: setpoint-stream interval at 50 Hz while another load keeps a core busy, and command round-trip.

    .venv/bin/python bench/bridge_timing.py [--seconds 10] [--rate 50] [--commands 50] [--sitl]

The autopilot is a scripted peer (``mavlink_bridge.fake_autopilot``) in a separate process on 127.0.0.1, or with
``--sitl`` the PX4 SITL. Loads (stand-ins for perception in the companion process):
``none``; ``numpy`` (a thread multiplying 300x300 matrices: releases the GIL, like OpenCV/torch inference);
``python`` (a thread in a pure-Python loop: holds the GIL, released every ``sys.getswitchinterval()``);
``process`` (another process spinning on a core). Intervals are measured where the stream thread hands frames
to the socket. Goal: p99 |interval - period| <= 5 ms. Prints one table.
"""

from __future__ import annotations

import argparse
import os

# "keeps a core busy": one BLAS thread (OpenBLAS would otherwise take both cores)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.ports import free_udp_port  # noqa: E402
from harness.sitl_process import start_sitl, stop_process  # noqa: E402
from mavlink_bridge import LinkError, PositionTarget, Vehicle  # noqa: E402

PEER = """
import sys, time
from mavlink_bridge.fake_autopilot import FakeAutopilot
fa = FakeAutopilot(sys.argv[1], heartbeat_hz=5.0, telemetry_hz=50.0)
try:
    while True:
        time.sleep(1.0)
except KeyboardInterrupt:
    pass
finally:
    fa.close()
"""


class Load:
    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._stop = threading.Event()
        self._th: threading.Thread | None = None
        self._proc: subprocess.Popen | None = None

    def __enter__(self) -> "Load":
        if self.kind == "numpy":
            a = np.random.default_rng(0).standard_normal((300, 300))

            def run() -> None:
                while not self._stop.is_set():
                    a @ a
            self._th = threading.Thread(target=run, daemon=True)
        elif self.kind == "python":
            def run() -> None:
                x = 0
                while not self._stop.is_set():
                    for i in range(1000):
                        x += i * i
            self._th = threading.Thread(target=run, daemon=True)
        elif self.kind == "process":
            self._proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        if self._th is not None:
            self._th.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._th is not None:
            self._th.join(timeout=2.0)
        if self._proc is not None:
            self._proc.kill()
            self._proc.wait()


def stream_stats(v: Vehicle, seconds: float, period: float) -> dict[str, float]:
    st = v.streamer
    st.send_times.clear()
    time.sleep(seconds)
    t = np.array(st.send_times)
    d = np.diff(t)
    dev = np.abs(d - period)
    return {"n": len(d), "p50_ms": 1e3 * float(np.percentile(d, 50)), "p99_ms": 1e3 * float(np.percentile(d, 99)),
            "dev_p99_ms": 1e3 * float(np.percentile(dev, 99)), "dev_max_ms": 1e3 * float(dev.max())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--commands", type=int, default=50)
    ap.add_argument("--sitl", action="store_true", help="use the PX4 SITL instead of the scripted peer")
    ap.add_argument("--switch-ms", type=float, default=None,
                    help="override setpoint.gil_switch_interval_ms of the bridge config")
    args = ap.parse_args()
    port = free_udp_port()
    if args.sitl:
        peer = start_sitl(port, "empty")
    else:
        env = {**os.environ, "JSBSIM_DEBUG": "0"}
        peer = subprocess.Popen([sys.executable, "-c", PEER, f"udpout:127.0.0.1:{port}"],
                                cwd=Path(__file__).resolve().parents[1], env=env)
    v = None
    try:
        deadline = time.monotonic() + 60
        while True:
            sp = {**Vehicle().config.setpoint.model_dump(), "rate_hz": args.rate}
            if args.switch_ms is not None:
                sp["gil_switch_interval_ms"] = args.switch_ms
            v = Vehicle(url=f"udpin:127.0.0.1:{port}", setpoint=sp)
            try:
                v.connect(timeout_s=2.0)
                break
            except LinkError:
                v.close()
                if time.monotonic() > deadline or peer.poll() is not None:
                    raise
        v.set_setpoint(PositionTarget([0, 0, -5], yaw_rad=0.0))
        v.streamer.start()  # stream only (no mode switch): the timing is the bridge's
        time.sleep(1.0)
        rows = []
        for kind in ("none", "numpy", "python", "process"):
            with Load(kind):
                time.sleep(0.5)
                rows.append((kind, stream_stats(v, args.seconds, 1.0 / args.rate)))
        rtts = []
        for _ in range(args.commands):
            r = v.request_message(148 if args.sitl else 242)
            rtts.append(r.rtt_s)
            time.sleep(0.02)
        v.streamer.stop()
    finally:
        if v is not None:
            v.close()
        stop_process(peer)  # SIGTERM, then SIGKILL after 6 s: the scripted peer stops the same way
    who = "PX4 SITL" if args.sitl else "scripted peer"
    print(f"\nsetpoint stream at {args.rate:g} Hz (period {1e3 / args.rate:.1f} ms), {args.seconds:g} s per load, "
          f"peer: {who}, switch interval {sys.getswitchinterval() * 1e3:.1f} ms")
    print(f"{'load':<10}{'frames':>8}{'p50 ms':>9}{'p99 ms':>9}{'|dev| p99 ms':>14}{'|dev| max ms':>14}")
    for kind, s in rows:
        print(f"{kind:<10}{s['n']:>8d}{s['p50_ms']:>9.2f}{s['p99_ms']:>9.2f}{s['dev_p99_ms']:>14.2f}"
              f"{s['dev_max_ms']:>14.2f}")
    r = np.array(rtts) * 1e3
    print(f"\ncommand round trip (COMMAND_LONG REQUEST_MESSAGE -> COMMAND_ACK), n={len(r)}: "
          f"p50 {np.percentile(r, 50):.2f} ms, p99 {np.percentile(r, 99):.2f} ms, max {r.max():.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
