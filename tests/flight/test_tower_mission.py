"""The tower mission end to end: ``python -m sitl run`` (camera on Zenoh) and ``python -m companion run`` as two
processes, exactly as ``python -m companion demo`` runs them, scored against the world file's truth and the SITL's
true pose (``harness.mission_demo``; the companion itself reads neither).

Bounds: height error at most 0.3 m, depth error (eq. 4 at the approach stop) at most 3 % of the true depth, the
EKF's final longitudinal distance within 2 % of the true one, no contact (closest approach to any object at least
the stand-off less 1 m), and the vehicle holding at the end (it moves less than 0.5 m in the 2 s after the
companion commanded the hold). Real time (speed-up 1): the SITL renders the camera on one core while the
companion's perception runs on the other, as on CI. Each flight's MCAP record is checked too: every companion
message against its JSON Schema, every Foxglove channel with its schema and a message count, and the report's
plots made from it. The hand-over flight serves the Foxglove live view, and a WebSocket client receives frames,
boxes and the pose while the SITL flies. The ArduPilot flight is signed end to end while a client without the key
tries to land and disarm the vehicle. The lossy MAVLink path is flown by the turbine's flight
(tests/flight/test_turbine_mission.py); the fleet flies the paper-like towers through PX4 and ArduPilot.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from companion.io.record import read_record, record_channels
from companion.report import make_report
from configs.schemas import validate_message
from harness.lossy_link import Impairment
from harness.mission_demo import DemoOptions, readable, run_demo

pytestmark = pytest.mark.flight
KEY_HEX = "a5" * 32  # the signed flight's key


def _fly(tmp_path, world: str, autopilot: str, handover: bool = False, link: Impairment | None = None,
         signing_key_hex: str | None = None, intruder: bool = False, foxglove: bool = False) -> dict:
    s = run_demo(DemoOptions(world=world, autopilot=autopilot, log_dir=str(tmp_path / "logs"),
                             record=str(tmp_path / "record"), timeout_s=400.0, handover=handover, link=link,
                             signing_key_hex=signing_key_hex, intruder=intruder, foxglove=foxglove))
    print("\n" + readable(s))
    _check_record(tmp_path / "record")
    return s


def _check_record(record: Path) -> None:
    """Every companion message of the flight record satisfies its JSON Schema, every kind is there, frames were
    recorded, and ``python -m companion report`` makes its three plots from the record and the demo's truth."""
    kinds: dict[str, int] = {}
    frames = 0
    setpoint_steps: set[str] = set()
    output_faults = []
    for topic, msg, _ in read_record(record):
        if topic.endswith("/camera/image"):
            frames += 1
            continue
        if "/companion/" in topic:
            validate_message(msg)
            kinds[topic.rsplit("/", 1)[1]] = kinds.get(topic.rsplit("/", 1)[1], 0) + 1
            if topic.endswith("/setpoint"):
                setpoint_steps.add(msg["step"])
            elif topic.endswith("/event") and msg.get("fault") == "output":
                output_faults.append(msg["detail"])
    assert set(kinds) >= {"status", "detection", "track", "estimate", "setpoint", "event", "report", "telemetry"}, kinds
    # every flown step's setpoints are in the record (the carrot's, acceleration unset, once were refused by it)
    assert setpoint_steps >= {"approach", "climb", "final_approach", "standoff", "refine"}, setpoint_steps
    assert not output_faults, output_faults
    assert kinds["report"] == 1 and kinds["status"] >= 100 and frames >= 500, (kinds, frames)
    # Foxglove's own messages: the schema of each channel, and as many messages as what feeds them
    chans = record_channels(record)
    fox = {t.split("/", 2)[2]: c for t, c in chans.items() if "/companion/" not in t}
    want = {"camera/image": "foxglove.CompressedImage", "camera/calibration": "foxglove.CameraCalibration",
            "foxglove/image_annotations": "foxglove.ImageAnnotations", "foxglove/transforms": "foxglove.FrameTransforms",
            "foxglove/location": "foxglove.LocationFix", "foxglove/scene": "foxglove.SceneUpdate",
            "foxglove/log": "foxglove.Log"}
    assert {t: c.schema_name for t, c in fox.items()} == want, fox
    assert all(c.message_encoding == "protobuf" and c.schema_encoding == "protobuf" for c in fox.values())
    n = {t: c.messages for t, c in fox.items()}
    assert n["camera/image"] == frames and n["camera/calibration"] == 1, n
    assert n["foxglove/transforms"] == kinds["telemetry"], (n, kinds)
    assert kinds["telemetry"] - 10 <= n["foxglove/location"] <= kinds["telemetry"], (n, kinds)  # once GPS is there
    assert n["foxglove/log"] == kinds["event"] and 1 <= n["foxglove/scene"] <= kinds["estimate"], (n, kinds)
    assert kinds["detection"] <= n["foxglove/image_annotations"] <= kinds["detection"] + kinds["track"], (n, kinds)
    # the MAVLink .tlog beside it (every frame in and out), as pymavlink reads it
    from pymavlink import mavutil

    (mcap,) = record.glob("*.mcap")
    tlog = mavutil.mavlink_connection(str(mcap.with_suffix(".tlog")))
    seen: dict[str, int] = {}
    for _ in range(2_000_000):  # bounded: a flight's tlog holds some 10^5 frames
        m = tlog.recv_match()
        if m is None:
            break
        seen[m.get_type()] = seen.get(m.get_type(), 0) + 1
    assert seen.get("HEARTBEAT", 0) > 100 and seen.get("SET_POSITION_TARGET_LOCAL_NED", 0) > 100, seen
    truth = json.loads((record / "truth.json").read_text())
    pngs = make_report(record, record / "plots", truth)
    assert [p.name for p in pngs] == ["climb_row_error.png", "trajectory_3d.png", "ekf_vs_depth.png",
                                      "confidence.png", "tip_pixel_error.png"]  # the turbine's two say "no data"
    for p in pngs:
        img = cv2.imread(str(p))
        assert img is not None and img.shape[0] > 100 and img.shape[1] > 100, p


