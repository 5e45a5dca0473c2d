"""Quad-X mixer (sitl/autopilot/mixer.py): allocation, saturation priorities, and torque signs in JSBSim."""

from __future__ import annotations

import math

import numpy as np
import pytest

from configs.vehicle import VehicleConfig, load_vehicle
from configs.world import Home
from sitl.autopilot.mixer import QuadXMixer
from sitl.dynamics import QuadDynamics
from sitl.geo import normal_gravity_mps2

HOME = Home(lat_deg=47.397742, lon_deg=8.545594, alt_amsl_m=488.0)


@pytest.fixture(scope="module")
def vehicle() -> VehicleConfig:
    return load_vehicle("quadx")


def test_allocation_reproduces_demand(vehicle: VehicleConfig) -> None:
    m = QuadXMixer(vehicle)
    rng = np.random.default_rng(1)
    for _ in range(50):
        thrust = rng.uniform(8.0, 20.0)
        tq = rng.uniform(-1.0, 1.0, 3) * np.array([0.3, 0.3, 0.03])
        t, sat = m.allocate(thrust, tq)
        assert not sat
        np.testing.assert_allclose(m.B @ t, [thrust, *tq], atol=1e-9)
    # known answer: a pure roll torque puts more thrust on the left rotors (1 rear-left, 2 front-left)
    t, _ = m.allocate(4 * 3.0, np.array([0.2, 0.0, 0.0]))
    d = 0.2 / (4 * vehicle.arm_length_m / math.sqrt(2))
    np.testing.assert_allclose(t, [3.0 - d, 3.0 + d, 3.0 + d, 3.0 - d])
    np.testing.assert_allclose(m.motor_commands(np.array([0.0, 2.0, 8.0, 50.0])), [0.0, 0.5, 1.0, 1.0])


def test_saturation_keeps_roll_pitch_then_thrust_then_yaw(vehicle: VehicleConfig) -> None:
    m = QuadXMixer(vehicle)
    tmax = vehicle.motor_thrust_max_n
    # near full thrust + large roll: roll is delivered whole, the collective gives way
    roll = 0.6 * m.torque_max_nm[0]
    t, sat = m.allocate(4 * tmax * 0.95, np.array([roll, 0.0, 0.0]))
    assert sat and np.all(t <= tmax + 1e-9) and np.all(t >= -1e-9)
    np.testing.assert_allclose((m.B @ t)[1], roll, rtol=1e-9)
    assert (m.B @ t)[0] < 4 * tmax * 0.95
    # roll + an impossible yaw demand: roll whole, yaw reduced but of the right sign, thrust kept
    t, sat = m.allocate(4 * tmax * 0.5, np.array([roll, 0.0, 10.0]))
    got = m.B @ t
    assert sat
    np.testing.assert_allclose(got[1], roll, rtol=1e-9)
    np.testing.assert_allclose(got[0], 4 * tmax * 0.5, rtol=1e-9)
    assert 0.0 < got[3] < 10.0
    # roll beyond the motors' spread: scaled down, still the right sign, outputs in range
    t, sat = m.allocate(4 * tmax * 0.5, np.array([5.0 * m.torque_max_nm[0], 0.0, 0.0]))
    assert sat and np.all((t >= 0) & (t <= tmax))
    np.testing.assert_allclose((m.B @ t)[1], m.torque_max_nm[0], rtol=1e-9)  # the most the rotors can give
    # garbage in -> finite, bounded out
    t, sat = m.allocate(float("nan"), np.array([np.nan, np.inf, -np.inf]))
    assert np.all(np.isfinite(t)) and np.all(t == 0.0)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_torque_signs_in_jsbsim(vehicle: VehicleConfig, axis: int) -> None:
    """A positive roll / pitch / yaw torque demand gives a positive angular acceleration on that axis only."""
    m = QuadXMixer(vehicle)
    g = normal_gravity_mps2(HOME.lat_deg, HOME.alt_amsl_m)
    dyn = QuadDynamics(vehicle, HOME, spawn_height_m=50.0)
    hover_n = vehicle.mass_kg * g
    t_hover, _ = m.allocate(hover_n, np.zeros(3))
    for _ in range(200):  # spin the motors up
        s0 = dyn.step(m.motor_commands(t_hover))
    tq = np.zeros(3)
    tq[axis] = 0.05
    t, sat = m.allocate(hover_n, tq)
    assert not sat
    for _ in range(40):  # 0.1 s
        s = dyn.step(m.motor_commands(t))
    dw = s.rates_frd_radps - s0.rates_frd_radps
    # with the 30 ms motor lag the torque is ~96 % there after 0.1 s: expected dw ~ (tq/I) * (0.1 - tau)
    expect = 0.05 / vehicle.inertia_diag_kgm2[axis] * (0.1 - vehicle.motor_time_constant_s)
    assert dw[axis] > 0.0
    assert 0.7 * expect < dw[axis] < 1.2 * expect
    others = [i for i in range(3) if i != axis]
    assert np.all(np.abs(dw[others]) < 0.02 * abs(dw[axis]))
