"""The SITL camera against geometry: eq. (4) projection, metric depth, boxes, rotor phase,
golden image, missing EGL. Renders with Mesa's llvmpipe on EGL (deterministic)."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from configs.camera import CameraConfig, load_camera
from configs.loader import ConfigError, load_model
from configs.world import World, load_world
from sitl.camera import pinhole
from sitl.camera.renderer import Renderer, RendererUnavailable
from sitl.dynamics.rotation import quat_from_euler, quat_to_dcm

GOLDEN = Path(__file__).parent / "golden"
HOME = {"lat_deg": 47.4, "lon_deg": 8.5, "alt_amsl_m": 488.0}


def q_deg(roll: float, pitch: float, yaw: float) -> np.ndarray:
    return quat_from_euler(math.radians(roll), math.radians(pitch), math.radians(yaw))


@pytest.fixture(scope="module")
def cam() -> CameraConfig:
    return load_camera("default")


@pytest.fixture(scope="module")
def paper_renderer(cam):
    r = Renderer(load_world("paper"), cam)
    yield r
    r.close()


def test_default_camera_matches_design(cam):
    assert (cam.width, cam.height, cam.cx, cam.cy) == (640, 480, 320.0, 240.0)
    assert cam.fx == pytest.approx(320.0) and cam.fy == pytest.approx(320.0)


def test_marker_appears_where_eq4_puts_it(cam):
    """Small cubes at known 3D points: mask centroid = eq. (4) projection of the centre within 0.5 px."""
    pts = [(40.0, 0.0, -20.0), (35.0, 14.0, -26.0), (45.0, -18.0, -12.0), (30.0, -8.0, -31.0), (50.0, 20.0, -8.0)]
    markers = [{"name": f"m{i}", "position_ned_m": list(p), "size_m": 0.5} for i, p in enumerate(pts)]
    world = World.model_validate({"name": "markers", "home": HOME, "markers": markers})
    poses = [((0.0, 0.0, -20.0), q_deg(0, 0, 0)), ((2.0, 1.0, -22.0), q_deg(8.0, -6.0, 4.0)),
             ((-3.0, 2.0, -18.0), q_deg(-5.0, 4.0, -7.0))]
    checked = 0
    with Renderer(world, cam) as r:
        for pos, q in poses:
            f = r.render(np.array(pos), q, 0.0)
            uv, xc = pinhole.project_ned(np.array(pts), np.array(pos), q, cam)
            for k in range(len(pts)):
                jj, ii = np.nonzero(f.instance == k + 1)
                if not (xc[k] > 0 and 5 <= uv[k, 0] <= cam.width - 6 and 5 <= uv[k, 1] <= cam.height - 6):
                    assert ii.size == 0
                    continue
                assert ii.size >= 9, f"marker {k} should cover a few pixels"
                err = math.hypot(ii.mean() - uv[k, 0], jj.mean() - uv[k, 1])
                assert err < 0.5, f"marker {k} at pose {pos}: centroid {ii.mean():.2f},{jj.mean():.2f} " \
                                  f"vs eq.(4) {uv[k, 0]:.2f},{uv[k, 1]:.2f}"
                checked += 1
    assert checked >= 12


def test_depth_is_metric_x_c(cam):
    """Ground pixels: depth = x_c of the ray's intersection with D = 0 within 1 %; a cube face likewise."""
    world = World.model_validate({"name": "flat", "home": HOME,
                                  "markers": [{"name": "cube", "position_ned_m": [30.0, 0.0, -12.0], "size_m": 4.0}]})
    pos = np.array([0.0, 0.0, -12.0])
    q = q_deg(3.0, -20.0, 5.0)
    with Renderer(world, cam) as r:
        f = r.render(pos, q, 0.0)
    R = quat_to_dcm(q)
    jj, ii = np.mgrid[0:cam.height, 0:cam.width]
    ray_c = np.stack([np.ones_like(ii, float), (ii - cam.cx) / cam.fx, (jj - cam.cy) / cam.fy], axis=-1)
    d_ned = ray_c @ R.T
    s = -pos[2] / d_ned[..., 2]  # x_c of the ground point (ray_c has x = 1)
    ground = (f.instance == 0) & (d_ned[..., 2] > 0) & (s < 2000.0)
    assert ground.sum() > 100000
    rel = np.abs(f.depth_m[ground] - s[ground]) / s[ground]
    assert np.quantile(rel, 0.999) < 0.01 and np.median(rel) < 0.002
    # sky: above the horizon nothing was drawn -> +inf
    sky = (f.instance == 0) & (d_ned[..., 2] < -0.05)
    assert sky.any() and np.all(np.isinf(f.depth_m[sky]))
    # the cube's face towards the camera: the plane N = 28 (x_c along the ray to it)
    cube = f.instance == 1
    assert cube.sum() > 500
    t_face = (28.0 - pos[0]) / d_ned[..., 0]
    face = cube & (np.abs(pos[1] + t_face * d_ned[..., 1]) < 1.8) & (np.abs(pos[2] + t_face * d_ned[..., 2] + 12) < 1.8)
    assert face.sum() > 300
    rel_c = np.abs(f.depth_m[face] - t_face[face]) / t_face[face]
    assert rel_c.max() < 0.01


