"""The Foxglove live view (``python -m companion run --foxglove``) over a WebSocket on 127.0.0.1: a client of
Foxglove's protocol receives frames, boxes and the pose; a taken port is a clear error."""

from __future__ import annotations

import json
import threading
import time

import cv2
import numpy as np
import pytest

from companion.io.zenoh_output import Output
from tests.unit.test_foxglove_output import _fly_a_little

pytestmark = pytest.mark.integration


def test_live_view_serves_frames_boxes_and_pose_to_a_websocket_client() -> None:
    """The harness's client of Foxglove's protocol (what the hand-over flight test uses) against the live view fed
    as the runtime feeds it, at 12.5 Hz, until every wanted topic has 3 messages (at most 20 s)."""
    from companion.io.live_view import LiveView
    from harness.foxglove_client import start_client

    live = LiveView(port=0)
    out = Output(None, "uav1", live=live)
    stop = threading.Event()
    want = {"uav/uav1/camera/image", "uav/uav1/foxglove/image_annotations", "uav/uav1/foxglove/transforms",
            "uav/uav1/companion/telemetry"}
    got, th = start_client(live.port, stop, connect_timeout_s=15.0, max_s=30.0)
    try:
        t_end = time.monotonic() + 20.0
        while time.monotonic() < t_end and not {t for t, n in dict(got.counts).items() if n >= 3} >= want:
            _fly_a_little(out, n=1)
            time.sleep(0.08)
    finally:
        stop.set()
        th.join(5.0)
        live.close()
    assert got.error is None, got.error
    assert set(got.counts) >= want, sorted(got.counts)
    img = got.channels["uav/uav1/camera/image"]
    assert img["schemaName"] == "foxglove.CompressedImage" and img["encoding"] == "protobuf"
    frame = got.decoded("uav/uav1/camera/image")
    assert frame.format == "jpeg" and cv2.imdecode(np.frombuffer(frame.data, np.uint8), cv2.IMREAD_COLOR).shape == (48, 64, 3)
    assert len(got.decoded("uav/uav1/foxglove/image_annotations").points) >= 1
    tel = json.loads(got.first["uav/uav1/companion/telemetry"])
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
