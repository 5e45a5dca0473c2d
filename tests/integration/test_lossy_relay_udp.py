"""The lossy relay on loopback: datagrams both ways, about the configured share lost, none early, order kept."""

import socket
import time

from harness.lossy_link import Impairment, LossyRelay
from harness.ports import free_udp_port


def test_relay_both_ways_with_loss_and_delay():
    comp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the companion's udpin socket
    comp.bind(("127.0.0.1", 0))
    sitl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the SITL's socket
    sitl.bind(("127.0.0.1", 0))
    comp.settimeout(0.001)
    sitl.settimeout(0.001)
    relay = LossyRelay(free_udp_port(), comp.getsockname()[1], Impairment(0.2, 0.1, seed=1),
                       Impairment(0.2, 0.1, seed=2))
    n = 400
    sent_at: dict[bytes, float] = {}
    got_down: list[tuple[bytes, float]] = []
    got_up: list[bytes] = []
    with relay:
        to_relay = ("127.0.0.1", relay.listen_port)
        reply_to = None
        t_end = time.monotonic() + 20.0  # bound: 400 datagrams at 2 ms take about 1 s; a loaded machine more
        i = 0
        while time.monotonic() < t_end and (i < n or time.monotonic() < t_last + 0.5):
            if i < n:
                msg = b"down%04d" % i
                sent_at[msg] = time.monotonic()
                sitl.sendto(msg, to_relay)
                i += 1
                t_last = time.monotonic()
                if reply_to is not None:
                    comp.sendto(b"up%04d" % i, reply_to)
            for sock, sink in ((comp, "down"), (sitl, "up")):
                try:
                    data, addr = sock.recvfrom(100)
                except socket.timeout:
                    continue
                if sink == "down":
                    got_down.append((data, time.monotonic()))
                    reply_to = addr  # the relay's own port: the companion answers where a frame came from
                else:
                    got_up.append(data)
    comp.close()
    sitl.close()
    c = relay.counters
    assert c.received["down"] == n
    assert 0.12 * n <= c.dropped["down"] <= 0.28 * n  # seeded: the same count every run for the same traffic
    assert len(got_down) == c.delivered["down"] == n - c.dropped["down"]
    assert all(t - sent_at[m] >= 0.1 - 1e-3 for m, t in got_down)  # never early
    seqs = [int(m[4:]) for m, _ in got_down]
    assert seqs == sorted(seqs)  # never reordered
    assert c.received["up"] > 100 and 0.1 * c.received["up"] <= c.dropped["up"] <= 0.3 * c.received["up"]
    assert len(got_up) >= 0.5 * c.received["up"] and all(m.startswith(b"up") for m in got_up)
