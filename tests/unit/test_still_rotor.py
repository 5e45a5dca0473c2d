"""A still rotor's hub, tips and blade length, and its highest tip, from single frames rendered by the SITL camera.

The paper world's turbine (hub 50 m, blades 27.48 m) with its rotor stopped at three angles, seen from the
approach stop's range (120-143 m) at two altitudes; the renderer's labels (the hub and the tips projected) and the
projection of the point a blade straight up reaches score it. With three tips in view the hub is their mean and the
tip a blade straight up would have lies within a pixel and a half of its projection (0.6 m at 143 m); with a blade
hidden in front of the tower the hub comes from the blades' lines, within two pixels.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from companion.perception.still_rotor import _blade_length, measure_still_rotor, upper_tip_point
from configs.camera import load_camera
from configs.world import load_world
from sitl.camera import pinhole
from sitl.camera.renderer import Renderer
from sitl.dynamics.rotation import quat_from_euler

CAM = load_camera()
VIEWS = [(143.0, 35.0, 0.0), (143.0, 55.0, 4.0), (120.0, 45.0, -6.0)]  # range (m), altitude (m), yaw off (deg)


def _frames(phase_deg: float):
    """The paper world's turbine stopped at ``phase_deg`` (0: a blade straight up), rendered from each view:
    (grey image, its label, the projected hub and 'Mercedes' tip)."""
    w = load_world("paper").model_copy(deep=True)
    t = next(x for x in w.targets if x.kind == "wind_turbine")
    t.rotor_speed_rpm, t.rotor_phase_deg = 0.0, float(phase_deg)
    out = []
    with Renderer(w, CAM) as r:
        for d, alt, dyaw in VIEWS:
            hub = np.array(t.hub_ned_m)
            yaw = math.radians(t.nacelle_yaw_deg)
            pos = np.array([hub[0] + d * math.cos(yaw), hub[1] + d * math.sin(yaw), -alt])
            q = quat_from_euler(0.0, 0.0, math.atan2(hub[1] - pos[1], hub[0] - pos[0]) + math.radians(dyaw))
            f = r.render(pos, q, 0.0)
            lab = next(x for x in f.labels if x.cls == "wind_turbine")
            uv, _ = pinhole.project_ned(np.vstack([hub, hub + np.array([0.0, 0.0, -t.blade_length_m])]), pos, q, CAM)
            out.append((cv2.cvtColor(f.rgb, cv2.COLOR_RGB2GRAY), lab, uv[0], uv[1]))
    return out


@pytest.mark.parametrize("phase_deg", [30.0, 90.0])
def test_three_tips_give_the_hub_and_the_tip_straight_up(phase_deg):
    for gray, lab, hub, tip in _frames(phase_deg):
        m = measure_still_rotor(gray, lab.box_xyxy_px)
        assert m is not None and len(m.tips_uv) == 3
        assert np.hypot(*np.subtract(m.hub_uv, lab.turbine["hub_px"])) <= 1.2
        for got in m.tips_uv:  # each tip found is one of the rendered tips
            assert min(np.hypot(*np.subtract(got, p)) for p in lab.turbine["blade_tips_px"]) <= 1.6
        assert m.blade_px == pytest.approx(hub[1] - tip[1], rel=0.025)
        assert m.mercedes_tip_uv[1] == pytest.approx(tip[1], abs=1.5)
        assert m.mercedes_tip_uv[0] == pytest.approx(hub[0], abs=1.2)


def test_a_blade_hidden_in_front_of_the_tower():
    """At 60 deg a blade points straight down, in front of the tower: two tips, the hub from the blades' lines."""
    for gray, lab, hub, tip in _frames(60.0):
        m = measure_still_rotor(gray, lab.box_xyxy_px)
        assert m is not None and len(m.tips_uv) == 2
        assert np.hypot(*np.subtract(m.hub_uv, lab.turbine["hub_px"])) <= 2.0
        assert m.mercedes_tip_uv[1] == pytest.approx(tip[1], abs=2.0)
        assert m.blade_px == pytest.approx(hub[1] - tip[1], rel=0.06)


def test_the_highest_tip_against_sky_horizon_and_ground():
    """wind_farm.yaml's still wt2 (its highest tip 86.2 m up, 35 deg off straight up) from 164 m, the camera from
    5 m up to 88 m: the tip against the sky, at the horizon (86 m) and below it; the prediction up to 6 px off."""
    w = load_world("wind_farm")
    wt = next(t for t in w.turbines if t.name == "wt2")
    b = math.atan2(wt.hub_ned_m[1], wt.hub_ned_m[0])
    with Renderer(w, CAM) as r:
        for alt in (5.0, 45.0, 75.0, 86.0, 88.0):
            pos = np.array([wt.hub_ned_m[0] - 164.4 * math.cos(b), wt.hub_ned_m[1] - 164.4 * math.sin(b), -alt])
            f = r.render(pos, quat_from_euler(0.0, math.radians(0.15), b), 0.0)
            lab = next(x for x in f.labels if x.name == "wt2")
            gray = cv2.cvtColor(f.rgb, cv2.COLOR_RGB2GRAY)
            tips = np.array(lab.turbine["blade_tips_px"])
            up = tips[np.argmin(tips[:, 1])]
            for off in ((0.0, 0.0), (4.0, -3.0), (-5.0, 4.0)):
                got = upper_tip_point(gray, up + np.array(off), np.array(lab.turbine["hub_px"]))
                assert got is not None, (alt, off)
                assert got[1] == pytest.approx(up[1], abs=0.6), (alt, off)
                assert got[0] == pytest.approx(up[0], abs=1.0), (alt, off)
    sky = np.full((480, 640), 180, np.uint8)
    assert upper_tip_point(sky, np.array([300.0, 100.0]), np.array([320.0, 160.0])) is None  # nothing there


def test_blade_length_from_tips_known_answers():
    """Tips of a 100 px rotor about the origin seen at 40 deg off its axis (columns x cos 40 deg), blade 0 at
    20 deg: three tips or the two upper ones give the length and the first tip's angle; a lone tip is not enough."""
    c = math.cos(math.radians(40.0))
    b = math.radians(20.0) + np.arange(3) * 2.0 * math.pi / 3.0
    rel = np.column_stack([100.0 * c * np.sin(b), -100.0 * np.cos(b)])
    for tips in (rel, rel[[0, 2]], rel[[2, 1, 0]]):
        ll, beta = _blade_length(tips)
        assert ll == pytest.approx(100.0, rel=1e-9)
        k = next(i for i in range(3) if np.allclose(rel[i], tips[0]))
        assert math.remainder(beta - b[k], 2.0 * math.pi) == pytest.approx(0.0, abs=1e-9)
    seen_from_behind = rel * np.array([-1.0, 1.0])
    assert _blade_length(seen_from_behind)[0] == pytest.approx(100.0, rel=1e-9)


def test_nothing_to_measure_in_empty_sky():
    sky = np.full((480, 640), 180, np.uint8)
    assert measure_still_rotor(sky, (200.0, 100.0, 300.0, 300.0)) is None
    one_line = sky.copy()
    cv2.line(one_line, (250, 120), (250, 280), 120, 3)  # a mast: one line, no hub
    assert measure_still_rotor(one_line, (200.0, 100.0, 300.0, 300.0)) is None
    with pytest.raises(ValueError, match="grey"):
        measure_still_rotor(np.zeros((10, 10, 3), np.uint8), (0.0, 0.0, 5.0, 5.0))
