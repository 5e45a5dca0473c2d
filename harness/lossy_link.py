"""A lossy UDP path between two MAVLink peers, for tests and benches: seeded loss, delay and bursts, both ways.

The kernel's ``netem`` queueing discipline is what one would use on a Linux router; it is not available on every
machine (CI containers, these test machines answer "unknown qdisc"), so this relay does the same in user space:

    SITL --udp--> [listen_port] relay [own port] --udp--> the companion's udpin port
    SITL <-------------------- relay <---------------------- the companion's replies

The SITL sends to ``listen_port`` (its ``--mavlink-out``, or the port the demo gives it) and the relay forwards to
``to_port``, where the companion listens (``udpin``); the companion answers the relay's own socket, and those
datagrams go back to the address the SITL last sent from. Each direction has its own :class:`Impairment` (its own
seeded generator), so a run is repeatable packet by packet for the same traffic.

    python -m harness.lossy_link --listen 14560 --to 14540 --loss 0.2 --delay-ms 100 --seed 1
"""

from __future__ import annotations

import argparse
import heapq
import math
import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

MAX_DATAGRAM = 65535
MAX_QUEUED = 10000  # datagrams held for their delay, per relay; beyond that new ones are dropped (counted)


@dataclass
class Impairment:
    """One direction's impairment: each datagram is lost with probability ``loss``; with ``burst_s`` > 0 losses come
    in whole windows instead (time cut into ``burst_s`` windows, each lost entirely with probability ``loss``: 5 %
    with 1 s bursts loses about one second in twenty); a datagram that survives is delivered ``delay_s`` later
    (plus a uniform ``jitter_s``; order kept: a datagram never overtakes the one before). ``seed`` makes it
    repeatable."""

    loss: float = 0.0
    delay_s: float = 0.0
    burst_s: float = 0.0
    jitter_s: float = 0.0
    seed: int = 0
    _rng: random.Random = field(init=False, repr=False)
    _window: int = field(default=-1, init=False, repr=False)
    _window_lost: bool = field(default=False, init=False, repr=False)
    _last_due_s: float = field(default=-math.inf, init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("loss", "delay_s", "burst_s", "jitter_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if self.loss > 1.0:
            raise ValueError(f"loss is a probability (0..1), got {self.loss}")
        self._rng = random.Random(self.seed)

    def decide(self, t_s: float) -> float | None:
        """For a datagram arriving at ``t_s`` (s, any monotonic clock): the time to deliver it, or None (lost)."""
        if self.burst_s > 0.0:
            w = math.floor(t_s / self.burst_s)
            if w != self._window:
                self._window, self._window_lost = w, self._rng.random() < self.loss
            if self._window_lost:
                return None
        elif self._rng.random() < self.loss:
            return None
        due = t_s + self.delay_s + (self._rng.uniform(0.0, self.jitter_s) if self.jitter_s > 0.0 else 0.0)
        due = max(due, self._last_due_s)  # FIFO, as one path's queue is
        self._last_due_s = due
        return due


@dataclass
class RelayCounters:
    """Datagrams per direction: ``down`` from the listening side (the SITL) to ``to_port``, ``up`` back."""

    received: dict[str, int] = field(default_factory=lambda: {"down": 0, "up": 0})
    dropped: dict[str, int] = field(default_factory=lambda: {"down": 0, "up": 0})
    delivered: dict[str, int] = field(default_factory=lambda: {"down": 0, "up": 0})
    overflow: int = 0


class LossyRelay:
    """The relay's thread (``start``/``close``, or a ``with`` block). ``down``: the impairment on datagrams from
    the listening side to ``to_port``; ``up``: on the way back. Both sockets on ``host`` (loopback by default).
    ``tap``: sees every datagram as it arrives, before the impairment (a test's record of what was sent on the
    wire: ``Impairment()`` both ways makes the relay a plain tap)."""

    def __init__(self, listen_port: int, to_port: int, down: Impairment, up: Impairment,
                 host: str = "127.0.0.1", tap: Callable[[str, float, bytes], None] | None = None) -> None:
        self.down, self.up = down, up
        self._tap = tap  # called with (direction, monotonic time, datagram) for each datagram received
        self.counters = RelayCounters()
        self._to = (host, int(to_port))
        self._a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # faces the listening side (the SITL)
        self._a.bind((host, int(listen_port)))
        self._b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # faces to_port (the companion)
        self._b.bind((host, 0))
        self.listen_port = int(self._a.getsockname()[1])
        self._peer_a: tuple[str, int] | None = None
        self._queue: list[tuple[float, int, str, bytes]] = []
        self._seq = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-relay", daemon=True)

    def start(self) -> LossyRelay:
        self._thread.start()
        return self

    def __enter__(self) -> LossyRelay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._a.close()
        self._b.close()

    def _receive(self, sock: socket.socket, direction: str, imp: Impairment, now: float) -> None:
        try:
            data, addr = sock.recvfrom(MAX_DATAGRAM)
        except OSError:
            return
        c = self.counters
        c.received[direction] += 1
        if self._tap is not None:
            self._tap(direction, now, data)
        if direction == "down":
            self._peer_a = addr
        due = imp.decide(now)
        if due is None:
            c.dropped[direction] += 1
        elif len(self._queue) >= MAX_QUEUED:
            c.overflow += 1
        else:
            self._seq += 1
            heapq.heappush(self._queue, (due, self._seq, direction, data))

    def _deliver(self, now: float) -> None:
        while self._queue and self._queue[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._queue)
            try:
                if direction == "down":
                    self._b.sendto(data, self._to)
                elif self._peer_a is not None:
                    self._a.sendto(data, self._peer_a)
                else:
                    continue
                self.counters.delivered[direction] += 1
            except OSError:  # nobody listens there (yet): lost, as on a network
                pass

    def _run(self) -> None:
        socks = {self._a: ("down", self.down), self._b: ("up", self.up)}
        while not self._stop.is_set():
            now = time.monotonic()
            timeout = 0.05 if not self._queue else min(0.05, max(0.0, self._queue[0][0] - now))
            try:
                ready, _, _ = select.select(list(socks), [], [], timeout)
            except (OSError, ValueError):  # closed under us
                return
            now = time.monotonic()
            for s in ready:
                self._receive(s, *socks[s], now)
            self._deliver(now)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--listen", type=int, required=True, help="UDP port the SITL (or autopilot) sends to")
    ap.add_argument("--to", type=int, required=True, help="UDP port the companion listens on (udpin)")
    ap.add_argument("--loss", type=float, default=0.0, help="loss probability per datagram, or per burst (0..1)")
    ap.add_argument("--delay-ms", type=float, default=0.0, help="one-way delay (ms)")
    ap.add_argument("--burst-s", type=float, default=0.0, help="losses in whole windows of this length (s)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    relay = LossyRelay(a.listen, a.to, Impairment(a.loss, a.delay_ms / 1000.0, a.burst_s, seed=a.seed),
                       Impairment(a.loss, a.delay_ms / 1000.0, a.burst_s, seed=a.seed + 1)).start()
    try:
        while True:
            time.sleep(5.0)
            c = relay.counters
            print(f"down {c.delivered['down']}/{c.received['down']}  up {c.delivered['up']}/{c.received['up']}",
                  flush=True)
    except KeyboardInterrupt:
        return 0
    finally:
        relay.close()


if __name__ == "__main__":
    raise SystemExit(main())
