"""The camera image wire format (:mod:`configs.wire.camera`): RGB in, RGB out for both encodings; the header
satisfies its JSON Schema; every corrupted sample is a ValueError naming the fault."""

from __future__ import annotations

import json

import numpy as np
import pytest

from configs.camera import CameraConfig
from configs.schemas import validate_message
from configs.wire import camera as wire

CAM = CameraConfig(width=64, height=48, hfov_deg=90.0)


def _frame() -> np.ndarray:
    """A smooth RGB test image (JPEG-friendly) with distinct channels, so a BGR/RGB swap shows."""
    v, u = np.mgrid[0:CAM.height, 0:CAM.width]
    rgb = np.stack([4 * u, 5 * v, np.full_like(u, 40)], axis=-1)
    return rgb.clip(0, 255).astype(np.uint8)


def _sample(encoding: str) -> tuple[bytes, bytes]:
    """(payload, attachment bytes) as the SITL publishes them."""
    hdr = wire.image_header(1.25, 7, CAM, encoding)
    return wire.encode_image(_frame(), encoding), json.dumps(hdr).encode()


def test_key_and_header_follow_the_schema() -> None:
    assert wire.image_key("uav3") == "uav/uav3/camera/image"
    for enc in wire.ENCODINGS:
        hdr = wire.image_header(1.25, 7, CAM, enc)
        validate_message(hdr)
        assert hdr["schema"] == wire.IMAGE_SCHEMA
        assert (hdr["width"], hdr["height"]) == (64, 48)
        assert (hdr["fx"], hdr["fy"], hdr["cx"], hdr["cy"]) == pytest.approx((32.0, 32.0, 32.0, 24.0))  # 90 deg hfov
        assert wire.parse_header(json.dumps(hdr).encode()) == hdr


def test_bgr8_round_trip_is_exact_rgb() -> None:
    payload, att = _sample("bgr8")
    assert len(payload) == 64 * 48 * 3
    assert payload[:3] == bytes(_frame()[0, 0, ::-1])  # the wire carries BGR
    rgb, hdr = wire.decode_frame(payload, att)
    assert rgb.dtype == np.uint8 and rgb.shape == (48, 64, 3) and rgb.flags.c_contiguous and rgb.flags.writeable
    assert np.array_equal(rgb, _frame())
    assert hdr["seq"] == 7 and hdr["stamp"] == 1.25 and hdr["encoding"] == "bgr8"


def test_jpeg_round_trip_is_rgb_within_tolerance() -> None:
    payload, att = _sample("jpeg")
    assert payload[:2] == b"\xff\xd8"
    rgb, hdr = wire.decode_frame(payload, att.decode())  # text attachment too
    assert rgb.shape == (48, 64, 3) and rgb.flags.c_contiguous and hdr["encoding"] == "jpeg"
    err = np.abs(rgb.astype(int) - _frame().astype(int))
    assert err.mean() < 3.0 and err.max() < 40
    # channel order kept: red grows along u, green along v
    assert rgb[24, 60, 0] > rgb[24, 4, 0] + 150 and rgb[44, 32, 1] > rgb[4, 32, 1] + 150


def test_decode_image_returns_the_wire_bgr() -> None:
    payload, att = _sample("bgr8")
    bgr = wire.decode_image(payload, wire.parse_header(att))
    assert np.array_equal(bgr, _frame()[..., ::-1])


def test_attachment_forms_and_extra_fields() -> None:
    payload, att = _sample("bgr8")
    hdr = json.loads(att)

    class FakeZBytes:  # zenoh.ZBytes: bytes through to_bytes()
        def __init__(self, b: bytes) -> None:
            self.b = b

        def to_bytes(self) -> bytes:
            return self.b

    rgb, parsed = wire.decode_frame(FakeZBytes(payload), FakeZBytes(att))
    assert np.array_equal(rgb, _frame())
    assert wire.parse_header({**hdr, "stamp": 2, "exposure_us": 500})["stamp"] == 2.0  # int stamp, extra kept


GOOD = json.loads(_sample("bgr8")[1])


@pytest.mark.parametrize(("attachment", "match"), [
    (None, "without an attachment"),
    (b"{not json", "not JSON"),
    (b"\xff\xfe\x00", "not JSON"),
    (b"[1, 2]", "JSON object"),
    ({**GOOD, "schema": "uav.camera_image/2"}, "'schema'"),
    ({k: v for k, v in GOOD.items() if k != "schema"}, "'schema'"),
    ({k: v for k, v in GOOD.items() if k != "fx"}, "missing field.*'fx'"),
    ({**GOOD, "width": 0}, "'width'"),
    ({**GOOD, "height": 9000}, "'height'"),
    ({**GOOD, "width": 64.0}, "'width'"),
    ({**GOOD, "seq": -1}, "'seq'"),
    ({**GOOD, "seq": True}, "'seq'"),
    ({**GOOD, "stamp": -0.5}, "'stamp'"),
    ({**GOOD, "stamp": float("nan")}, "'stamp'"),
    ({**GOOD, "stamp": "1.25"}, "'stamp'"),
    ({**GOOD, "encoding": "png"}, "'encoding'"),
    ({**GOOD, "fx": 0.0}, "'fx'"),
    ({**GOOD, "fy": float("inf")}, "'fy'"),
    ({**GOOD, "cx": None}, "'cx'"),
])
def test_malformed_headers_are_value_errors(attachment, match: str) -> None:
    payload = _sample("bgr8")[0]
    with pytest.raises(ValueError, match=match):
        wire.parse_header(attachment)
    with pytest.raises(ValueError, match=match):
        wire.decode_frame(payload, attachment)


def test_corrupted_payloads_are_value_errors() -> None:
    payload, att = _sample("bgr8")
    with pytest.raises(ValueError, match="bytes, expected 64x48x3"):
        wire.decode_frame(payload[:-1], att)
    with pytest.raises(ValueError, match="bytes, expected"):  # the header says another size
        wire.decode_frame(payload, json.dumps({**GOOD, "width": 32}))
    jpeg_att = json.dumps({**GOOD, "encoding": "jpeg"})
    with pytest.raises(ValueError, match="JPEG"):
        wire.decode_frame(b"\xff\xd8garbage", jpeg_att)
    with pytest.raises(ValueError, match="JPEG"):
        wire.decode_frame(b"", jpeg_att)
    with pytest.raises(ValueError, match="JPEG"):  # a good JPEG of another size than the header says
        wire.decode_frame(_sample("jpeg")[0], json.dumps({**GOOD, "encoding": "jpeg", "height": 24}))
    with pytest.raises(ValueError, match="must be bytes"):
        wire.decode_frame("not bytes", att)  # type: ignore[arg-type]


def test_encode_refuses_an_unknown_encoding() -> None:
    with pytest.raises(ValueError, match="encoding"):
        wire.encode_image(_frame(), "png")
