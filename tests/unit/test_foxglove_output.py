"""Foxglove's messages in the flight record: known answers for each view (boxes, frames, covariance ellipsoid,
log levels), every channel's schema and message count read back with the ``mcap`` reader, a record cut short, a
disk that fills mid-flight. The live view over a socket: tests/integration/test_live_view.py."""

from __future__ import annotations

import base64
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from foxglove import messages as fm

from companion.io import foxglove_messages as fxm
from companion.io.record import FlightRecord, protobuf_class, read_record, record_channels
from companion.io.zenoh_output import Output
from configs.wire import companion as C
from tests.unit.test_wire_companion import example, example_fields


def _decode(msg) -> object:
    """A foxglove message object -> a protobuf message parsed from its own bytes and schema (what a reader sees)."""
    schema = msg.get_schema()
    m = protobuf_class(schema.name, schema.data)()
    m.ParseFromString(msg.encode())
    return m


def _rot(q) -> np.ndarray:
    """Quaternion (a decoded protobuf message, or x, y, z, w) -> rotation matrix."""
    x, y, z, w = (q.x, q.y, q.z, q.w) if hasattr(q, "x") else q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def jpeg(seed: int = 0) -> bytes:
    img = np.random.default_rng(seed).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    return cv2.imencode(".jpg", img)[1].tobytes()


def test_telemetry_gives_the_frame_tree_map_ned_body_camera() -> None:
    yaw = 0.7
    msg = C.message("telemetry", "uav1", 5.25, **{**example_fields("telemetry"),
                                                  "q_wxyz": [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]})
    (view,) = fxm.from_message(msg)
    assert view.topic == "uav/uav1/foxglove/transforms" and view.stamp_s == 5.25
    tfs = _decode(view.message).transforms
    assert [(t.parent_frame_id, t.child_frame_id) for t in tfs] == [("map", "ned"), ("ned", "base_link"),
                                                                     ("base_link", "camera")]
    assert (tfs[1].timestamp.seconds, tfs[1].timestamp.nanos) == (5, 250_000_000)
    # map is ENU: north (NED x) is ENU y, down is -z
    R_map_ned = _rot(tfs[0].rotation)
    assert np.allclose(R_map_ned @ [1, 0, 0], [0, 1, 0]) and np.allclose(R_map_ned @ [0, 0, 1], [0, 0, -1])
    t = tfs[1].translation
    assert (t.x, t.y, t.z) == (1.0, 2.0, -10.0)
    R_ned_body = _rot(tfs[1].rotation)
    assert np.allclose(R_ned_body @ [1, 0, 0], [math.cos(yaw), math.sin(yaw), 0])  # nose at the yaw
    # optical: z forward = body x, x right = body y, y down = body z
    R_body_cam = _rot(tfs[2].rotation)
    assert np.allclose(R_body_cam, [[0, 0, 1], [1, 0, 0], [0, 1, 0]])
    unknown = C.message("telemetry", "uav1", 1.0, **{**example_fields("telemetry"), "pos_ned_m": None})
    assert fxm.from_message(unknown) == []  # no pose, no transform (never a made-up one)


def test_detection_and_track_become_image_annotations_on_their_frame() -> None:
    (d,) = fxm.from_message(example("detection"))
    assert d.topic == "uav/uav1/foxglove/image_annotations" and d.stamp_s == 12.32  # the frame's stamp
    a = _decode(d.message)
    assert len(a.points) == 2 and len(a.texts) == 2
    box = [(p.x, p.y) for p in a.points[0].points]
    assert box == [(301.0, 140.0), (341.0, 140.0), (341.0, 260.0), (301.0, 260.0)]  # u 321 v 200 w 40 h 120
    assert a.points[0].thickness > a.points[1].thickness  # the chosen one
    assert a.texts[0].text == "electric_tower 0.93"
    assert (a.points[0].timestamp.seconds, a.points[0].timestamp.nanos) == (12, 320_000_000)
    (t,) = fxm.from_message(example("track"))
    ta = _decode(t.message)
    assert (ta.circles[0].position.x, ta.circles[0].position.y) == (320.0, 141.0) and len(ta.points) == 1
    lost = C.message("track", "uav1", 3.0, **{**example_fields("track"), "box": None, "top_uv": None})
    assert fxm.from_message(lost) == []


