"""A vehicle spawned away from the world's home (a fleet in one world): its own home where it stands, its GPS there,
its truth and camera in the world's frame."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

os.environ.setdefault("JSBSIM_DEBUG", "0")

from configs.camera import load_camera  # noqa: E402
from configs.schemas import validate_message  # noqa: E402
from configs.sensors import load_sensors  # noqa: E402
from configs.world import load_world  # noqa: E402
from sitl.camera.truth import truth_message  # noqa: E402
from sitl.geo import NedFrame  # noqa: E402
from sitl.sim import Simulation  # noqa: E402
from sitl.spawn import Spawn, WorldFrame, parse_spawn, vehicle_home  # noqa: E402

WORLD = load_world("fleet")


def test_parse_spawn_and_its_errors() -> None:
    assert parse_spawn("0,200") == Spawn(0.0, 200.0, None)
    assert parse_spawn(" -12.5, 3 ,90") == Spawn(-12.5, 3.0, 90.0)
    for bad, why in (("0", "expected"), ("1,2,3,4", "expected"), ("a,b", "not numbers"),
                     ("20000,0", "10 km"), ("0,0,400", "yaw")):
        with pytest.raises(ValueError, match=why):
            parse_spawn(bad)


def test_vehicle_home_is_the_world_point_and_world_frame_maps_back_exactly() -> None:
    home = vehicle_home(WORLD.home, Spawn(30.0, 200.0, 45.0))
    assert home.yaw_deg == 45.0 and home.alt_amsl_m == WORLD.home.alt_amsl_m
    # the home lies 30 m north and 200 m east of the world's, on its ground (the tangent plane drops 3.2 mm there)
    p = NedFrame(WORLD.home.lat_deg, WORLD.home.lon_deg, WORLD.home.alt_amsl_m).geodetic_to_ned(
        home.lat_deg, home.lon_deg, home.alt_amsl_m)
    assert np.allclose(p[:2], [30.0, 200.0], atol=1e-6)
    assert 0.0 < p[2] < 0.005
    wf = WorldFrame(WORLD.home, home)
    assert not wf.identity and np.allclose(wf.home_ned_m, p, atol=1e-9)
    # a point 10 m up and 50 m north of the vehicle's home: 50 m north of it in the world too, to the tangent planes'
    # curvature (3.4 mm lower at 206 m)
    q = wf.position(np.array([50.0, 0.0, -10.0]))
    assert np.allclose(q, [80.0, 200.0, -10.0], atol=5e-3)
    assert np.allclose(WorldFrame(WORLD.home, WORLD.home).position([1.0, 2.0, 3.0]), [1.0, 2.0, 3.0])
    assert vehicle_home(WORLD.home, Spawn()) is WORLD.home


def test_a_spawned_simulation_starts_at_its_home_with_gps_there_and_its_heading() -> None:
    home = vehicle_home(WORLD.home, Spawn(0.0, 200.0, 90.0))
    sim = Simulation(WORLD, sensors=load_sensors("zero_noise"), home=home)
    try:
        sim.run_for(6.0)  # GPS fix and the estimate's origin
        snap = sim.snapshot()
        assert (snap.home_lat_deg, snap.home_lon_deg) == (home.lat_deg, home.lon_deg)
        assert snap.gps is not None
        # the GPS reads the spawn point: 200 m east of the world's home, 0 m north
        g = NedFrame(WORLD.home.lat_deg, WORLD.home.lon_deg, WORLD.home.alt_amsl_m).geodetic_to_ned(
            snap.gps.lat_deg, snap.gps.lon_deg, snap.gps.alt_amsl_m)
        assert abs(g[0]) < 0.05 and abs(g[1] - 200.0) < 0.05, g
        # the vehicle is at its own NED origin, facing east
        assert np.linalg.norm(sim.state.pos_ned_m[:2]) < 0.01
        w, x, y, z = sim.state.q_wxyz
        assert abs(math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))) - 90.0) < 0.5
    finally:
        sim.close()


def test_truth_carries_the_world_position_and_the_vehicles_home() -> None:
    home = vehicle_home(WORLD.home, Spawn(0.0, 200.0))
    wf = WorldFrame(WORLD.home, home)
    pos = wf.position(np.array([10.0, 0.0, -5.0]))
    msg = truth_message(WORLD, load_camera("default"), "uav2", 1.0, 0, pos, np.array([1.0, 0, 0, 0]), [],
                        wf.home_ned_m)
    validate_message(msg)
    assert np.allclose(msg["vehicle"]["home_ned_m"], [0.0, 200.0, 0.0], atol=5e-3)
    assert np.allclose(msg["vehicle"]["pos_ned_m"], [10.0, 200.0, -5.0], atol=5e-3)
    plain = truth_message(WORLD, load_camera("default"), "uav1", 1.0, 0, [0, 0, -5], [1.0, 0, 0, 0], [])
    assert plain["vehicle"]["home_ned_m"] == [0.0, 0.0, 0.0]