def test_boxes_agree_with_projected_geometry(paper_renderer, cam):
    """Tight boxes from the mask = boxes of the projected mesh within 1 px; tower top row = projected peak."""
    pos, q = np.array([0.0, 0.0, -15.0]), q_deg(0.0, 12.0, 0.0)
    f = paper_renderer.render(pos, q, 1.0)
    labs = {lab.name: lab for lab in f.labels}
    assert {"wt1", "et1"} <= set(labs)
    for name in ("wt1", "et1"):
        lab = labs[name]
        inst = paper_renderer.scene.by_id(lab.id)
        uv, xc = pinhole.project_ned(inst.vertices_ned_m(1.0), pos, q, cam)
        assert np.all(xc > 0)
        proj = (uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max())
        assert np.allclose(lab.box_xyxy_px, proj, atol=1.0), (name, lab.box_xyxy_px, proj)
        assert not lab.truncated and not lab.occluded
        assert lab.box_cxcywh_px[2] == pytest.approx(lab.box_xyxy_px[2] - lab.box_xyxy_px[0])
    et = labs["et1"]
    top_uv, _ = pinhole.project_ned(np.array([[130.0, 45.0, -31.88]]), pos, q, cam)
    assert et.top_px == pytest.approx(tuple(top_uv[0]), abs=1e-6)
    assert abs(et.box_xyxy_px[1] - top_uv[0, 1]) < 1.0  # the peak is the top of the box
    assert et.height_m == pytest.approx(31.88) and labs["wt1"].height_m == pytest.approx(77.48)


def test_truncation_and_occlusion_flags(cam):
    world = World.model_validate({
        "name": "occl", "home": HOME,
        "electric_towers": [{"name": "et", "position_ned_m": [80.0, 0.0], "height_m": 30.0,
                             "cross_arms": [{"height_m": 22.0, "half_length_m": 5.0}]}],
        "buildings": [{"name": "wall", "position_ned_m": [30.0, 0.0], "size_m": [2.0, 30.0, 12.0],
                       "roof_height_m": 0.0}],
    })
    with Renderer(world, cam) as r:
        low = r.render(np.array([0.0, 0.0, -2.0]), q_deg(0, 8.0, 0), 0.0)  # the wall hides the tower's foot
        high = r.render(np.array([0.0, 0.0, -40.0]), q_deg(0, -25.0, 0), 0.0)  # looking over the wall
        side = r.render(np.array([60.0, 8.0, -15.0]), q_deg(0, 0, -90.0 + 14.0), 0.0)  # tower cut by the edge
    et_low = next(lab for lab in low.labels if lab.name == "et")
    assert et_low.occluded and et_low.visible_fraction < 0.8 and not et_low.truncated
    et_high = next(lab for lab in high.labels if lab.name == "et")
    assert not et_high.occluded and et_high.visible_fraction > 0.97
    et_side = next(lab for lab in side.labels if lab.name == "et")
    assert et_side.truncated


