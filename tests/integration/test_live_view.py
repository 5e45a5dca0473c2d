"""The Foxglove live view (``python -m companion run --foxglove``) over a WebSocket on 127.0.0.1: a client of
Foxglove's protocol receives frames, boxes and the pose; a taken port is a clear error."""

from __future__ import annotations

import asyncio
import base64
import json
import struct
import threading
import time

import cv2
import numpy as np
import pytest

from companion.io.record import protobuf_class
from companion.io.zenoh_output import Output
from tests.unit.test_foxglove_output import _fly_a_little

pytestmark = pytest.mark.integration


def test_live_view_serves_frames_boxes_and_pose_to_a_websocket_client() -> None:
    import websockets  # a dev dependency (pyproject [dev])
    from companion.io.live_view import LiveView

    live = LiveView(port=0)
    out = Output(None, "uav1", live=live)
    stop = threading.Event()

    def feed() -> None:  # the runtime's threads, at 12.5 Hz, until the client has what it wants (at most 20 s)
        t_end = time.monotonic() + 20.0
        i = 0
        while not stop.is_set() and time.monotonic() < t_end:
            _fly_a_little(out, n=1)
            i += 1
            time.sleep(0.08)

    want = {"uav/uav1/camera/image", "uav/uav1/foxglove/image_annotations", "uav/uav1/foxglove/transforms",
            "uav/uav1/companion/telemetry"}

    async def client() -> tuple[dict, dict, dict]:
        got: dict[int, list[bytes]] = {}
        chans: dict[int, dict] = {}
        async with websockets.connect(f"ws://127.0.0.1:{live.port}",
                                      subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]) as ws:
            t_end = time.monotonic() + 15.0
            while time.monotonic() < t_end:
                if {chans[k]["topic"] for k, v in got.items() if len(v) >= 3} >= want:
                    break
                m = await asyncio.wait_for(ws.recv(), 5.0)
                if isinstance(m, str):
                    j = json.loads(m)
                    if j["op"] == "advertise":
                        new = [c for c in j["channels"] if c["id"] not in chans]
                        chans.update({c["id"]: c for c in new})
                        await ws.send(json.dumps({"op": "subscribe",
                                                  "subscriptions": [{"id": c["id"], "channelId": c["id"]} for c in new]}))
                elif m[0] == 1:  # message data: opcode, subscription id (u32), log time (u64), payload
                    sub, _log_ns = struct.unpack_from("<IQ", m, 1)
                    got.setdefault(sub, []).append(m[13:])
        return chans, got, {c["topic"]: c for c in chans.values()}

    th = threading.Thread(target=feed, daemon=True)
    th.start()
    try:
        chans, got, by_topic = asyncio.run(client())
    finally:
        stop.set()
        th.join(5.0)
        live.close()
    received = {chans[k]["topic"]: v for k, v in got.items()}
    assert set(received) >= want, sorted(received)
    img = by_topic["uav/uav1/camera/image"]
    assert img["schemaName"] == "foxglove.CompressedImage" and img["encoding"] == "protobuf"
    cls = protobuf_class(img["schemaName"], base64.b64decode(img["schema"]))
    frame = cls.FromString(received["uav/uav1/camera/image"][0])
    assert frame.format == "jpeg" and cv2.imdecode(np.frombuffer(frame.data, np.uint8), cv2.IMREAD_COLOR).shape == (48, 64, 3)
    ann = by_topic["uav/uav1/foxglove/image_annotations"]
    boxes = protobuf_class(ann["schemaName"], base64.b64decode(ann["schema"])).FromString(
        received["uav/uav1/foxglove/image_annotations"][0])
    assert len(boxes.points) >= 1
    tel = json.loads(received["uav/uav1/companion/telemetry"][0])
    assert tel["pos_ned_m"] == [1.0, 2.0, -10.0]
    assert out.errors == 0 and live.errors == 0, (out.last_error, live.last_error)


def test_live_view_on_a_taken_port_is_a_clear_error() -> None:
    from companion.io.live_view import LiveView, LiveViewError

    first = LiveView(port=0)
    try:
        with pytest.raises(LiveViewError, match=f"127.0.0.1:{first.port}.*in use"):
            LiveView(port=first.port)
    finally:
        first.close()
