"""``python -m sitl run`` stops within 2 s of SIGINT or SIGTERM, every time: 50 stops in a row, alternating the
two signals, at random moments (during start-up, or up to 1 s after the first MAVLink frame).

Two ways a stop hung or was lost: the signal handler called ``threading.Event.set()``, which can block on the lock
``Event.wait()`` holds as it returns, and a signal during the imports came before the handler (a background job's
SIGINT is inherited as ignored). The handler now sets a lock-free flag and is installed before the imports
(``sitl.stop_signal``).
"""

from __future__ import annotations

import random
import signal
import socket
import subprocess
import time

import pytest

from harness.sitl_process import SitlProcess, start_sitl

pytestmark = [pytest.mark.integration, pytest.mark.timeout(600)]
STOPS = 50
# the README's promise; a stop takes about 0.1 s on an idle machine (interpreter and JSBSim teardown)
STOP_BOUND_S = 2.0


def test_fifty_stops_in_a_row_each_within_2_s(tmp_path):
    rng = random.Random(20)
    took: list[float] = []
    for i in range(STOPS):
        sig = signal.SIGINT if i % 2 else signal.SIGTERM
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
            rx.bind(("127.0.0.1", 0))
            rx.settimeout(60.0)  # start-up on a loaded machine: imports, JSBSim model load
            port, log_path = rx.getsockname()[1], tmp_path / f"stop{i}.log"
            s = SitlProcess(start_sitl(port, "empty", log_path=log_path), port, log_path)
            try:
                early = i % 5 == 4
                if early:  # during start-up (imports, configs, model load), once the handler is in place
                    t_end = time.monotonic() + 30.0
                    while "sitl: starting" not in s.log() and time.monotonic() < t_end and s.proc.poll() is None:
                        time.sleep(0.005)
                    time.sleep(rng.uniform(0.0, 0.3))
                else:
                    rx.recvfrom(4096)  # the first MAVLink frame: the main loop runs
                    time.sleep(rng.uniform(0.0, 1.0))
                t0 = time.monotonic()
                s.proc.send_signal(sig)
                try:
                    s.proc.wait(STOP_BOUND_S)
                except subprocess.TimeoutExpired:
                    pytest.fail(f"stop {i} ({sig.name}) still running {STOP_BOUND_S} s after the signal:\n"
                                f"{s.log()[-3000:]}")
                took.append(time.monotonic() - t0)
                # Only after "sitl: starting": before ``python -m sitl`` installs its handler (the interpreter's
                # own start-up) a signal has its inherited disposition, and a shell's background job inherits
                # SIGINT ignored; from the handler on every stop is clean, during the imports too
                assert s.proc.returncode == 0, f"stop {i} ({sig.name}) exit {s.proc.returncode}:\n{s.log()[-3000:]}"
                assert f"signal {int(sig)}" in s.log() and "stopping" in s.log()
            finally:
                s.stop()
    assert len(took) == STOPS
    print(f"{STOPS} stops: median {sorted(took)[STOPS // 2]:.3f} s, max {max(took):.3f} s")
