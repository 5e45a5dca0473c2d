"""The perception pipeline's still-rotor modes on a frame rendered by the SITL camera: STILL (the shipped detector's
box, the hub and blade length in it, the tip a blade straight up would have as ``top_uv``) and STILL_TIP (the
highest tip where its world point projects at the frame's pose; no detector). wind_farm.yaml's still wt2 from
164 m, the camera 20 m up, where a turbine 300 m behind touches wt2's blades in the image (its tower passed for a
tip, the blade 17 % long, until a tip had to be joined to the hub by a solid blade); the renderer's labels score
it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation.camera_model import PinholeCamera
from companion.estimation.pose import Pose
from companion.mission.types import PerceptionMode, PerceptionRequest
from companion.perception.detector.infer import Detector
from companion.perception.frame import CameraFrame
from companion.perception.pipeline import PerceptionPipeline
from configs.camera import load_camera
from configs.perception import load_perception
from configs.world import load_world
from sitl.camera.renderer import Renderer
from sitl.dynamics.rotation import quat_from_euler


def test_still_and_still_tip_modes_on_a_rendered_frame():
    cfg = load_camera()
    cam = PinholeCamera(cfg.fx, cfg.fy, cfg.cx, cfg.cy, cfg.width, cfg.height)
    w = load_world("wind_farm")
    wt = next(t for t in w.turbines if t.name == "wt2")
    hub = np.array(wt.hub_ned_m)
    b = math.atan2(hub[1], hub[0])
    pos = np.array([hub[0] - 164.0 * math.cos(b), hub[1] - 164.0 * math.sin(b), -20.0])
    q = quat_from_euler(0.0, 0.0, b)
    with Renderer(w, cfg) as r:
        f = r.render(pos, q, 0.0)
    lab = next(x for x in f.labels if x.name == "wt2")
    pose = Pose(0.0, pos, np.zeros(3), np.asarray(q, float), np.zeros(3))
    frame = CameraFrame(f.rgb, 0.0, 1, cam)
    pipe = PerceptionPipeline(Detector.load(), load_perception())

    req = PerceptionRequest(PerceptionMode.STILL, "wind_turbine", min_confidence=0.4)
    fp = pipe.process(frame, pose, req)
    assert fp.target is not None and fp.still is not None
    assert np.hypot(*np.subtract(fp.still.hub_uv, lab.turbine["hub_px"])) <= 2.0
    l_true = cfg.fy * wt.blade_length_m / math.hypot(*(hub[:2] - pos[:2]))
    assert fp.still.blade_px == pytest.approx(l_true, rel=0.04)
    assert fp.top_uv == fp.still.mercedes_tip_uv

    tips = np.array(lab.turbine["blade_tips_px"])
    up = tips[np.argmin(tips[:, 1])]
    k = int(np.argmin(tips[:, 1]))
    req = PerceptionRequest(PerceptionMode.STILL_TIP, "wind_turbine", top_ned_m=tuple(lab.turbine["blade_tips_ned_m"][k]),
                            hub_ned_m=tuple(hub))
    fp = pipe.process(frame, pose, req)
    assert pipe.detections_run == 1  # STILL_TIP runs no detector
    assert fp.top_uv is not None and np.hypot(*np.subtract(fp.top_uv, up)) <= 1.0
    assert pipe.process(frame, None, req).top_uv is None  # no pose, no projection
