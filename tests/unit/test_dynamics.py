"""JSBSim quad-X dynamics (sitl/dynamics): model generation, safe loading, spawn, ground contact, motors, wind."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from configs.loader import ConfigError, validate
from configs.vehicle import VehicleConfig, load_vehicle
from configs.world import Home
from sitl.dynamics import ModelLoadError, QuadDynamics, validate_model, write_root
from sitl.dynamics.model_xml import aircraft_xml
from sitl.geo import normal_gravity_mps2

HOME = Home(lat_deg=47.397742, lon_deg=8.545594, alt_amsl_m=488.0, yaw_deg=0.0)
G = normal_gravity_mps2(HOME.lat_deg, HOME.alt_amsl_m)


@pytest.fixture(scope="module")
def vehicle() -> VehicleConfig:
    return load_vehicle("quadx")


def test_vehicle_config_derives_geometry(vehicle: VehicleConfig) -> None:
    pos = vehicle.rotor_pos_frd_m
    np.testing.assert_allclose(np.hypot(pos[:, 0], pos[:, 1]), vehicle.arm_length_m)
    # PX4 quad-X: 0 front-right, 1 rear-left, 2 front-left, 3 rear-right; 0,1 ccw and 2,3 cw
    assert pos[0, 0] > 0 and pos[0, 1] > 0 and pos[1, 0] < 0 and pos[1, 1] < 0
    assert pos[2, 0] > 0 and pos[2, 1] < 0 and pos[3, 0] < 0 and pos[3, 1] > 0
    np.testing.assert_array_equal(vehicle.rotor_spin_ccw, [1, 1, -1, -1])
    # the notes' ground-contact rules at 400 Hz
    k4, c4, m = 4 * vehicle.foot_spring_npm, 4 * vehicle.foot_damping_nspm, vehicle.mass_kg
    assert math.sqrt(k4 / m) / 400.0 <= 0.5
    assert 0.7 <= c4 / (2 * math.sqrt(k4 * m)) <= 1.0
    xml = aircraft_xml(vehicle)
    assert xml.count('<contact type="STRUCTURE"') == 4 and xml.count("<force name=") == 4


def test_vehicle_config_errors_name_the_key(vehicle: VehicleConfig) -> None:
    data = vehicle.model_dump()
    data["mass_kg"] = -1.0
    with pytest.raises(ConfigError, match="mass_kg"):
        validate(VehicleConfig, data, "quadx.yaml")
    data = vehicle.model_dump()
    data["motor_thrust_max_n"] = 1.0  # cannot lift 1.5 kg
    with pytest.raises(ConfigError, match="motor_thrust_max_n"):
        validate(VehicleConfig, data, "quadx.yaml")


def test_broken_model_gives_python_error_not_segfault(tmp_path, vehicle: VehicleConfig) -> None:
    root = write_root(vehicle, tmp_path)
    path = root / "aircraft" / vehicle.name / f"{vehicle.name}.xml"
    # a magnetometer without <location> makes JSBSim throw in load_model (its FGFDMExec then segfaults on delete)
    path.write_text(path.read_text().replace(
        '<system name="rotors">',
        '<system name="rotors"><channel name="bad"><magnetometer name="m"><axis>X</axis></magnetometer></channel>'))
    with pytest.raises(ModelLoadError, match="does not load"):
        validate_model(root, vehicle.name)
    with pytest.raises(ModelLoadError):
        validate_model(tmp_path / "nowhere", vehicle.name)
    # the same through a fresh interpreter, to show the parent survives and exits normally
    code = ("import sys; from pathlib import Path; from sitl.dynamics import validate_model, ModelLoadError\n"
            f"try:\n validate_model(Path({str(root)!r}), {vehicle.name!r})\nexcept ModelLoadError as e:\n"
            " print('caught', e); sys.exit(0)\nsys.exit(1)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         env=dict(os.environ, JSBSIM_DEBUG="0"))
    assert res.returncode == 0, res.stderr
    assert "caught" in res.stdout


def test_spawn_on_feet_at_rest(vehicle: VehicleConfig) -> None:
    dyn = QuadDynamics(vehicle, HOME.model_copy(update={"yaw_deg": 200.0}))
    s0 = dyn.state()
    rest_d = -(vehicle.foot_depth_m - vehicle.static_sink_m(G))
    assert abs(s0.pos_ned_m[2] - rest_d) < 1e-3
    assert np.linalg.norm(s0.pos_ned_m[:2]) < 1e-3
    assert abs(s0.lat_deg - HOME.lat_deg) < 1e-8 and abs(s0.lon_deg - HOME.lon_deg) < 1e-8
    assert abs(s0.euler_rad[2] - math.radians(-160.0)) < 1e-9  # 200 deg reads as -160 in (-pi, pi]
    np.testing.assert_allclose(np.linalg.norm(s0.q_wxyz), 1.0, atol=1e-12)
    dyn.set_hold_down(False)
    for _ in range(800):
        s = dyn.step(np.zeros(4))
    assert s.on_ground
    assert np.linalg.norm(s.pos_ned_m - s0.pos_ned_m) < 1e-3  # nothing bounces or slides
    assert abs(s.specific_force_frd_mps2[2] + G) < 0.01  # accelerometer reads -g at rest
    assert abs(s.t_s - 2.0) < 1e-9


def test_drop_from_40cm_does_not_bounce(vehicle: VehicleConfig) -> None:
    dyn = QuadDynamics(vehicle, HOME, spawn_height_m=0.4)
    z = np.array([dyn.step(np.zeros(4)).pos_ned_m[2] for _ in range(1200)])  # 3 s
    rest = -(vehicle.foot_depth_m - vehicle.static_sink_m(G))
    assert abs(z[0] - (-(vehicle.foot_depth_m + 0.4))) < 1e-3
    i_low = int(np.argmax(z))  # deepest compression
    assert z[i_low] > rest  # it did hit the ground and compress the feet
    rebound = rest - z[i_low:].min()  # highest point above the rest height after the impact
    assert rebound < 0.005
    assert abs(z[-1] - rest) < 1e-3


def test_hold_down_and_release(vehicle: VehicleConfig) -> None:
    dyn = QuadDynamics(vehicle, HOME)
    assert dyn.hold_down
    z0 = dyn.state().pos_ned_m[2]
    for _ in range(200):
        s = dyn.step(np.ones(4))
    assert abs(s.pos_ned_m[2] - z0) < 1e-6  # pinned at full thrust
    dyn.set_hold_down(False)
    for _ in range(200):
        s = dyn.step(np.ones(4))
    assert s.pos_ned_m[2] < z0 - 0.5  # 2.2 g climbs > 0.5 m in 0.5 s
    dyn.reset()
    s = dyn.state()
    assert s.t_s == 0.0 and abs(s.pos_ned_m[2] - z0) < 1e-6 and not dyn.hold_down


def test_motor_lag_thrust_and_command_sanitising(vehicle: VehicleConfig) -> None:
    dyn = QuadDynamics(vehicle, HOME, spawn_height_m=20.0)
    tau = vehicle.motor_time_constant_s
    n = round(tau * 400)
    for _ in range(n):
        s = dyn.step(np.array([1.0, 0.5, np.nan, 7.0]))
    # first-order lag after one time constant; JSBSim's Tustin form delays a step by half a frame
    y = 1.0 - math.exp(-(n - 0.5) / 400.0 / tau)
    np.testing.assert_allclose(s.motor_out_norm, [y, 0.5 * y, 0.0, y], atol=2e-3)
    assert abs(y - 0.632) < 0.02
    # hover: commands sqrt(m g / (4 Tmax)) balance the weight
    dyn = QuadDynamics(vehicle, HOME, spawn_height_m=20.0)
    u = math.sqrt(vehicle.mass_kg * G / (4 * vehicle.motor_thrust_max_n))
    for _ in range(400):
        s0 = dyn.step(np.full(4, u))
    for _ in range(400):
        s = dyn.step(np.full(4, u))
    assert abs(s.vel_ned_mps[2] - s0.vel_ned_mps[2]) < 0.01  # no vertical acceleration once spun up
    assert abs(s.specific_force_frd_mps2[2] + G) < 0.01
    with pytest.raises(ValueError):
        dyn.step(np.zeros(3))


def test_wind_pushes_the_vehicle_downwind(vehicle: VehicleConfig) -> None:
    dyn = QuadDynamics(vehicle, HOME, spawn_height_m=20.0)
    u = math.sqrt(vehicle.mass_kg * G / (4 * vehicle.motor_thrust_max_n))
    dyn.set_wind_ned(np.array([0.0, 8.0, 0.0]))
    for _ in range(800):
        s = dyn.step(np.full(4, u))
    # drag 0.5 rho V^2 S Cd = 0.5*1.17*64*0.05 = 1.9 N at first -> ~1 m/s^2 east; the speed grows towards the wind's
    assert 0.5 < s.vel_ned_mps[1] < 8.0
    assert abs(s.vel_ned_mps[0]) < 0.05
    with pytest.raises(ValueError):
        dyn.set_wind_ned(np.array([np.nan, 0.0, 0.0]))


def test_model_follows_the_config(vehicle: VehicleConfig) -> None:
    """Nothing typed twice: a heavier vehicle with stronger motors hovers at the command its figures predict."""
    heavy = vehicle.model_copy(update={"name": "quadx_heavy", "mass_kg": 2.4, "motor_thrust_max_n": 11.0})
    dyn = QuadDynamics(heavy, HOME, spawn_height_m=20.0)
    u = math.sqrt(heavy.mass_kg * G / (4 * heavy.motor_thrust_max_n))
    for _ in range(400):
        s0 = dyn.step(np.full(4, u))
    for _ in range(400):
        s = dyn.step(np.full(4, u))
    assert abs(s.vel_ned_mps[2] - s0.vel_ned_mps[2]) < 0.01
    for _ in range(400):  # 5 % more command: 10 % more thrust, about 1 m/s^2 up
        s1 = dyn.step(np.full(4, 1.05 * u))
    acc_up = -(s1.vel_ned_mps[2] - s.vel_ned_mps[2]) / 1.0
    assert 0.7 < acc_up < 1.1
