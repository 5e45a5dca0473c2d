"""The companion's output: each message published on Zenoh under ``uav/{id}/companion/<name>`` and handed to the
sinks (the flight record, the Foxglove live view) together with its Foxglove views
(:mod:`companion.io.foxglove_messages`), from any thread. Publishing never raises into the mission: failures are
counted."""

from __future__ import annotations

import threading
from typing import Any

from companion.io import foxglove_messages as fxm
from configs.wire.companion import encode, key, message


class Output:
    """``session``: an open ``zenoh.Session`` or None (sinks only); ``record`` and ``live``: a
    :class:`~companion.io.record.FlightRecord` and a :class:`~companion.io.live_view.LiveView`, or None. Both
    sinks take ``write(msg)``, ``write_foxglove(m)``, ``write_frame(...)`` and ``write_calibration(...)``."""

    def __init__(self, session, vehicle_id: str, record=None, live=None) -> None:
        self.session = session
        self.vehicle_id = vehicle_id
        self.record = record
        self.live = live
        self._pubs: dict[str, Any] = {}
        self._lock = threading.Lock()
        self.published = 0
        self.errors = 0
        self.last_error = ""

    @property
    def sinks(self) -> list:
        return [s for s in (self.record, self.live) if s is not None]

    def _pub(self, name: str):
        with self._lock:
            pub = self._pubs.get(name)
            if pub is None and self.session is not None:
                pub = self.session.declare_publisher(key(self.vehicle_id, name))
                self._pubs[name] = pub
            return pub

    def publish(self, name: str, stamp: float, **fields: Any) -> dict | None:
        """Build, publish and hand one message to the sinks; returns it (None when it could not be built)."""
        try:
            msg = message(name, self.vehicle_id, stamp, **fields)
            pub = self._pub(name)
            if pub is not None:
                pub.put(encode(msg))
            sinks = self.sinks
            if sinks:
                views = fxm.from_message(msg)
                for s in sinks:
                    s.write(msg)
                    for v in views:
                        s.write_foxglove(v)
            self.published += 1
            return msg
        except Exception as exc:  # a failed publish must never stop the mission
            self._fail(name, exc)
            return None

    def frame(self, jpeg: bytes, stamp: float, seq: int, width: int, height: int,
              fx: float, fy: float, cx: float, cy: float) -> None:
        """A camera frame (JPEG, stamp s since autopilot boot) and its pinhole intrinsics (px) to the sinks."""
        for s in self.sinks:
            try:
                s.write_calibration(width, height, fx, fy, cx, cy, stamp)
                s.write_frame(jpeg, stamp, seq, width, height)
            except Exception as exc:
                self._fail("frame", exc)

    def location(self, lat_deg: float, lon_deg: float, alt_amsl_m: float, stamp: float) -> None:
        """The vehicle's global position (the autopilot's) as a Foxglove LocationFix to the sinks."""
        try:
            fix = fxm.location(lat_deg, lon_deg, alt_amsl_m, stamp)
            if fix is None:
                return
            m = fxm.FoxgloveMessage(f"uav/{self.vehicle_id}/foxglove/location", fix, float(stamp))
            for s in self.sinks:
                s.write_foxglove(m)
        except Exception as exc:
            self._fail("location", exc)

    def _fail(self, name: str, exc: Exception) -> None:
        self.errors += 1
        self.last_error = f"{name}: {type(exc).__name__}: {exc}"

    def close(self) -> None:
        with self._lock:
            for pub in self._pubs.values():
                try:
                    pub.undeclare()
                except Exception:
                    pass
            self._pubs.clear()