def test_rotor_phase_follows_set_speed(cam):
    """Frontal view of a turning rotor: blade angles in the image = phase + omega*t (clockwise from up)."""
    world = World.model_validate({"name": "rotor", "home": HOME, "turbines": [{
        "name": "wt", "position_ned_m": [150.0, 0.0], "tower_height_m": 48.0, "hub_height_m": 50.0,
        "blade_length_m": 27.48, "nacelle_yaw_deg": 180.0, "rotor_speed_rpm": 12.0, "rotor_phase_deg": 10.0}]})
    t = world.turbines[0]
    hub = np.array(t.hub_ned_m)
    pos = hub + np.array([-80.0, 0.0, 0.0])
    q = q_deg(0, 0, 0)
    (hu, hv), = pinhole.project_ned(hub[None], pos, q, cam)[0]
    R_px = cam.fx * t.blade_length_m / 80.0
    omega = 12.0 * 2 * math.pi / 60.0
    with Renderer(world, cam) as r:
        for t_s in (0.0, 0.7, 1.9, 3.3, 4.1):
            psi = math.radians(10.0) + omega * t_s
            f = r.render(pos, q, t_s)
            jj, ii = np.nonzero(f.instance == 1)
            du, dv = ii - hu, jj - hv
            rad = np.hypot(du, dv)
            ang = np.arctan2(du, -dv)  # clockwise from image up, as seen from upwind (the camera is upwind)
            sel = (rad > 0.55 * R_px) & (rad < 0.95 * R_px)
            lab = f.labels[0]
            assert lab.turbine["rotor_angle_rad"] == pytest.approx(psi)
            assert lab.turbine["mercedes_phase_rad"] == pytest.approx(psi % (2 * math.pi / 3))
            for k in range(3):
                want = psi + k * 2 * math.pi / 3
                if abs(math.remainder(want - math.pi, 2 * math.pi)) < math.radians(25):
                    continue  # a blade in front of the tower: the tower's pixels would bias the angle
                d = np.remainder(ang[sel] - want + math.pi, 2 * math.pi) - math.pi
                near = np.abs(d) < math.radians(20)
                assert near.sum() > 30
                assert abs(np.degrees(np.median(d[near]))) < 1.5, (t_s, k, np.degrees(np.median(d[near])))


def _golden_pose():
    return np.array([10.0, 5.0, -25.0]), q_deg(2.0, 10.0, 3.0), 2.5


def test_golden_image(paper_renderer):
    """Mesa's output is deterministic: same hash on the same Mesa, close to the stored thumbnail on any."""
    meta = json.loads((GOLDEN / "paper.json").read_text())
    pos, q, t_s = _golden_pose()
    f = paper_renderer.render(pos, q, t_s)
    thumb = cv2.resize(f.rgb, (160, 120), interpolation=cv2.INTER_AREA)
    ref = cv2.cvtColor(cv2.imread(str(GOLDEN / "paper_160x120.png")), cv2.COLOR_BGR2RGB)
    diff = np.abs(thumb.astype(int) - ref.astype(int))
    assert diff.mean() < 2.0 and np.quantile(diff, 0.99) < 40
    if paper_renderer.renderer_info == meta["renderer"]:
        assert hashlib.sha256(f.rgb.tobytes()).hexdigest() == meta["rgb_sha256"]
        assert hashlib.sha256(f.instance.tobytes()).hexdigest() == meta["instance_sha256"]


def test_missing_egl_gives_clear_error(cam, monkeypatch):
    monkeypatch.setenv("GLCONTEXT_LINUX_LIBEGL", "/nonexistent/libEGL.so.1")
    with pytest.raises(RendererUnavailable, match="libegl1 libgl1"):
        Renderer(load_world("empty"), cam)


def test_bad_pose_is_refused(paper_renderer):
    with pytest.raises(ValueError, match="finite"):
        paper_renderer.render(np.array([0.0, np.nan, -10.0]), q_deg(0, 0, 0), 0.0)
    with pytest.raises(ValueError, match="unit quaternion"):
        paper_renderer.render(np.array([0.0, 0.0, -10.0]), np.array([0.0, 0.0, 0.0, 0.0]), 0.0)


@pytest.mark.parametrize("key,value", [("hfov_deg", 175.0), ("width", 8), ("cx", 900.0), ("rate_hz", 0.0),
                                       ("far_m", 0.2)])
def test_camera_settings_out_of_range_name_the_key(tmp_path, key, value):
    data = {"width": 640, "height": 480, "hfov_deg": 90.0, key: value}
    p = tmp_path / "cam.yaml"
    p.write_text("\n".join(f"{k}: {v}" for k, v in data.items()))
    with pytest.raises(ConfigError) as ei:
        load_model(CameraConfig, p)
    assert str(p) in str(ei.value)
    assert f": {key}: " in str(ei.value)


