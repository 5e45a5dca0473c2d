"""The Foxglove live view: ``foxglove-sdk``'s WebSocket server with the flight record's channels, live.

``python -m companion run ... --foxglove [PORT]`` (default 8765; ``--foxglove-host``, default 127.0.0.1, 0.0.0.0 to
be seen from another machine). In Foxglove: Open connection -> Foxglove WebSocket -> ``ws://HOST:PORT``. The
channels are the record's (:mod:`companion.io.record`): every companion message as JSON with its schema, the
frames, the calibration and the Foxglove views (:mod:`companion.io.foxglove_messages`) in protobuf. Messages are
stamped with the wall clock when sent (``log_time``); the autopilot's stamp stays in each message.

The server runs in the SDK's own threads; logging from any thread never blocks the mission (a slow client loses
old messages, the SDK's per-client backlog) and never raises into it (failures are counted in ``errors``).
"""

from __future__ import annotations

import threading
import time
from typing import Any

from companion.io import foxglove_messages as fxm
from configs.wire.companion import encode, key, name_of

CALIBRATION_PERIOD_S = 1.0  # the calibration is sent again this often (a client may connect at any time)


class LiveViewError(RuntimeError):
    """The server could not start (the port is taken, the host is not an address of this machine)."""


class LiveView:
    """A Foxglove WebSocket server on ``host:port`` (port 0: any free port; ``port`` says which)."""

    def __init__(self, port: int = 8765, host: str = "127.0.0.1", vehicle_id: str = "uav1") -> None:
        import foxglove

        self._fg = foxglove
        self.vehicle_id = vehicle_id
        self._ctx = foxglove.Context()
        try:
            self.server = foxglove.start_server(name=f"companion {vehicle_id}", host=host, port=int(port),
                                                context=self._ctx)
        except Exception as exc:  # the SDK raises its own error type for a port in use
            raise LiveViewError(f"Foxglove live view on {host}:{port}: {exc}") from None
        self.host = host
        self.port = self.server.port
        self._channels: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._last_calibration = -1e9
        self.sent = 0
        self.errors = 0
        self.last_error: str | None = None

    def _channel(self, topic: str, schema: Any, encoding: str) -> Any:
        with self._lock:
            ch = self._channels.get(topic)
            if ch is None:
                ch = self._channels[topic] = self._fg.Channel(topic, schema=schema, message_encoding=encoding,
                                                              context=self._ctx)
            return ch

    def _log(self, topic: str, schema_fn, encoding: str, data: bytes) -> None:
        try:
            ch = self._channels.get(topic) or self._channel(topic, schema_fn(), encoding)
            ch.log(data, log_time=time.time_ns())
            self.sent += 1
        except Exception as exc:
            self.errors += 1
            if self.last_error is None:
                self.last_error = f"{topic}: {type(exc).__name__}: {exc}"

    def write(self, msg: dict[str, Any]) -> None:
        """A companion message on its JSON channel ``uav/{id}/companion/<name>``, with the record's schema."""
        from companion.io.record import companion_channel_schema

        sid = msg["schema"]
        self._log(key(self.vehicle_id, name_of(sid)),
                  lambda: self._fg.Schema(name=sid, encoding="jsonschema", data=companion_channel_schema(sid)),
                  "json", encode(msg))

    def write_foxglove(self, m: fxm.FoxgloveMessage) -> None:
        """A Foxglove message (protobuf) on its topic."""
        self._log(m.topic, m.message.get_schema, "protobuf", m.message.encode())

    def write_frame(self, jpeg: bytes, stamp: float, seq: int, width: int, height: int) -> None:
        self.write_foxglove(fxm.FoxgloveMessage(f"uav/{self.vehicle_id}/camera/image", fxm.image(jpeg, stamp), stamp))

    def write_calibration(self, width: int, height: int, fx: float, fy: float, cx: float, cy: float,
                          stamp: float) -> None:
        now = time.monotonic()
        if now - self._last_calibration < CALIBRATION_PERIOD_S:
            return
        self._last_calibration = now
        self.write_foxglove(fxm.FoxgloveMessage(f"uav/{self.vehicle_id}/camera/calibration",
                                                fxm.calibration(width, height, fx, fy, cx, cy, stamp), stamp))

    def close(self) -> None:
        """Stop the server; idempotent."""
        try:
            self.server.stop()
        except Exception:
            pass
