"""The Simulation loop: step hooks, hold-down only on the ground, bounded hooks (pacing and the MAVLink endpoint
on a socket: ``tests/integration/test_sim_loop_io.py``)."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("JSBSIM_DEBUG", "0")

from configs.sensors import load_sensors  # noqa: E402
from configs.world import load_world  # noqa: E402
from sitl.autopilot.commander import FlightMode, LandedState  # noqa: E402
from sitl.sim import Simulation  # noqa: E402


@pytest.fixture(scope="module")
def sim():
    logs: list[str] = []
    s = Simulation(load_world("empty"), sensors=load_sensors("zero_noise"), on_log=logs.append)
    s.logs = logs
    yield s
    s.close()


def test_step_hooks_every_physics_step_and_a_failing_hook_is_dropped(sim):
    seen: list[float] = []
    calls = {"bad": 0}

    def hook(t_s, state):
        assert state.t_s == t_s
        seen.append(t_s)

    def bad(t_s, state):
        calls["bad"] += 1
        raise RuntimeError("boom")

    sim.add_step_hook(hook)
    sim.add_step_hook(bad)
    t0 = sim.t_s
    sim.run_for(0.5)
    sim.remove_step_hook(hook)
    assert len(seen) == 200  # 0.5 s at 400 Hz
    assert seen[0] == pytest.approx(t0 + 0.0025) and seen[-1] == pytest.approx(t0 + 0.5)
    assert all(b - a == pytest.approx(0.0025) for a, b in zip(seen, seen[1:]))
    assert calls["bad"] == 1 and any("hook" in line and "removed" in line for line in sim.logs)


def test_flight_termination_in_air_falls_and_is_held_down_only_on_the_ground(sim):
    c = sim.commander
    assert c.arm(sim.t_s).ok and c.takeoff(sim.t_s).ok
    for _ in range(40):
        sim.run_for(0.25)
        if c.mode == FlightMode.AUTO_LOITER:
            break
    assert c.mode == FlightMode.AUTO_LOITER and sim.state.pos_ned_m[2] < -2.2
    assert c.landed_state == LandedState.IN_AIR
    assert c.terminate(sim.t_s).ok and not c.armed
    z0 = sim.state.pos_ned_m[2]
    sim.run_for(0.3)
    assert sim.state.pos_ned_m[2] > z0 + 0.3  # falling: not pinned in mid-air
    sim.run_for(2.0)
    assert sim.state.on_ground and abs(sim.state.vel_ned_mps[2]) < 0.05
    assert sim.dynamics.hold_down


def test_telemetry_is_stamped_with_the_estimates_own_time():
    """MAVLink time T carries the estimate of time T (the sensor sample it fused), as a camera frame stamped T
    shows the pose of time T: the snapshot taken after a step is stamped one physics step before the state."""
    s = Simulation(load_world("empty"), sensors=load_sensors("zero_noise"))
    try:
        s.run_for(0.5)
        snap = s.snapshot()
        assert snap.t_s == s.est.t_s == pytest.approx(s.t_s - s.dt_s, abs=1e-12)
        assert snap.est is s.est
        assert abs(float(snap.est.pos_ned_m[2]) - float(s.dynamics.state().pos_ned_m[2])) < 1e-3
    finally:
        s.close()


def test_land_detector_drives_the_controllers_in_air_gate():
    """The commander's land detector tells the controller when it flies (velocity integrators and hover-thrust
    learning only then): false on the ground after arming, true once the takeoff has lifted off, false again
    after landing."""
    s = Simulation(load_world("empty"), sensors=load_sensors("zero_noise"))
    try:
        c, ctl = s.commander, s.controller
        s.run_for(1.0)
        assert c.arm(s.t_s).ok
        s.run_for(0.2)
        assert ctl.in_air is False and ctl._vel_int == [0.0, 0.0, 0.0]
        assert c.takeoff(s.t_s).ok
        seen_air = False
        for _ in range(400):  # <= 20 s
            s.run_for(0.05)
            if c.landed_state == LandedState.ON_GROUND:
                assert ctl.in_air is False and ctl._vel_int == [0.0, 0.0, 0.0]
            else:
                assert ctl.in_air is True
                seen_air = True
            if c.mode == FlightMode.AUTO_LOITER:
                break
        assert seen_air and c.mode == FlightMode.AUTO_LOITER
        s.run_for(3.0)
        assert any(v != 0.0 for v in ctl._vel_int)  # integrating in the air
        assert c.land(s.t_s).ok
        for _ in range(300):  # <= 30 s
            s.run_for(0.1)
            if c.landed_state == LandedState.ON_GROUND:
                break
        assert c.landed_state == LandedState.ON_GROUND and ctl.in_air is False
    finally:
        s.close()
