"""When to look at a turning rotor (paper section III.A) from what the companion sees at a calibrated hover:
the blade period from the appearance of the detector's crops, the phase of the confidence peak from the folded
confidence series, and ``dt1`` (seconds to the next peak) for any time.

A three-bladed rotor looks the same every blade period ``T_b = 2 pi / (3 |omega|)``, so the detector's confidence,
a function of the picture, repeats with it. Phases here are "Mercedes" phases in ``[0, 2 pi / 3)``: either the
rotor angle ``psi mod 120 deg`` (simulator truth, for labelling datasets) or the clock phase
``2 pi / 3 * t / T_b`` (what a drone knows once ``T_b`` is measured). Pure NumPy: arrays in, arrays out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

BLADE_PHASE_PERIOD_RAD = 2 * math.pi / 3
N_BINS = 24


def fold_profile(phase_rad: np.ndarray, conf: np.ndarray, n_bins: int = N_BINS) -> np.ndarray:
    """Mean confidence per Mercedes-phase bin over [0, 2 pi / 3), circularly smoothed (3 bins); empty bins
    are filled from their neighbours."""
    period = BLADE_PHASE_PERIOD_RAD
    idx = np.floor((np.mod(phase_rad, period) / period) * n_bins).astype(int) % n_bins
    s = np.bincount(idx, conf, n_bins)
    c = np.bincount(idx, None, n_bins)
    prof = np.where(c > 0, s / np.maximum(c, 1), np.nan)
    if np.isnan(prof).any():
        ok = ~np.isnan(prof)
        xs = np.arange(n_bins)
        prof = np.interp(xs, xs[ok], prof[ok], period=n_bins)
    return (np.roll(prof, 1) + prof + np.roll(prof, -1)) / 3.0


def peak_phase(profile: np.ndarray) -> float:
    """Phase (rad, in [0, 2 pi / 3)) of the profile's maximum, refined by a parabola through 3 bins."""
    n = len(profile)
    k = int(np.argmax(profile))
    y0, y1, y2 = profile[(k - 1) % n], profile[k], profile[(k + 1) % n]
    den = y0 - 2 * y1 + y2
    off = 0.5 * (y0 - y2) / den if abs(den) > 1e-12 else 0.0
    return float(np.mod((k + 0.5 + np.clip(off, -0.5, 0.5)) / n * BLADE_PHASE_PERIOD_RAD, BLADE_PHASE_PERIOD_RAD))


def time_to_peak(phase_rad: np.ndarray, phi_star: float, omega_radps: float) -> np.ndarray:
    """dt1 (s) from phase to the next peak phase: ((phi* - phi) mod 120 deg) / |omega| (omega > 0 grows phi)."""
    d = np.mod((phi_star - phase_rad) if omega_radps > 0 else (phase_rad - phi_star), BLADE_PHASE_PERIOD_RAD)
    return d / abs(omega_radps)


def _parabola_min(D: np.ndarray, k: int) -> float:
    """Sub-sample offset of the minimum of ``D`` at index ``k`` (parabola through three samples)."""
    if not 0 < k < len(D) - 1:
        return 0.0
    y0, y1, y2 = D[k - 1], D[k], D[k + 1]
    den = y0 - 2 * y1 + y2
    return float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5)) if den > 1e-12 else 0.0


def clock_phase_rad(t_s: np.ndarray | float, t_ref_s: float, period_s: float) -> np.ndarray:
    """Mercedes phase from the clock, ``2 pi / 3 * (t - t_ref) / T_b`` (rad; grows by 120 deg per blade period)."""
    return BLADE_PHASE_PERIOD_RAD * (np.asarray(t_s, dtype=np.float64) - t_ref_s) / period_s


