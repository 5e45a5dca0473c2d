"""``choose_target`` (companion/perception/pipeline.py): which of several detections is the mission's target.

The scene: two electric towers and a wind turbine; pixels from known world bearings seen from a vehicle whose yaw
is not 0, so a bearing rule that forgot the heading would pick the wrong tower.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation.camera_model import PinholeCamera
from companion.estimation.pose import Pose
from companion.mission.types import PerceptionMode, PerceptionRequest
from companion.perception.detector.infer import Detection
from companion.perception.pipeline import apparent_size, bearing_of, choose_target

CAM = PinholeCamera(320.0, 320.0, 320.0, 240.0, 640, 480)


def _pose(yaw: float) -> Pose:
    return Pose(1.0, np.zeros(3), np.zeros(3), np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]),
                np.zeros(3))


def _det(bearing: float, yaw: float, w: float, h: float, conf: float, name: str, cls: int) -> Detection:
    """A detection whose centre column looks along the world ``bearing`` from heading ``yaw``."""
    return Detection(CAM.cx + CAM.fx * math.tan(bearing - yaw), 240.0, w, h, conf, cls, name)


YAW = 1.0
TOWER_A = _det(0.80, YAW, 30.0, 120.0, 0.90, "electric_tower", 0)  # bearing 0.80 rad, the larger box
TOWER_B = _det(1.30, YAW, 20.0, 80.0, 0.95, "electric_tower", 0)  # bearing 1.30 rad
TURBINE = _det(1.05, YAW, 200.0, 300.0, 0.99, "wind_turbine", 1)  # the largest box of all
DETS = (TOWER_A, TOWER_B, TURBINE)
REQ = PerceptionRequest(PerceptionMode.DETECT, "electric_tower", min_confidence=0.4)


def test_bearing_of_adds_the_heading():
    assert bearing_of(TOWER_A, _pose(YAW), CAM) == pytest.approx(0.80, abs=1e-12)
    assert bearing_of(TOWER_B, _pose(YAW), CAM) == pytest.approx(1.30, abs=1e-12)


def test_class_filter_and_the_largest_apparent_size():
    assert choose_target(DETS, REQ, CAM, _pose(YAW)) is TOWER_A  # the turbine is larger but the wrong class
    req = PerceptionRequest(PerceptionMode.DETECT, "wind_turbine")
    assert choose_target(DETS, req, CAM, _pose(YAW)) is TURBINE
    assert choose_target((TOWER_A, TOWER_B), req, CAM, _pose(YAW)) is None
    assert choose_target((), REQ, CAM, None) is None


def test_min_confidence():
    weak_a = Detection(TOWER_A.u, TOWER_A.v, TOWER_A.w, TOWER_A.h, 0.35, 0, "electric_tower")
    assert choose_target((weak_a, TOWER_B, TURBINE), REQ, CAM, _pose(YAW)) is TOWER_B
    at_threshold = Detection(TOWER_A.u, TOWER_A.v, TOWER_A.w, TOWER_A.h, 0.4, 0, "electric_tower")
    assert choose_target((at_threshold, TOWER_B), REQ, CAM, _pose(YAW)) is at_threshold
    strict = PerceptionRequest(PerceptionMode.DETECT, "electric_tower", min_confidence=0.96)
    assert choose_target(DETS, strict, CAM, _pose(YAW)) is None


def test_prefer_uv_picks_the_nearest_pixel_over_bearing_and_size():
    near_b = (TOWER_B.u + 15.0, TOWER_B.v - 20.0)
    req = PerceptionRequest(PerceptionMode.TRACK, "electric_tower", prefer_uv=near_b, bearing_hint_rad=0.8)
    assert choose_target(DETS, req, CAM, _pose(YAW)) is TOWER_B
    req = PerceptionRequest(PerceptionMode.TRACK, "electric_tower", prefer_uv=(TOWER_A.u - 3.0, 100.0))
    assert choose_target(DETS, req, CAM, None) is TOWER_A  # no pose needed
    # the turbine sits nearest the preferred pixel, but it is not of the class
    req = PerceptionRequest(PerceptionMode.TRACK, "electric_tower", prefer_uv=(TURBINE.u, TURBINE.v))
    assert choose_target(DETS, req, CAM, _pose(YAW)) in (TOWER_A, TOWER_B)
    assert choose_target(DETS, req, CAM, _pose(YAW)) is min(
        (TOWER_A, TOWER_B), key=lambda d: math.hypot(d.u - TURBINE.u, d.v - TURBINE.v))


def test_prefer_uv_keeps_the_near_target_over_a_far_one_behind_it():
    """The wind farm's boxes at 80 m of the approach (rendered): wt2 (the target, 200 m off at the start) grows
    upward, and wt5, 300 m behind it, has its small box around the target's old centre. The nearest centre alone
    would take wt5; the boxes over that pixel give the larger, the near one."""
    wt2 = Detection(301.0, 130.5, 140.0, 247.0, 0.93, 1, "wind_turbine")  # [231, 7, 371, 254] px
    wt5 = Detection(287.5, 204.0, 41.0, 84.0, 0.69, 1, "wind_turbine")  # [267, 162, 308, 246] px
    req = PerceptionRequest(PerceptionMode.TRACK, "wind_turbine", prefer_uv=(305.0, 200.0))
    assert math.hypot(wt5.u - 305.0, wt5.v - 200.0) < math.hypot(wt2.u - 305.0, wt2.v - 200.0)
    assert choose_target((wt5, wt2), req, CAM, None) is wt2
    # over a pixel only the far one covers, the far one is the one looked at
    req = PerceptionRequest(PerceptionMode.TRACK, "wind_turbine", prefer_uv=(290.0, 240.0))
    assert choose_target((wt5, Detection(301.0, 120.0, 140.0, 200.0, 0.93, 1, "wind_turbine")), req, CAM, None) is wt5


def test_bearing_hint_picks_the_nearest_world_bearing():
    pose = _pose(YAW)
    for hint, want in [(1.25, TOWER_B), (1.10, TOWER_B), (1.00, TOWER_A), (0.5, TOWER_A), (-2.0, TOWER_A)]:
        req = PerceptionRequest(PerceptionMode.DETECT, "electric_tower", bearing_hint_rad=hint)
        assert choose_target(DETS, req, CAM, pose) is want, hint
    # the hint is a world bearing: in image terms TOWER_B lies right of centre; with the heading ignored
    # (bearing = atan((u - cx)/fx) only: A -0.2, B +0.3) a hint of 0.3 would pick B, the world answer is A
    req = PerceptionRequest(PerceptionMode.DETECT, "electric_tower", bearing_hint_rad=0.3)
    assert choose_target(DETS, req, CAM, pose) is TOWER_A
    # without a pose the hint cannot be used: the largest box
    assert choose_target(DETS, req, CAM, None) is TOWER_A
    req = PerceptionRequest(PerceptionMode.DETECT, "electric_tower", bearing_hint_rad=1.3)
    assert choose_target(DETS, req, CAM, None) is TOWER_A


def test_bearing_hint_wraps_across_180_degrees():
    yaw = 3.0
    east_of_south = _det(2.80, yaw, 40.0, 160.0, 0.9, "electric_tower", 0)
    across = _det(-3.05, yaw, 10.0, 40.0, 0.9, "electric_tower", 0)  # = 3.233 rad, 0.43 rad right of 2.80
    for hint in (3.10, -3.10):  # 3.10: 0.13 rad from -3.05 across +-pi, 0.30 from 2.80 (6.15 without the wrap)
        req = PerceptionRequest(PerceptionMode.DETECT, "electric_tower", bearing_hint_rad=hint)
        assert choose_target((east_of_south, across), req, CAM, _pose(yaw)) is across, hint
    req = PerceptionRequest(PerceptionMode.DETECT, "electric_tower", bearing_hint_rad=2.9)
    assert choose_target((east_of_south, across), req, CAM, _pose(yaw)) is east_of_south


def test_largest_apparent_size_ties_go_to_the_confidence():
    a = Detection(320.0, 200.0, 20.0, 50.0, 0.6, 0, "electric_tower")
    b = Detection(320.0 + 320.0 * math.tan(0.3), 200.0, 25.0, 50.0 / math.cos(0.3), 0.8, 0, "electric_tower")
    c = Detection(500.0, 200.0, 10.0, 30.0, 0.99, 0, "electric_tower")
    assert apparent_size(b, CAM) == pytest.approx(50.0)  # as tall as a, once its off-axis magnification is out
    assert choose_target((a, b, c), REQ, CAM, None) is b


def test_the_nearest_of_two_similar_objects_off_the_axis():
    """Two 92 m turbines: one 200 m away 3 deg right of the heading, one 240 m away 42 deg left. The far one's box
    is the taller (164 px against 147: its depth along the axis is 179 m), the near one is chosen."""
    def seen(dist: float, bearing_deg: float) -> Detection:
        b = math.radians(bearing_deg)
        x = dist * math.cos(b)
        return Detection(CAM.cx + CAM.fx * math.tan(b), 200.0, 60.0, CAM.fy * 92.0 / x, 0.9, 1, "wind_turbine")

    near, far = seen(200.0, 3.0), seen(240.0, -41.6)
    assert far.h > near.h
    req = PerceptionRequest(PerceptionMode.DETECT, "wind_turbine")
    assert choose_target((far, near), req, CAM, None) is near
    assert apparent_size(near, CAM) == pytest.approx(CAM.fy * 92.0 / 200.0)
