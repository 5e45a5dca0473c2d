"""Parameter get / set (PARAM_REQUEST_READ, PARAM_SET -> PARAM_VALUE), as MAVSDK's parameter client.

A read succeeds when a PARAM_VALUE with the same name comes back; a write when the PARAM_VALUE that comes back
carries the value written (an autopilot that refuses a value answers with the current one). Values are encoded
per dialect: PX4 integers bytewise in the float field, ArduPilot numerically cast.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mavlink_bridge.dialects import MAV_PARAM_TYPE_REAL32, Dialect
from mavlink_bridge.errors import ParamFailure


@dataclass(frozen=True)
class ParamValue:
    name: str
    value: float
    mav_type: int
    index: int
    count: int


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).rstrip("\x00")


class ParamClient:
    """Reads and writes one autopilot's parameters. Feed received messages to :meth:`on_message`."""

    def __init__(self, conn: Any, dialect: Dialect, target: tuple[int, int], timeout_s: float = 0.5,
                 retries: int = 5, clock: Callable[[], float] = time.monotonic) -> None:
        self._conn = conn
        self.dialect = dialect
        self.target = target
        self.timeout_s = timeout_s
        self.retries = retries
        self._clock = clock
        self._cond = threading.Condition()
        self._latest: dict[str, ParamValue] = {}
        self._seq: dict[str, int] = {}
        self._busy = threading.Lock()
        self.cache: dict[str, ParamValue] = {}

    def on_message(self, msg: Any) -> None:
        if msg.get_type() != "PARAM_VALUE":
            return
        ts, tc = self.target
        if (ts and msg.get_srcSystem() != ts) or (tc and msg.get_srcComponent() != tc):
            return
        name = _name(msg.param_id)
        pv = ParamValue(name, self.dialect.decode_param(float(msg.param_value), int(msg.param_type)),
                        int(msg.param_type), int(msg.param_index), int(msg.param_count))
        with self._cond:
            self._latest[name] = pv
            self._seq[name] = self._seq.get(name, 0) + 1
            self.cache[name] = pv
            self._cond.notify_all()

    def _check_name(self, name: str) -> bytes:
        if not name or len(name) > 16 or not name.isascii():
            raise ParamFailure(f"parameter name {name!r} must be 1..16 ASCII characters")
        return name.encode("ascii")

    def _exchange(self, name: str, send: Callable[[], None], what: str) -> ParamValue:
        """Send, and return the first PARAM_VALUE for ``name`` that arrives after it (re-send on timeout)."""
        with self._busy:
            for _ in range(self.retries + 1):
                with self._cond:
                    seq0 = self._seq.get(name, 0)
                send()
                deadline = self._clock() + self.timeout_s
                with self._cond:
                    while True:
                        if self._seq.get(name, 0) != seq0:
                            return self._latest[name]
                        left = deadline - self._clock()
                        if left <= 0:
                            break
                        self._cond.wait(left)
            raise ParamFailure(f"{what} {name}: no PARAM_VALUE after {self.retries + 1} requests "
                               f"({(self.retries + 1) * self.timeout_s:.1f} s)")

    def get(self, name: str) -> ParamValue:
        """Read one parameter by name. Raises :class:`ParamFailure`."""
        pid = self._check_name(name)
        ts, tc = self.target

        def send() -> None:
            self._conn.send(self._conn.mav.param_request_read_encode(ts, tc, pid, -1))

        return self._exchange(name, send, "read")

    def set(self, name: str, value: float, mav_type: int | None = None) -> ParamValue:
        """Write one parameter; its type is read first unless given. Raises :class:`ParamFailure`."""
        v = float(value)
        if not math.isfinite(v):
            raise ParamFailure(f"set {name}: value must be finite, got {value!r}")
        pid = self._check_name(name)
        if mav_type is None:
            mav_type = self.cache[name].mav_type if name in self.cache else self.get(name).mav_type
        if mav_type != MAV_PARAM_TYPE_REAL32:
            if v != round(v):
                raise ParamFailure(f"set {name}: integer parameter (type {mav_type}) needs a whole number, got {v}")
            v = float(round(v))
        raw = self.dialect.encode_param(v, mav_type)
        ts, tc = self.target

        def send() -> None:
            self._conn.send(self._conn.mav.param_set_encode(ts, tc, pid, raw, mav_type))

        pv = self._exchange(name, send, "set")
        if pv.mav_type != mav_type or not math.isclose(pv.value, v, rel_tol=1e-6, abs_tol=1e-6):
            raise ParamFailure(f"set {name} = {v:g} refused: the autopilot kept {pv.value:g} (type {pv.mav_type})")
        return pv
