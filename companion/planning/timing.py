"""Segment times (the timing law interval of section III.C) chosen so the acceleration stays well below a limit.

Initial guess per segment ``k`` of length ``d_k`` (m): the cruise time ``d_k / v_cruise`` (end segments:
``2 d_k / (v_cruise + v_end)``, a cubic leaving or reaching ``v_end`` averages the two speeds; a single segment
averages both ends), at least ``t_min_s``. After each solve the planner stretches the segments whose peak
acceleration is over ``a_allow = margin * a_max`` or whose peak speed is over its allowance
(:func:`rescale_segment_times`: acceleration scales as ``1/T^2``, speed as ``1/T``), so the plan keeps its
acceleration well below the configured limit.
"""

from __future__ import annotations

import numpy as np


class TimingError(ValueError):
    """Segment times cannot be chosen (non-finite or non-positive limits or points)."""


def segment_lengths(points_ned_m: np.ndarray) -> np.ndarray:
    """Straight-line lengths (m) between consecutive points ``(N+1, 3)`` -> ``(N,)``."""
    return np.linalg.norm(np.diff(np.asarray(points_ned_m, dtype=float), axis=0), axis=1)


def initial_segment_times(
    points_ned_m: np.ndarray,
    v_start_mps: float,
    v_goal_mps: float,
    v_cruise_mps: float | np.ndarray,
    t_min_s: float = 0.2,
) -> np.ndarray:
    """Initial segment durations (s) for the points ``(N+1, 3)``; see the module doc for the rule.

    ``v_cruise_mps``: one speed, or one per segment (e.g. lower on steep segments with a tighter vertical limit).
    """
    d = segment_lengths(points_ned_m)
    if not np.all(np.isfinite(d)):
        raise TimingError("points must be finite")
    n = d.shape[0]
    vc = np.broadcast_to(np.asarray(v_cruise_mps, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(vc)) or np.any(vc <= 0.0) or not (np.isfinite(t_min_s) and t_min_s > 0.0):
        raise TimingError(f"cruise speeds and t_min_s must be positive and finite, got {vc.tolist()}, {t_min_s!r}")
    vs, vg = min(abs(v_start_mps), vc[0]), min(abs(v_goal_mps), vc[-1])
    v_ref = vc.copy()
    if n == 1:
        v_ref[0] = 0.5 * (vc[0] + 0.5 * (vs + vg))
    else:
        v_ref[0] = 0.5 * (vc[0] + vs)
        v_ref[-1] = 0.5 * (vc[-1] + vg)
    return np.maximum(d / v_ref, t_min_s)


def rescale_segment_times(
    times_s: np.ndarray,
    peak_acc_mps2: np.ndarray,
    peak_speed_mps: np.ndarray,
    a_allow_mps2: float = 1.0,
    v_allow_mps: float = 1.0,
    growth: float = 1.05,
) -> tuple[np.ndarray, bool]:
    """Stretch the segments over their allowance: acceleration scales as ``1/T^2``, speed as ``1/T``.

    ``peak_*`` per segment; with the default allowances of 1 they may be given as ratios peak/allowance.
    Returns the new times and whether any segment changed. ``growth`` (> 1) overshoots slightly so the iteration
    ends in a few steps even where the boundary velocities make the scaling laws inexact.
    """
    t = np.array(times_s, dtype=float)
    fa = np.sqrt(np.maximum(np.asarray(peak_acc_mps2) / a_allow_mps2, 1.0))
    fv = np.maximum(np.asarray(peak_speed_mps) / v_allow_mps, 1.0)
    f = np.maximum(fa, fv)
    changed = bool(np.any(f > 1.0))
    t = np.where(f > 1.0, t * f * growth, t)
    return t, changed
