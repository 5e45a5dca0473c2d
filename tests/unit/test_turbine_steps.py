"""Pieces of the turbine mission (companion/mission/turbine.py) with known answers: the uniform run of hover frames
the blade period is measured on, and a tip seen off 'Mercedes' moved to where it stands with its blade straight up."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control.config import load_control_config
from companion.control.follower import PathFollower
from companion.control.geometric import GeometricController
from companion.estimation.camera_model import PinholeCamera
from companion.estimation.pose import Pose
from companion.mission.turbine import TurbineMission, longest_uniform_run
from companion.mission.types import FramePerception, PerceptionMode, PerceptionRequest
from companion.perception.blades import BladeModel
from configs.mission import load_mission
from configs.perception import load_perception

CAM = PinholeCamera(320.0, 320.0, 320.0, 240.0, 640, 480)


def test_longest_uniform_run_ends_at_a_dropped_frame():
    t = np.r_[np.arange(10) * 0.08, 0.96 + np.arange(20) * 0.08]  # one frame missing after the 10th
    assert longest_uniform_run(t) == slice(10, 30)
    assert longest_uniform_run(np.arange(5) * 0.08) == slice(0, 5)
    assert longest_uniform_run(np.array([1.0])) == slice(0, 1)


def _mission() -> TurbineMission:
    P = load_perception()
    ccfg = load_control_config()
    cfg = load_mission().model_copy(update={"target": "wind_turbine"})
    return TurbineMission(cfg, CAM, ccfg.planning.to_params(), PathFollower(GeometricController(ccfg.control)),
                          P.ekf, P.servo, P.blades)


@pytest.mark.parametrize("beta_deg", [0.0, 3.0, -7.0])
def test_a_tip_off_mercedes_is_moved_to_straight_up(beta_deg):
    """A blade of 220 px about a hub at (320, 400) leaning ``beta``: its tip moved to the top of the circle, 180 px,
    whichever side it leans (1.6 px at 7 deg); leaning more than the window: not a tip."""
    m = _mission()
    model = BladeModel(320.0, 400.0, 220.0, 0.0, 0.0, 1.466, 3, 0.0, 20)
    m._req = PerceptionRequest(PerceptionMode.MOTION, "wind_turbine", blade_model=model)
    b = math.radians(beta_deg)
    tip = (320.0 + 220.0 * math.sin(b), 400.0 - 220.0 * math.cos(b))
    pose = Pose(0.0, np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    u, v, beta = m._tip_at_mercedes(FramePerception(0.0, 0, pose, top_uv=tip))
    assert v == pytest.approx(180.0, abs=1e-9) and u == pytest.approx(tip[0]) and beta == pytest.approx(b)
    lean = (320.0 + 220.0 * math.sin(math.radians(9.0)), 400.0 - 220.0 * math.cos(math.radians(9.0)))
    assert m._tip_at_mercedes(FramePerception(0.0, 1, pose, top_uv=lean)) is None