def test_estimate_is_its_covariance_ellipsoid() -> None:
    (s,) = fxm.from_message(example("estimate"))
    e = _decode(s.message).entities[0]
    assert e.frame_id == "ned" and e.id == "electric_tower_top"
    sp = e.spheres[0]
    assert (sp.pose.position.x, sp.pose.position.y, sp.pose.position.z) == (60.0, 5.0, -31.0)
    # diag(0.09, 0.04, 0.01) m^2: 2-sigma full axes 4 * (0.1, 0.2, 0.3) in ascending order
    assert sorted([sp.size.x, sp.size.y, sp.size.z]) == pytest.approx([0.4, 0.8, 1.2])
    assert "height 31.85 m" in e.texts[0].text
    rng = np.random.default_rng(1)
    for _ in range(20):  # the ellipsoid reproduces any covariance: R diag((size/4)^2) R^T
        A = rng.normal(size=(3, 3))
        cov = A @ A.T + 0.01 * np.eye(3)
        size, q = fxm.covariance_ellipsoid(cov)
        R = _rot(q)
        assert np.linalg.det(R) == pytest.approx(1.0)
        assert np.allclose(R @ np.diag((size / 4) ** 2) @ R.T, cov, atol=1e-9)
    pending = C.message("estimate", "uav1", 1.0, **{**example_fields("estimate"),
                                                    "ekf": {"initialised": False, "pos_ned_m": None,
                                                            "cov_ned_m2": None, "x_c_m": None, "reason": "waiting"}})
    assert fxm.from_message(pending) == []


def test_events_are_logs_with_foxglove_levels() -> None:
    (lg,) = fxm.from_message(example("event"))
    m = _decode(lg.message)
    assert m.level == int(fm.LogLevel.Warning) and m.name == "companion"
    assert m.message == "climb timeout: top not centred after 30 s"
    for sev, level in [("critical", fm.LogLevel.Fatal), ("error", fm.LogLevel.Error), ("notice", fm.LogLevel.Info)]:
        msg = C.message("event", "uav1", 2.0, **{**example_fields("event"), "severity": sev, "fault": "camera_input"})
        got = _decode(fxm.from_message(msg)[0].message)
        assert got.level == int(level) and got.message.endswith("(fault: camera_input)")
    assert fxm.from_message(example("status")) == [] and fxm.from_message(example("setpoint")) == []


def test_quaternion_from_matrix_round_trips() -> None:
    rng = np.random.default_rng(2)
    for _ in range(50):
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        Q *= np.sign(np.linalg.det(Q))
        x, y, z, w = fxm.quat_from_matrix(Q)
        assert w >= 0 and np.allclose(_rot((x, y, z, w)), Q, atol=1e-12)


def _fly_a_little(out: Output, n: int = 10) -> None:
    """What the runtime sends in ``n`` frame periods: a frame with its detection and track, telemetry, location;
    an estimate and an event once."""
    for i in range(n):
        t = 10.0 + 0.08 * i
        out.frame(jpeg(i), t, i, 64, 48, 50.0, 50.0, 32.0, 24.0)
        out.publish("detection", t + 0.02, **{**example_fields("detection"), "frame_stamp": t, "seq": i})
        out.publish("track", t + 0.02, **{**example_fields("track"), "frame_stamp": t})
        out.publish("telemetry", t, **example_fields("telemetry"))
        out.location(47.397742, 8.545594, 488.0 + i, t)
    out.publish("estimate", 11.0, **example_fields("estimate"))
    out.publish("event", 11.0, **example_fields("event"))


FOXGLOVE_CHANNELS = {  # topic -> (schema, messages in _fly_a_little(n=10))
    "uav/uav1/camera/image": ("foxglove.CompressedImage", 10),
    "uav/uav1/camera/calibration": ("foxglove.CameraCalibration", 1),
    "uav/uav1/foxglove/image_annotations": ("foxglove.ImageAnnotations", 20),
    "uav/uav1/foxglove/transforms": ("foxglove.FrameTransforms", 10),
    "uav/uav1/foxglove/location": ("foxglove.LocationFix", 10),
    "uav/uav1/foxglove/scene": ("foxglove.SceneUpdate", 1),
    "uav/uav1/foxglove/log": ("foxglove.Log", 1),
}


