"""Planner: closed-form cubic, the eq. (13)-(17) QP on OSQP, bounds, timing, sampling and Frenet frame."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from companion.control.config import load_control_config
from companion.planning.cubic import accel_cost, cubic_eval, hermite_cubic
from companion.planning.faults import PlanFault, PlanningError
from companion.planning.planner import PlannerParams, merge_duplicates, plan_trajectory, segment_peaks
from companion.planning.qp import Bounds, solve_min_accel
from companion.planning.reference import Trajectory, frenet_frame, sample, sample_many
from companion.planning.timing import initial_segment_times, rescale_segment_times


def _random_path(rng, n):
    return np.cumsum(rng.normal(size=(n + 1, 3)) * 4.0, axis=0)


def test_hermite_cubic_meets_its_boundary_conditions():
    p0, v0, p1, v1 = np.array([1.0, -2, 3]), np.array([0.5, 0, -1]), np.array([4.0, 2, -1]), np.array([0, 1, 0.0])
    c = hermite_cubic(p0, v0, p1, v1, 2.5)
    np.testing.assert_allclose(cubic_eval(c, 0.0), p0, atol=1e-12)
    np.testing.assert_allclose(cubic_eval(c, 0.0, 1), v0, atol=1e-12)
    np.testing.assert_allclose(cubic_eval(c, 2.5), p1, atol=1e-12)
    np.testing.assert_allclose(cubic_eval(c, 2.5, 1), v1, atol=1e-12)
    # rest-to-rest over d in T: peak acceleration 6 d / T^2 at the ends, jerk -12 d / T^3
    c = hermite_cubic([0.0], [0.0], [3.0], [0.0], 2.0)
    assert cubic_eval(c, 0.0, 2)[0] == pytest.approx(6 * 3 / 4)
    assert cubic_eval(c, 1.0, 3)[0] == pytest.approx(-12 * 3 / 8)
    with pytest.raises(ValueError):
        hermite_cubic(p0, v0, p1, v1, 0.0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_qp_single_segment_equals_closed_form(seed):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(2, 3)) * 10
    v0, v1 = rng.normal(size=3), rng.normal(size=3)
    T = float(rng.uniform(0.5, 20.0))
    traj = solve_min_accel(p, [T], v0, v1, t0_s=5.0)
    np.testing.assert_allclose(traj.coeffs[0], hermite_cubic(p[0], v0, p[1], v1, T), atol=1e-6, rtol=1e-6)
    assert traj.t_knots_s[0] == 5.0 and traj.t_knots_s[-1] == pytest.approx(5.0 + T)


@pytest.mark.parametrize("seed", [0, 7])
def test_qp_through_via_points_is_the_clamped_spline_and_c2(seed):
    """C1 imposed; with no active bound the minimiser of eq. (13) is the clamped cubic spline (C2)."""
    rng = np.random.default_rng(seed)
    pts = _random_path(rng, 10)
    times = rng.uniform(0.8, 4.0, size=10)
    v0, vf = rng.normal(size=3), rng.normal(size=3)
    traj = solve_min_accel(pts, times, v0, vf)
    cs = CubicSpline(traj.t_knots_s, pts, bc_type=((1, v0), (1, vf)))
    t = np.linspace(0.0, traj.t_knots_s[-1], 400)
    for order in (0, 1, 2):
        np.testing.assert_allclose(sample_many(traj, t, order), cs(t, order), atol=1e-5)
    # acceleration continuous at each via point
    for k in range(1, 10):
        a_left = cubic_eval(traj.coeffs[k - 1], times[k - 1], 2)
        a_right = cubic_eval(traj.coeffs[k], 0.0, 2)
        np.testing.assert_allclose(a_left, a_right, atol=1e-5)
    # continuity=2 gives the same trajectory
    traj2 = solve_min_accel(pts, times, v0, vf, continuity=2)
    np.testing.assert_allclose(traj2.coeffs, traj.coeffs, atol=1e-5)


def test_qp_cost_is_minimal_among_c1_interpolants():
    rng = np.random.default_rng(3)
    pts = _random_path(rng, 5)
    times = rng.uniform(1.0, 3.0, size=5)
    traj = solve_min_accel(pts, times)
    best = sum(accel_cost(traj.coeffs[k], times[k]) for k in range(5))
    knot_v = np.vstack([cubic_eval(traj.coeffs[k], 0.0, 1) for k in range(5)] + [np.zeros(3)])
    for _ in range(20):
        v = knot_v.copy()
        v[1:-1] += rng.normal(size=(4, 3)) * 0.3
        cost = sum(accel_cost(hermite_cubic(pts[k], v[k], pts[k + 1], v[k + 1], times[k]), times[k])
                   for k in range(5))
        assert cost > best


def test_bounds_are_respected_and_change_the_plan():
    pts = np.array([[0.0, 0, -5], [6, 0, -5], [6, 6, -5], [0, 6, -8]])
    times = np.array([2.5, 2.0, 2.5])
    free = solve_min_accel(pts, times)
    _, _, pa_xy_free, pa_z_free = segment_peaks(free)
    b = Bounds(v_max_xy_mps=4.5, v_max_up_mps=2.0, v_max_down_mps=1.5, a_max_xy_mps2=4.0, a_max_up_mps2=3.0,
               a_max_down_mps2=3.0, samples_per_segment=9)
    assert pa_xy_free.max() > b.a_max_xy_mps2  # the unbounded plan violates the bound ...
    traj = solve_min_accel(pts, times, bounds=b)
    t = np.linspace(0.0, traj.t_knots_s[-1], 2000)
    v, a = sample_many(traj, t, 1), sample_many(traj, t, 2)
    # ... the bounded one does not: acceleration exactly (linear per segment), speed within the sampling slack
    tol = 1e-3
    assert np.hypot(a[:, 0], a[:, 1]).max() <= b.a_max_xy_mps2 + tol
    assert a[:, 2].max() <= b.a_max_down_mps2 + tol and -a[:, 2].min() <= b.a_max_up_mps2 + tol
    assert np.hypot(v[:, 0], v[:, 1]).max() <= b.v_max_xy_mps * 1.02
    assert -v[:, 2].min() <= b.v_max_up_mps * 1.02 and v[:, 2].max() <= b.v_max_down_mps * 1.02
    # still through every point, C1 at the via points, boundary velocities zero
    for k in range(3):
        np.testing.assert_allclose(cubic_eval(traj.coeffs[k], 0.0), pts[k], atol=1e-4)
        np.testing.assert_allclose(cubic_eval(traj.coeffs[k], times[k]), pts[k + 1], atol=1e-4)
    for k in range(1, 3):
        np.testing.assert_allclose(cubic_eval(traj.coeffs[k - 1], times[k - 1], 1), cubic_eval(traj.coeffs[k], 0.0, 1),
                                   atol=1e-4)
    np.testing.assert_allclose(cubic_eval(traj.coeffs[0], 0.0, 1), 0.0, atol=1e-5)
    # lazy bound rows (default) and all rows at once give the same optimum
    full = solve_min_accel(pts, times, bounds=b, lazy_bounds=False)
    np.testing.assert_allclose(traj.coeffs, full.coeffs, atol=1e-5)


def test_infeasible_bounds_raise_a_typed_error():
    pts = np.array([[0.0, 0, 0], [10, 0, 0], [20, 0, 0]])
    b = Bounds(v_max_xy_mps=2.0, a_max_xy_mps2=2.0)
    with pytest.raises(PlanningError) as exc:  # 20 m in 4 s needs more than 2 m/s
        solve_min_accel(pts, [2.0, 2.0], bounds=b)
    assert exc.value.fault is PlanFault.INFEASIBLE
    with pytest.raises(PlanningError) as exc:  # boundary speed above the bound: named before solving
        solve_min_accel(pts, [10.0, 10.0], v_start_ned_mps=[3.0, 0, 0], bounds=b)
    assert exc.value.fault is PlanFault.INFEASIBLE and "start horizontal speed" in str(exc.value)
    with pytest.raises(PlanningError) as exc:
        solve_min_accel(pts, [1.0, 1.0], bounds=Bounds(v_max_xy_mps=-1.0))
    assert exc.value.fault is PlanFault.INFEASIBLE


def test_bad_input_and_zero_length():
    pts = np.array([[0.0, 0, 0], [1, 0, 0]])
    for bad_times, fault in (([0.0], PlanFault.ZERO_DURATION), ([-1.0], PlanFault.ZERO_DURATION),
                             ([np.nan], PlanFault.BAD_INPUT), ([1.0, 1.0], PlanFault.BAD_INPUT)):
        with pytest.raises(PlanningError) as exc:
            solve_min_accel(pts, bad_times)
        assert exc.value.fault is fault
    with pytest.raises(PlanningError) as exc:
        solve_min_accel(np.array([[0.0, np.nan, 0], [1, 0, 0]]), [1.0])
    assert exc.value.fault is PlanFault.BAD_INPUT
    params = load_control_config().planning.to_params()
    with pytest.raises(PlanningError) as exc:
        plan_trajectory(np.array([[1.0, 2, -3], [1.0, 2, -3.001], [1.0, 2, -3]]), params)
    assert exc.value.fault is PlanFault.ZERO_LENGTH
    merged, n = merge_duplicates(np.array([[0.0, 0, 0], [0, 0, 0], [5, 0, 0], [5, 0, 0.001]]), 0.01)
    assert n == 2
    np.testing.assert_allclose(merged, [[0, 0, 0], [5, 0, 0.001]])
    plan = plan_trajectory(np.array([[0.0, 0, -2], [0, 0, -2], [5, 0, -2]]), params)
    assert plan.merged_points == 1 and plan.trajectory.n_segments == 1


def test_timing_keeps_acceleration_well_below_the_limit():
    cfg = load_control_config().planning
    params = cfg.to_params()
    x = np.linspace(0.0, 20.0, 6)
    pts = np.stack([x, 3.0 * np.sin(2 * np.pi * x / 20.0), np.full(6, -5.0)], axis=1)
    plan = plan_trajectory(pts, params)
    assert plan.peak_acc_xy_mps2 <= cfg.accel_margin * cfg.a_max_xy_mps2 * 1.001
    assert 2.7 <= plan.peak_speed_xy_mps <= cfg.speed_margin * cfg.v_max_xy_mps * 1.001
    # a short hop at a high cruise speed gets stretched by the timing law until its acceleration fits
    fast = PlannerParams(20.0, params.bounds, accel_margin=0.5)
    hop = plan_trajectory(np.array([[0.0, 0, -2], [2, 0, -2], [4, 0, -2]]), fast)
    assert hop.timing_iterations > 1
    assert hop.peak_acc_xy_mps2 <= 0.5 * params.bounds.a_max_xy_mps2 * 1.001
    assert hop.peak_acc_xy_mps2 >= 0.3 * params.bounds.a_max_xy_mps2  # stretched, not overly slowed
    # a climb (NED: up is negative z) respects the vertical allowance
    climb = plan_trajectory(np.array([[0.0, 0, -2], [0, 0, -12]]), params)
    t = np.linspace(0, climb.trajectory.duration_s, 500)
    vz = sample_many(climb.trajectory, t, 1)[:, 2]
    assert vz.min() < -1.0 and vz.max() <= 1e-9
    assert -vz.min() <= cfg.speed_margin * cfg.v_max_up_mps * 1.001


def test_initial_times_and_rescale_rules():
    pts = np.array([[0.0, 0, 0], [3, 0, 0], [6, 0, 0], [9, 0, 0]])
    t = initial_segment_times(pts, 0.0, 0.0, 3.0)
    np.testing.assert_allclose(t, [2.0, 1.0, 2.0])  # end segments average 0 and 3 m/s
    t2, changed = rescale_segment_times(t, np.array([4.0, 1.0, 0.5]), np.array([0.5, 2.0, 1.0]), growth=1.0)
    assert changed
    np.testing.assert_allclose(t2, [4.0, 2.0, 2.0])  # accel ratio 4 -> x2, speed ratio 2 -> x2


def test_sample_holds_at_the_ends_and_matches_many():
    traj = solve_min_accel(np.array([[0.0, 0, 0], [2, 1, -1], [4, 0, -2]]), [1.5, 2.0], t0_s=10.0)
    before, after = sample(traj, 0.0), sample(traj, 100.0)
    np.testing.assert_allclose(before.pos_ned_m, [0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(after.pos_ned_m, [4, 0, -2], atol=1e-6)
    assert np.all(after.vel_ned_mps == 0) and np.all(after.acc_ned_mps2 == 0)
    r = sample(traj, 11.7)
    np.testing.assert_allclose(r.pos_ned_m, sample_many(traj, np.array([11.7]), 0)[0])
    np.testing.assert_allclose(r.acc_ned_mps2, sample_many(traj, np.array([11.7]), 2)[0])
    with pytest.raises(ValueError):
        sample(traj, float("nan"))


def test_frenet_frame_on_a_circle_and_degenerate_cases():
    # level circle flown clockwise seen from above (a right turn): at the north-most point heading east the
    # centre is south, so the normal points south (-x) and the binormal T x N points down (+z in NED), along the
    # turn's angular velocity
    R, w = 5.0, 0.6
    vel = np.array([0.0, R * w, 0.0])
    acc = np.array([-R * w * w, 0.0, 0.0])
    tnb = frenet_frame(vel, acc)
    np.testing.assert_allclose(tnb, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(tnb @ tnb.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(tnb) == pytest.approx(1.0)
    # straight and level: normal = world down
    tnb = frenet_frame(np.array([2.0, 0, 0]), np.zeros(3))
    np.testing.assert_allclose(tnb, [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-12)
    # straight climb: tangent up (-z), normal falls back to north
    tnb = frenet_frame(np.array([0.0, 0, -2]), np.zeros(3))
    np.testing.assert_allclose(tnb[0], [0, 0, -1]) and np.testing.assert_allclose(tnb[1], [1, 0, 0])
    # too slow: the fallback (last frame), or the world axes
    last = frenet_frame(vel, acc)
    np.testing.assert_allclose(frenet_frame(np.array([0.01, 0, 0]), acc, last), last)
    np.testing.assert_allclose(frenet_frame(np.array([np.nan, 0, 0]), acc), np.eye(3))


def test_trajectory_properties():
    traj = Trajectory(np.array([0.0, 1.0, 3.0]), np.zeros((2, 4, 3)))
    assert traj.n_segments == 2 and traj.duration_s == 3.0
    np.testing.assert_allclose(traj.segment_times_s, [1.0, 2.0])
