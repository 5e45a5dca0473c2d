"""The companion's output: each message published on Zenoh under ``uav/{id}/companion/<name>`` and written to the
flight record, from any thread. Publishing never raises into the mission: failures are counted."""

from __future__ import annotations

import threading
from typing import Any

from configs.wire.companion import encode, key, message


class Output:
    """``session``: an open ``zenoh.Session`` or None (record only); ``record``: a FlightRecord or None."""

    def __init__(self, session, vehicle_id: str, record=None) -> None:
        self.session = session
        self.vehicle_id = vehicle_id
        self.record = record
        self._pubs: dict[str, Any] = {}
        self._lock = threading.Lock()
        self.published = 0
        self.errors = 0
        self.last_error = ""

    def _pub(self, name: str):
        with self._lock:
            pub = self._pubs.get(name)
            if pub is None and self.session is not None:
                pub = self.session.declare_publisher(key(self.vehicle_id, name))
                self._pubs[name] = pub
            return pub

    def publish(self, name: str, stamp: float, **fields: Any) -> dict | None:
        """Build, publish and record one message; returns it (None when it could not be built)."""
        try:
            msg = message(name, self.vehicle_id, stamp, **fields)
            pub = self._pub(name)
            if pub is not None:
                pub.put(encode(msg))
            if self.record is not None:
                self.record.write(msg)
            self.published += 1
            return msg
        except Exception as exc:  # a failed publish must never stop the mission
            self.errors += 1
            self.last_error = f"{name}: {type(exc).__name__}: {exc}"
            return None

    def close(self) -> None:
        with self._lock:
            for pub in self._pubs.values():
                try:
                    pub.undeclare()
                except Exception:
                    pass
            self._pubs.clear()