def test_record_holds_every_foxglove_channel_with_its_schema_and_count(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    rec = FlightRecord(tmp_path)
    out = Output(None, "uav1", rec)
    _fly_a_little(out)
    rec.close()
    assert out.errors == 0 and rec.errors == 0, (out.last_error, rec.last_error)
    chans = record_channels(rec.path)
    for topic, (schema, n) in FOXGLOVE_CHANNELS.items():
        c = chans[topic]
        assert (c.schema_name, c.schema_encoding, c.message_encoding, c.messages) == (schema, "protobuf", "protobuf", n)
    for name, n in [("detection", 10), ("track", 10), ("telemetry", 10), ("estimate", 1), ("event", 1)]:
        c = chans[C.key("uav1", name)]
        assert (c.schema_name, c.schema_encoding, c.message_encoding, c.messages) == (C.schema_id(name), "jsonschema",
                                                                                      "json", n)
    with open(rec.path, "rb") as f:  # the file's own summary agrees, and the schemas are the package's
        summary = make_reader(f).get_summary()
    assert sum(summary.statistics.channel_message_counts.values()) == sum(c.messages for c in chans.values())
    by_name = {s.name: s for s in summary.schemas.values()}
    assert by_name["foxglove.SceneUpdate"].data == fm.SceneUpdate.get_schema().data
    rows = [(t, m) for t, m, _ in read_record(rec.path)]
    fixes = [m for t, m in rows if t == "uav/uav1/foxglove/location"]
    assert fixes[0]["latitude"] == pytest.approx(47.397742) and fixes[-1]["altitude"] == pytest.approx(497.0)
    frames = [m for t, m in rows if t == "uav/uav1/camera/image"]
    assert base64.b64decode(frames[3]["data"]) == jpeg(3) and frames[3]["format"] == "jpeg"


def test_record_cut_short_keeps_the_foxglove_channels_up_to_the_cut(tmp_path: Path) -> None:
    rec = FlightRecord(tmp_path)
    out = Output(None, "uav1", rec)
    _fly_a_little(out, n=60)  # several 64 KiB chunks (the frames are random pixels, ~4 KiB each)
    rec._file.flush()
    cut = tmp_path / "cut.mcap"
    data = rec.path.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.6)])  # as a killed companion leaves it: no summary, a partial chunk
    rec.close()
    whole, part = record_channels(rec.path), record_channels(cut)
    assert 0 < part["uav/uav1/camera/image"].messages < whole["uav/uav1/camera/image"].messages
    assert part["uav/uav1/foxglove/transforms"].messages >= part["uav/uav1/camera/image"].messages - 2
    assert all(p.schema_name == whole[t].schema_name for t, p in part.items())


class _FillingFile:
    """A file that takes ``room`` bytes and then fails every write as a full disk does (ENOSPC)."""

    def __init__(self, f, room: int) -> None:
        self._f, self.room = f, room

    def write(self, b) -> int:
        import errno

        if len(b) > self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= len(b)
        return self._f.write(b)

    def __getattr__(self, name):
        return getattr(self._f, name)


class _SmallDiskRecord(FlightRecord):
    def _create_file(self):
        path, f = super()._create_file()
        return path, _FillingFile(f, 200_000)


def test_full_disk_is_counted_never_raised_and_the_record_stays_readable(tmp_path: Path) -> None:
    rec = _SmallDiskRecord(tmp_path)
    out = Output(None, "uav1", rec)
    _fly_a_little(out, n=100)  # some 400 KiB of frames: the disk fills half-way
    assert rec.errors > 0 and "No space left on device" in rec.last_error
    assert out.errors == 0  # publishing went on (a flight never stops for its record)
    rec.close()  # the summary cannot be written either: counted, not raised
    chans = record_channels(rec.path)  # read up to the last chunk that reached the disk
    assert 10 <= chans["uav/uav1/camera/image"].messages < 100, chans["uav/uav1/camera/image"]
    assert chans["uav/uav1/companion/telemetry"].messages >= 10
