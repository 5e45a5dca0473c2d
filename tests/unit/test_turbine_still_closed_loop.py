"""The turbine mission with a still rotor, flown in the closed loop of the tower mission's test (a kinematic vehicle,
synthetic perception, no I/O).

The rotor stands still with a blade 25 deg off straight up. The synthetic perception projects it with the frame's
pose: the detector's box spans the tower's foot and the blade tips; frame differencing (eq. 7) sees nothing move;
in STILL mode the hub and the tips project exactly and the blade length is the blade's length at the hub's depth.
Independent answers: the world's hub height plus blade length (the height a blade straight up reaches), the
vehicle's true pose and distance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation.geometry import camera_from_world
from companion.mission.turbine import TurbineMission
from companion.mission.types import FramePerception, MotionSample, PerceptionMode
from companion.perception.detector.infer import Detection
from companion.perception.pipeline import choose_target
from companion.perception.still_rotor import StillRotor
from configs.mission import load_mission
from configs.perception import load_perception
from tests.unit.test_tower_mission_closed_loop import CAM, Flight, _check_envelope, _check_silent_after_done

HUB = np.array([250.0, 30.0, -80.0])  # NED, m: 80 m above the ground
BLADE_M = 38.0
BETA = math.radians(25.0)  # the first blade's angle from straight up (the rotor does not turn)


def _tips() -> np.ndarray:
    """The three tips (NED): the rotor faces home, its plane vertical, across the line from home to the hub."""
    axis = -HUB[:2] / np.linalg.norm(HUB[:2])
    side = np.array([-axis[1], axis[0], 0.0])
    b = BETA + np.arange(3) * 2.0 * math.pi / 3.0
    return HUB + BLADE_M * (np.sin(b)[:, None] * side + np.cos(b)[:, None] * np.array([0.0, 0.0, -1.0]))


class StillTurbineFlight(Flight):
    def __post_init__(self) -> None:
        super().__post_init__()
        old = self.mission
        P = load_perception()
        self.mission = TurbineMission(self.cfg, CAM, old.planner, old.follower, P.ekf, P.servo, P.blades)
        self._last_stamp: float | None = None

    def frame(self, pose, k: int) -> FramePerception:
        req, R = self.req, pose.R
        last, self._last_stamp = self._last_stamp, pose.stamp_s
        if req.mode is PerceptionMode.OFF:
            return FramePerception(pose.stamp_s, k, pose, epoch=req.epoch)
        pts = np.vstack([HUB, _tips(), [HUB[0], HUB[1], 0.0]])
        c = camera_from_world(pts, pose.pos_ned_m, R)
        if np.any(c[:, 0] < 1.0):
            return FramePerception(pose.stamp_s, k, pose, epoch=req.epoch)
        uv, _ = CAM.project(c)
        uv = np.asarray(uv, float)
        if req.mode is PerceptionMode.STILL_TIP:  # no detector: the highest tip, exactly
            i = 1 + int(np.argmin(uv[1:4, 1]))
            return FramePerception(pose.stamp_s, k, pose, top_uv=(float(uv[i, 0]), float(uv[i, 1])), epoch=req.epoch)
        u0, v0 = uv[:, 0].min(), max(uv[:, 1].min(), -0.5)
        u1, v1 = uv[:, 0].max(), min(uv[:, 1].max(), CAM.height - 0.5)
        if u1 < -0.5 or u0 > CAM.width - 0.5:
            return FramePerception(pose.stamp_s, k, pose, epoch=req.epoch)
        det = Detection(float(0.5 * (u0 + u1)), float(0.5 * (v0 + v1)), float(u1 - u0), float(v1 - v0), 0.9, 0,
                        "wind_turbine")
        tgt = choose_target((det,), req, CAM, pose)
        if tgt is None:
            return FramePerception(pose.stamp_s, k, pose, (det,), epoch=req.epoch)
        top_i = 1 + int(np.argmin(uv[1:4, 1]))
        top = (float(uv[top_i, 0]), float(uv[top_i, 1])) if uv[top_i, 1] >= -0.5 else None
        if req.mode is PerceptionMode.MOTION:
            ms = MotionSample(last, pose.stamp_s, False, 0.0, np.zeros((0, 2), np.int16)) if last is not None else None
            return FramePerception(pose.stamp_s, k, pose, (det,), tgt, None, epoch=req.epoch, motion=ms)
        if req.mode is PerceptionMode.STILL:
            blade_px = CAM.fy * BLADE_M / float(c[0, 0])
            still = StillRotor((float(uv[0, 0]), float(uv[0, 1])), tuple((float(a), float(b)) for a, b in uv[1:4]),
                               blade_px, BETA, 0.0)
            return FramePerception(pose.stamp_s, k, pose, (det,), tgt, still.mercedes_tip_uv, epoch=req.epoch,
                                   still=still)
        return FramePerception(pose.stamp_s, k, pose, (det,), tgt, top, epoch=req.epoch)


def test_a_still_rotor_is_measured_as_hub_plus_blade_length():
    cfg = load_mission().model_copy(update={"target": "wind_turbine"})
    fl = StillTurbineFlight([], cfg=cfg).run()
    _check_silent_after_done(fl)
    _check_envelope(fl)
    (_, rep), = fl.reports()
    assert rep.success, rep.reason
    assert "still rotor" in rep.reason
    steps = fl.steps()
    assert steps[steps.index("rotor"):] == ["rotor", "still_climb", "still_servo", "done"]
    tb = rep.turbine
    sr = tb["still_rotor"]
    # the climb's line alone is exact here (0.00 px of noise); the report adds the highest tip's drop below
    # 'Mercedes' measured at the climb's end, 88 m below that tip: the camera's 2 deg off the rotor's axis (it
    # centres the box, not the hub) puts that tip 0.6 m nearer than the hub, its row 0.35 px off, 0.22 m
    assert sr["climb_height_m"] == pytest.approx(-HUB[2] + BLADE_M, abs=0.01)
    assert rep.estimate.height_m == pytest.approx(-HUB[2] + BLADE_M, abs=0.3)
    x_true = math.hypot(*(HUB[:2] - fl.poses[-1][:2]))
    assert rep.estimate.depth_m == pytest.approx(x_true, rel=0.002)
    assert sr["tips_seen"] == 3 and tb["blade_fit"]["omega_radps"] == 0.0
    assert tb["blade_fit"]["blade_length_m"] == pytest.approx(BLADE_M, rel=0.005)
    assert tb["blade_fit"]["hub_height_m"] == pytest.approx(-HUB[2], abs=0.3)
    # the climb ends before its lowest tip comes within the margin above the level line: its last sighting's
    # lowest tip (the blade at 145 deg, 80 - 38 cos 35 deg = 48.9 m) still clears it
    alt_end = -fl.poses[fl.first_step_in("still_servo") - 1][2]
    low_tip_m = -HUB[2] + BLADE_M * min(math.cos(BETA + k * 2.0 * math.pi / 3.0) for k in range(3))
    assert CAM.fy * (low_tip_m - alt_end) / x_true >= cfg.turbine.still_horizon_margin_px
    assert 3 <= sr["sightings"] <= cfg.turbine.still_sightings
    # then the servoing onto the highest tip (80 + 38 cos 25 deg = 114.4 m): it ends there, the drop added
    assert -fl.poses[-1][2] == pytest.approx(-HUB[2] + BLADE_M * math.cos(BETA), abs=1.0)
    assert sr["drop_m"] == pytest.approx(BLADE_M * (1.0 - math.cos(BETA)), abs=0.25)
    assert abs(sr["residual_px"]) <= cfg.turbine.tolerance_px
    # the blade fit was tried and found nothing turning before the still measurement
    assert any("the rotor is still" in e.detail for _, e in fl.events("measurement"))
    # never nearer the rotor's plane than the approach stop
    dist = [math.hypot(*(p[:2] - HUB[:2])) for p in fl.poses]
    assert min(dist) > cfg.turbine.standoff_m
