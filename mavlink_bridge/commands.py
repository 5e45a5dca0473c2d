"""COMMAND_LONG with acknowledgement matching and retries (MAVSDK's rule).

Each transmission waits ``timeout_s`` (0.5 s) for a COMMAND_ACK, up to ``retries`` (3) re-transmissions of the
same frame (confirmation 0). ACCEPTED succeeds; DENIED / UNSUPPORTED / TEMPORARILY_REJECTED / FAILED /
CANCELLED are final (no retry); IN_PROGRESS extends the wait to ``in_progress_timeout_s`` (3 s).
An ACK matches when its command id is ours, its sender is the command's target (when non-zero) and its
target is 0 or our own ids. Only one command per command id is in flight; others wait their turn.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from mavlink_bridge.errors import CommandRefused, CommandTimeout

MAV_RESULT = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
              5: "IN_PROGRESS", 6: "CANCELLED"}
ACCEPTED = 0
IN_PROGRESS = 5

COMMAND_NAMES = {16: "NAV_WAYPOINT", 20: "NAV_RETURN_TO_LAUNCH", 21: "NAV_LAND", 22: "NAV_TAKEOFF",
                 176: "DO_SET_MODE", 400: "COMPONENT_ARM_DISARM", 511: "SET_MESSAGE_INTERVAL",
                 512: "REQUEST_MESSAGE", 520: "REQUEST_AUTOPILOT_CAPABILITIES"}


@dataclass(frozen=True)
class CommandResult:
    command: int
    result: int
    attempts: int
    rtt_s: float  # from the first transmission to the final ack
    progress: int = 0  # last IN_PROGRESS percentage (255 = unknown)


class _Pending:
    __slots__ = ("command", "target", "event", "ack", "in_progress")

    def __init__(self, command: int, target: tuple[int, int]) -> None:
        self.command = command
        self.target = target
        self.event = threading.Event()
        self.ack: Any = None
        self.in_progress: Any = None


class CommandSender:
    """Sends COMMAND_LONG through ``send`` (a :class:`~mavlink_bridge.connection.Connection`'s) and matches acks.

    Feed every received message to :meth:`on_message`.
    """

    def __init__(self, conn: Any, own_ids: tuple[int, int], timeout_s: float = 0.5, retries: int = 3,
                 in_progress_timeout_s: float = 3.0, clock: Callable[[], float] = time.monotonic) -> None:
        self._conn = conn
        self.own_ids = own_ids
        self.timeout_s = timeout_s
        self.retries = retries
        self.in_progress_timeout_s = in_progress_timeout_s
        self._clock = clock
        self._lock = threading.Lock()
        self._pending: dict[int, _Pending] = {}
        self._per_command: dict[int, threading.Lock] = {}

    def on_message(self, msg: Any) -> None:
        if msg.get_type() != "COMMAND_ACK":
            return
        with self._lock:
            p = self._pending.get(int(msg.command))
        if p is None:
            return
        ts, tc = p.target
        if ts and msg.get_srcSystem() != ts:
            return
        if tc and msg.get_srcComponent() != tc:
            return
        ack_ts = getattr(msg, "target_system", 0)
        ack_tc = getattr(msg, "target_component", 0)
        if ack_ts not in (0, self.own_ids[0]) or ack_tc not in (0, self.own_ids[1]):
            return  # an ack for somebody else's command (a ground station's)
        if msg.result == IN_PROGRESS:
            p.in_progress = msg
        else:
            p.ack = msg
        p.event.set()

    def command_long(self, command: int, params: Sequence[float], target: tuple[int, int],
                     name: str | None = None) -> CommandResult:
        """Send and wait for the final ack. Raises :class:`CommandRefused` or :class:`CommandTimeout`."""
        name = name or COMMAND_NAMES.get(command, f"MAV_CMD_{command}")
        if len(params) != 7:
            raise ValueError(f"{name}: COMMAND_LONG takes 7 parameters, got {len(params)}")
        p7 = [float(v) for v in params]
        for v in p7:
            if math.isinf(v):
                raise ValueError(f"{name}: parameters must be finite or NaN (unset), got {p7}")
        with self._lock:
            cmd_lock = self._per_command.setdefault(command, threading.Lock())
        with cmd_lock:
            pend = _Pending(command, target)
            with self._lock:
                self._pending[command] = pend
            try:
                return self._run(pend, p7, name)
            finally:
                with self._lock:
                    self._pending.pop(command, None)

    def _run(self, pend: _Pending, p7: list[float], name: str) -> CommandResult:
        ts, tc = pend.target
        msg = self._conn.mav.command_long_encode(ts, tc, pend.command, 0, *p7)
        t0 = self._clock()
        self._conn.send(msg)
        attempts = 1
        progress = 0
        deadline = self._clock() + self.timeout_s
        while True:
            left = deadline - self._clock()
            if left > 0 and pend.event.wait(left):
                pend.event.clear()
                if pend.ack is not None:
                    res = int(pend.ack.result)
                    if res == ACCEPTED:
                        return CommandResult(pend.command, res, attempts, self._clock() - t0, progress)
                    raise CommandRefused(pend.command, name, res, MAV_RESULT.get(res, "UNKNOWN"),
                                         int(getattr(pend.ack, "result_param2", 0) or 0))
                if pend.in_progress is not None:
                    progress = int(getattr(pend.in_progress, "progress", 255))
                    pend.in_progress = None
                    deadline = self._clock() + self.in_progress_timeout_s
                continue
            if left > 0:
                continue
            if attempts > self.retries:
                raise CommandTimeout(pend.command, name, attempts, self._clock() - t0)
            self._conn.send(msg)  # the same frame again (confirmation stays 0, as MAVSDK)
            attempts += 1
            deadline = self._clock() + self.timeout_s
