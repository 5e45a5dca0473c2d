"""A Foxglove WebSocket client for tests and the demo: what a Foxglove app connected to the companion's live view
(``--foxglove PORT``) receives, counted per topic.

It speaks the Foxglove WebSocket protocol as the app does: subprotocol ``foxglove.sdk.v1`` (or the older
``foxglove.websocket.v1``), waits for ``advertise``, subscribes to every channel, and reads binary
``messageData`` frames (opcode 1, subscription id u32, log time u64, payload). Bounded: it retries the connection
until ``connect_timeout_s`` and stops at ``stop`` or ``max_s``.
"""

from __future__ import annotations

import asyncio
import json
import struct
import threading
import time
from dataclasses import dataclass, field


@dataclass
class LiveLog:
    """What the client received: per topic the message count, the channel as advertised and the first payload."""

    counts: dict[str, int] = field(default_factory=dict)
    channels: dict[str, dict] = field(default_factory=dict)
    first: dict[str, bytes] = field(default_factory=dict)
    connected_after_s: float | None = None
    error: str | None = None

    def decoded(self, topic: str):
        """The first protobuf message received on ``topic``, parsed with the schema the server advertised."""
        import base64

        from companion.io.record import protobuf_class

        c = self.channels[topic]
        return protobuf_class(c["schemaName"], base64.b64decode(c["schema"])).FromString(self.first[topic])

    def summary(self) -> dict:
        """JSON-able: counts and schema names per topic, the first frame's size, when it connected, the error."""
        out = {"counts": dict(self.counts), "schemas": {t: c.get("schemaName") for t, c in self.channels.items()},
               "connected_after_s": self.connected_after_s, "error": self.error, "first_frame_shape": None,
               "first_boxes": None}
        try:
            import cv2
            import numpy as np

            img = self.decoded(next(t for t in self.first if t.endswith("/camera/image")))
            out["first_frame_shape"] = list(cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_COLOR).shape)
            ann = self.decoded(next(t for t in self.first if t.endswith("/foxglove/image_annotations")))
            out["first_boxes"] = len(ann.points)
        except (StopIteration, KeyError, ValueError, AttributeError):
            pass
        return out


def start_client(port: int, stop: threading.Event, host: str = "127.0.0.1", connect_timeout_s: float = 90.0,
                 max_s: float = 900.0) -> tuple[LiveLog, threading.Thread]:
    """Run the client in a daemon thread; returns its log (filled as messages come) and the thread."""
    out = LiveLog()
    th = threading.Thread(target=lambda: asyncio.run(_run(host, port, stop, out, connect_timeout_s, max_s)),
                          name="foxglove-client", daemon=True)
    th.start()
    return out, th


async def _run(host: str, port: int, stop: threading.Event, out: LiveLog, connect_timeout_s: float,
               max_s: float) -> None:
    import websockets

    t0 = time.monotonic()
    ws = None
    while ws is None:
        if stop.is_set():
            return
        try:
            ws = await websockets.connect(f"ws://{host}:{port}", max_size=None,
                                          subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"])
        except OSError:
            if time.monotonic() - t0 > connect_timeout_s:
                out.error = f"no live view on {host}:{port} after {connect_timeout_s:.0f} s"
                return
            await asyncio.sleep(0.5)
    out.connected_after_s = time.monotonic() - t0
    subs: dict[int, str] = {}
    try:
        while not stop.is_set() and time.monotonic() - t0 < max_s:
            try:
                m = await asyncio.wait_for(ws.recv(), 0.5)
            except asyncio.TimeoutError:
                continue
            if isinstance(m, str):
                j = json.loads(m)
                if j.get("op") == "advertise":
                    new = [c for c in j["channels"] if c["id"] not in subs]
                    for c in new:
                        subs[c["id"]] = c["topic"]
                        out.channels[c["topic"]] = c
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": c["id"], "channelId": c["id"]} for c in new]}))
            elif len(m) >= 13 and m[0] == 1:
                sub, _log_ns = struct.unpack_from("<IQ", m, 1)
                topic = subs.get(sub)
                if topic is not None:
                    out.counts[topic] = out.counts.get(topic, 0) + 1
                    out.first.setdefault(topic, bytes(m[13:]))
    except websockets.exceptions.ConnectionClosed:  # the companion exited: keep what came
        pass
    except Exception as exc:
        out.error = f"{type(exc).__name__}: {exc}"
    finally:
        await ws.close()
