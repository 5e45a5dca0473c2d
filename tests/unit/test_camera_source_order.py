"""The Zenoh camera source hands perception only frames newer than the last: a repeated or out-of-order frame is
counted as bad with its reason, a restarted sender clock (stamps back by more than 5 s) starts again."""

from __future__ import annotations

import json

import numpy as np

from companion.io.camera_source import ZenohCamera
from configs.camera import load_camera
from configs.wire.camera import encode_image, image_header


class _Bytes:
    def __init__(self, b: bytes) -> None:
        self._b = b

    def to_bytes(self) -> bytes:
        return self._b


class _Sample:
    def __init__(self, payload: bytes, attachment: bytes) -> None:
        self.payload, self.attachment = _Bytes(payload), _Bytes(attachment)


class _Session:
    def declare_subscriber(self, key, callback):
        return self


def _sample(stamp: float, seq: int) -> _Sample:
    cam = load_camera()
    rgb = np.full((cam.height, cam.width, 3), 90, np.uint8)
    return _Sample(encode_image(rgb, "bgr8"), json.dumps(image_header(stamp, seq, cam, "bgr8")).encode())


def test_repeated_and_out_of_order_frames_are_bad_a_clock_restart_is_not() -> None:
    src = ZenohCamera(_Session(), "uav1")
    got = []
    for stamp, seq in ((10.00, 1), (10.08, 2), (10.08, 2), (10.04, 3), (10.16, 4), (2.0, 1), (2.08, 2)):
        src._on_sample(_sample(stamp, seq))
        f = src.next_frame(0.0)
        got.append(None if f is None else (f.stamp_s, f.seq))
    assert got == [(10.0, 1), (10.08, 2), None, None, (10.16, 4), (2.0, 1), (2.08, 2)]
    received, dropped, bad = src.counters
    assert (received, dropped, bad) == (7, 0, 2)
    assert "10.040 s, not after the last frame's 10.080 s" in src.last_error
