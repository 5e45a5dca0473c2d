"""One readable line per companion message, with the numbers that matter."""

from __future__ import annotations

import io
import json

import pytest

from companion.cli import main
from companion.io.listen import format_line, listen
from configs.wire import companion as C
from tests.unit.test_wire_companion import example, example_fields


def test_status_line() -> None:
    line = format_line(example("status", stamp=12.34))
    assert line.startswith("12.34 status   approach")
    for part in ("link ok", "cam 12.4 Hz", "dropped 3", "lat 31 ms", "armed", "OFFBOARD"):
        assert part in line, (part, line)
    lost = C.message("status", "uav1", 1.0, **{**example_fields("status"), "armed": False, "faults": ["no camera"],
                                               "health": {"link": False, "camera": False, "perception": True,
                                                          "estimate": False}})
    line = format_line(lost)
    assert "link LOST" in line and "cam LOST" in line and "disarmed" in line and "faults: no camera" in line


def test_detection_line() -> None:
    line = format_line(example("detection", stamp=12.4))
    assert line.startswith("12.40 detect   electric_tower 0.93 at (321, 200) 40x120 px"), line
    assert "+1 more" in line
    none = C.message("detection", "uav1", 1.0, **{**example_fields("detection"), "detections": [], "chosen": None})
    assert "none" in format_line(none)


def test_track_line() -> None:
    line = format_line(example("track", stamp=12.45))
    assert line.startswith("12.45 track    tracking")
    assert "top (320, 141)" in line and "row err -99.0 px" in line and "54" in line


def test_estimate_line() -> None:
    line = format_line(example("estimate", stamp=12.5))
    assert line.startswith("12.50 estimate height 31.85 m depth 64.2 m ekf [60.0, 5.0, -31.0] +-0.3 m"), line
    f = example_fields("estimate")
    f["ekf"] = {"initialised": False, "pos_ned_m": None, "cov_ned_m2": None, "x_c_m": None, "reason": "no depth"}
    f["height_m"] = None
    line = format_line(C.message("estimate", "uav1", 1.0, **f))
    assert "height - m" in line and "not initialised (no depth)" in line


def test_setpoint_event_report_telemetry_lines() -> None:
    sp = format_line(example("setpoint", stamp=3.0))
    assert sp.startswith("3.00 setpoint position pos [10.00, 0.00, -10.00]") and "yaw 90.0 deg" in sp
    ev = format_line(example("event", stamp=12.6))
    assert ev == "12.60 event    warning climb: timeout top not centred after 30 s"
    rep = format_line(example("report", stamp=90.0))
    for part in ("SUCCESS", "electric_tower", "height 31.85 m", "depth 64.2 m", "climb 31.0 s", "total 80.2 s",
                 "detections 312"):
        assert part in rep, (part, rep)
    failed = format_line(C.message("report", "uav1", 1.0, **{**example_fields("report"), "success": False,
                                                            "reason": "target lost"}))
    assert "FAILED" in failed and "target lost" in failed
    tel = format_line(example("telemetry", stamp=1.5))
    assert tel.startswith("1.50 telem    pos [1.00, 2.00, -10.00]") and "OFFBOARD" in tel


def test_unknown_or_malformed_is_compact_json() -> None:
    other = {"schema": "uav.camera_image/1", "stamp": 1.0, "seq": 3}
    assert format_line(other) == json.dumps(other, separators=(",", ":"))
    weird = {**example("estimate"), "ekf": "not an object"}
    assert format_line(weird) == json.dumps(weird, separators=(",", ":"))


def test_cli_has_listen_and_report(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["listen", "--help"])
    out = capsys.readouterr().out
    for opt in ("--vehicle-id", "--json", "--zenoh-connect", "--zenoh-listen", "--no-zenoh-scouting", "--duration"):
        assert opt in out
    assert main(["report", str(tmp_path / "none")]) == 2
    assert "does not exist" in capsys.readouterr().err
    from companion.io.record import FlightRecord

    with FlightRecord(tmp_path) as rec:
        rec.write(example("telemetry"))
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "png")]) == 0
    printed = capsys.readouterr().out.split()
    assert [p.rsplit("/", 1)[1] for p in printed] == ["climb_row_error.png", "trajectory_3d.png", "ekf_vs_depth.png",
                                                     "confidence.png", "tip_pixel_error.png"]


class FakeSample:
    def __init__(self, key: str, payload: bytes) -> None:
        self.key_expr = key
        self.payload = type("Z", (), {"to_bytes": lambda _self, p=payload: p})()


class FakeSession:
    """Delivers the given payloads to the subscriber as soon as it is declared (from the caller's thread)."""

    def __init__(self, payloads: list[bytes]) -> None:
        self.payloads = payloads
        self.keys: list[str] = []
        self.undeclared = False

    def declare_subscriber(self, key_expr: str, handler):
        self.keys.append(key_expr)
        for p in self.payloads:
            handler(FakeSample("uav/uav1/companion/x", p))
        session = self

        class Sub:
            def undeclare(self) -> None:
                session.undeclared = True
        return Sub()


def test_listen_prints_good_lines_and_warns_on_garbage() -> None:
    msgs = [example(n, stamp=1.0 + i) for i, n in enumerate(("status", "event", "report"))]
    payloads = [C.encode(msgs[0]), b"\x00garbage", C.encode(msgs[1]), b'{"schema": "other/1"}', C.encode(msgs[2])]
    out, err = io.StringIO(), io.StringIO()
    sess = FakeSession(payloads)
    n = listen(sess, "uav1", json_out=False, out=out, err=err, duration_s=0.5)
    assert n == 3 and sess.keys == ["uav/uav1/companion/**"] and sess.undeclared
    assert out.getvalue().splitlines() == [format_line(m) for m in msgs]
    assert len(err.getvalue().splitlines()) == 2 and all(w.startswith("warning:") for w in err.getvalue().splitlines())
    out = io.StringIO()
    assert listen(FakeSession(payloads), "uav1", json_out=True, out=out, err=io.StringIO(), max_messages=2) == 2
    assert [json.loads(x) for x in out.getvalue().splitlines()] == msgs[:2]
