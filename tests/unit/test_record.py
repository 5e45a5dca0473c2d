"""The flight record: what is written reads back equal; bad input is counted, never raised."""

from __future__ import annotations

import base64
import json
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest

from companion.io.record import FlightRecord, foxglove_view, read_record, record_channels, resolve_record
from configs.schemas import load_schema
from configs.wire import companion as C
from tests.unit.test_wire_companion import example


def jpeg(seed: int, w: int = 64, h: int = 48) -> bytes:
    img = np.random.default_rng(seed).integers(0, 255, (h, w, 3), dtype=np.uint8)
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


def write_sample(directory: Path) -> tuple[Path, list[dict], list[bytes]]:
    msgs = [example(name, stamp=10.0 + i + 0.25 * k) for k in range(2) for i, name in enumerate(C.NAMES)]
    frames = [jpeg(1), jpeg(2)]
    frame_after = {3: frames[0], 9: frames[1]}  # message index -> frame written right after it, same stamp
    with FlightRecord(directory) as rec:
        rec.write_calibration(64, 48, 50.0, 50.0, 32.0, 24.0, stamp=9.5)
        for i, m in enumerate(msgs):
            rec.write(m)
            if i in frame_after:
                rec.write_frame(frame_after[i], stamp=m["stamp"], seq=i, width=64, height=48)
        assert rec.errors == 0, rec.last_error
    return rec.path, msgs, frames


def rfc3339(stamp_s: float) -> str:
    """How ``read_record`` gives a Foxglove timestamp (google.protobuf.json_format)."""
    from google.protobuf.timestamp_pb2 import Timestamp

    ts = Timestamp()
    ts.FromNanoseconds(round(stamp_s * 1e9))
    return ts.ToJsonString()


def foxglove_accepts(schema: dict, where: str = "") -> None:
    """The rules Foxglove's JSON Schema reader applies to a channel schema (it rejects the channel otherwise)."""
    assert schema.get("type") == "object", where
    assert isinstance(schema.get("properties"), dict), where
    for name, sub in schema["properties"].items():
        path = f"{where}.{name}"
        t = sub.get("type")
        assert isinstance(t, str) and t in ("boolean", "string", "number", "integer", "object", "array"), path
        if t == "object":
            foxglove_accepts(sub, path)
        elif t == "array":
            it = sub["items"].get("type")
            assert it in ("boolean", "string", "number", "integer", "object"), path
            if it == "object":
                foxglove_accepts(sub["items"], path)
        elif t == "string":
            assert sub.get("contentEncoding") in (None, "base64"), path


def test_file_name_and_directory(tmp_path: Path) -> None:
    d = tmp_path / "a" / "b"
    with FlightRecord(d, vehicle_id="uav7") as rec:
        assert rec.path.parent == d and rec.path.exists()
        assert rec.path.name.startswith("flight-") and rec.path.suffix == ".mcap"
        stem = rec.path.stem[len("flight-"):]
        assert len(stem) == 15 and stem[8] == "T" and stem.replace("T", "").isdigit()
        with FlightRecord(d) as rec2:  # same second: a second file, never the same one
            assert rec2.path != rec.path


def test_round_trip_topics_fields_and_frames(tmp_path: Path) -> None:
    path, msgs, frames = write_sample(tmp_path)
    rows = list(read_record(path))
    assert rows == list(read_record(tmp_path))  # a directory reads its newest record
    companion = [(t, m) for t, m, _ in rows if t.split("/")[2] == "companion"]
    assert [m for _, m in companion] == msgs
    assert [t for t, _ in companion] == [C.key("uav1", m["schema"].split("_", 1)[1].split("/")[0]) for m in msgs]
    log_ns = [ns for _, _, ns in rows]
    assert log_ns == sorted(log_ns) and log_ns[0] > 1.6e18  # wall clock, ns since the epoch

    images = [m for t, m, _ in rows if t == "uav/uav1/camera/image"]
    assert len(images) == 2
    for img, raw, stamp in zip(images, frames, (msgs[3]["stamp"], msgs[9]["stamp"])):
        assert img["format"] == "jpeg" and img["frame_id"] == "camera"
        assert img["timestamp"] == rfc3339(stamp)
        data = base64.b64decode(img["data"])
        assert data == raw
        assert cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR).shape == (48, 64, 3)
    calib = [m for t, m, _ in rows if t == "uav/uav1/camera/calibration"]
    assert len(calib) == 1
    assert calib[0]["K"] == [50.0, 0.0, 32.0, 0.0, 50.0, 24.0, 0.0, 0.0, 1.0] and calib[0]["width"] == 64


