"""STATUSTEXT: the autopilot's words, reassembled from MAVLink 2 chunks and kept for a while.

A text longer than 50 characters comes as several STATUSTEXT with the same non-zero ``id`` and increasing
``chunk_seq``; the last chunk is shorter than 50 characters (it holds the terminating NUL). Pure bookkeeping:
callers pass the time.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
from typing import Any

CHUNK = 50
MAX_TEXT = 1000  # longer assembled texts are cut: a malformed or hostile sender cannot grow memory
MAX_PENDING = 4  # chunked texts under assembly at once
PENDING_MAX_AGE_S = 2.0  # a chunked text whose end never comes is delivered as it stands


@dataclass(frozen=True)
class StatusText:
    t_s: float  # monotonic time of arrival (of the last chunk)
    severity: int  # MAV_SEVERITY: 0 emergency .. 7 debug
    text: str


def _text_of(msg: Any) -> str:
    raw = msg.text
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).decode("utf-8", errors="replace")
    return str(raw).split("\x00", 1)[0]


class StatusTextAssembler:
    """Feed every STATUSTEXT; get back the complete texts. Keeps the last ``keep`` of them in :attr:`recent`."""

    def __init__(self, keep: int = 64) -> None:
        self.recent: collections.deque[StatusText] = collections.deque(maxlen=keep)
        self._pending: dict[int, tuple[float, int, list[str]]] = {}

    def feed(self, msg: Any, now_s: float) -> list[StatusText]:
        out = self._expire(now_s)
        text = _text_of(msg)
        sev = int(getattr(msg, "severity", 6))
        tid = int(getattr(msg, "id", 0) or 0)
        if tid == 0:
            out.append(self._done(now_s, sev, text))
            return out
        t_first, sev0, parts = self._pending.pop(tid, (now_s, sev, []))
        parts.append(text)
        if len(text) < CHUNK or sum(len(p) for p in parts) >= MAX_TEXT:
            out.append(self._done(now_s, sev0, "".join(parts)))
        else:
            if len(self._pending) >= MAX_PENDING:
                oldest = min(self._pending, key=lambda k: self._pending[k][0])
                _, s_old, p_old = self._pending.pop(oldest)
                out.append(self._done(now_s, s_old, "".join(p_old)))
            self._pending[tid] = (t_first, sev0, parts)
        return out

    def since(self, t_s: float) -> list[StatusText]:
        return [st for st in self.recent if st.t_s >= t_s]

    def _expire(self, now_s: float) -> list[StatusText]:
        old = [k for k, (t0, _, _) in self._pending.items() if now_s - t0 > PENDING_MAX_AGE_S]
        out = []
        for k in old:
            _, sev, parts = self._pending.pop(k)
            out.append(self._done(now_s, sev, "".join(parts)))
        return out

    def _done(self, now_s: float, severity: int, text: str) -> StatusText:
        st = StatusText(now_s, severity, text[:MAX_TEXT])
        self.recent.append(st)
        return st
