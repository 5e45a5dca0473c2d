"""The companion's wire format: keys, the JSON-safe builder, schemas, encode / decode."""

from __future__ import annotations

import enum
import json
import math

import numpy as np
import pytest

from configs.schemas import SchemaError, load_schema, validate_message
from configs.wire import companion as C

EYE3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def example_fields(name: str) -> dict:
    """Valid fields (beyond schema, vehicle_id, stamp) of one message kind; shared with the record tests."""
    return {
        "status": dict(state="approach", step="approach",
                       health={"link": True, "camera": True, "perception": True, "estimate": False},
                       armed=True, mode="OFFBOARD",
                       rates_hz={"frames": 12.4, "perception": 12.1, "setpoints": 50.0, "telemetry": None},
                       frames_received=120, frames_dropped=3, frames_bad=0,
                       latency_ms={"frame_to_setpoint_median": 31.0, "frame_to_setpoint_p99": 58.5,
                                   "perception_median": 22.0},
                       pos_ned_m=[1.0, 2.0, -10.0], faults=[]),
        "detection": dict(seq=42, frame_stamp=12.32, step="approach",
                          detections=[{"u": 321.0, "v": 200.0, "w": 40.0, "h": 120.0, "confidence": 0.93, "cls": 1,
                                       "name": "electric_tower"},
                                      {"u": 100.0, "v": 50.0, "w": 10.0, "h": 12.0, "confidence": 0.31, "cls": 0,
                                       "name": "wind_turbine"}],
                          chosen=0, perception_ms=21.5),
        "track": dict(frame_stamp=12.4, step="climb", status="tracking", box=[321.0, 200.0, 40.0, 120.0],
                      uv=[321.0, 200.0], n_points=54, top_uv=[320.0, 141.0], top_row_error_px=-99.0,
                      pose={"pos_ned_m": [1.0, 2.0, -10.0], "vel_ned_mps": [0.5, 0.0, -0.1],
                            "q_wxyz": [1.0, 0.0, 0.0, 0.0], "rates_frd_radps": [0.0, 0.01, 0.0]}),
        "estimate": dict(step="measure", target_class="electric_tower", height_m=31.85, depth_m=64.2,
                         ekf={"initialised": True, "pos_ned_m": [60.0, 5.0, -31.0],
                              "cov_ned_m2": [[0.09, 0.0, 0.0], [0.0, 0.04, 0.0], [0.0, 0.0, 0.01]],
                              "x_c_m": [63.9, 1.2, 0.4], "reason": "updated"}),
        "setpoint": dict(step="approach", kind="position", pos_ned_m=[10.0, 0.0, -10.0], vel_ned_mps=[1.0, 0.0, 0.0],
                         acc_ned_mps2=None, yaw_rad=math.pi / 2, q_wxyz=None, thrust_norm=None),
        "event": dict(kind="timeout", step="climb", severity="warning", detail="top not centred after 30 s"),
        "report": dict(target_class="electric_tower", success=True, reason="measured", height_m=31.85, depth_m=64.2,
                       ekf_pos_ned_m=[60.0, 5.0, -31.0], ekf_cov_ned_m2=EYE3, ekf_longitudinal_m=63.9,
                       target_ned_m=[60.0, 5.0, 0.0], standoff_m=60.0, final_pos_ned_m=[0.0, 5.0, -31.0],
                       times_s={"approach": 20.5, "climb": 31.0, "total": 80.25}, detections=312),
        "telemetry": dict(pos_ned_m=[1.0, 2.0, -10.0], vel_ned_mps=[0.5, 0.0, -0.1], q_wxyz=[1.0, 0.0, 0.0, 0.0],
                          rates_frd_radps=[0.0, 0.01, 0.0], armed=True, mode="OFFBOARD"),
    }[name]


def example(name: str, vehicle_id: str = "uav1", stamp: float = 12.34) -> dict:
    return C.message(name, vehicle_id, stamp, **example_fields(name))


def test_names_keys_and_schema_ids() -> None:
    assert C.NAMES == ("status", "detection", "track", "estimate", "setpoint", "event", "report", "telemetry")
    assert C.schema_id("track") == "uav.companion_track/1"
    assert C.key("uav2", "status") == "uav/uav2/companion/status"
    assert C.key_all("uav2") == "uav/uav2/companion/**"
    assert C.name_of("uav.companion_report/1") == "report"
    for bad in ("uav.companion_nope/1", "uav.camera_image/1", "uav.companion_status/2", None):
        with pytest.raises(ValueError):
            C.name_of(bad)
    with pytest.raises(ValueError):
        C.schema_id("nope")
    with pytest.raises(ValueError):
        C.key("uav1", "nope")


def test_every_name_has_a_schema_file_that_pins_its_id() -> None:
    for name in C.NAMES:
        s = load_schema(C.schema_id(name))
        assert s["properties"]["schema"]["const"] == C.schema_id(name)
        assert {"schema", "vehicle_id", "stamp"} <= set(s["required"])


@pytest.mark.parametrize("name", C.NAMES)
def test_valid_example_validates(name: str) -> None:
    msg = example(name)
    validate_message(msg)
    assert msg["schema"] == C.schema_id(name) and msg["vehicle_id"] == "uav1" and msg["stamp"] == 12.34


def test_report_calibrated_pose_is_optional() -> None:
    validate_message(C.message("report", "uav1", 1.0, **example_fields("report"),
                               calibrated_pose={"pos_ned_m": [0.0, 0.0, -30.0], "yaw_rad": 0.1}))


