"""World files and their geometry: truth from geometry, errors that name the key."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from configs.loader import ConfigError
from configs.world import World, load_world
from sitl.world import conductors, lattice, turbine
from sitl.world.mesh import Mesh, box, frustum
from sitl.world.scene import build_scene

HOME = {"lat_deg": 47.4, "lon_deg": 8.5, "alt_amsl_m": 488.0}
TURBINE = {"name": "wt", "position_ned_m": [150.0, 0.0], "tower_height_m": 48.0, "hub_height_m": 50.0,
           "blade_length_m": 27.48, "nacelle_yaw_deg": 180.0}
TOWER = {"name": "et", "position_ned_m": [120.0, 60.0], "height_m": 31.88,
         "cross_arms": [{"height_m": 22.0, "half_length_m": 5.0}]}


def write(tmp_path, data: dict) -> str:
    p = tmp_path / "w.yaml"
    p.write_text(yaml.safe_dump(data))
    return str(p)


def world_dict(**over) -> dict:
    d = {"name": "t", "home": HOME, "turbines": [copy.deepcopy(TURBINE)], "electric_towers": [copy.deepcopy(TOWER)]}
    d.update(over)
    return d


def test_paper_world_matches_the_paper():
    w = load_world("paper")
    (wt,), (et,) = w.turbines, w.electric_towers
    assert wt.tip_height_m == pytest.approx(77.48)
    assert wt.hub_height_m + wt.blade_length_m == pytest.approx(77.48)
    assert et.top_height_m == pytest.approx(31.88)
    for t in (wt, et):
        n, e, _ = t.base_ned_m
        dist = math.hypot(n, e)
        bearing = math.degrees(math.atan2(e, n))
        assert 100.0 <= dist <= 200.0
        assert abs(bearing - w.home.yaw_deg) < 40.0  # in front of the camera at home (90 deg field of view)
    assert wt.rotor_speed_rpm != 0.0


def test_wind_farm_and_power_line():
    wf = load_world("wind_farm")
    turning = [t.rotor_speed_rpm != 0.0 for t in wf.turbines]
    assert len(wf.turbines) >= 4 and any(turning) and not all(turning)
    pl = load_world("power_line")
    assert len(pl.electric_towers) >= 3 and pl.conductors
    assert set(pl.conductors[0].towers) <= {t.name for t in pl.electric_towers}


@pytest.mark.parametrize("name", ["paper", "wind_farm", "power_line", "empty"])
def test_shipped_worlds_build(name):
    sc = build_scene(load_world(name))
    assert len(sc.instances) == sum(len(getattr(sc.world, k)) for k in
                                    ("turbines", "electric_towers", "trees", "buildings", "markers")) \
        + len(sc.world.conductors)
    for inst in sc.instances:
        assert inst.static.n_triangles > 0 and np.all(np.isfinite(inst.static.pos))
        assert inst.vertices_ned_m(0.0)[:, 2].max() <= 1e-3  # nothing below the ground


def test_truth_height_follows_geometry_not_typing():
    w = World.model_validate(world_dict())
    w2 = World.model_validate(world_dict(turbines=[dict(TURBINE, hub_height_m=51.0, tower_height_m=49.0)]))
    assert w2.turbines[0].tip_height_m - w.turbines[0].tip_height_m == pytest.approx(1.0)
    with pytest.raises(ValidationError, match="tip_height_m"):
        World.model_validate(world_dict(turbines=[dict(TURBINE, tip_height_m=80.0)]))  # derived, not a key


def test_turbine_mesh_top_at_mercedes_is_the_truth_height():
    w = World.model_validate(world_dict(turbines=[dict(TURBINE, rotor_phase_deg=0.0, rotor_speed_rpm=10.0)]))
    t = w.turbines[0]
    inst = build_scene(w).instances[0]
    top = -inst.vertices_ned_m(0.0)[:, 2].max()
    assert -inst.vertices_ned_m(0.0)[:, 2].min() == pytest.approx(t.tip_height_m, abs=0.05)
    # one full Mercedes period later (120 deg) the top is the same; half of it (60 deg) it is lower
    period = (2 * math.pi / 3) / t.omega_radps
    assert -inst.vertices_ned_m(period)[:, 2].min() == pytest.approx(t.tip_height_m, abs=0.05)
    low = -inst.vertices_ned_m(period / 2)[:, 2].min()
    assert low == pytest.approx(t.hub_height_m + t.blade_length_m * math.cos(math.radians(60)), abs=0.3)
    assert top <= 1e-3
    tips = turbine.blade_tips_ned_m(t, 0.0)
    assert tips[0] == pytest.approx(np.array(t.top_ned_m))
    # blade 1 at +120 deg clockwise seen from upwind (from the south, facing north): to the viewer's right = east
    assert tips[1][1] > t.hub_ned_m[1] + 20.0 and tips[2][1] < t.hub_ned_m[1] - 20.0


def test_rotor_model_matrix_is_a_rotation_about_the_axis():
    t = World.model_validate(world_dict(turbines=[dict(TURBINE, rotor_speed_rpm=15.0)])).turbines[0]
    for ts in (0.0, 1.3, 7.7):
        Mx = turbine.rotor_model_matrix(t, ts)
        R = Mx[:3, :3]
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
        assert np.allclose(R @ [1, 0, 0], t.axis_ned, atol=1e-12)  # the axis stays put
        assert np.allclose(Mx[:3, 3], t.hub_ned_m)


def test_lattice_top_is_the_tower_height_and_arms_carry_insulators():
    t = World.model_validate(world_dict()).electric_towers[0]
    m = lattice.mesh(t)
    # the mesh's highest point is the truth height: the pyramid's beams must not rise above their meeting point
    # (they did by 7 cm with 0.28 m members, which the measured height then carried as an error)
    assert -m.pos[:, 2].min() == pytest.approx(t.height_m, abs=1e-3)
    for width in (0.1, 0.28, 0.5):
        t2 = t.model_copy(update={"member_width_m": width})
        assert -lattice.mesh(t2).pos[:, 2].min() == pytest.approx(t.height_m, abs=1e-3)
    assert m.pos[:, 2].max() == pytest.approx(0.0, abs=1e-3)
    pts = t.attachment_points_ned_m()
    assert len(pts) == 2 and pts[0][2] == pytest.approx(-(22.0 - 2.0))
    assert abs(pts[1][0] - pts[0][0]) == pytest.approx(10.0)  # yaw 0: arms along north


def test_catenary_sag_and_ends():
    p0, p1 = np.array([0.0, 0.0, -20.0]), np.array([0.0, 130.0, -20.0])
    pts = conductors.catenary_points(p0, p1, 4.5, n=24)
    assert np.allclose(pts[0], p0) and np.allclose(pts[-1], p1)
    assert pts[12, 2] - (-20.0) == pytest.approx(4.5, abs=1e-3)
    assert np.all(np.diff(pts[:13, 2]) >= 0) and np.all(np.diff(pts[12:, 2]) <= 0)


def _signed_volume(m: Mesh) -> float:
    a, b, c = m.pos[0::3].astype(float), m.pos[1::3].astype(float), m.pos[2::3].astype(float)
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def test_primitives_are_closed_and_outward():
    f = frustum([0, 0, 0], [0, 0, -10], 2.0, 1.0, (1, 1, 1), segments=64)
    v_cone = math.pi * 10 / 3 * (4 + 2 + 1)
    assert _signed_volume(f) == pytest.approx(v_cone, rel=0.01)
    b = box([1, 2, 3], [1, 2, 3], (1, 1, 1))
    assert _signed_volume(b) == pytest.approx(48.0)


def _err(tmp_path, data) -> str:
    with pytest.raises(ConfigError) as ei:
        load_world(write(tmp_path, data))
    return str(ei.value)


def test_errors_name_the_key(tmp_path):
    msg = _err(tmp_path, world_dict(turbines=[dict(TURBINE, blade_length_m=-3.0)]))
    assert "turbines[0].blade_length_m" in msg and "w.yaml" in msg
    msg = _err(tmp_path, world_dict(electric_towers=[dict(TOWER, height_m=500.0)]))
    assert "electric_towers[0].height_m" in msg and "150" in msg
    msg = _err(tmp_path, world_dict(turbines=[dict(TURBINE, colour=[1, 1, 1])]))
    assert "turbines[0].colour" in msg
    msg = _err(tmp_path, world_dict(turbines=[dict(TURBINE, hub_height_m=40.0)]))
    assert "turbines[0]" in msg and "hub_height_m" in msg


def test_underground_and_overlapping_objects_are_refused(tmp_path):
    msg = _err(tmp_path, world_dict(turbines=[dict(TURBINE, position_ned_m=[150.0, 0.0, 3.0])]))
    assert "turbines[0].position_ned_m" in msg and "underground" in msg
    msg = _err(tmp_path, world_dict(turbines=[dict(TURBINE, hub_height_m=28.0, tower_height_m=26.0)]))
    assert "turbines[0]" in msg and "underground" in msg  # the blades would cut the ground
    msg = _err(tmp_path, world_dict(electric_towers=[dict(TOWER, position_ned_m=[152.0, 3.0])]))
    assert "overlap" in msg and "turbines[0]" in msg and "electric_towers[0]" in msg
    msg = _err(tmp_path, world_dict(trees=[{"name": "tr", "position_ned_m": [1.0, 1.0]}]))
    assert "trees[0]" in msg and "home" in msg
    msg = _err(tmp_path, world_dict(markers=[{"name": "m", "position_ned_m": [10.0, 0.0, 0.1]}]))
    assert "markers[0]" in msg and "underground" in msg


def test_conductor_errors(tmp_path):
    t2 = dict(TOWER, name="et2", position_ned_m=[120.0, 190.0])
    ok = world_dict(electric_towers=[copy.deepcopy(TOWER), t2], conductors=[{"towers": ["et", "et2"], "sag_m": 5}])
    assert len(World.model_validate(ok).conductors) == 1
    msg = _err(tmp_path, dict(ok, conductors=[{"towers": ["et", "nope"]}]))
    assert "conductors[0].towers" in msg and "nope" in msg
    msg = _err(tmp_path, dict(ok, conductors=[{"towers": ["et", "et2"], "sag_m": 19.0}]))
    assert "conductors[0].sag_m" in msg and "above ground" in msg
    msg = _err(tmp_path, world_dict(trees=[{"name": "et", "position_ned_m": [300.0, 0.0]}]))
    assert "already used" in msg
