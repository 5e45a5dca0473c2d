"""The shipped detector on fixed rendered frames of the paper world: it finds the wind turbine and the electric
tower with IoU >= 0.7 to the renderer's truth boxes, and returns eq. (1) boxes in image pixels; at the wind farm's
hover, no box the mission would take (its detect.min_confidence) lies on nothing."""

import math
import os

import numpy as np
import pytest

from companion.perception.detector.boxes import box_iou_np
from companion.perception.detector.infer import DEFAULT_WEIGHTS, Detector

os.environ.setdefault("JSBSIM_DEBUG", "0")

# (pos_ned_m, yaw_deg, t_s): from home (both targets in view), and nearer each target
POSES = [((0.0, 0.0, -20.0), 0.0, 0.0), ((0.0, 0.0, -35.0), 5.0, 1.3), ((60.0, -20.0, -30.0), -10.0, 2.0),
         ((70.0, 30.0, -15.0), 20.0, 0.5)]


def _q_yaw(yaw_deg: float) -> np.ndarray:
    y = math.radians(yaw_deg) / 2
    return np.array([math.cos(y), 0.0, 0.0, math.sin(y)])


@pytest.fixture(scope="module")
def frames():
    from configs.camera import load_camera
    from configs.world import load_world
    from sitl.camera.renderer import Renderer

    out = []
    with Renderer(load_world("paper"), load_camera()) as r:
        for pos, yaw, t in POSES:
            f = r.render(np.array(pos), _q_yaw(yaw), t)
            out.append((f.rgb, [lb for lb in f.labels if lb.cls in ("wind_turbine", "electric_tower")]))
    return out


def test_shipped_weights_load():
    det = Detector.load()
    assert DEFAULT_WEIGHTS.is_file() and DEFAULT_WEIGHTS.stat().st_size < 20e6
    assert det.classes == ["wind_turbine", "electric_tower"]


def test_finds_turbine_and_tower_with_iou_07(frames):
    det = Detector.load()
    seen = {"wind_turbine": 0, "electric_tower": 0}
    for rgb, labels in frames:
        dets = det.detect(rgb)
        for lab in labels:
            if lab.truncated or lab.occluded:
                continue
            same = [d for d in dets if d.name == lab.cls]
            assert same, f"no {lab.cls} detected (truth box {lab.box_xyxy_px})"
            iou = box_iou_np(np.array([d.xyxy() for d in same]), np.array([lab.box_xyxy_px]))[:, 0]
            assert iou.max() >= 0.7, (lab.cls, lab.box_xyxy_px, [d.xyxy() for d in same])
            d = same[int(np.argmax(iou))]
            # eq. (1): centre and size in pixels of the 640x480 frame
            u, v, w, h = lab.box_cxcywh_px
            assert abs(d.u - u) < 0.15 * w + 3 and abs(d.v - v) < 0.15 * h + 3
            seen[lab.cls] += 1
    assert seen["wind_turbine"] >= 2 and seen["electric_tower"] >= 2, seen


def test_bgr_flag_and_empty_sky(frames):
    det = Detector.load()
    rgb, _ = frames[0]
    a = det.detect(rgb)
    b = det.detect(np.ascontiguousarray(rgb[..., ::-1]), bgr=True)
    assert [(x.name, round(x.u, 3)) for x in a] == [(x.name, round(x.u, 3)) for x in b]
    sky = np.ascontiguousarray(rgb[:100])  # a strip of sky only
    assert all(d.confidence < 0.5 for d in det.detect(sky))


def test_no_false_turbine_at_the_wind_farm_hover():
    """wind_farm.yaml from its hover (5 m up, facing north): six turbines at 200-560 m, trees. Every turbine box at or
    above the mission's min_confidence (0.4) must lie on a true turbine: at least half of it inside one's truth box
    (not IoU: a far turbine's box narrower than its blades' reach is a true one). A candidate detector trained with
    the bilinear letterbox gave a box over two turbines and the ground (0.51; 8 % of it on one), the largest in
    view, and the mission flew to it."""
    from configs.camera import load_camera
    from configs.mission import load_mission
    from configs.world import load_world
    from sitl.camera.renderer import Renderer

    with Renderer(load_world("wind_farm"), load_camera()) as r:
        f = r.render(np.array([0.0, 0.0, -5.0]), _q_yaw(0.0), 0.0)
    truth = np.array([lb.box_xyxy_px for lb in f.labels if lb.cls == "wind_turbine"])
    min_conf = load_mission().detect.min_confidence
    dets = [d for d in Detector.load().detect(f.rgb) if d.name == "wind_turbine" and d.confidence >= min_conf]
    assert len(dets) >= 4  # wt1, wt2, wt4, wt6 at least (wt3 and wt5 are partly hidden)
    b = np.array([d.xyxy() for d in dets])
    wh = np.clip(np.minimum(b[:, None, 2:], truth[None, :, 2:]) - np.maximum(b[:, None, :2], truth[None, :, :2]), 0, None)
    on = (wh[..., 0] * wh[..., 1]).max(axis=1) / ((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]))  # share inside a turbine
    assert (on >= 0.5).all(), [(d.xyxy(), d.confidence, s) for d, s in zip(dets, on) if s < 0.5]
