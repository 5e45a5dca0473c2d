"""Fuzzing the camera wire format as the companion receives it from Zenoh: attachments with every field replaced by
values of the wrong type, out of range, huge integers and NaN literals, cut or spliced JSON, and payloads that are
random, cut short, of another size or another encoding. ``decode_frame`` either returns a frame that matches its
header or raises ValueError naming the fault: nothing else escapes (the camera source catches ValueError only)."""

from __future__ import annotations

import json
import random

import cv2
import numpy as np

from configs.camera import load_camera
from configs.wire.camera import decode_frame, encode_image, image_header

ODD = (None, True, False, [], {}, "x", "", -1, 0, 1, 2**31, 10**400, -10**400, 1e308, -1e308, 0.5, 8193, "NaN")


def _attachment(rng: random.Random, hdr: dict) -> bytes:
    h = dict(hdr)
    for _ in range(rng.randint(1, 3)):
        k = rng.choice(list(h) + ["extra"])
        if rng.random() < 0.2:
            h.pop(k, None)
        else:
            h[k] = rng.choice(ODD)
    text = json.dumps(h).replace('"NaN"', "NaN" if rng.random() < 0.5 else '"NaN"')
    if rng.random() < 0.1:
        text = text[: rng.randrange(len(text))]  # cut short
    if rng.random() < 0.05:
        return bytes(rng.randrange(256) for _ in range(rng.randint(0, 64)))
    return text.encode()


def _payload(rng: random.Random, good_jpeg: bytes, good_raw: bytes) -> bytes:
    k = rng.randrange(6)
    if k == 0:
        return good_jpeg[: rng.randrange(len(good_jpeg))]
    if k == 1:
        b = bytearray(good_jpeg)
        for _ in range(20):
            b[rng.randrange(len(b))] = rng.randrange(256)
        return bytes(b)
    if k == 2:
        return good_raw[: rng.randrange(len(good_raw))]
    if k == 3:
        return bytes(rng.randrange(256) for _ in range(rng.randint(0, 2000)))
    if k == 4:  # a valid JPEG of another size
        ok, buf = cv2.imencode(".jpg", np.zeros((rng.randint(1, 50), rng.randint(1, 50), 3), np.uint8))
        return buf.tobytes()
    return good_jpeg


def test_corrupted_samples_raise_value_error_only() -> None:
    rng = random.Random(4)
    cam = load_camera()
    rgb = np.random.default_rng(0).integers(0, 255, (cam.height, cam.width, 3), dtype=np.uint8)
    jpeg, raw = encode_image(rgb, "jpeg"), encode_image(rgb, "bgr8")
    decoded = refused = 0
    for i in range(1500):
        enc = rng.choice(("jpeg", "bgr8"))
        hdr = image_header(12.5 + i * 0.08, i, cam, enc)
        att = _attachment(rng, hdr) if rng.random() < 0.6 else json.dumps(hdr).encode()
        payload = _payload(rng, jpeg, raw) if rng.random() < 0.6 else (jpeg if enc == "jpeg" else raw)
        try:
            img, h = decode_frame(payload, att)
        except ValueError:
            refused += 1
            continue
        decoded += 1
        assert img.shape == (h["height"], h["width"], 3) and img.dtype == np.uint8
        assert h["stamp"] >= 0.0 and h["fx"] > 0.0 and np.isfinite([h["cx"], h["cy"], h["stamp"]]).all()
    assert decoded > 200 and refused > 500, (decoded, refused)
