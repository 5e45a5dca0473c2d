"""Minimum-acceleration piecewise cubics as a QP (paper eqs. 13-17), solved with qpsolvers on OSQP.

Unknowns: for each of the ``N`` segments and each NED axis the four coefficients of eq. (14). Cost: the sum over
segments of eq. (17), ``c^T (int_0^T b b^T dt) c`` with ``b = [0, 0, 2, 6t]``, i.e. eq. (13) summed over the axes.
Equalities: the positions at both ends of every segment (start, via points, goal), the start and goal velocities,
and C1 continuity (velocity) at the via points; ``continuity=2`` also imposes equal accelerations (C2).

Continuity choice: C1 is imposed and C2 is obtained by optimality. With C1 and no active bound the minimiser of
eq. (13) among all interpolants with clamped end velocities is the clamped cubic spline (Holladay's theorem), which is
C2; so the default plan is C2 and only where a bound is active may the acceleration jump at a via point (the freedom
needed to meet the bound). ``continuity=2`` fixes all ``4N`` coefficients per axis (the clamped spline), leaving the
bounds nothing to act on: it can only be feasible or not.

Bounds (at sample points, conservative): horizontal speed and acceleration inside a regular polygon inscribed in the
circle of the limit (``xy_directions`` directions, ``2*xy_directions`` sides), vertical ones in ``[-up, down]``
(NED: up is negative z), as PX4's separate MPC_*_UP / _DOWN limits. Acceleration is linear on a cubic segment, so
its bounds are enforced exactly at both segment ends; velocity is quadratic, so it is sampled at
``samples_per_segment`` evenly spaced points.

Bound rows are added lazily by default (``lazy_bounds``; constraint generation): solve with the rows violated so far,
check every row, add the violated ones, repeat. The result is the same optimum as with all rows (the relaxed
problem's feasible set contains the full one, and its optimum satisfies every row), found with one unbounded solve
in the common case where the timing law left the bounds inactive. After ``MAX_LAZY_ROUNDS`` it solves with all rows.

Numerics: the solver sees coefficients of the normalised time ``s = (t - t_k)/T_k`` and positions relative to the start
divided by a length scale; results are returned in eq. (14)'s physical form.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
import math
import warnings

import numpy as np
import scipy.sparse as sp
from qpsolvers import solve_problem, Problem

from companion.planning.faults import PlanFault, PlanningError
from companion.planning.reference import Trajectory

INF = float("inf")
MAX_LAZY_ROUNDS = 4


@dataclass(frozen=True)
class Bounds:
    """Velocity (m/s) and acceleration (m/s^2) bounds, horizontal (norm) and vertical (up/down separately)."""

    v_max_xy_mps: float = INF
    v_max_up_mps: float = INF
    v_max_down_mps: float = INF
    a_max_xy_mps2: float = INF
    a_max_up_mps2: float = INF
    a_max_down_mps2: float = INF
    samples_per_segment: int = 5
    xy_directions: int = 4


@dataclass(frozen=True)
class OsqpSettings:
    """OSQP settings passed through qpsolvers (see osqp.org 'solver settings')."""

    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    max_iter: int = 4000
    polish: bool = True
    extra: dict = field(default_factory=dict)


def _check_inputs(points: np.ndarray, times: np.ndarray, v_start: np.ndarray, v_goal: np.ndarray) -> None:
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 2:
        raise PlanningError(PlanFault.BAD_INPUT, f"points must be (N+1, 3) with N >= 1, got shape {points.shape}")
    if times.shape != (points.shape[0] - 1,):
        raise PlanningError(PlanFault.BAD_INPUT, f"times must be ({points.shape[0] - 1},), got {times.shape}")
    for name, arr in (("points", points), ("times", times), ("v_start", v_start), ("v_goal", v_goal)):
        if not np.all(np.isfinite(arr)):
            raise PlanningError(PlanFault.BAD_INPUT, f"{name} must be finite, got {arr.tolist()}")
    if v_start.shape != (3,) or v_goal.shape != (3,):
        raise PlanningError(PlanFault.BAD_INPUT, "v_start and v_goal must be 3-vectors (m/s, NED)")
    bad = np.flatnonzero(times <= 0.0)
    if bad.size:
        raise PlanningError(PlanFault.ZERO_DURATION, f"segment {int(bad[0])} has duration {times[bad[0]]!r} s (> 0 needed)")


def _check_boundary_speeds(v: np.ndarray, b: Bounds, which: str) -> None:
    """A boundary velocity outside the (polygon) bound makes the QP infeasible: say which, before solving."""
    vxy = float(np.hypot(v[0], v[1]))
    inscribed = b.v_max_xy_mps * math.cos(math.pi / (2 * b.xy_directions))
    if vxy > inscribed + 1e-9:
        raise PlanningError(
            PlanFault.INFEASIBLE, f"{which} horizontal speed {vxy:.3f} m/s exceeds v_max_xy {b.v_max_xy_mps} m/s "
            f"(polygon bound {inscribed:.3f} m/s)")
    if -v[2] > b.v_max_up_mps + 1e-9 or v[2] > b.v_max_down_mps + 1e-9:
        raise PlanningError(
            PlanFault.INFEASIBLE, f"{which} vertical speed {v[2]:.3f} m/s (NED) outside "
            f"[-{b.v_max_up_mps}, {b.v_max_down_mps}] m/s")


def solve_min_accel(
    points_ned_m: np.ndarray,
    times_s: np.ndarray,
    v_start_ned_mps: np.ndarray | None = None,
    v_goal_ned_mps: np.ndarray | None = None,
    bounds: Bounds | None = None,
    continuity: int = 1,
    t0_s: float = 0.0,
    osqp: OsqpSettings | None = None,
    lazy_bounds: bool = True,
) -> Trajectory:
    """Solve eqs. (13)-(17) for piecewise cubics through ``points_ned_m`` ``(N+1, 3)`` with durations ``times_s``.

    ``v_start/v_goal``: boundary velocities (default zero), world NED m/s. ``lazy_bounds``: add bound rows as they
    are violated (module doc; same optimum). Raises :class:`PlanningError` with a :class:`PlanFault` (bad input,
    zero duration, infeasible bounds, solver failure).
    """
    points = np.asarray(points_ned_m, dtype=float)
    times = np.atleast_1d(np.asarray(times_s, dtype=float))
    v_start = np.zeros(3) if v_start_ned_mps is None else np.asarray(v_start_ned_mps, dtype=float)
    v_goal = np.zeros(3) if v_goal_ned_mps is None else np.asarray(v_goal_ned_mps, dtype=float)
    _check_inputs(points, times, v_start, v_goal)
    if continuity not in (1, 2):
        raise PlanningError(PlanFault.BAD_INPUT, f"continuity must be 1 or 2, got {continuity!r}")
    if bounds is not None:
        _check_bounds(bounds)
        _check_boundary_speeds(v_start, bounds, "start")
        _check_boundary_speeds(v_goal, bounds, "goal")
    opts = osqp or OsqpSettings()

    n = times.shape[0]
    origin = points[0].copy()
    scale_m = max(1.0, float(np.max(np.abs(points - origin))))
    p = (points - origin) / scale_m
    vs, vg = v_start / scale_m, v_goal / scale_m
    nv = 12 * n  # variable index: 12*k + 4*axis + i  (segment k, axis 0..2, coefficient i of s^i)

    # cost: eq. (17) per segment and axis in normalised time: (1/T^3) [c2 c3] [[4, 6], [6, 12]] [c2 c3]^T;
    # multiplied by T_ref^3 for conditioning (does not change the minimiser). 0.5 x^T P x form -> factor 2.
    t_ref = float(np.mean(times))
    w = 2.0 * (t_ref / times) ** 3
    P = _cost_matrix(w, n)
    q = np.zeros(nv)

    A, b = _equalities(p, times, vs, vg, continuity, n)
    G, h = (None, None) if bounds is None else _inequalities(times, bounds, n, scale_m)

    kwargs = dict(eps_abs=opts.eps_abs, eps_rel=opts.eps_rel, max_iter=opts.max_iter, polish=opts.polish)
    kwargs.update(opts.extra)
    if G is None or not lazy_bounds:
        x = _solve(P, q, G, h, A, b, kwargs)
    else:
        tol = 1e-6 * np.maximum(1.0, np.abs(h))
        active = np.zeros(h.shape[0], dtype=bool)
        G_rows = None
        for _ in range(MAX_LAZY_ROUNDS):
            if active.any():
                G_rows = G.tocsr() if G_rows is None else G_rows
                x = _solve(P, q, G_rows[active].tocsc(), h[active], A, b, kwargs)
            else:
                x = _solve(P, q, None, None, A, b, kwargs)
            new = ((G @ x - h) > tol) & ~active  # rows already in the QP hold to the solver's tolerance
            if not new.any():
                break
            active |= new
        else:
            x = _solve(P, q, G, h, A, b, kwargs)

    ct = x.reshape(n, 3, 4).transpose(0, 2, 1)  # (N, 4, 3): normalised coefficients
    powers = times[:, None] ** np.arange(4)[None, :]  # T^i
    coeffs = ct * scale_m / powers[:, :, None]
    coeffs[:, 0, :] += origin
    t_knots = t0_s + np.concatenate([[0.0], np.cumsum(times)])
    return Trajectory(t_knots_s=t_knots, coeffs=coeffs)


def _solve(P, q, G, h, A, b, kwargs) -> np.ndarray:
    """One qpsolvers/OSQP solve; a typed error unless a finite solution comes back."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = solve_problem(Problem(P, q, G, h, A, b), solver="osqp", **kwargs)
    info = sol.extras.get("info")
    status = str(info.status) if info is not None else "unknown"
    if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
        if "infeasible" in status.lower():
            raise PlanningError(PlanFault.INFEASIBLE, f"bounds cannot be met with these segment times (OSQP: {status})")
        raise PlanningError(PlanFault.SOLVER_FAILED, f"OSQP status {status}")
    return sol.x