def make_golden() -> None:  # pragma: no cover - run by hand: python -m tests.unit.test_renderer
    GOLDEN.mkdir(exist_ok=True)
    with Renderer(load_world("paper"), load_camera("default")) as r:
        pos, q, t_s = _golden_pose()
        f = r.render(pos, q, t_s)
        thumb = cv2.resize(f.rgb, (160, 120), interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(GOLDEN / "paper_160x120.png"), cv2.cvtColor(thumb, cv2.COLOR_RGB2BGR))
        (GOLDEN / "paper.json").write_text(json.dumps({
            "renderer": r.renderer_info, "world": "paper", "pos_ned_m": pos.tolist(), "q_wxyz": q.tolist(),
            "t_s": t_s, "rgb_sha256": hashlib.sha256(f.rgb.tobytes()).hexdigest(),
            "instance_sha256": hashlib.sha256(f.instance.tobytes()).hexdigest()}, indent=1) + "\n")


if __name__ == "__main__":  # pragma: no cover
    make_golden()


def test_randomized_worlds_are_valid_reproducible_and_in_range(cam):
    from sitl.camera.randomize import camera_effects, load_randomize, sample_pose, sample_world

    cfg = load_randomize("default")
    tips, towers = [], []
    for s in range(40):
        w = sample_world(np.random.default_rng(s), cfg)
        tips += [t.tip_height_m for t in w.turbines]
        towers += [t.top_height_m for t in w.electric_towers]
        assert w.targets, "every random world has a target"
    assert 50.0 <= min(tips) and max(tips) <= 150.0 and max(tips) - min(tips) > 60.0
    assert 20.0 <= min(towers) and max(towers) <= 60.0 and max(towers) - min(towers) > 20.0
    a = sample_world(np.random.default_rng(7), cfg)
    b = sample_world(np.random.default_rng(7), cfg)
    assert a == b
    # poses aimed at a target see it; camera effects add noise of the drawn size
    rng = np.random.default_rng(3)
    seen = 0
    with Renderer(a, cam) as r:
        for k in range(6):
            w = sample_world(rng, cfg)
            r.set_world(w)
            tgt = w.targets[0]
            pos, q, t_s = sample_pose(rng, w, tgt, cfg)
            f = r.render(pos, q, t_s)
            seen += any(lab.name == tgt.name for lab in f.labels)
    assert seen >= 5
    flat = np.full((100, 100, 3), 128, np.uint8)
    noisy = camera_effects(flat, np.random.default_rng(0), cfg.model_copy(update={"noise_sigma_dn": (3.0, 3.0),
                                                                                    "blur_sigma_px": (0.0, 0.0)}))
    assert noisy.astype(float).std() == pytest.approx(3.0, rel=0.1)


def test_snapshot_command_writes_frame_depth_mask_and_labels(tmp_path, capsys):
    from sitl.cli import main

    out, dep, mask, labs, pan = (tmp_path / n for n in ("f.png", "d.png", "m.png", "l.json", "p.png"))
    rc = main(["snapshot", "--world", "paper", "--position", "0,0,-15", "--yaw-deg", "0", "--pitch-deg", "12",
               "--time-s", "1", "--out", str(out), "--depth-out", str(dep), "--mask-out", str(mask),
               "--labels-out", str(labs), "--panel-out", str(pan)])
    assert rc == 0 and "wt1 (wind_turbine)" in capsys.readouterr().out
    img = cv2.imread(str(out))
    assert img.shape == (480, 640, 3)
    pimg = cv2.imread(str(pan))
    changed = np.any(pimg[:, :640] != img, axis=2).mean()  # boxes and text drawn on the frame, nothing else
    assert pimg.shape == (480, 1920, 3) and 0.001 < changed < 0.05
    m = cv2.imread(str(mask), cv2.IMREAD_UNCHANGED)
    d = cv2.imread(str(dep), cv2.IMREAD_UNCHANGED)
    assert m.dtype == np.uint16 and set(np.unique(m)) >= {0, 1, 2}
    assert d[470, 320] == pytest.approx(3029, abs=3)  # ground 30.29 m ahead at the bottom row (cm)
    labels = json.loads(labs.read_text())
    wt = next(lab for lab in labels if lab["name"] == "wt1")
    assert wt["height_m"] == pytest.approx(77.48) and wt["turbine"]["rotor_angle_rad"] == pytest.approx(
        math.radians(20.0) + 14.0 * 2 * math.pi / 60.0)
    assert main(["snapshot", "--world", "nope", "--position", "0,0,-15", "--out", str(out)]) == 2
