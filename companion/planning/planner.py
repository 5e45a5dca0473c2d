"""Plan a flyable trajectory: merge duplicate points, choose segment times (timing.py), solve the QP (qp.py).

Iteration: solve without bounds (the C2 minimum-acceleration spline), measure each segment's peak acceleration and
speed, stretch the segments over ``margin * limit`` (:func:`rescale_segment_times`), repeat; then solve once more
with the full limits as hard bounds (a safety net: the timed plan normally sits well inside them, so they are
inactive and the result is the spline itself).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.planning.faults import PlanFault, PlanningError
from companion.planning.qp import Bounds, OsqpSettings, solve_min_accel
from companion.planning.reference import Trajectory
from companion.planning.timing import initial_segment_times, rescale_segment_times
from companion.planning.cubic import cubic_eval


@dataclass(frozen=True)
class PlannerParams:
    """Planner inputs from ``configs/control/*.yaml`` ``planning``: cruise speed, limits, margin, solver settings."""

    v_cruise_mps: float
    bounds: Bounds
    accel_margin: float = 0.5  # plan to at most this share of the acceleration limits ("well below")
    speed_margin: float = 0.9  # and this share of the speed limits
    min_segment_m: float = 0.01  # consecutive points closer than this are merged
    continuity: int = 1
    max_timing_iterations: int = 8
    osqp: OsqpSettings = OsqpSettings()


@dataclass(frozen=True)
class Plan:
    """A planned trajectory and what the planner did: ``merged_points`` dropped duplicates, peaks over the result."""

    trajectory: Trajectory
    merged_points: int
    timing_iterations: int
    peak_speed_xy_mps: float
    peak_speed_z_mps: float
    peak_acc_xy_mps2: float
    peak_acc_z_mps2: float


def merge_duplicates(points_ned_m: np.ndarray, min_segment_m: float) -> tuple[np.ndarray, int]:
    """Drop points closer than ``min_segment_m`` to the previous kept one (the goal is always kept)."""
    pts = np.asarray(points_ned_m, dtype=float)
    keep = [0]
    for i in range(1, pts.shape[0]):
        if np.linalg.norm(pts[i] - pts[keep[-1]]) >= min_segment_m:
            keep.append(i)
        elif i == pts.shape[0] - 1 and len(keep) > 1:
            keep[-1] = i  # keep the goal exactly, drop the near-duplicate before it
    return pts[keep], pts.shape[0] - len(keep)


def segment_peaks(traj: Trajectory, n_samples: int = 9) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per segment: peak horizontal speed, peak |vertical speed|, peak horizontal and |vertical| acceleration.

    Acceleration is linear on a cubic, so its peak is at a segment end (exact); speed is sampled.
    """
    s = np.linspace(0.0, 1.0, n_samples)
    out = np.zeros((4, traj.n_segments))
    for k, T in enumerate(traj.segment_times_s):
        c = traj.coeffs[k]
        v = cubic_eval(c, s * T, 1)
        a = cubic_eval(c, np.array([0.0, T]), 2)
        out[:, k] = (np.hypot(v[:, 0], v[:, 1]).max(), np.abs(v[:, 2]).max(),
                     np.hypot(a[:, 0], a[:, 1]).max(), np.abs(a[:, 2]).max())
    return out[0], out[1], out[2], out[3]


def plan_trajectory(
    points_ned_m: np.ndarray,
    params: PlannerParams,
    v_start_ned_mps: np.ndarray | None = None,
    v_goal_ned_mps: np.ndarray | None = None,
    t0_s: float = 0.0,
) -> Plan:
    """Plan through ``points_ned_m`` ``(K, 3)`` (start, via points, goal; world NED m) from ``t0_s``.

    Raises :class:`PlanningError`: ``BAD_INPUT`` (shape/NaN), ``ZERO_LENGTH`` (all points coincide),
    ``INFEASIBLE`` (a boundary speed over a bound), ``SOLVER_FAILED``.
    """
    pts = np.asarray(points_ned_m, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
        raise PlanningError(PlanFault.BAD_INPUT, f"points must be (K >= 2, 3), got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise PlanningError(PlanFault.BAD_INPUT, "points must be finite")
    vs = np.zeros(3) if v_start_ned_mps is None else np.asarray(v_start_ned_mps, dtype=float)
    vg = np.zeros(3) if v_goal_ned_mps is None else np.asarray(v_goal_ned_mps, dtype=float)
    if not (np.all(np.isfinite(vs)) and np.all(np.isfinite(vg))):
        raise PlanningError(PlanFault.BAD_INPUT, "boundary velocities must be finite")
    pts, merged = merge_duplicates(pts, params.min_segment_m)
    if pts.shape[0] < 2:
        raise PlanningError(PlanFault.ZERO_LENGTH, f"start and goal coincide (within {params.min_segment_m} m): "
                            "nothing to fly, hold instead")
    b = params.bounds
    a_allow = params.accel_margin * np.array([b.a_max_xy_mps2, b.a_max_up_mps2, b.a_max_down_mps2])
    v_allow = params.speed_margin * np.array([b.v_max_xy_mps, b.v_max_up_mps, b.v_max_down_mps])
    # cruise speed per segment, capped by the horizontal and vertical speed allowances along its direction
    u = np.diff(pts, axis=0)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    with np.errstate(divide="ignore"):
        cap_xy = v_allow[0] / np.hypot(u[:, 0], u[:, 1])
        cap_z = np.where(u[:, 2] < 0.0, v_allow[1], v_allow[2]) / np.abs(u[:, 2])
    v_cruise = np.minimum(params.v_cruise_mps, np.minimum(cap_xy, cap_z))
    times = initial_segment_times(pts, float(np.linalg.norm(vs)), float(np.linalg.norm(vg)), v_cruise)
    it = 0
    for it in range(1, params.max_timing_iterations + 1):
        traj = solve_min_accel(pts, times, vs, vg, None, params.continuity, t0_s, params.osqp)
        pv_xy, pv_z, pa_xy, pa_z = segment_peaks(traj)
        # one ratio per segment: the worst of horizontal and vertical (vertical uses the tighter of up/down)
        acc_ratio = np.maximum(pa_xy / a_allow[0], pa_z / min(a_allow[1], a_allow[2]))
        spd_ratio = np.maximum(pv_xy / v_allow[0], pv_z / min(v_allow[1], v_allow[2]))
        times, changed = rescale_segment_times(times, acc_ratio, spd_ratio)
        if not changed:
            break
    traj = solve_min_accel(pts, times, vs, vg, b, params.continuity, t0_s, params.osqp)
    pv_xy, pv_z, pa_xy, pa_z = segment_peaks(traj)
    return Plan(traj, merged, it, float(pv_xy.max()), float(pv_z.max()), float(pa_xy.max()), float(pa_z.max()))