def _check(s: dict, standoff_m: float = 20.0) -> None:
    assert s.get("mission_success"), f"{s.get('reason') or s.get('error')} (logs {s.get('logs')})"
    assert abs(s["height_error_m"]) <= 0.3
    assert abs(s["depth_error_m"]) <= 0.03 * s["depth_true_m"]
    assert abs(s["ekf_longitudinal_error_m"]) <= 0.02 * s["ekf_longitudinal_true_m"]
    assert s["closest_approach_m"] >= standoff_m - 1.0
    assert s["end_motion_m"] is not None and s["end_motion_m"] < 0.5
    assert s["success"]
    assert s["companion_exit"] == 0


def test_paper_tower_ardupilot_signed_with_an_intruder(tmp_path) -> None:
    """ArduPilot, the link signed end to end (the SITL requires signing, the companion signs with the same key) while
    a third client without the key commands a landing and a forced disarm every 2 s, unsigned and wrongly signed:
    the mission flies within its bounds and none of those commands is answered."""
    s = _fly(tmp_path, "configs/worlds/paper.yaml", "ardupilot", signing_key_hex=KEY_HEX, intruder=True)
    _check(s)
    intr = s["intruder"]
    assert intr["error"] is None and intr["heard"] > 100 and intr["sent"] >= 100, intr
    assert intr["acked"] == [], intr


def test_other_tower_from_a_pilots_hand_over(tmp_path) -> None:
    """A 24 m tower 108 m away at a bearing of -22 deg (configs/worlds/tower_test.yaml), flown from a hover a
    ground-station pilot took off into and handed over in OFFBOARD (the companion runs without ``--takeoff``: it
    never arms)."""
    s = _fly(tmp_path, "configs/worlds/tower_test.yaml", "px4", handover=True, foxglove=True)
    live = s["foxglove"]
    assert live["error"] is None, live
    got = live["counts"]
    # at 12.5 Hz frames and 10 Hz telemetry over a flight of about two minutes
    assert got["uav/uav1/camera/image"] >= 500 and got["uav/uav1/foxglove/image_annotations"] >= 300, got
    assert got["uav/uav1/foxglove/transforms"] >= 500 and got["uav/uav1/companion/telemetry"] >= 500, got
    assert live["schemas"]["uav/uav1/camera/image"] == "foxglove.CompressedImage"
    assert live["first_frame_shape"] == [480, 640, 3] and live["first_boxes"] is not None, live
    pilot = s["pilot"]
    assert pilot["error"] is None, pilot
    assert any("handed over in OFFBOARD" in x for x in pilot["steps"]), pilot
    assert any("armed" == x.split(": ", 1)[1] for x in pilot["steps"]), pilot  # the pilot armed, not the companion
    _check(s)
    assert abs(s["height_true_m"] - 24.0) < 1e-9
    events = [e for _, e, _ in read_record(tmp_path / "record") if e.get("kind") == "step_done"
              and e.get("step") == "launch"]
    assert len(events) == 1 and events[0]["detail"].startswith("handed over in OFFBOARD"), events
