"""The camera image on Zenoh: key, JSON header (the sample's attachment), payload encodings; pure, no I/O.

Key ``uav/{id}/camera/image``. Payload = the image bytes, ``bgr8`` (raw, row-major H x W x 3, BGR order, no
padding) or ``jpeg``. Attachment = the JSON header :func:`image_header`:
``{"schema": "uav.camera_image/1", "stamp", "seq", "width", "height", "encoding", "fx", "fy", "cx", "cy"}``,
``stamp`` in seconds since boot (the clock of MAVLink ``time_boot_ms``) of the pose the frame was rendered from,
``seq`` counting frames from 0, ``width``/``height`` in pixels, ``fx, fy, cx, cy`` the pinhole intrinsics in
pixels (image u right, v down; the model: :mod:`configs.camera`). JSON Schema:
``configs/schemas/uav.camera_image.v1.json``.

The SITL publishes with :func:`image_header` + :func:`encode_image`; a subscriber calls :func:`decode_frame`
(validated header, RGB image). Arrays in and out of this module are RGB except :func:`decode_image`'s, which
returns the wire's BGR for callers that hand the image to OpenCV.
"""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

if TYPE_CHECKING:  # only for the signature: the wire format needs no pydantic model at run time
    from configs.camera import CameraConfig

IMAGE_SCHEMA = "uav.camera_image/1"
ENCODINGS = ("bgr8", "jpeg")
MAX_SIDE_PX = 8192  # larger sides are refused: a corrupted header must not make the decoder allocate gigabytes


def image_key(vehicle_id: str) -> str:
    """The Zenoh key of a vehicle's camera images."""
    return f"uav/{vehicle_id}/camera/image"


def image_header(stamp: float, seq: int, cam: CameraConfig, encoding: str) -> dict[str, Any]:
    """The attachment of an image sample: ``stamp`` s since boot, ``seq`` frame counter, ``cam``'s size and
    intrinsics (pixels)."""
    return {"schema": IMAGE_SCHEMA, "stamp": float(stamp), "seq": int(seq), "width": cam.width,
            "height": cam.height, "encoding": encoding, "fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy}


def encode_image(rgb: np.ndarray, encoding: str, jpeg_quality: int = 90) -> bytes:
    """RGB (H,W,3) uint8 -> payload bytes (``bgr8`` raw or ``jpeg``)."""
    if encoding not in ENCODINGS:
        raise ValueError(f"encoding must be one of {ENCODINGS}, got {encoding!r}")
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    if encoding == "bgr8":
        return bgr.tobytes()
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


def _as_bytes(data: Any, what: str) -> bytes:
    """bytes-like or a ``zenoh.ZBytes`` (anything with ``to_bytes()``) -> bytes."""
    if isinstance(data, (bytes, bytearray, memoryview)):
        return bytes(data)
    to_bytes = getattr(data, "to_bytes", None)
    if callable(to_bytes):
        return bytes(to_bytes())
    raise ValueError(f"camera image {what} must be bytes, got {type(data).__name__}")


def _number(h: dict[str, Any], key: str) -> float:
    v = h[key]
    # bool is an int subclass; JSON true is no number here. An integer beyond a float's range is no finite number
    # either (math.isfinite would raise OverflowError on it)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (isinstance(v, int) and abs(v) > 2**1023) \
            or not math.isfinite(v):
        raise ValueError(f"camera image header: {key!r} must be a finite number, got {str(v)[:40]}")
    return float(v)


def _integer(h: dict[str, Any], key: str, lo: int, hi: int | None = None) -> int:
    v = h[key]
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
        allowed = f"in {lo}..{hi}" if hi is not None else f">= {lo}"
        raise ValueError(f"camera image header: {key!r} must be an integer {allowed}, got {v!r}")
    return v


def parse_header(attachment: bytes | str | dict | None) -> dict[str, Any]:
    """The Zenoh attachment of an image sample (JSON bytes or text, an already decoded dict, or a
    ``zenoh.ZBytes``) -> the validated header, numbers normalised (``stamp``, intrinsics as float).

    Raises ValueError naming the fault: no attachment, not JSON, not an object, another schema, a missing field,
    a field of the wrong type or out of range (``stamp`` >= 0 s, ``seq`` >= 0, ``width``/``height`` in
    1..8192 px, ``encoding`` in :data:`ENCODINGS`, ``fx, fy`` > 0 px, ``cx, cy`` finite)."""
    if attachment is None:
        raise ValueError("camera image without an attachment (the JSON header)")
    if isinstance(attachment, dict):
        h = attachment
    else:
        raw = attachment if isinstance(attachment, str) else _as_bytes(attachment, "attachment")
        try:
            h = json.loads(raw)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"camera image attachment is not JSON: {exc}") from None
    if not isinstance(h, dict):
        raise ValueError(f"camera image header must be a JSON object, got {type(h).__name__}")
    if h.get("schema") != IMAGE_SCHEMA:
        raise ValueError(f"camera image header: 'schema' must be {IMAGE_SCHEMA!r}, got {h.get('schema')!r}")
    missing = [k for k in ("stamp", "seq", "width", "height", "encoding", "fx", "fy", "cx", "cy") if k not in h]
    if missing:
        raise ValueError(f"camera image header: missing field(s) {', '.join(map(repr, missing))}")
    out = dict(h)  # extra fields pass through: a later minor addition must not break older subscribers
    out["stamp"] = _number(h, "stamp")
    if out["stamp"] < 0.0:
        raise ValueError(f"camera image header: 'stamp' must be >= 0 s, got {h['stamp']!r}")
    out["seq"] = _integer(h, "seq", 0)
    out["width"] = _integer(h, "width", 1, MAX_SIDE_PX)
    out["height"] = _integer(h, "height", 1, MAX_SIDE_PX)
    if h["encoding"] not in ENCODINGS:
        raise ValueError(f"camera image header: 'encoding' must be one of {ENCODINGS}, got {h['encoding']!r}")
    for k in ("fx", "fy"):
        out[k] = _number(h, k)
        if out[k] <= 0.0:
            raise ValueError(f"camera image header: {k!r} must be > 0 px, got {h[k]!r}")
    for k in ("cx", "cy"):
        out[k] = _number(h, k)
    return out


