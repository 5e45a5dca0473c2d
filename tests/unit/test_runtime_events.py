"""The companion's runtime turns the bridge's link events into Zenoh ``event`` messages: an autopilot's STATUSTEXT
keeps its text and its MAVLink severity, a lost link is a warning; each message satisfies its JSON Schema (written
through the flight record, the same ``Output`` that publishes on Zenoh, with no session)."""

from __future__ import annotations

from companion.io.record import FlightRecord, read_record
from companion.io.zenoh_output import Output
from companion.runtime import Runtime, RunOptions
from configs.schemas import validate_message
from mavlink_bridge.health import LinkEvent


def test_statustext_and_link_events_become_zenoh_events(tmp_path) -> None:
    rt = Runtime(RunOptions(target="electric_tower"))
    rec = FlightRecord(tmp_path, "uav1")
    rt.out = Output(None, "uav1", rec)
    rt._clock.add(12.5, 100.0)  # the autopilot's clock: stamps come out near 12.5 s + elapsed
    rt._on_link_event(LinkEvent("statustext", 0.0, "Mode change to GUIDED failed: requires position", "STABILIZE", 4))
    rt._on_link_event(LinkEvent("statustext", 0.0, "EKF3 IMU0 is using GPS", "GUIDED", 6))
    rt._on_link_event(LinkEvent("link_lost", 0.0, "no heartbeat for 1.5 s", "GUIDED"))
    rec.close()
    msgs = [m for topic, m, _ in read_record(rec.path) if topic == "uav/uav1/companion/event"]
    assert [(m["kind"], m["severity"], m["detail"]) for m in msgs] == [
        ("statustext", "warning", "Mode change to GUIDED failed: requires position"),
        ("statustext", "info", "EKF3 IMU0 is using GPS"),
        ("link", "warning", "link_lost: no heartbeat for 1.5 s")]
    for m in msgs:
        validate_message(m)
        assert m["stamp"] >= 12.5
    assert rt.out.errors == 0


def test_the_wind_turbine_target_is_refused_until_its_steps_exist() -> None:
    import pytest

    from companion.runtime import SetupError

    with pytest.raises(SetupError, match="wind turbine"):
        Runtime(RunOptions(target="wind_turbine"))


def test_a_capture_camera_without_its_calibration_is_refused_before_anything_opens() -> None:
    import pytest

    from companion.runtime import SetupError

    with pytest.raises(SetupError, match="--camera-calibration"):
        Runtime(RunOptions(target="electric_tower", camera="/dev/video0"))