def test_channels_carry_the_json_schemas_and_stamps(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path, msgs, _ = write_sample(tmp_path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        seen = {}
        for schema, channel, message in reader.iter_messages():
            seen[channel.topic] = schema
            if "/companion/" not in channel.topic:  # Foxglove's own messages, protobuf
                assert channel.message_encoding == "protobuf" and schema.encoding == "protobuf", channel.topic
                continue
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            body = json.loads(message.data)
            assert message.publish_time == round(body["stamp"] * 1e9)
    assert len(summary.channels) == len(C.NAMES) + 2  # one channel per topic
    for name in C.NAMES:
        s = seen[C.key("uav1", name)]
        sid = C.schema_id(name)
        assert s.name == sid
        view = json.loads(s.data)
        assert view == foxglove_view(load_schema(sid))
        foxglove_accepts(view, sid)
        # the view names the same fields as the schema file (minus what Foxglove cannot describe)
        assert set(view["properties"]) <= set(load_schema(sid)["properties"])
        assert {"schema", "stamp", "vehicle_id"} <= set(view["properties"])
    from foxglove.messages import CameraCalibration, CompressedImage

    img = seen["uav/uav1/camera/image"]
    assert img.name == "foxglove.CompressedImage" and img.data == CompressedImage.get_schema().data
    assert seen["uav/uav1/camera/calibration"].data == CameraCalibration.get_schema().data
    chans = record_channels(path)
    assert chans["uav/uav1/camera/image"].messages == 2 and chans["uav/uav1/camera/calibration"].messages == 1
    assert all(chans[C.key("uav1", n)].messages == 2 for n in C.NAMES)


def test_foxglove_view_keeps_nullable_fields_and_drops_matrices() -> None:
    view = foxglove_view(load_schema(C.schema_id("estimate")))
    ekf = view["properties"]["ekf"]["properties"]
    assert ekf["pos_ned_m"]["type"] == "array" and ekf["pos_ned_m"]["items"]["type"] == "number"
    assert view["properties"]["height_m"]["type"] == "number"
    assert "cov_ned_m2" not in ekf and "cov_ned_m2" not in view["properties"]["ekf"]["required"]
    assert view["properties"]["schema"]["type"] == "string"
    assert foxglove_view(load_schema(C.schema_id("track")))["properties"]["status"]["type"] == "string"


def test_bad_messages_are_counted_not_raised(tmp_path: Path) -> None:
    rec = FlightRecord(tmp_path)
    good = example("event")
    rec.write({**good, "severity": 3})                        # wrong type
    rec.write({k: v for k, v in good.items() if k != "detail"})  # missing field
    rec.write({"schema": "uav.companion_nope/1", "stamp": 1.0})  # unknown schema
    rec.write({**good, "stamp": float("nan")})                # not JSON
    rec.write("not a dict")                                   # type: ignore[arg-type]
    rec.write_frame(b"raw pixels", stamp=1.0, seq=0, width=64, height=48)
    rec.write_frame(jpeg(3), stamp=-1.0, seq=1, width=64, height=48)
    assert rec.errors == 7
    assert rec.last_error is not None and "severity" in rec.last_error
    rec.write(good)
    rec.close()
    rec.close()  # idempotent
    rec.write(good)  # after close: counted too
    assert rec.errors == 8
    rows = list(read_record(rec.path))
    assert [m for _, m, _ in rows] == [good]


def test_calibration_is_written_once(tmp_path: Path) -> None:
    with FlightRecord(tmp_path) as rec:
        rec.write_calibration(640, 480, 320.0, 320.0, 320.0, 240.0, stamp=1.0)
        rec.write_calibration(640, 480, 999.0, 999.0, 320.0, 240.0, stamp=2.0)
    calib = [m for t, m, _ in read_record(rec.path) if t.endswith("/camera/calibration")]
    assert len(calib) == 1 and calib[0]["K"][0] == 320.0


def test_explicit_topic_and_threads(tmp_path: Path) -> None:
    with FlightRecord(tmp_path, vehicle_id="uav3") as rec:
        def worker(k: int) -> None:
            for i in range(50):
                rec.write(example("telemetry", vehicle_id="uav3", stamp=k * 100 + i))
        threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        rec.write(example("status", vehicle_id="uav3"), topic="debug/status")
        assert rec.errors == 0 and rec.messages == 201
    rows = list(read_record(rec.path))
    assert sum(t == "uav/uav3/companion/telemetry" for t, _, _ in rows) == 200
    assert rows[-1][0] == "debug/status"


def test_record_cut_short_reads_up_to_the_cut(tmp_path: Path) -> None:
    path, msgs, _ = write_sample(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 200])  # footer and summary gone, as if the companion was killed
    got = [m for t, m, _ in read_record(path) if "schema" in m]
    assert got == msgs
    path.write_bytes(data[: len(data) // 2])  # cut inside the data: a prefix, no error
    got = [m for t, m, _ in read_record(path) if "schema" in m]
    assert got == msgs[: len(got)]


def test_bad_paths_raise_value_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        read_record(tmp_path / "nope.mcap")
    with pytest.raises(ValueError, match="no .mcap"):
        read_record(tmp_path)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not mcap at all")
    with pytest.raises(ValueError, match="not an MCAP file"):
        read_record(junk)
    assert resolve_record(write_sample(tmp_path / "d")[0]).suffix == ".mcap"