def _check_bounds(b: Bounds) -> None:
    for name in ("v_max_xy_mps", "v_max_up_mps", "v_max_down_mps", "a_max_xy_mps2", "a_max_up_mps2",
                 "a_max_down_mps2"):
        val = getattr(b, name)
        if math.isnan(val) or val <= 0.0:
            raise PlanningError(PlanFault.INFEASIBLE, f"bound {name} must be > 0 (inf = none), got {val!r}")
    if b.samples_per_segment < 2 or b.xy_directions < 2:
        raise PlanningError(PlanFault.BAD_INPUT, "samples_per_segment and xy_directions must be >= 2")


def _cost_matrix(w: np.ndarray, n: int) -> sp.csc_matrix:
    """Block-diagonal ``P`` of eq. (17) built directly in CSC: per segment k and axis, columns c2 and c3 hold
    ``w_k [4, 6]`` and ``w_k [6, 12]`` on rows c2, c3 (columns c0, c1 are empty)."""
    wk = np.repeat(w, 3)  # (3n,) per block
    base = 4 * np.arange(3 * n)  # block start column (12k + 4a)
    indices = np.stack([base + 2, base + 3, base + 2, base + 3], axis=1).ravel()
    data = (wk[:, None] * np.array([4.0, 6.0, 6.0, 12.0])[None, :]).ravel()
    counts = np.tile([0, 0, 2, 2], 3 * n)
    indptr = np.concatenate([[0], np.cumsum(counts)])
    return sp.csc_matrix((data, indices, indptr), shape=(12 * n, 12 * n))