def decode_image(payload: bytes, header: dict[str, Any]) -> np.ndarray:
    """Payload + a parsed header (:func:`parse_header`) -> BGR (H,W,3) uint8 as on the wire (read-only for
    ``bgr8``); ValueError on a corrupted or inconsistent frame. Subscribers wanting RGB call :func:`decode_frame`."""
    try:
        w, h, enc = int(header["width"]), int(header["height"]), header["encoding"]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"camera image header lacks a usable width/height/encoding: {exc}") from None
    payload = _as_bytes(payload, "payload")
    if enc == "bgr8":
        if len(payload) != w * h * 3:
            raise ValueError(f"bgr8 frame of {len(payload)} bytes, expected {w}x{h}x3 = {w * h * 3}")
        return np.frombuffer(payload, np.uint8).reshape(h, w, 3)
    if enc == "jpeg":
        img = cv2.imdecode(np.frombuffer(payload, np.uint8), cv2.IMREAD_COLOR) if payload else None
        if img is None or img.shape[:2] != (h, w):
            got = "undecodable" if img is None else f"{img.shape[1]}x{img.shape[0]}"
            raise ValueError(f"cannot decode a {w}x{h} JPEG frame ({len(payload)} bytes, {got})")
        return img
    raise ValueError(f"unknown encoding {enc!r}")


def decode_frame(payload: bytes, attachment: bytes | str | dict | None) -> tuple[np.ndarray, dict[str, Any]]:
    """An image sample -> (RGB (H,W,3) uint8 C-contiguous and writable, the validated header). The wire's BGR
    is converted once here. ValueError on anything corrupted (header or payload)."""
    header = parse_header(attachment)
    bgr = decode_image(payload, header)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), header
