"""The companion's runtime turns the bridge's link events into Zenoh ``event`` messages: an autopilot's STATUSTEXT
keeps its text and its MAVLink severity, a lost link is a warning; each message satisfies its JSON Schema (written
through the flight record, the same ``Output`` that publishes on Zenoh, with no session)."""

from __future__ import annotations

import pytest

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


def test_a_message_the_record_refuses_raises_an_output_fault_once(tmp_path) -> None:
    """A message its schema refuses is counted by the record, not lost silently: the next status check publishes one
    ``output`` fault naming the first error, and a check with nothing new publishes nothing."""
    rt = Runtime(RunOptions(target="electric_tower"))
    rec = FlightRecord(tmp_path, "uav1")
    rt.record = rec
    rt.out = Output(None, "uav1", rec)
    rt._clock.add(12.5, 100.0)
    rt.out.publish("setpoint", 12.5, step="approach", kind="position", pos_ned_m=[1.0, 2.0, -5.0],
                   vel_ned_mps=[0.0, 0.0, 0.0], acc_ned_mps2=[float("nan")] * 3, yaw_rad=0.3, q_wxyz=None,
                   thrust_norm=None)
    rt._check_output()
    rt._check_output()
    rec.close()
    faults = [m for topic, m, _ in read_record(rec.path) if topic == "uav/uav1/companion/event"]
    assert len(faults) == 1 and faults[0]["fault"] == "output", faults
    assert "1 messages" in faults[0]["detail"] and "acc_ned_mps2" in faults[0]["detail"]
    assert "output" in rt.active_faults()


def test_each_target_gets_its_own_mission() -> None:
    from companion.estimation.camera_model import PinholeCamera
    from companion.mission.tower import TowerMission
    from companion.mission.turbine import TurbineMission
    from configs.camera import load_camera

    cam = PinholeCamera.from_config(load_camera())
    turbine = Runtime(RunOptions(target="wind_turbine"))._make_mission(cam)
    tower = Runtime(RunOptions(target="electric_tower"))._make_mission(cam)
    assert type(turbine) is TurbineMission and type(tower) is TowerMission
    assert turbine.cfg.target == "wind_turbine" and turbine._req.target_class == "wind_turbine"


def test_a_capture_camera_without_its_calibration_is_refused_before_anything_opens() -> None:
    import pytest

    from companion.runtime import SetupError

    with pytest.raises(SetupError, match="--camera-calibration"):
        Runtime(RunOptions(target="electric_tower", camera="/dev/video0"))


class _Readiness:
    def __init__(self, ok: bool) -> None:
        self.ok, self.missing = ok, () if ok else ("position estimate",)


class _RefusingVehicle:
    """A bridge stand-in whose OFFBOARD entry is refused ``refusals`` times (the autopilot's text attached)."""

    def __init__(self, refusals: int, ready_after: int = 0) -> None:
        from types import SimpleNamespace

        self.refusals, self.ready_after, self.calls, self.polls = refusals, ready_after, 0, 0
        self._state = SimpleNamespace(readiness=_Readiness(True))
        self.actions: list[str] = []

    @property
    def state(self):
        self.polls += 1
        self._state.readiness = _Readiness(self.polls > self.ready_after)
        return self._state

    def start_offboard(self, target) -> None:
        from mavlink_bridge.errors import CommandRefused

        self.calls += 1
        if self.calls <= self.refusals:
            raise CommandRefused(176, "DO_SET_MODE", 4, "FAILED", 0, ("Mode change to GUIDED failed: requires position",))

    def return_to_launch(self) -> None:
        self.actions.append("return")


def _runtime_with(vehicle, tmp_path):
    rt = Runtime(RunOptions(target="electric_tower"))
    rt.cfg = rt.cfg.model_copy(update={"safety": rt.cfg.safety.model_copy(update={"offboard_retry_s": 0.01})})
    rec = FlightRecord(tmp_path, "uav1")
    rt.out = Output(None, "uav1", rec)
    rt.vehicle = vehicle
    rt._clock.add(5.0, 0.0)
    return rt, rec


def _events(rec):
    rec.close()
    return [m for topic, m, _ in read_record(rec.path) if topic == "uav/uav1/companion/event"]


def test_offboard_refused_twice_is_tried_again_with_the_autopilots_reason(tmp_path) -> None:
    v = _RefusingVehicle(refusals=2)
    rt, rec = _runtime_with(v, tmp_path)
    rt._enter_offboard(object())
    assert v.calls == 3
    assert rt.active_faults() == []  # cleared by the accepted try
    evs = _events(rec)
    faults = [m for m in evs if m["kind"] == "fault"]
    assert len(faults) == 2 and all(m["fault"] == "offboard" for m in faults)
    assert "requires position" in faults[0]["detail"] and "try 1 of 4" in faults[0]["detail"]
    assert [m["kind"] for m in evs][-1] == "fault_cleared"
    for m in evs:
        validate_message(m)


