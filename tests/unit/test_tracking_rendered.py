"""Tracking, blade kinematics and motion detection on sequences rendered by the SITL camera (sitl.camera.renderer).

The algorithms see only the RGB frames (and, at the start, a box standing in for the detector's); the renderer's
labels (tight truth boxes, blade tips in pixels) score them. Hover jitter: white attitude noise of 0.05 deg and
position noise of 3 cm (1 sigma) per frame.
"""

import math

import numpy as np
import pytest

from companion.perception.blades import BladeFitter
from companion.perception.detector.boxes import box_iou_np, xywh_to_xyxy
from companion.perception.motion import MotionDetector
from companion.perception.tracker import Tracker
from configs.camera import load_camera
from configs.perception import load_perception
from configs.world import load_world
from sitl.camera.renderer import Renderer
from sitl.dynamics.rotation import quat_from_euler

CFG = load_perception()
DT = 1.0 / 12.5


@pytest.fixture(scope="module")
def paper():
    with Renderer(load_world("paper"), load_camera()) as r:
        yield r


@pytest.fixture(scope="module")
def wind_farm():
    with Renderer(load_world("wind_farm"), load_camera()) as r:
        yield r


def _label(frame, name):
    return next(lab for lab in frame.labels if lab.name == name)


def _track_approach(renderer, name, start_ned, v_ned, yaw_rad):
    """Fly a wobbling approach for 10 s at 12.5 Hz; seed the tracker with the truth box at t = 0 only."""
    tr = Tracker(CFG.tracker, CFG.edges)
    ious = []
    for k in range(126):
        t = k * DT
        pos = np.asarray(start_ned, float) + np.asarray(v_ned, float) * t
        q = quat_from_euler(0.02 * math.sin(1.3 * t), -0.05 + 0.02 * math.sin(0.9 * t),
                            yaw_rad + 0.03 * math.sin(0.5 * t))
        f = renderer.render(pos, q, t)
        lab = _label(f, name)
        st = tr.start(f.rgb, lab.box_cxcywh_px, t) if k == 0 else tr.update(f.rgb, t)
        assert st.status == "tracking", (k, st.status)
        ious.append(box_iou_np(xywh_to_xyxy(np.array(st.box)), np.array(lab.box_xyxy_px))[0, 0])
    return np.array(ious), lab


def test_tracker_iou_on_electric_tower_approach(paper):
    """paper.yaml: approach the 31.88 m lattice tower from 70 m to 40 m, climbing slowly."""
    ious, lab = _track_approach(paper, "et1", (60.0, 41.0, -16.0), (3.0, 0.3, -0.2), 0.0)
    assert lab.box_cxcywh_px[3] > 1.5 * 151  # the box grew a lot over the 10 s
    assert ious.min() >= 0.7, ious.min()


def test_tracker_iou_on_still_turbine_approach(wind_farm):
    """wind_farm.yaml: approach the still turbine wt2 (rotor stopped) from 140 m to 110 m."""
    ious, lab = _track_approach(wind_farm, "wt2", (60.0, 8.0, -40.0), (3.0, 0.3, -0.2), 0.0)
    assert ious.min() >= 0.7, ious.min()


def test_blade_model_predicts_tip_one_period_ahead(paper):
    """paper.yaml wt1 (14 rpm) seen face-on from 90 m at hub height, hovering with jitter: fit eq. (8) over one
    revolution of motion masks, predict the upper tip one period after the last frame."""
    rng = np.random.default_rng(0)
    hover = np.array([60.0, -35.0, -50.0])
    det, fitter = MotionDetector(CFG.motion), BladeFitter(CFG.blades)
    n = 56
    for k in range(n):
        t = k * DT
        pos = hover + rng.normal(0, 0.03, 3)
        q = quat_from_euler(*rng.normal(0, math.radians(0.05), 3))
        f = paper.render(pos, q, t)
        r = det.update(f.rgb, _label(f, "wt1").box_cxcywh_px, t)
        if r.valid:
            fitter.add(r.t0_s, r.t1_s, r.raw_mask)
    assert det.rotating
    m = fitter.fit()
    assert m is not None
    truth = _label(f, "wt1").turbine
    assert m.omega_radps == pytest.approx(truth["omega_radps"], rel=0.01)
    t_end = (n - 1) * DT
    errs = []
    for t in (t_end, t_end + m.period_s, t_end + m.next_mercedes_s(t_end) - t_end):
        f = paper.render(hover, quat_from_euler(0.0, 0.0, 0.0), t)
        tips = np.array(_label(f, "wt1").turbine["blade_tips_px"])
        errs.append(float(np.linalg.norm(m.upper_tip(t) - tips[np.argmin(tips[:, 1])])))
    assert max(errs) <= 3.0, errs
    # at the predicted 'Mercedes' time one blade points straight up: its tip is straight above the hub
    hub_u = _label(f, "wt1").turbine["hub_px"][0]
    assert abs(tips[np.argmin(tips[:, 1])][0] - hub_u) <= 3.0


@pytest.mark.parametrize("pose, turning, still", [
    (((-40.0, 10.0, -55.0), 0.0), ["wt1"], ["wt3"]),
    (((200.0, -20.0, -70.0), -20.0), ["wt4"], ["wt5"]),
])
def test_motion_tells_turning_from_still_turbines(wind_farm, pose, turning, still):
    """wind_farm.yaml (paper Fig. 4): from a hover, the turning rotors (wt1 15 rpm, wt4 12 rpm) are 'rotating',
    the stopped ones are not. The turbines scored are those under 400 m whose boxes overlap no other turbine."""
    rng = np.random.default_rng(5)
    (p, yaw_deg) = pose
    dets: dict[str, MotionDetector] = {}
    for k in range(40):
        pos = np.array(p) + rng.normal(0, 0.03, 3)
        q = quat_from_euler(*(rng.normal(0, math.radians(0.05), 3) + [0.0, 0.0, math.radians(yaw_deg)]))
        f = wind_farm.render(pos, q, k * DT)
        labs = [lab for lab in f.labels if lab.cls == "wind_turbine"]
        for lab in labs:
            dets.setdefault(lab.name, MotionDetector(CFG.motion)).update(f.rgb, lab.box_cxcywh_px, k * DT)
    boxes = {lab.name: np.array(lab.box_xyxy_px) for lab in labs}
    for name in turning + still:
        lab = _label(f, name)
        assert lab.distance_m < 400.0 and not lab.truncated
        others = [b for n, b in boxes.items() if n != name]
        assert max(box_iou_np(boxes[name], np.array(others))[0]) == 0.0
        assert (lab.turbine["omega_radps"] != 0.0) == (name in turning)  # the world file's truth
    assert all(dets[n].rotating for n in turning)
    assert not any(dets[n].rotating for n in still)