def test_message_makes_numpy_tuples_enums_and_nan_json_safe() -> None:
    class Kind(enum.Enum):
        POSITION = "position"

    f = example_fields("setpoint")
    f.update(kind=Kind.POSITION, pos_ned_m=np.array([1.0, np.nan, -5.0], dtype=np.float32),
             vel_ned_mps=(np.float64(0.5), 0, np.int64(2)), yaw_rad=float("inf"), thrust_norm=np.float32(np.nan))
    msg = C.message("setpoint", "uav1", np.float64(3.5), **f)
    assert msg["kind"] == "position"
    assert msg["pos_ned_m"] == [1.0, None, -5.0]
    assert msg["vel_ned_mps"] == [0.5, 0, 2] and all(type(v) in (int, float) for v in msg["vel_ned_mps"])
    assert msg["yaw_rad"] is None and msg["thrust_norm"] is None
    assert type(msg["stamp"]) is float
    nested = C.message("status", "uav1", 1.0, **{**example_fields("status"), "armed": np.bool_(True),
                                                 "latency_ms": {"frame_to_setpoint_median": float("nan"),
                                                                "frame_to_setpoint_p99": None,
                                                                "perception_median": np.float32(2.5)},
                                                 "faults": ("camera stalled",)})
    assert nested["armed"] is True
    assert nested["latency_ms"] == {"frame_to_setpoint_median": None, "frame_to_setpoint_p99": None,
                                    "perception_median": 2.5}
    assert nested["faults"] == ["camera stalled"]
    json.dumps(nested, allow_nan=False)
    validate_message(nested)


def test_nan_where_the_schema_allows_null_still_validates() -> None:
    f = example_fields("estimate")
    f["height_m"] = float("nan")
    f["ekf"] = {**f["ekf"], "pos_ned_m": np.full(3, np.nan)}  # a vector not known -> [None]*3 is NOT null
    msg = C.message("estimate", "uav1", 5.0, **f)
    assert msg["height_m"] is None
    with pytest.raises(SchemaError, match="pos_ned_m"):
        validate_message(msg)  # a half-known vector is a bug: send None for the whole vector
    f["ekf"]["pos_ned_m"] = None
    validate_message(C.message("estimate", "uav1", 5.0, **f))


def test_message_refusals() -> None:
    with pytest.raises(ValueError, match="unknown companion message"):
        C.message("nope", "uav1", 1.0)
    with pytest.raises(ValueError):
        C.message("event", "uav1", float("nan"), **example_fields("event"))
    with pytest.raises(ValueError):
        C.message("event", "uav1", 1.0, schema="x", **example_fields("event"))
    with pytest.raises(TypeError, match="detail"):
        C.message("event", "uav1", 1.0, **{**example_fields("event"), "detail": object()})


def test_wrong_type_and_missing_field_fail_validation() -> None:
    with pytest.raises(SchemaError, match="armed"):
        validate_message({**example("status"), "armed": "yes"})
    with pytest.raises(SchemaError, match="frames_dropped"):
        validate_message({**example("status"), "frames_dropped": 1.5})
    with pytest.raises(SchemaError, match="status"):
        validate_message({**example("track"), "status": "confused"})
    with pytest.raises(SchemaError, match="severity"):
        validate_message({**example("event"), "severity": "loud"})
    with pytest.raises(SchemaError, match="confidence"):
        bad = example("detection")
        bad["detections"][0]["confidence"] = 1.5
        validate_message(bad)
    with pytest.raises(SchemaError, match="cov_ned_m2"):
        validate_message({**example("report"), "ekf_cov_ned_m2": [[1.0, 0.0], [0.0, 1.0]]})
    for name in C.NAMES:
        msg = example(name)
        drop = [k for k in load_schema(C.schema_id(name))["required"] if k != "schema"][-1]
        del msg[drop]
        with pytest.raises(SchemaError, match=drop):
            validate_message(msg)
    with pytest.raises(SchemaError):
        validate_message({**example("event"), "schema": "uav.companion_nope/1"})


def test_encode_decode_round_trip() -> None:
    for name in C.NAMES:
        msg = example(name)
        payload = C.encode(msg)
        assert isinstance(payload, bytes) and b" " not in payload.replace(b"top not centred after 30 s", b"")
        assert C.decode(payload) == msg
        assert C.decode(bytearray(payload)) == msg and C.decode(memoryview(payload)) == msg
    with pytest.raises(ValueError):
        C.encode({"schema": "uav.companion_event/1", "x": float("nan")})


@pytest.mark.parametrize("payload, match", [
    (b"\xff\xfe not utf-8", "not UTF-8 JSON"),
    (b"{not json", "not UTF-8 JSON"),
    (b"[1, 2]", "expected an object"),
    (b'{"stamp": 1.0}', "no 'schema'"),
    (b'{"schema": "uav.camera_image/1"}', "not a companion schema"),
    (b'{"schema": 7}', "not a companion schema"),
])
def test_decode_garbage_raises_value_error(payload: bytes, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        C.decode(payload)


def test_severity_names_follow_mav_severity() -> None:
    assert C.SEVERITIES == ("emergency", "alert", "critical", "error", "warning", "notice", "info", "debug")
    assert [C.severity_name(i) for i in range(8)] == list(C.SEVERITIES)
    assert C.severity_name(4) == "warning" and C.severity_name(6) == "info"
    assert C.severity_name(-1) == "emergency" and C.severity_name(99) == "debug"
    assert set(load_schema(C.schema_id("event"))["properties"]["severity"]["enum"]) == set(C.SEVERITIES)
