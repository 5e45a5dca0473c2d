"""The estimate stays on the ground after a landing under OFFBOARD (position, velocity or attitude setpoints),
through auto-disarm and while disarmed for minutes: what telemetry reports (the snapshot's estimate) is compared
with the simulator's truth, in simulator time, with the default (noisy) sensors.

The defect this guards against: held down after an OFFBOARD landing that disarmed at hover thrust, the simulated
accelerometer read a quarter of gravity and the estimate fell through the ground at 7 m/s within 4 s.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

os.environ.setdefault("JSBSIM_DEBUG", "0")

from configs.world import load_world  # noqa: E402
from sitl.autopilot.commander import FlightMode, LandedState  # noqa: E402
from sitl.autopilot.types import AttitudeSetpoint, Setpoint, TrajectorySetpoint  # noqa: E402
from sitl.dynamics.rotation import quat_to_dcm  # noqa: E402
from sitl.sim import Simulation  # noqa: E402

STREAM_S = 0.05  # offboard setpoints at 20 Hz of simulator time


def _tilt_error_deg(q_est: np.ndarray, q_true: np.ndarray) -> float:
    """Angle between the estimated and the true body z axes (NED), degrees."""
    c = float(quat_to_dcm(q_est)[:, 2] @ quat_to_dcm(q_true)[:, 2])
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def _setpoint(kind: str, t_s: float) -> Setpoint:
    """Climb to about 3 m, hold, then come down and stay pressed to the ground (how an offboard landing ends)."""
    if kind == "position":
        z = -3.0 if t_s < 14.0 else 0.5
        return TrajectorySetpoint(pos_ned_m=np.array([0.0, 0.0, z]), yaw_rad=0.0)
    if kind == "velocity":
        vz = -1.0 if t_s < 9.0 else (0.0 if t_s < 12.0 else 0.7)
        return TrajectorySetpoint(vel_ned_mps=np.array([0.0, 0.0, vz]), yaw_rad=0.0)
    thrust = 0.6 if t_s < 8.0 else (0.4 if t_s < 12.0 else 0.2)
    return AttitudeSetpoint(q_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), thrust_norm=thrust)


def _check(sim: Simulation, errs: dict[str, list[float]]) -> None:
    snap, truth = sim.snapshot(), sim.state
    errs["alt"].append(abs(float(snap.est.pos_ned_m[2] - truth.pos_ned_m[2])))
    errs["tilt"].append(_tilt_error_deg(snap.est.q_wxyz, truth.q_wxyz))
    errs["vz"].append(abs(float(snap.est.vel_ned_mps[2])))


@pytest.mark.parametrize("kind", ["position", "velocity", "attitude"])
def test_estimate_stays_on_the_ground_after_an_offboard_landing(kind: str) -> None:
    sim = Simulation(load_world("empty"), seed=3)
    c = sim.commander
    try:
        sim.run_for(5.0)  # GPS and baro settle
        for _ in range(20):  # PX4: the stream runs before OFFBOARD is accepted
            c.external_setpoint(sim.t_s, _setpoint(kind, sim.t_s - 5.0))
            sim.run_for(STREAM_S)
        assert c.arm(sim.t_s).ok and c.set_mode(sim.t_s, FlightMode.OFFBOARD).ok
        t0, flew, t_disarm = sim.t_s, False, None
        while sim.t_s - t0 < 60.0 and t_disarm is None:
            c.external_setpoint(sim.t_s, _setpoint(kind, sim.t_s - t0))
            sim.run_for(STREAM_S)
            flew = flew or -sim.state.pos_ned_m[2] > 2.0
            if not c.armed:
                t_disarm = sim.t_s
        assert flew, "never climbed above 2 m"
        assert t_disarm is not None, "did not land and auto-disarm under OFFBOARD"
        assert c.mode == FlightMode.OFFBOARD  # disarmed while the stream still runs: the case that failed
        errs: dict[str, list[float]] = {"alt": [], "tilt": [], "vz": []}
        while sim.t_s - t_disarm < 60.0:  # the stream goes on, as a companion's would
            c.external_setpoint(sim.t_s, _setpoint(kind, sim.t_s - t0))
            sim.run_for(STREAM_S)
            _check(sim, errs)
        assert max(errs["alt"]) < 0.1, max(errs["alt"])
        assert max(errs["tilt"]) < 1.0, max(errs["tilt"])
        assert max(errs["vz"]) < 0.2, max(errs["vz"])
        assert c.landed_state == LandedState.ON_GROUND and not c.armed
    finally:
        sim.close()


def test_estimate_stays_on_the_ground_while_disarmed_for_minutes() -> None:
    sim = Simulation(load_world("empty"), seed=4)
    try:
        sim.run_for(5.0)
        errs: dict[str, list[float]] = {"alt": [], "tilt": [], "vz": []}
        for _ in range(300):
            sim.run_for(1.0)
            _check(sim, errs)
        assert max(errs["alt"]) < 0.1 and max(errs["tilt"]) < 1.0 and max(errs["vz"]) < 0.2, \
            {k: max(v) for k, v in errs.items()}
    finally:
        sim.close()