def test_offboard_never_requested_while_the_vehicle_is_not_ready(tmp_path) -> None:
    v = _RefusingVehicle(refusals=0, ready_after=2)
    rt, rec = _runtime_with(v, tmp_path)
    rt._enter_offboard(object())
    assert v.calls == 1  # asked only once readiness was there
    details = [m["detail"] for m in _events(rec) if m["kind"] == "fault"]
    assert len(details) == 2 and all("not ready: position estimate" in d for d in details)


def test_offboard_refused_every_time_gives_up_after_the_configured_tries(tmp_path) -> None:
    import pytest

    from companion.runtime import OffboardRefused

    v = _RefusingVehicle(refusals=100)
    rt, rec = _runtime_with(v, tmp_path)
    with pytest.raises(OffboardRefused, match="refused 4 times"):
        rt._enter_offboard(object())
    assert v.calls == rt.cfg.safety.offboard_retries + 1 == 4
    assert rt.active_faults() == ["offboard"]
    _events(rec)


def test_status_faults_list_lasting_faults_until_cleared_and_one_offs_for_a_while(monkeypatch) -> None:
    import companion.runtime as runtime

    rt = Runtime(RunOptions(target="electric_tower"))
    now = [100.0]
    monkeypatch.setattr(runtime.time, "monotonic", lambda: now[0])
    rt._event("fault", "warning", "no camera frame for 1.2 s: holding", "camera", persistent=True)
    rt._event("fault", "warning", "EKF reset", "ekf_reset")
    assert rt.active_faults() == ["camera", "ekf_reset"]
    now[0] += runtime.FAULT_SHOW_S + 0.1
    assert rt.active_faults() == ["camera"]
    rt._event("fault_cleared", "notice", "camera frames are back", "camera")
    assert rt.active_faults() == []


def test_events_before_the_first_telemetry_sample_are_stamped_0_not_lost(tmp_path) -> None:
    """The link's first events come before the autopilot's clock is known: stamped 0, published and recorded."""
    rt = Runtime(RunOptions(target="electric_tower"))
    rec = FlightRecord(tmp_path, "uav1")
    rt.record = rec
    rt.out = Output(None, "uav1", rec)
    rt._on_link_event(LinkEvent("statustext", 0.0, "PX4 SITL ready", "MANUAL", 6))
    rt._event("link", "info", "connected")
    rt._check_output()
    rec.close()
    msgs = [m for topic, m, _ in read_record(rec.path) if topic == "uav/uav1/companion/event"]
    assert [(m["stamp"], m["detail"]) for m in msgs] == [(0.0, "PX4 SITL ready"), (0.0, "connected")]
    assert rt.out.errors == 0 and rec.errors == 0


def test_a_frame_waits_for_the_telemetry_that_covers_it() -> None:
    """Telemetry 100 ms behind the camera (a slow MAVLink path): the frame's pose is interpolated from the samples
    that come after it, not refused for being beyond the buffer's 50 ms extrapolation; with no telemetry at all
    the wait ends at its bound with None."""
    import threading
    import time

    import numpy as np

    from companion.estimation.pose import Pose

    rt = Runtime(RunOptions(target="electric_tower"))

    def pose(t: float) -> Pose:
        return Pose(t, np.array([t, 0.0, -5.0]), np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0]),
                    np.zeros(3))

    with rt._poses_added:
        rt._poses.add(pose(10.0))

    def late_telemetry() -> None:
        for k in range(1, 11):  # 10.02 .. 10.20 s, the sample past the frame's stamp (10.13 s) comes late
            time.sleep(0.01)
            with rt._poses_added:
                rt._poses.add(pose(10.0 + 0.02 * k))
                rt._poses_added.notify_all()

    th = threading.Thread(target=late_telemetry)
    th.start()
    p = rt._pose_at(10.13, wait_s=10.0)
    th.join()
    assert p is not None and p.pos_ned_m[0] == pytest.approx(10.13)
    assert rt._pose_at(11.0, wait_s=0.05) is None


def test_stale_frames_are_not_used_and_said_once_per_run(tmp_path) -> None:
    """Frames 1 s behind the newest telemetry (limit 0.5 s) are stale: not used, counted, one ``stale_frames``
    event for a run of them; a fresh frame ends the run and the next stale one is said again."""
    import numpy as np

    from companion.estimation.pose import Pose

    rt = Runtime(RunOptions(target="electric_tower"))
    rec = FlightRecord(tmp_path, "uav1")
    rt.out = Output(None, "uav1", rec)
    rt._poses.add(Pose(20.0, np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)))
    assert [rt._stale(t) for t in (19.0, 19.02, 19.6, 19.0)] == [True, True, False, True]
    assert rt._stale_frames == 3
    rec.close()
    evs = [m for topic, m, _ in read_record(rec.path) if topic == "uav/uav1/companion/event"]
    assert [m["fault"] for m in evs] == ["stale_frames", "stale_frames"]
    assert "1.00 s behind the telemetry" in evs[0]["detail"]