def appearance_period_s(crops: np.ndarray, frame_dt_s: float, min_s: float, max_s: float,
                        dip: float = 0.5) -> tuple[float, float]:
    """Blade period (s) of a uniformly sampled crop sequence (N, h, w[, 3]) from the mean squared difference of
    crops L frames apart, ``D(L) = mean_i |g_i - g_{i+L}|^2``, normalised by its median over the lags searched.
    The fundamental is the first lag in ``[min_s, max_s]`` where ``D`` dips under ``dip`` (else the smallest
    ``D``), taken down to its local minimum. A period is rarely a whole number of frames, so a multiple ``k T``
    can lie nearer a whole lag and dip deeper than ``T`` itself: the first clear dip, not the deepest, is the
    fundamental. The dips near ``k T`` for every multiple that still pairs 40 % of the frames are then located
    to a fraction of a frame (parabola through three lags) and ``T`` is their least-squares slope over ``k``.
    Returns (period_s, contrast): contrast is ``1 - D(T) / median D`` (near 1: clearly periodic; near 0: no
    repetition). Raises ValueError if the series is too short for the longest period."""
    g = crops.astype(np.float32)
    if g.ndim == 4:
        g = g.mean(-1)
    g = g.reshape(len(g), -1)
    n = len(g)
    lo = max(1, int(math.floor(min_s / frame_dt_s)))
    hi = min(int(math.ceil(max_s / frame_dt_s)), n - 2)
    if hi < lo + 2:
        raise ValueError(f"{n} frames at {frame_dt_s:.3f} s cannot show a period of {min_s}-{max_s} s")
    top = max(hi, int(0.6 * n))
    lags = np.arange(lo, top + 2)
    D = np.array([float(np.mean((g[L:] - g[:-L]) ** 2)) for L in lags])
    D = D / max(float(np.median(D[: hi - lo + 1])), 1e-12)
    Df = D[: hi - lo + 1]
    under = np.flatnonzero(Df < dip)
    k = int(under[0]) if len(under) else int(np.argmin(Df))
    while k + 1 < len(Df) and Df[k + 1] < Df[k]:
        k += 1
    contrast = 1.0 - float(D[k])
    period = lags[k] + _parabola_min(D, k)
    ks, pos = [1.0], [period]
    for m in range(2, int((top + 0.5) // period) + 1):
        j = int(round(m * period)) - lo
        win = np.arange(max(j - 1, 0), min(j + 2, len(D) - 1))
        j = int(win[np.argmin(D[win])])
        ks.append(float(m))
        pos.append(lags[j] + _parabola_min(D, j))
    ks_a, pos_a = np.array(ks), np.array(pos)
    period = float(np.dot(ks_a, pos_a) / np.dot(ks_a, ks_a))
    return float(period * frame_dt_s), float(contrast)


@dataclass(frozen=True)
class RotorTiming:
    """Confidence timing of one rotor at one viewpoint: blade period ``period_s``, and the clock phase of the
    confidence peak ``peak_phase_rad`` (clock phase ``2 pi / 3 * (t - t_ref_s) / period_s``)."""

    period_s: float
    peak_phase_rad: float
    t_ref_s: float
    peak_to_trough: float
    contrast: float

    def phase_rad(self, t_s: np.ndarray | float) -> np.ndarray:
        return clock_phase_rad(t_s, self.t_ref_s, self.period_s)

    def dt1_s(self, t_s: np.ndarray | float) -> np.ndarray:
        """Seconds from ``t_s`` to the next confidence peak, in [0, period_s)."""
        return time_to_peak(self.phase_rad(t_s), self.peak_phase_rad, BLADE_PHASE_PERIOD_RAD / self.period_s)


def calibrate_timing(t_s: np.ndarray, crops: np.ndarray, conf: np.ndarray, min_period_s: float,
                     max_period_s: float) -> RotorTiming:
    """Measure a rotor's :class:`RotorTiming` from a hover: frame times ``t_s`` (N,) uniformly sampled, the
    detector's crops (N, 32, 32, 3) and confidences (N,). The period comes from the crops' appearance, the peak
    from the confidence folded onto the clock phase. Raises ValueError on non-uniform times or too few frames."""
    t_s = np.asarray(t_s, dtype=np.float64)
    conf = np.asarray(conf, dtype=np.float64)
    if len(t_s) != len(crops) or len(t_s) != len(conf):
        raise ValueError(f"times {len(t_s)}, crops {len(crops)} and confidences {len(conf)} differ in length")
    if len(t_s) < 4:
        raise ValueError(f"{len(t_s)} frames: too few to calibrate")
    dt = np.diff(t_s)
    step = float(np.median(dt))
    if step <= 0 or np.max(np.abs(dt - step)) > 0.1 * step:
        raise ValueError("frame times are not uniformly sampled (a dropped frame?): gaps "
                         f"{dt.min():.4f}-{dt.max():.4f} s")
    period, contrast = appearance_period_s(crops, step, min_period_s, max_period_s)
    t_ref = float(t_s[0])
    prof = fold_profile(clock_phase_rad(t_s, t_ref, period), conf)
    return RotorTiming(period, peak_phase(prof), t_ref, float(prof.max() - prof.min()), contrast)
