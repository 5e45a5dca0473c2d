"""Blade kinematics in the image plane, paper eq. (8):

    d(beta)/dt = omega_beta,   x_p = x_bc + l_b sin(beta),   y_p = y_bc - l_b cos(beta)      (px, rad, s)

``beta = 0`` is a blade pointing straight up; ``beta`` grows clockwise on the image (the tip moves right at the top).

Fit from motion (eq. 7 masks) over a sequence, robustly:
- the rotor disc: the union of the moving pixels; its outer boundary (outermost moving pixel per angular bin) is a
  circle through the blade tips: an algebraic (Kasa) circle fit with outlier rejection gives ``(x_bc, y_bc)`` and
  the per-bin radii give ``l_b``;
- the angle: the mask ``|I(t1) - I(t0)|`` is the symmetric difference of the rotor at t0 and t1, whose n-fold
  circular mean (phase of ``sum r e^{i n theta}``, n blades) is ``n beta`` at the mid time ``(t0 + t1)/2``;
- ``n beta(t)`` unwrapped in time and fitted by a line (least squares, residual gate, refit): ``beta_0``,
  ``omega_beta``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from configs.perception import BladesConfig


@dataclass(frozen=True)
class BladeModel:
    """Eq. (8) with ``n_blades`` equally spaced blades; ``beta(t) = beta0 + omega (t - t0)`` of blade 0."""

    x_bc: float
    y_bc: float
    l_b: float
    beta0_rad: float
    t0_s: float
    omega_radps: float
    n_blades: int
    rms_rad: float
    n_samples: int

    @property
    def period_s(self) -> float:
        """One full revolution, ``2 pi / |omega|`` (inf when still)."""
        return 2.0 * math.pi / abs(self.omega_radps) if self.omega_radps != 0.0 else math.inf

    def beta(self, t_s: float) -> float:
        return self.beta0_rad + self.omega_radps * (t_s - self.t0_s)

    def upper_beta(self, t_s: float) -> float:
        """Angle of the uppermost blade at ``t_s``, wrapped to ``[-pi/n, pi/n)``."""
        sector = 2.0 * math.pi / self.n_blades
        return (self.beta(t_s) + sector / 2.0) % sector - sector / 2.0

    def tip(self, beta_rad: float) -> np.ndarray:
        """Eq. (8): the tip ``(x_p, y_p)`` (px) of a blade at angle ``beta_rad``."""
        return np.array([self.x_bc + self.l_b * math.sin(beta_rad), self.y_bc - self.l_b * math.cos(beta_rad)])

    def upper_tip(self, t_s: float) -> np.ndarray:
        """Predicted upper blade tip at any time (px)."""
        return self.tip(self.upper_beta(t_s))

    def next_mercedes_s(self, t_s: float) -> float:
        """Earliest time ``>= t_s`` with one blade straight up (the 'Mercedes' orientation); inf when still."""
        if self.omega_radps == 0.0:
            return math.inf
        sector = 2.0 * math.pi / self.n_blades
        b = self.beta(t_s)
        to_go = (-b) % sector if self.omega_radps > 0 else b % sector
        return t_s + to_go / abs(self.omega_radps)


def fit_circle(points_uv: np.ndarray) -> tuple[float, float, float]:
    """Algebraic (Kasa) least-squares circle through (N, 2) points: ``(xc, yc, r)``."""
    x, y = points_uv[:, 0], points_uv[:, 1]
    A = np.column_stack([x, y, np.ones_like(x)])
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    xc, yc = sol[0] / 2.0, sol[1] / 2.0
    r2 = sol[2] + xc * xc + yc * yc
    return float(xc), float(yc), float(math.sqrt(max(r2, 0.0)))


def rotor_disc(points_uv: np.ndarray, n_bins: int, percentile: float,
               iterations: int = 3) -> tuple[float, float, float] | None:
    """Centre and blade length from the union of moving pixels: outermost pixel per angular bin about the current
    centre, circle fit with 3-MAD rejection, repeated; ``l_b`` = ``percentile`` of the per-bin radii."""
    if len(points_uv) < 3 * n_bins:
        return None
    c = points_uv.mean(axis=0)
    r_out = None
    for _ in range(iterations):
        d = points_uv - c
        ang = np.arctan2(d[:, 1], d[:, 0])
        rad = np.hypot(d[:, 0], d[:, 1])
        b = ((ang + math.pi) / (2 * math.pi) * n_bins).astype(int) % n_bins
        order = np.lexsort((rad, b))  # within each bin the largest radius is last
        last = np.r_[b[order][1:] != b[order][:-1], True]
        outer = points_uv[order[last]]
        if len(outer) < max(8, n_bins // 2):
            return None
        xc, yc, r = fit_circle(outer)
        res = np.hypot(outer[:, 0] - xc, outer[:, 1] - yc) - r
        mad = float(np.median(np.abs(res - np.median(res)))) + 1e-6
        keep = np.abs(res - np.median(res)) <= 3.0 * 1.4826 * mad + 0.5
        if keep.sum() >= 8:
            xc, yc, r = fit_circle(outer[keep])
        c = np.array([xc, yc])
        r_out = np.hypot(outer[keep, 0] - xc, outer[keep, 1] - yc)
    if r_out is None or len(r_out) == 0:
        return None
    return float(c[0]), float(c[1]), float(np.percentile(r_out, percentile))


class BladeFitter:
    """Collects motion masks of one rotor over a sequence and fits :class:`BladeModel` (eq. 8)."""

    def __init__(self, cfg: BladesConfig, max_points_per_frame: int = 4000) -> None:
        self.cfg = cfg
        self.max_points = int(max_points_per_frame)
        self.reset()

    def reset(self) -> None:
        self._t: list[float] = []
        self._pts: list[np.ndarray] = []

    @property
    def n_frames(self) -> int:
        return len(self._t)

    def add(self, t0_s: float, t1_s: float, moving_mask: np.ndarray | None) -> None:
        """Add the motion mask ``|I(t1) - I(t0)|`` (full image, non-zero = moving); empty / NaN input is ignored."""
        if moving_mask is None or not (math.isfinite(t0_s) and math.isfinite(t1_s)) or t1_s <= t0_s:
            return
        vv, uu = np.nonzero(moving_mask)
        self.add_points(t0_s, t1_s, np.column_stack([uu, vv]))

    def add_points(self, t0_s: float, t1_s: float, points_uv: np.ndarray) -> None:
        """Add the moving pixels ``(u, v)`` (N x 2) of the mask ``|I(t1) - I(t0)|``; as :meth:`add`."""
        if not (math.isfinite(t0_s) and math.isfinite(t1_s)) or t1_s <= t0_s or len(points_uv) < 4:
            return
        pts = np.asarray(points_uv, dtype=np.float64).reshape(-1, 2)
        if len(pts) > self.max_points:
            pts = pts[np.linspace(0, len(pts) - 1, self.max_points).astype(int)]
        self._t.append(0.5 * (t0_s + t1_s))
        self._pts.append(pts)

    def fit(self) -> BladeModel | None:
        """The eq. (8) parameters, or None with too little or inconsistent motion."""
        c = self.cfg
        if self.n_frames < c.min_frames:
            return None
        union = np.concatenate(self._pts)
        if len(union) > 60000:  # the disc's outline needs far fewer points than a revolution of masks gives
            union = union[np.linspace(0, len(union) - 1, 60000).astype(int)]
        disc = rotor_disc(union, c.angle_bins, c.radius_percentile)
        if disc is None or disc[2] < c.min_radius_px:
            return None
        xbc, ybc, lb = disc
        n = c.n_blades
        ts, phis, ws = [], [], []
        for t, p in zip(self._t, self._pts):
            dx, dy = p[:, 0] - xbc, p[:, 1] - ybc
            r = np.hypot(dx, dy)
            sel = (r > 0.3 * lb) & (r < 1.05 * lb)
            if sel.sum() < 4:
                continue
            th = np.arctan2(dx[sel], -dy[sel])  # eq. (8): beta = atan2(x - x_bc, -(y - y_bc))
            z = np.sum(r[sel] * np.exp(1j * n * th))
            strength = abs(z) / np.sum(r[sel])  # 1: all moving pixels agree on the n-fold phase
            if strength < 0.2:
                continue
            ts.append(t)
            phis.append(float(np.angle(z)))
            ws.append(strength)
        if len(ts) < c.min_frames:
            return None
        order = np.argsort(ts)
        t = np.asarray(ts)[order]
        phi = np.unwrap(np.asarray(phis)[order])
        w = np.asarray(ws)[order]
        t0 = float(t.mean())
        keep = np.ones(len(t), bool)
        gate = math.radians(c.residual_gate_deg) * n
        for _ in range(3):
            A = np.column_stack([np.ones(keep.sum()), t[keep] - t0]) * w[keep, None]
            sol, *_ = np.linalg.lstsq(A, phi[keep] * w[keep], rcond=None)
            res = phi - (sol[0] + sol[1] * (t - t0))
            new_keep = np.abs(res) <= gate
            if new_keep.sum() < c.min_frames or np.array_equal(new_keep, keep):
                break
            keep = new_keep
        rms = float(np.sqrt(np.mean(res[keep] ** 2))) / n
        return BladeModel(x_bc=xbc, y_bc=ybc, l_b=lb, beta0_rad=float(sol[0]) / n, t0_s=t0,
                          omega_radps=float(sol[1]) / n, n_blades=n, rms_rad=rms, n_samples=int(keep.sum()))


class RotorPhase:
    """The rotor's phase kept over many fits, so that a blade's 'Mercedes' instants are known long after the last
    one: each fit's angle (known modulo the blade spacing, ``2 pi / n``) is unwrapped to the one the phase so far
    predicts, and ``beta0 + omega t`` is a least-squares line through all the fits' angles. One fit's speed is
    good to 2-10 % (1.6 s of masks: measured 12.2-15.0 against 14.0 rpm), which misses a 4 deg window after 3 s; fits
    10 s apart pin it to a few parts in a thousand. A fit whose speed differs from the line's by more than
    ``max_rel_change`` (one fit's speed is noisy: 12-15 rpm measured for 14) or whose angle lies more than a
    quarter of the spacing off the prediction starts the line again (the rotor sped up or slowed)."""

    def __init__(self, max_rel_change: float = 0.25) -> None:
        self.max_rel_change = float(max_rel_change)
        self.reset()

    def reset(self) -> None:
        self._anchors: list[tuple[float, float]] = []  # (t0 s, unwrapped beta0 rad)
        self.model: BladeModel | None = None

    @property
    def span_s(self) -> float:
        return self._anchors[-1][0] - self._anchors[0][0] if self._anchors else 0.0

    def add(self, m: BladeModel) -> tuple[BladeModel, bool]:
        """Take a new fit; returns (the fit with the line's phase and speed, whether the line started again)."""
        sector = 2.0 * math.pi / m.n_blades
        restarted = False
        if self.model is not None:
            pred = self.model.beta(m.t0_s)
            b = m.beta0_rad + round((pred - m.beta0_rad) / sector) * sector
            w = self.model.omega_radps
            if abs(m.omega_radps - w) > self.max_rel_change * abs(w) or abs(b - pred) > sector / 4.0:
                self._anchors = []
                restarted = True
                b = m.beta0_rad
        else:
            b = m.beta0_rad
        self._anchors.append((m.t0_s, b))
        if len(self._anchors) < 2 or self.span_s < 1.0:
            self.model = dataclasses.replace(m, beta0_rad=b)
            return self.model, restarted
        self.model = self._line(m)
        return self.model, restarted

    def add_angle(self, t_s: float, beta_rad: float) -> BladeModel | None:
        """A blade's angle measured at ``t_s`` another way (a tip's column against the hub's, near 'Mercedes'): it
        joins the line where it lies within a quarter of the spacing of the prediction. Returns the model (None
        before the first fit)."""
        m = self.model
        if m is None or not (math.isfinite(t_s) and math.isfinite(beta_rad)):
            return m
        sector = 2.0 * math.pi / m.n_blades
        pred = m.beta(t_s)
        b = beta_rad + round((pred - beta_rad) / sector) * sector
        if abs(b - pred) <= sector / 4.0:
            self._anchors.append((t_s, b))
            if self.span_s >= 1.0 and len(self._anchors) >= 2:
                self.model = self._line(m)
        return self.model

    def _line(self, m: BladeModel) -> BladeModel:
        """``m`` with the least-squares line through the angles (its ``beta0`` at ``m.t0_s``)."""
        t, beta = np.array(self._anchors).T
        A = np.column_stack([np.ones_like(t), t - m.t0_s])
        (b0, omega), *_ = np.linalg.lstsq(A, beta, rcond=None)
        return dataclasses.replace(m, beta0_rad=float(b0), omega_radps=float(omega))


def blade_tip_point(gray: np.ndarray, tip_uv: np.ndarray, hub_uv: np.ndarray, half_width_px: int = 7,
                    above_px: int = 16, min_contrast: float = 3.0) -> tuple[float, float] | None:
    """The upper end of a blade near straight up (the 'Mercedes' orientation), measured in the image.

    ``tip_uv``: the predicted tip (eq. 8; its row may be several px off: the rotor disc from motion masks misses the
    thin tips), ``hub_uv``: the hub. The window spans columns within ``half_width_px`` of the predicted tip and rows
    from ``above_px`` above it to a third of the blade below it. The sky behind a blade changes with the row, not
    across a few columns: each row's background is its median (a far blade covers 1-3 of the window's columns), and
    a pixel belongs to the blade where it differs from that by at least ``min_contrast`` grey levels. (A lit blade
    face differs from a bright sky by as little as 4-6 levels: measured on the SITL's frames, which have no sensor
    noise; a real camera's noise sets this threshold.) The blade's column is the one (with its neighbours) whose rows
    below the predicted tip are most often blade; from inside the blade upwards, its last blade row ``r`` ends it and
    the tip edge lies half a pixel above, ``r - 0.5`` (the convention of
    :func:`~companion.perception.edges.refine_top_row`: an edge between rows k and k+1 is k + 0.5; the renderer has
    no anti-aliasing, so a single frame knows no finer than that). None where the window leaves the image, no column
    is blade on half its rows, or the blade reaches the window's top (no sky above the tip)."""
    g = np.asarray(gray)
    if g.ndim != 2:
        raise ValueError(f"expected a grey image, got shape {g.shape}")
    h, w = g.shape
    tu, tv = float(tip_uv[0]), float(tip_uv[1])
    l_px = float(np.hypot(tu - float(hub_uv[0]), tv - float(hub_uv[1])))
    if not (math.isfinite(tu) and math.isfinite(tv) and math.isfinite(l_px)) or l_px < 6.0:
        return None
    inner = int(max(4, min(40, round(l_px / 3.0))))
    u0, u1 = int(round(tu)) - half_width_px, int(round(tu)) + half_width_px + 1
    v0, v1 = int(round(tv)) - above_px, int(round(tv)) + inner + 1
    if u0 < 1 or v0 < 0 or u1 > w - 1 or v1 > h:
        return None
    win = g[v0:v1, u0 - 1:u1 + 1].astype(np.float32)  # one column more on each side for the neighbours' max
    blade = np.abs(win - np.median(win, axis=1, keepdims=True)) >= min_contrast
    nb = blade[:, :-2] | blade[:, 1:-1] | blade[:, 2:]  # (rows, columns u0..u1-1): a blade 1-3 px wide
    body = nb[above_px + 2:]
    score = body.mean(axis=0)
    if float(score.max()) < 0.5:
        return None
    # a near blade is wider than the window's body rows show: of the columns that are blade about as often as the
    # best, the one whose blade reaches highest (its tip tapers: the outer columns start lower)
    best_r, j = None, -1
    for c in np.flatnonzero(score >= 0.9 * float(score.max())):
        col = nb[:, c]
        r = above_px + 2 + int(np.argmax(body[:, c]))  # the first blade row below the predicted tip
        while r > 0 and col[r - 1]:
            r -= 1
        if best_r is None or r < best_r:
            best_r, j = r, int(c)
    r = best_r
    if r <= 2:  # the blade runs to the window's top: no sky above the tip in it
        return None
    # the blade's column among j's neighbours: the one blade at row r (the tip's own column)
    cols = [c for c in (j - 1, j, j + 1) if 0 <= c + 1 < blade.shape[1] and blade[r, c + 1]]
    u = float(np.mean(cols)) if cols else float(j)
    return float(u0 + u), float(v0 + r - 0.5)
