"""Geometric path-following controller: known answers, NED/FRD signs on every axis, limits, bad input, closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control.attitude import G_MPS2, attitude_from_force, limit_specific_force
from companion.control.config import ControlConfigFile, load_control_config
from companion.control.geometric import GeometricController, tnb_feedback
from companion.control.hover_thrust import HoverThrustEstimator, make_hover_thrust_estimator, specific_force_z_frd
from companion.frames import euler_zyx_from_matrix, matrix_from_quaternion
from companion.control.types import ControlFlags, OutputMode
from companion.planning.planner import plan_trajectory
from companion.planning.reference import Reference, frenet_frame, sample
from configs.loader import ConfigError, validate
from tests.unit.point_mass_quad import PointMassQuad

Z3 = np.zeros(3)
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
CFG = load_control_config()


def _ctrl(output: str = "attitude", **over) -> GeometricController:
    c = CFG.control.model_copy(update={"output": output, "ki": 0.0, **over})
    return GeometricController(c, None)


def _hover_ref(p=(0.0, 0.0, -5.0), v=Z3, a=Z3, j=Z3) -> Reference:
    return Reference(0.0, np.asarray(p, float), np.asarray(v, float), np.asarray(a, float), np.asarray(j, float))


def _euler(out) -> tuple[float, float, float]:
    return euler_zyx_from_matrix(matrix_from_quaternion(out.q_wxyz))


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -135.0])
def test_zero_error_gives_level_attitude_and_hover_thrust(yaw_deg):
    ctrl = _ctrl()
    yaw = math.radians(yaw_deg)
    q_now = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
    out = ctrl.step(np.array([0.0, 0, -5]), Z3, q_now, _hover_ref(), yaw, 0.02)
    np.testing.assert_allclose(out.q_wxyz, q_now, atol=1e-12)
    assert out.thrust_norm == pytest.approx(CFG.control.hover_thrust, abs=1e-12)
    np.testing.assert_allclose(out.rates_ff_frd_radps, 0.0, atol=1e-12)
    assert out.flags == ControlFlags.NONE and not out.is_fault
    assert out.mode is OutputMode.ATTITUDE


def test_signs_on_every_axis_ned_frd():
    ctrl = _ctrl()
    pos = np.array([0.0, 0.0, -5.0])
    # target 0.3 m north: accelerate north = pitch nose down (negative pitch in FRD/ZYX), no roll
    roll, pitch, yaw = _euler(ctrl.step(pos, Z3, LEVEL, _hover_ref((0.3, 0, -5)), 0.0, 0.02))
    assert pitch < -0.05 and abs(roll) < 1e-9 and abs(yaw) < 1e-9
    # target south: nose up
    assert _euler(ctrl.step(pos, Z3, LEVEL, _hover_ref((-0.3, 0, -5)), 0.0, 0.02))[1] > 0.05
    # target east: roll right (positive roll), no pitch
    roll, pitch, _ = _euler(ctrl.step(pos, Z3, LEVEL, _hover_ref((0, 0.3, -5)), 0.0, 0.02))
    assert roll > 0.05 and abs(pitch) < 1e-9
    # heading east (yaw +90 deg), target north = to the left: roll left (negative)
    q_east = np.array([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    roll, pitch, yaw = _euler(ctrl.step(pos, Z3, q_east, _hover_ref((0.3, 0, -5)), math.pi / 2, 0.02))
    assert roll < -0.05 and abs(pitch) < 1e-9 and yaw == pytest.approx(math.pi / 2)
    # target above (more negative z): more thrust; below: less; level attitude both times
    up = ctrl.step(pos, Z3, LEVEL, _hover_ref((0, 0, -5.3)), 0.0, 0.02)
    down = ctrl.step(pos, Z3, LEVEL, _hover_ref((0, 0, -4.7)), 0.0, 0.02)
    assert up.thrust_norm > CFG.control.hover_thrust + 0.01 and down.thrust_norm < CFG.control.hover_thrust - 0.01
    np.testing.assert_allclose(up.q_wxyz, LEVEL, atol=1e-12)
    # moving up too fast (velocity -z) while on the reference: less thrust (velocity feedback sign)
    assert ctrl.step(pos, np.array([0, 0, -1.0]), LEVEL, _hover_ref(), 0.0, 0.02).thrust_norm < \
        CFG.control.hover_thrust - 0.01
    # body x of the desired attitude points along the desired yaw
    R_d = attitude_from_force(np.array([0.0, 0, -G_MPS2]), math.radians(30))
    np.testing.assert_allclose(R_d[:, 0], [math.cos(math.radians(30)), math.sin(math.radians(30)), 0], atol=1e-12)


def test_feedforward_acceleration_known_answer():
    """Reference acceleration 2 m/s^2 north, no error: pitch -atan(2/g); thrust h*sqrt(g^2+4)/g at that attitude."""
    ctrl = _ctrl()
    ref = _hover_ref(a=(2.0, 0, 0))
    out = ctrl.step(np.array([0.0, 0, -5]), Z3, LEVEL, ref, 0.0, 0.02)
    roll, pitch, _ = _euler(out)
    assert pitch == pytest.approx(-math.atan2(2.0, G_MPS2), abs=1e-9) and abs(roll) < 1e-9
    # at the level attitude Lee's projection gives exactly the hover thrust (vertical balance) ...
    assert out.thrust_norm == pytest.approx(CFG.control.hover_thrust, abs=1e-9)
    # ... at the desired attitude, the full magnitude
    out2 = ctrl.step(np.array([0.0, 0, -5]), Z3, out.q_wxyz, ref, 0.0, 0.02)
    h = CFG.control.hover_thrust
    assert out2.thrust_norm == pytest.approx(h * math.hypot(G_MPS2, 2.0) / G_MPS2, abs=1e-9)


def test_tangent_normal_binormal_gains_act_separately():
    kp = np.array([1.0, 2.0, 3.0])
    kv = np.array([0.5, 0.7, 0.9])
    tnb = frenet_frame(np.array([2.0, 0, 0]), Z3)  # straight north: t = north, n = down, b = t x n = west
    np.testing.assert_allclose(tnb, [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-12)
    for e, expected in (((1.0, 0, 0), (-1.0, 0, 0)), ((0, 0, 1.0), (0, 0, -2.0)), ((0, 1.0, 0), (0, -3.0, 0))):
        a, e_tnb = tnb_feedback(np.array(e), Z3, tnb, kp, kv)
        np.testing.assert_allclose(a, expected, atol=1e-12)
    a, _ = tnb_feedback(Z3, np.array([0.0, 1.0, 0]), tnb, kp, kv)
    np.testing.assert_allclose(a, [0, -0.9, 0], atol=1e-12)
    # in the controller: 0.1 m east of a northbound path -> binormal gain kp_b, roll left by atan(kp_b*0.1/g)
    ctrl = _ctrl(kp_tnb=(1.0, 2.0, 3.0))
    ref = _hover_ref(v=(2.0, 0, 0))
    out = ctrl.step(np.array([0.0, 0.1, -5]), np.array([2.0, 0, 0]), LEVEL, ref, 0.0, 0.02)
    np.testing.assert_allclose(out.err_tnb_m, [0, 0, -0.1], atol=1e-12)
    assert _euler(out)[0] == pytest.approx(-math.atan2(0.3, G_MPS2), abs=1e-9)


def test_feedforward_body_rates_from_jerk():
    ctrl = _ctrl()
    out = ctrl.step(np.array([0.0, 0, -5]), Z3, LEVEL, _hover_ref(j=(1.0, 0, 0)), 0.0, 0.02, yawspeed_radps=0.2)
    p, q, r = out.rates_ff_frd_radps
    assert q == pytest.approx(-1.0 / G_MPS2) and p == pytest.approx(0.0, abs=1e-12)  # pitching nose down
    assert r == pytest.approx(0.2) and out.yawspeed_radps == pytest.approx(0.2)
    out = ctrl.step(np.array([0.0, 0, -5]), Z3, LEVEL, _hover_ref(j=(0, 1.0, 0)), 0.0, 0.02)
    assert out.rates_ff_frd_radps[0] == pytest.approx(1.0 / G_MPS2)  # rolling right
    # yaw rate request beyond the limit is clamped
    out = ctrl.step(np.array([0.0, 0, -5]), Z3, LEVEL, _hover_ref(), 0.0, 0.02, yawspeed_radps=10.0)
    assert out.yawspeed_radps == pytest.approx(math.radians(CFG.control.yaw_rate_max_deg_s))


def test_thrust_and_tilt_limits_clamp_and_flag():
    ctrl = _ctrl()
    c = CFG.control
    pos = np.array([0.0, 0, -5])
    up = ctrl.step(pos, Z3, LEVEL, _hover_ref((0, 0, -50)), 0.0, 0.02)
    assert up.thrust_norm == pytest.approx(c.thrust_max) and up.flags & ControlFlags.THRUST_LIMITED_HIGH
    down = ctrl.step(pos, Z3, LEVEL, _hover_ref((0, 0, 50)), 0.0, 0.02)
    assert down.thrust_norm == pytest.approx(c.thrust_min) and down.flags & ControlFlags.THRUST_LIMITED_LOW
    np.testing.assert_allclose(down.q_wxyz, LEVEL, atol=1e-12)  # never inverted for a downward request
    side = ctrl.step(pos, Z3, LEVEL, _hover_ref((0, 100, -5)), 0.0, 0.02)
    R = matrix_from_quaternion(side.q_wxyz)
    tilt = math.acos(R[2, 2])
    assert tilt == pytest.approx(c.tilt_max_rad, abs=1e-9) and side.flags & ControlFlags.TILT_LIMITED
    assert not side.is_fault
    # the limiter keeps the vertical part and the magnitude within the thrust range
    f, fl = limit_specific_force(np.array([30.0, 0, -30.0]), 0.5, 0.1, 0.9, math.radians(35))
    c_max = G_MPS2 * 0.9 / 0.5
    assert np.linalg.norm(f) <= c_max + 1e-9 and -f[2] == pytest.approx(c_max * 0 + 17.6520, abs=1e-3)


def test_nan_state_gives_safe_output_and_fault_flag():
    for mode in ("attitude", "position"):
        ctrl = _ctrl(mode)
        for pos, vel, q in ((np.array([np.nan, 0, -5]), Z3, LEVEL), (np.zeros(3), np.array([0, np.inf, 0]), LEVEL),
                            (np.zeros(3), Z3, np.zeros(4))):
            out = ctrl.step(pos, vel, q, _hover_ref(), 0.5, 0.02)
            assert out.is_fault and out.flags & ControlFlags.NAN_STATE
            if mode == "attitude":
                np.testing.assert_allclose(out.q_wxyz, [math.cos(0.25), 0, 0, math.sin(0.25)], atol=1e-12)
                assert out.thrust_norm == pytest.approx(CFG.control.hover_thrust)
            else:
                np.testing.assert_allclose(out.vel_ned_mps, 0.0)
                assert np.all(np.isnan(out.pos_ned_m))


def test_nan_reference_holds_the_last_position():
    ctrl = _ctrl("position")
    bad = Reference(0.0, np.array([np.nan, 0, 0]), Z3, Z3, Z3)
    out1 = ctrl.step(np.array([1.0, 2, -3]), Z3, LEVEL, bad, 0.0, 0.02)
    out2 = ctrl.step(np.array([1.5, 2, -3]), Z3, LEVEL, bad, float("nan"), 0.02)
    assert out1.flags & ControlFlags.NAN_REFERENCE and out2.is_fault
    np.testing.assert_allclose(out2.pos_ned_m, [1.0, 2, -3])
    # zero reference velocity plus the path-following correction towards the hold point (0.5 m behind)
    np.testing.assert_allclose(out2.vel_ned_mps, [-CFG.control.position_kp_tnb[0] * 0.5, 0, 0], atol=1e-12)
    assert out2.yaw_rad == pytest.approx(0.0)  # current heading when the desired yaw is NaN
    good = ctrl.step(np.array([1.5, 2, -3]), Z3, LEVEL, _hover_ref(), 0.0, 0.02)
    assert good.flags == ControlFlags.NONE
    np.testing.assert_allclose(good.pos_ned_m, [0, 0, -5])
    assert ctrl.step(np.zeros(3), Z3, LEVEL, _hover_ref(), 0.0, float("nan")).flags & ControlFlags.BAD_DT


def test_position_output_passes_the_reference():
    ctrl = _ctrl("position")
    ref = _hover_ref((1, 2, -3), (0.5, 0, -0.2), (0.1, 0.2, 0.0))
    out = ctrl.step(np.array([1.1, 2, -3]), Z3, LEVEL, ref, 0.3, 0.02, yawspeed_radps=0.1)
    assert out.mode is OutputMode.POSITION
    np.testing.assert_allclose(out.pos_ned_m, ref.pos_ned_m)
    # velocity feed-forward + path-following correction: 0.1 m ahead along the tangent (north) -> -kc_t * 0.1
    kc = CFG.control.position_kp_tnb
    np.testing.assert_allclose(out.vel_ned_mps, ref.vel_ned_mps + np.array([-kc[0] * 0.1, 0, 0]), atol=1e-12)
    tnb = frenet_frame(ref.vel_ned_mps, ref.acc_ned_mps2)
    np.testing.assert_allclose(out.err_tnb_m, tnb @ np.array([0.1, 0, 0]), atol=1e-12)
    # the correction is bounded
    far = ctrl.step(np.array([50.0, 2, -3]), Z3, LEVEL, ref, 0.3, 0.02)
    assert np.linalg.norm(far.vel_ned_mps - ref.vel_ned_mps) == pytest.approx(CFG.control.position_correction_max_mps)
    np.testing.assert_allclose(out.acc_ned_mps2, ref.acc_ned_mps2)
    assert out.yaw_rad == 0.3 and out.yawspeed_radps == pytest.approx(0.1)
    assert np.all(np.isnan(out.q_wxyz)) and math.isnan(out.thrust_norm)
    big = ctrl.step(np.zeros(3), Z3, LEVEL, _hover_ref(a=(30.0, 0, 0)), 0.0, 0.02)
    assert big.acc_ned_mps2[0] == pytest.approx(G_MPS2 * math.tan(CFG.control.tilt_max_rad))
    assert big.flags & ControlFlags.TILT_LIMITED


def test_hover_thrust_estimator_converges_and_rejects_outliers():
    cfg = CFG.hover_thrust_estimator
    hte = HoverThrustEstimator.from_config(0.46, cfg)
    rng = np.random.default_rng(1)
    h_true = 0.52
    est = []
    for k in range(1500):  # 30 s at 50 Hz, thrust varying around hover, accelerometer noise 0.5 m/s^2
        T = 0.52 + 0.05 * math.sin(0.5 * k * 0.02)
        est.append(hte.update(T, -G_MPS2 * T / h_true + rng.normal() * 0.5, 0.02))
    assert abs(est[100] - h_true) < 0.01  # converged within 2 s
    assert np.mean(est[-500:]) == pytest.approx(h_true, abs=0.003)
    assert np.max(np.abs(np.array(est[-500:]) - h_true)) < 0.01
    before = hte.x
    hte.update(0.5, 50.0, 0.02)  # a spike (touch-down): gated out
    assert hte.x == before and hte.rejected >= 1
    hte.update(float("nan"), -9.8, 0.02)
    assert hte.x == before
    # specific force from a world acceleration: hovering level reads -g on body z
    assert specific_force_z_frd(Z3, LEVEL) == pytest.approx(-G_MPS2)
    assert make_hover_thrust_estimator(CFG) is not None


def test_model_defaults_match_the_shipped_yaml():
    """One set of defaults: configs/control/default.yaml and the pydantic model agree field by field."""
    assert ControlConfigFile() == CFG


def test_config_errors_name_the_key():
    with pytest.raises(ConfigError) as exc:
        validate(ControlConfigFile, {"control": {"output": "rates"}}, "x.yaml")
    assert "control.output" in str(exc.value)
    with pytest.raises(ConfigError) as exc:
        validate(ControlConfigFile, {"control": {"tilt_max_deg": 80}}, "x.yaml")
    assert "control.tilt_max_deg" in str(exc.value) and "60" in str(exc.value)
    with pytest.raises(ConfigError):
        validate(ControlConfigFile, {"control": {"kp_tnb": [1.0, -1.0, 1.0]}}, "x.yaml")
    with pytest.raises(ConfigError):
        validate(ControlConfigFile, {"control": {"hover_thrust": 0.1, "thrust_min": 0.12}}, "x.yaml")


def _fly_s_curve(output: str, h_true: float, seconds_after: float = 2.0):
    cfg = CFG.control.model_copy(update={"output": output})
    hte = make_hover_thrust_estimator(CFG)
    ctrl = GeometricController(cfg, hte)
    x = np.linspace(0.0, 20.0, 6)
    pts = np.stack([x, 3.0 * np.sin(2 * np.pi * x / 20.0), np.full(6, -5.0)], axis=1)
    plan = plan_trajectory(pts, CFG.planning.to_params())
    quad = PointMassQuad(pts[0], h_true=h_true)
    dt = 0.02
    errs = []
    n = int((plan.trajectory.duration_s + seconds_after) / dt)
    for k in range(n):
        ref = sample(plan.trajectory, k * dt)
        out = ctrl.step(quad.p, quad.v, quad.q_wxyz, ref, 0.0, dt, specific_force_z_frd_mps2=quad.f_body_z)
        assert not out.is_fault
        quad.step(out.q_wxyz, out.thrust_norm, dt)
        errs.append(np.linalg.norm(quad.p - ref.pos_ned_m))
    return np.array(errs), ctrl


def test_closed_loop_s_curve_on_a_lagged_point_mass():
    """20 m S-curve at 3 m/s on a model with a 0.08 s attitude lag and a hover thrust 0.04 off the config."""
    errs, ctrl = _fly_s_curve("attitude", h_true=0.50)
    assert float(np.sqrt(np.mean(errs**2))) <= 0.10
    assert float(errs.max()) <= 0.25
    assert ctrl.hover_thrust == pytest.approx(0.50, abs=0.01)  # the online estimate found the true hover thrust


def test_follower_steps_its_controller_once_per_sample_stamp():
    """The mission steps again on the same telemetry sample when a frame's perception arrives: the follower then
    returns that sample's output, and the controller's integral advances once per stamp, not once per call."""
    from companion.control.follower import PathFollower
    from companion.estimation.pose import Pose

    x = np.linspace(0.0, 10.0, 3)
    plan = plan_trajectory(np.stack([x, np.zeros(3), np.full(3, -5.0)], axis=1), CFG.planning.to_params())
    once, twice = (PathFollower(GeometricController(CFG.control.model_copy(update={"output": "position"})))
                   for _ in range(2))
    once.start(plan.trajectory, 0.0)
    twice.start(plan.trajectory, 0.0)
    for k in range(1, 60):
        t = 0.02 * k
        pose = Pose(t, np.array([0.3, -0.2, -5.1]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
        a = once.step(pose, t, None, 0.0)
        b = twice.step(pose, t, None, 0.0)
        assert twice.step(pose, t, None, 0.0) is b  # the repeated stamp: the same output
        np.testing.assert_allclose(a.vel_ned_mps, b.vel_ned_mps, atol=1e-12)
    assert np.abs(once.controller.i_ned).max() > 1e-3  # the integral did grow (so the comparison means something)
    np.testing.assert_allclose(once.controller.i_ned, twice.controller.i_ned, atol=1e-12)
