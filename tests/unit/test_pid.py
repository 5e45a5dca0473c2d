"""PID hover controller: known answers, anti-windup, limits, bad input, a climb step on a lagged point mass."""

from __future__ import annotations

import numpy as np
import pytest

from companion.control.config import load_control_config
from companion.control.hover_thrust import make_hover_thrust_estimator
from companion.control.pid import HoverPid, Pid
from companion.frames import euler_zyx_from_matrix, matrix_from_quaternion
from companion.control.types import ControlFlags, OutputMode
from tests.unit.point_mass_quad import PointMassQuad

CFG = load_control_config()
Z3 = np.zeros(3)
LEVEL = np.array([1.0, 0, 0, 0])


def test_pid_known_answers():
    pid = Pid(kp=2.0, ki=0.5, kd=0.3, i_limit=10.0, out_limit=100.0)
    u, sat, ilim = pid.step(np.array([1.0]), np.array([-2.0]), 0.1)
    # integral advanced first: i = 0.5 * 1 * 0.1
    assert u[0] == pytest.approx(2.0 + 0.05 - 0.6) and not sat and not ilim
    for _ in range(9):
        u, _, _ = pid.step(np.array([1.0]), np.array([0.0]), 0.1)
    assert pid.i_term[0] == pytest.approx(0.5 * 1.0 * 1.0)
    assert u[0] == pytest.approx(2.0 + 0.5)
    pid.reset()
    assert np.all(pid.i_term == 0.0)


def test_pid_anti_windup_and_output_limit():
    pid = Pid(kp=1.0, ki=1.0, kd=0.0, i_limit=5.0, out_limit=2.0)
    for _ in range(100):  # a large persistent error: output saturated, the integral frozen after the first step
        u, sat, _ = pid.step(np.array([5.0]), np.array([0.0]), 0.1)
    assert u[0] == pytest.approx(2.0) and sat
    assert pid.i_term[0] == pytest.approx(0.5)  # 1 * 5 * 0.1 once; without anti-windup it would reach 5
    # clamp without saturation: integral limited to i_limit
    pid2 = Pid(kp=0.1, ki=1.0, kd=0.0, i_limit=0.5, out_limit=10.0)
    for _ in range(100):
        u, sat, ilim = pid2.step(np.array([1.0]), np.array([0.0]), 0.1)
    assert pid2.i_term[0] == pytest.approx(0.5) and ilim and not sat
    # the error reverses: the integral unwinds immediately
    u, _, _ = pid2.step(np.array([-1.0]), np.array([0.0]), 0.1)
    assert pid2.i_term[0] == pytest.approx(0.4)
    # non-finite dt: the integral does not move
    pid2.step(np.array([1.0]), np.array([0.0]), float("nan"))
    assert pid2.i_term[0] == pytest.approx(0.4)
    with pytest.raises(ValueError):
        Pid(1.0, 0.0, 0.0, 0.0, 0.0)
    # integral separation: no integration outside the band
    pid3 = Pid(kp=1.0, ki=1.0, kd=0.0, i_limit=5.0, out_limit=10.0, i_band=0.5)
    pid3.step(np.array([1.0, 0.4]), np.zeros(2), 0.1)
    np.testing.assert_allclose(pid3.i_term, [0.0, 0.04])


def test_hover_pid_signs_and_hover():
    ctrl = HoverPid(CFG.hover_pid, CFG.control, None)
    pos = np.array([0.0, 0, -5])
    out = ctrl.step(pos, Z3, LEVEL, pos, 0.0, 0.02)
    np.testing.assert_allclose(out.q_wxyz, LEVEL, atol=1e-12)
    assert out.thrust_norm == pytest.approx(CFG.control.hover_thrust) and out.flags == ControlFlags.NONE
    ctrl.reset()
    up = ctrl.step(pos, Z3, LEVEL, pos + [0, 0, -1.0], 0.0, 0.02)  # climb 1 m (NED: -z)
    assert up.thrust_norm > CFG.control.hover_thrust + 0.05
    ctrl.reset()
    roll, pitch, _ = euler_zyx_from_matrix(matrix_from_quaternion(ctrl.step(pos, Z3, LEVEL, pos + [0.5, 0, 0], 0.0, 0.02).q_wxyz))
    assert pitch < -0.05 and abs(roll) < 1e-9


def test_hover_pid_bad_input():
    ctrl = HoverPid(CFG.hover_pid, CFG.control, None)
    out = ctrl.step(np.array([np.nan, 0, 0]), Z3, LEVEL, np.zeros(3), 0.3, 0.02)
    assert out.is_fault and out.thrust_norm == pytest.approx(CFG.control.hover_thrust)
    out = ctrl.step(np.array([1.0, 2, -3]), Z3, LEVEL, np.array([np.nan, 0, -3]), float("nan"), 0.02)
    assert out.flags & ControlFlags.NAN_REFERENCE
    np.testing.assert_allclose(out.pos_ned_m, [1.0, 0, -3])
    out = ctrl.step(np.array([1.3, 2, -3]), Z3, LEVEL, np.array([np.nan, 0, -3]), float("nan"), 0.02)
    np.testing.assert_allclose(out.pos_ned_m, [1.0, 0, -3])  # the hold point stays put
    pos_mode = HoverPid(CFG.hover_pid, CFG.control.model_copy(update={"output": "position"}))
    out = pos_mode.step(np.array([1.0, 2, -3]), Z3, LEVEL, np.array([1.0, 2, -4]), 0.0, 0.02)
    assert out.mode is OutputMode.POSITION
    np.testing.assert_allclose(out.pos_ned_m, [1.0, 2, -4])
    np.testing.assert_allclose(out.vel_ned_mps, 0.0)
    out = pos_mode.step(np.array([np.nan, 2, -3]), Z3, LEVEL, np.array([1.0, 2, -4]), 0.0, 0.02)
    assert out.is_fault and np.all(out.vel_ned_mps == 0) and np.all(np.isnan(out.pos_ned_m))


@pytest.mark.parametrize("h_true", [0.46, 0.52])
def test_hover_pid_holds_a_climb_step(h_true):
    """1 m climb step on a point mass with a 0.08 s attitude lag: settles and holds within 0.05 m."""
    hte = make_hover_thrust_estimator(CFG)
    ctrl = HoverPid(CFG.hover_pid, CFG.control, hte)
    quad = PointMassQuad([0.0, 0.0, -5.0], h_true=h_true)
    dt = 0.02
    sp = np.array([0.0, 0.0, -5.0])
    for _ in range(int(3.0 / dt)):  # settle at hover first (the estimate learns h_true)
        out = ctrl.step(quad.p, quad.v, quad.q_wxyz, sp, 0.0, dt, specific_force_z_frd_mps2=quad.f_body_z)
        quad.step(out.q_wxyz, out.thrust_norm, dt)
    sp = np.array([0.0, 0.0, -6.0])
    z = []
    for _ in range(int(12.0 / dt)):
        out = ctrl.step(quad.p, quad.v, quad.q_wxyz, sp, 0.0, dt, specific_force_z_frd_mps2=quad.f_body_z)
        assert not out.is_fault
        quad.step(out.q_wxyz, out.thrust_norm, dt)
        z.append(quad.p[2])
    z = np.array(z)
    settle = int(4.0 / dt)
    assert np.max(np.abs(z[settle:] - sp[2])) <= 0.05  # held within 0.05 m after 4 s
    assert z.min() >= sp[2] - 0.05  # overshoot within 0.05 m
    assert abs(quad.p[0]) < 1e-6 and abs(quad.p[1]) < 1e-6