@lru_cache(maxsize=64)
def _equality_pattern(n: int, continuity: int):
    """Sparsity of ``A`` (depends on ``n`` and ``continuity`` only; memoised): COO rows/cols per axis template,
    the constant values, the slots of the time-ratio entries, and the COO -> CSC permutation."""
    k = np.arange(n)
    rows = [k, np.repeat(n + k, 4)]  # r_k(0) = p_k ; r_k(1) = p_{k+1}
    cols = [4 * k, (4 * k[:, None] + np.arange(4)).ravel()]
    vals = [np.ones(n), np.ones(4 * n)]
    r = 2 * n
    rows += [np.array([r]), np.full(3, r + 1)]  # start velocity c1 = v0 T0 ; goal velocity c1 + 2c2 + 3c3 = vg T
    cols += [np.array([1]), 4 * (n - 1) + np.array([1, 2, 3])]
    vals += [np.ones(1), np.array([1.0, 2.0, 3.0])]
    r += 2
    kk = np.arange(1, n)
    nconst = sum(len(v) for v in vals)
    slots_c1 = slots_c2 = np.zeros(0, dtype=int)
    if n > 1:  # C1: (c1 + 2c2 + 3c3)_{k-1} - (T_{k-1}/T_k) c1_k = 0
        rc1 = r + (kk - 1)
        rows += [np.repeat(rc1, 3), rc1]
        cols += [(4 * (kk[:, None] - 1) + np.array([1, 2, 3])).ravel(), 4 * kk + 1]
        vals += [np.tile([1.0, 2.0, 3.0], n - 1), np.zeros(n - 1)]
        slots_c1 = nconst + 3 * (n - 1) + np.arange(n - 1)
        nconst += 4 * (n - 1)
        r += n - 1
        if continuity == 2:  # C2: (2c2 + 6c3)_{k-1} - 2 (T_{k-1}/T_k)^2 c2_k = 0
            rc2 = r + (kk - 1)
            rows += [np.repeat(rc2, 2), rc2]
            cols += [(4 * (kk[:, None] - 1) + np.array([2, 3])).ravel(), 4 * kk + 2]
            vals += [np.tile([2.0, 6.0], n - 1), np.zeros(n - 1)]
            slots_c2 = nconst + 2 * (n - 1) + np.arange(n - 1)
            r += n - 1
    rows_a, cols_a, vals_a = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    m = rows_a.shape[0]
    # the three axes: row offset a*r, template column 4k + i -> 12k + 4a + i
    R = np.concatenate([rows_a + a * r for a in range(3)])
    C = np.concatenate([12 * (cols_a // 4) + 4 * a + cols_a % 4 for a in range(3)])
    perm = np.lexsort((R, C))  # CSC order: by column, then row
    indptr = np.concatenate([[0], np.cumsum(np.bincount(C, minlength=12 * n))])
    return r, m, vals_a, slots_c1, slots_c2, R[perm], indptr, perm


def _equalities(p, times, vs, vg, continuity, n):
    """``A x = b``: positions at segment ends, boundary velocities, C1 (and C2) at via points (module doc)."""
    r, m, vals_a, slots_c1, slots_c2, indices, indptr, perm = _equality_pattern(n, continuity)
    vals = vals_a.copy()
    if n > 1:
        ratio = times[:-1] / times[1:]
        vals[slots_c1] = -ratio
        if continuity == 2:
            vals[slots_c2] = -2.0 * ratio**2
    data = np.tile(vals, 3)[perm]
    A = sp.csc_matrix((data, indices, indptr), shape=(3 * r, 12 * n))
    rhs = np.zeros((3, r))
    rhs[:, :n] = p[:-1].T
    rhs[:, n:2 * n] = p[1:].T
    rhs[:, 2 * n] = vs * times[0]
    rhs[:, 2 * n + 1] = vg * times[-1]
    return A, rhs.ravel()


@lru_cache(maxsize=16)
def _segment_template(b: Bounds):
    """Bound rows for one segment over its 12 columns (4*axis + i), their limits, their time power (1 or 2), and
    the block-diagonal CSC pattern pieces (memoised per ``Bounds``). Velocity samples exclude ``s = 0``: C1 makes it
    the previous segment's ``s = 1`` (and the start velocity is checked before solving)."""
    m = b.xy_directions
    ang = np.pi * np.arange(m) / m
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)  # +-d covers 2m directions
    shrink = math.cos(math.pi / (2 * m))  # polygon inscribed in the circle of the limit
    s_vel = np.linspace(0.0, 1.0, b.samples_per_segment)[1:]
    s_acc = np.array([0.0, 1.0])
    # derivative rows in normalised coefficients: velocity*T = [0, 1, 2s, 3s^2]; acceleration*T^2 = [0, 0, 2, 6s]
    dv = np.stack([np.zeros_like(s_vel), np.ones_like(s_vel), 2.0 * s_vel, 3.0 * s_vel**2], axis=1)
    da = np.stack([np.zeros(2), np.zeros(2), 2.0 * np.ones(2), 6.0 * s_acc], axis=1)
    rows, lims, pows = [], [], []
    for dmat, lim_xy, lim_up, lim_dn, power in (
        (dv, b.v_max_xy_mps, b.v_max_up_mps, b.v_max_down_mps, 1),
        (da, b.a_max_xy_mps2, b.a_max_up_mps2, b.a_max_down_mps2, 2),
    ):
        for srow in dmat:
            if math.isfinite(lim_xy):
                for d in dirs:
                    row = np.concatenate([d[0] * srow, d[1] * srow, np.zeros(4)])
                    rows += [row, -row]
                    lims += [lim_xy * shrink] * 2
                    pows += [power] * 2
            if math.isfinite(lim_dn):
                rows.append(np.concatenate([np.zeros(8), srow])); lims.append(lim_dn); pows.append(power)
            if math.isfinite(lim_up):
                rows.append(np.concatenate([np.zeros(8), -srow])); lims.append(lim_up); pows.append(power)
    tpl = np.array(rows) if rows else np.zeros((0, 12))
    nz_r, nz_c = np.nonzero(tpl.T)  # nz_r: template column j, nz_c: template row (sorted by column)
    counts = np.bincount(nz_r, minlength=12)
    return tpl, np.array(lims), np.array(pows), tpl[nz_c, nz_r], nz_c, counts


def _inequalities(times, b: Bounds, n: int, scale_m: float):
    """Rows of ``G x <= h`` for the polygon/vertical bounds at the sample points (see module doc)."""
    tpl, lims, pows, vals, nz_c, counts = _segment_template(b)
    if tpl.shape[0] == 0:
        return None, None
    # block-diagonal CSC built directly: column 12k + j holds template column j's nonzeros shifted by k*rows
    m_t = tpl.shape[0]
    offs = (np.arange(n) * m_t)[:, None]
    indices = (offs + nz_c[None, :]).ravel()
    data = np.tile(vals, n)
    indptr = np.concatenate([[0], np.cumsum(np.tile(counts, n))])
    G = sp.csc_matrix((data, indices, indptr), shape=(n * m_t, 12 * n))
    h = (lims[None, :] * times[:, None] ** pows[None, :] / scale_m).ravel()
    return G, h
