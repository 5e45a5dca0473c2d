"""Closed loop through the SITL and mavlink_bridge: the planner + geometric controller fly a 20 m S-curve at
3 m/s with attitude output and with position output, and the hover PID holds a climb step.

One SITL (``python -m sitl run --no-camera``, PX4 personality, real time) on a free UDP port for the module;
the vehicle takes off to 5 m, then each test flies from where the last left it. The controller steps on every new
LOCAL_POSITION_NED sample (50 Hz) with the autopilot's stamps as its clock; errors are scored from the same
telemetry (the autopilot's estimate, as the companion sees it): the distance between the reported position and
the reference at the sample's stamp. The SITL is always killed in a finally.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np
import pytest

from companion.control.config import load_control_config
from companion.control.follower import PathFollower
from companion.control.geometric import GeometricController
from companion.control.hover_thrust import make_hover_thrust_estimator
from companion.control.pid import HoverPid
from companion.estimation.pose import Pose
from companion.io.setpoints import bridge_target
from companion.planning.planner import plan_trajectory
from harness.ports import free_udp_port
from harness.sitl_process import start_sitl, stop_process
from mavlink_bridge import PositionTarget, Vehicle

pytestmark = pytest.mark.flight

CFG = load_control_config()
ALT_M = 5.0



@dataclass
class Flown:
    t_s: np.ndarray
    err_m: np.ndarray
    pos_ned_m: np.ndarray
    ref_ned_m: np.ndarray
    faults: int


def s_curve(start_ned_m: np.ndarray, heading: float = 1.0) -> np.ndarray:
    """20 m along north (``heading`` +1 or -1) with a 3 m sine swing east: start, 4 via points, goal."""
    x = np.linspace(0.0, 20.0, 6)
    return start_ned_m + np.stack([heading * x, 3.0 * np.sin(2 * np.pi * x / 20.0), np.zeros(6)], axis=1)


def wait_new_sample(v: Vehicle, last_stamp: float, timeout_s: float = 5.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        s = v.state
        if s.pos_stamp_s != last_stamp and np.isfinite(s.pos_stamp_s):
            return s
        time.sleep(0.002)
    raise TimeoutError(f"no new LOCAL_POSITION_NED within {timeout_s} s")


def fly(v: Vehicle, ctrl, reference, duration_s: float, yaw_rad: float = 0.0) -> Flown:
    """Step ``ctrl`` on every position sample for ``duration_s`` of autopilot time and send its output.

    ``reference(ctrl, state, t_rel, dt, f_z, yaw)`` steps the controller and returns ``(desired position, output)``;
    the result holds the telemetry-scored errors. Bounded in wall time (3x the duration + 10 s)."""
    s = wait_new_sample(v, math.nan)
    t0 = s.pos_stamp_s
    last = t0
    ts, errs, ps, rs = [], [], [], []
    faults = 0
    deadline = time.monotonic() + duration_s * 3 + 10.0  # wall-clock bound on the loop
    while time.monotonic() < deadline:
        s = wait_new_sample(v, last)
        dt = s.pos_stamp_s - last
        last = s.pos_stamp_s
        t_rel = s.pos_stamp_s - t0
        if t_rel > duration_s:
            break
        assert v.streaming, f"setpoint stream stopped: {v.streamer.stop_reason}"
        f_z = float(s.accel_frd_mps2[2]) if s.accel_frd_mps2 is not None else None
        ref_pos, out = reference(ctrl, s, t_rel, dt if dt > 0 else 0.02, f_z, yaw_rad)
        faults += int(out.is_fault)
        v.set_setpoint(bridge_target(out))
        ts.append(t_rel)
        errs.append(float(np.linalg.norm(s.pos_ned_m - ref_pos)))
        ps.append(np.array(s.pos_ned_m))
        rs.append(ref_pos)
    if not ts or ts[-1] < duration_s - 0.1:
        raise TimeoutError(f"flew {ts[-1] if ts else 0.0:.1f} of {duration_s:.1f} s before the wall-clock bound")
    return Flown(np.array(ts), np.array(errs), np.array(ps), np.array(rs), faults)


def follow(traj):
    """The companion's own loop (:class:`companion.control.follower.PathFollower`) on the trajectory."""
    follower: PathFollower | None = None

    def step(ctrl, s, t_rel, dt, f_z, yaw):
        nonlocal follower
        if follower is None:
            follower = PathFollower(ctrl)
            follower.start(traj, s.pos_stamp_s - t_rel)
        pose = Pose(s.pos_stamp_s, s.pos_ned_m, s.vel_ned_mps, s.q_wxyz, np.zeros(3))
        out = follower.step(pose, s.pos_stamp_s, s.accel_frd_mps2, yaw)
        return follower.last_reference.pos_ned_m, out
    return step


def hold_at(sp):
    def step(ctrl, s, t_rel, dt, f_z, yaw):
        return sp, ctrl.step(s.pos_ned_m, s.vel_ned_mps, s.q_wxyz, sp, yaw, dt, f_z)
    return step


