"""The Zenoh router (python -m configs.wire.zenoh_router) on loopback: clients connected only to it by endpoint,
scouting off, reach each other through it; the containers' health probe (python -m configs.wire.health) says
healthy only when the message it waits for comes, with the wanted field value."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import pytest

from configs.wire.zenoh_session import open_session
from harness.ports import free_tcp_port
from harness.sitl_process import REPO

pytestmark = pytest.mark.integration


@pytest.fixture()
def router():
    port = free_tcp_port()
    p = subprocess.Popen([sys.executable, "-m", "configs.wire.zenoh_router", "--listen", f"tcp/127.0.0.1:{port}"],
                         cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = p.stdout.readline()  # "routing on ..." once it listens (start-up: imports, at most a few seconds)
    assert "routing on" in line, line
    yield f"tcp/127.0.0.1:{port}"
    p.terminate()
    assert p.wait(10) == 0


def _publish(ep: str, key: str, payloads: list[bytes], stop: threading.Event) -> threading.Thread:
    def run() -> None:
        s = open_session("client", connect=[ep], multicast_scouting=False)
        pub = s.declare_publisher(key)
        for _ in range(400):  # at most 20 s
            if stop.is_set():
                break
            for p in payloads:
                pub.put(p)
            time.sleep(0.05)
        s.close()
    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def test_clients_reach_each_other_only_through_the_router(router) -> None:
    a = open_session("client", connect=[router], multicast_scouting=False)
    b = open_session("client", connect=[router], multicast_scouting=False)
    got: list[bytes] = []
    sub = b.declare_subscriber("uav/uav2/**", lambda s: got.append(s.payload.to_bytes()))
    pub = a.declare_publisher("uav/uav2/companion/status")
    other = a.declare_publisher("uav/uav1/companion/status")  # another vehicle's key: not subscribed
    t_end = time.monotonic() + 10.0
    while len(got) < 20 and time.monotonic() < t_end:
        pub.put(b"two")
        other.put(b"one")
        time.sleep(0.02)
    sub.undeclare()
    a.close()
    b.close()
    assert len(got) >= 20 and set(got) == {b"two"}


def _health(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "configs.wire.health", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=60)


def test_health_probe_wants_the_message_and_the_field(router) -> None:
    key = "uav/uav9/companion/status"
    r = _health(key, "--connect", router, "--mode", "client", "--no-scouting", "--timeout", "1")
    assert r.returncode == 1 and f"nothing on {key} within 1 s" in r.stderr
    stop = threading.Event()
    th = _publish(router, key, [json.dumps({"health": {"link": False}}).encode()], stop)
    try:
        r = _health(key, "--connect", router, "--mode", "client", "--no-scouting", "--timeout", "3",
                    "--expect", "health.link=true")
        assert r.returncode == 1 and "health.link is False, not True" in r.stderr, r.stderr
        r = _health(key, "--connect", router, "--mode", "client", "--no-scouting", "--timeout", "5",
                    "--expect", "health.link=false")
        assert r.returncode == 0 and "ok" in r.stdout, r.stderr
        r = _health(key, "--connect", router, "--mode", "client", "--no-scouting", "--expect", "health.link")
        assert r.returncode == 2 and "FIELD=VALUE" in r.stderr
    finally:
        stop.set()
        th.join(10)


def test_router_that_cannot_listen_says_so() -> None:
    r = subprocess.run([sys.executable, "-m", "configs.wire.zenoh_router", "--listen", "tcp/203.0.113.1:7447"],
                       cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "zenoh_router: cannot open a zenoh session" in r.stderr
