"""Camera faults on the Zenoh path, for tests and benches: a relay between the SITL's camera and the companion's.

    SITL --uav/{src}/camera/image--> relay --uav/{dst}/camera/image--> companion

The relay passes every sample on (payload and attachment as they came) or, while a fault is set, hurts it:

- ``stop``: frames stop;
- ``late``: the header's stamp 1 s older than the frame (a camera path that lags);
- ``reorder``: frames swapped in pairs (the older one arrives second: out of order);
- ``repeat``: each frame twice (the same stamp and seq);
- ``bad_jpeg``: the image bytes' first 2 KiB overwritten (markers and tables gone: no decoder makes an image of it);
- ``wrong_size``: the header says twice the image's width and height;
- ``other_camera``: a consistent frame of another camera (half the size, intrinsics to match);
- ``no_attachment``: the header missing;
- ``bad_attachment``: a header that does not satisfy its schema (a stamp that is text).
"""

from __future__ import annotations

import json
import random
import threading

import cv2

from configs.wire.camera import decode_frame, encode_image, image_key

KINDS = ("stop", "late", "reorder", "repeat", "bad_jpeg", "wrong_size", "other_camera", "no_attachment",
         "bad_attachment")


class CameraFaults:
    """The relay (``close()`` to end it); :meth:`set` chooses the fault (None: frames pass unharmed)."""

    def __init__(self, session, src_id: str, dst_id: str, seed: int = 0) -> None:
        self._pub = session.declare_publisher(image_key(dst_id))
        self._kind: str | None = None
        self._held: tuple[bytes, bytes | None] | None = None
        self._rng = random.Random(seed)
        self._lock = threading.Lock()
        self.passed = 0
        self.hurt: dict[str, int] = {k: 0 for k in KINDS}
        self._sub = session.declare_subscriber(image_key(src_id), self._on_sample)

    def set(self, kind: str | None) -> None:
        if kind is not None and kind not in KINDS:
            raise ValueError(f"camera fault must be one of {KINDS} or None, got {kind!r}")
        with self._lock:
            self._kind = kind
            self._held = None

    def _put(self, payload: bytes, att: bytes | None) -> None:
        if att is None:
            self._pub.put(payload)
        else:
            self._pub.put(payload, attachment=att)

    def _on_sample(self, sample) -> None:
        payload = bytes(sample.payload.to_bytes())
        att = sample.attachment.to_bytes() if sample.attachment is not None else None
        with self._lock:
            kind = self._kind
            if kind is None:
                self.passed += 1
                self._put(payload, att)
                return
            self.hurt[kind] += 1
            if kind == "stop":
                return
            if kind == "reorder":
                if self._held is None:
                    self._held = (payload, att)
                else:
                    self._put(payload, att)
                    self._put(*self._held)
                    self._held = None
                return
            if kind == "repeat":
                self._put(payload, att)
                self._put(payload, att)
                return
            if kind == "no_attachment":
                self._put(payload, None)
                return
            if kind == "bad_attachment":
                self._put(payload, b'{"schema": "uav.camera_image/1", "stamp": "soon", "seq": -1}')
                return
            try:
                rgb, hdr = decode_frame(payload, att)  # what the SITL sent is good: hurt a copy of it
            except ValueError:
                return
            if kind == "late":
                hdr["stamp"] = float(hdr["stamp"]) - 1.0
            elif kind == "bad_jpeg":
                payload = encode_image(rgb, "jpeg")
                n = min(2048, len(payload))
                payload = bytes(self._rng.randrange(256) for _ in range(n)) + payload[n:]
                hdr["encoding"] = "jpeg"
            elif kind == "wrong_size":
                hdr["width"], hdr["height"] = 2 * int(hdr["width"]), 2 * int(hdr["height"])
            elif kind == "other_camera":
                small = cv2.resize(rgb, (rgb.shape[1] // 2, rgb.shape[0] // 2), interpolation=cv2.INTER_AREA)
                payload = encode_image(small, hdr["encoding"])
                hdr.update(width=small.shape[1], height=small.shape[0], fx=hdr["fx"] / 2, fy=hdr["fy"] / 2,
                           cx=hdr["cx"] / 2, cy=hdr["cy"] / 2)
            self._put(payload, json.dumps(hdr).encode())

    def close(self) -> None:
        for h in (self._sub, self._pub):
            try:
                h.undeclare()
            except Exception:  # the session may be closed already
                pass