@pytest.fixture(scope="module")
def vehicle():
    port = free_udp_port()
    proc = start_sitl(port, "configs/worlds/empty.yaml", "px4", 1.0, None, f"/tmp/sitl-path-following-{port}.log")
    v = None
    try:
        v = Vehicle(url=f"udpin:127.0.0.1:{port}")
        v.connect(timeout_s=60.0)
        v.wait_ready(60.0)
        v.arm()
        v.wait_for(lambda s: s.armed, 5.0)
        v.takeoff(ALT_M)
        v.wait_for(lambda s: -s.pos_ned_m[2] > ALT_M - 0.3 and abs(s.vel_ned_mps[2]) < 0.3, 40.0)
        p = v.state.pos_ned_m
        v.start_offboard(PositionTarget(np.array([p[0], p[1], -ALT_M]), yaw_rad=0.0))
        v.wait_for(lambda s: np.linalg.norm(s.pos_ned_m - [p[0], p[1], -ALT_M]) < 0.2
                   and np.linalg.norm(s.vel_ned_mps) < 0.2, 15.0)
        yield v
    finally:
        if v is not None:
            try:
                if v.link_ok and v.state.armed:
                    v.land()
            except Exception:
                pass
            v.close()
        stop_process(proc)


def _settle(v: Vehicle, sp: np.ndarray) -> None:
    v.set_setpoint(PositionTarget(sp, yaw_rad=0.0))
    v.wait_for(lambda s: np.linalg.norm(s.pos_ned_m - sp) < 0.15 and np.linalg.norm(s.vel_ned_mps) < 0.15, 20.0)


def _s_curve_flight(v: Vehicle, output: str, heading: float, hte) -> tuple[Flown, float]:
    start = np.array(v.state.pos_ned_m)
    start[2] = -ALT_M
    _settle(v, start)
    plan = plan_trajectory(s_curve(start, heading), CFG.planning.to_params())
    ctrl = GeometricController(CFG.control.model_copy(update={"output": output}), hte)
    flown = fly(v, ctrl, follow(plan.trajectory), plan.trajectory.duration_s + 1.0)
    _settle(v, s_curve(start, heading)[-1])
    return flown, plan.peak_speed_xy_mps


def _report(name: str, f: Flown, extra: str = "") -> None:
    rms = float(np.sqrt(np.mean(f.err_m**2)))
    d = f.pos_ned_m - f.ref_ned_m
    print(f"\n{name}: {len(f.err_m)} samples over {f.t_s[-1]:.1f} s, RMS {rms:.3f} m, max {f.err_m.max():.3f} m "
          f"(horizontal max {np.hypot(d[:, 0], d[:, 1]).max():.3f} m, vertical max {np.abs(d[:, 2]).max():.3f} m) "
          f"{extra}")
    out = os.environ.get("PATH_FOLLOWING_DUMP")
    if out:
        np.savez(f"{out}-{name.replace(' ', '_')}.npz", t=f.t_s, pos=f.pos_ned_m, ref=f.ref_ned_m)


@pytest.fixture(scope="module")
def hte():
    return make_hover_thrust_estimator(CFG)


def test_s_curve_attitude_output(vehicle, hte):
    flown, v_peak = _s_curve_flight(vehicle, "attitude", +1.0, hte)
    _report("attitude S-curve", flown, f"(peak planned speed {v_peak:.2f} m/s, hover thrust {hte.x:.3f})")
    assert flown.faults == 0
    assert np.linalg.norm(flown.pos_ned_m[-1, :2] - flown.ref_ned_m[-1, :2]) < 0.4
    assert float(np.sqrt(np.mean(flown.err_m**2))) <= 0.15
    assert float(flown.err_m.max()) <= 0.4


def test_s_curve_position_output(vehicle, hte):
    flown, v_peak = _s_curve_flight(vehicle, "position", -1.0, hte)
    _report("position S-curve", flown, f"(peak planned speed {v_peak:.2f} m/s)")
    assert flown.faults == 0
    assert float(np.sqrt(np.mean(flown.err_m**2))) <= 0.15
    assert float(flown.err_m.max()) <= 0.4


def test_hover_pid_holds_a_climb_step(vehicle, hte):
    """Climb 1 m with the hover PID: after 5 s the altitude stays within 0.05 m of the step (telemetry), the
    overshoot is within 0.05 m, and the horizontal hold within 0.15 m."""
    start = np.array(vehicle.state.pos_ned_m)
    start[2] = -ALT_M
    _settle(vehicle, start)
    pid = HoverPid(CFG.hover_pid, CFG.control, hte)
    fly(vehicle, pid, hold_at(start), 3.0)  # PID takes over at hover
    sp = start + np.array([0.0, 0.0, -1.0])  # climb 1 m (NED: up = -z)
    flown = fly(vehicle, pid, hold_at(sp), 12.0)
    settled = flown.t_s >= 5.0
    dz = flown.pos_ned_m[:, 2] - sp[2]
    dxy = np.hypot(*(flown.pos_ned_m[:, :2] - sp[:2]).T)
    overshoot = max(0.0, float(-dz.min()))
    _report("PID climb step", flown, f"(after 5 s: vertical max {np.abs(dz[settled]).max():.3f} m, horizontal max "
            f"{dxy[settled].max():.3f} m; overshoot {overshoot:.3f} m)")
    assert flown.faults == 0
    assert float(np.abs(dz[settled]).max()) <= 0.05
    assert overshoot <= 0.05
    assert float(dxy.max()) <= 0.15
