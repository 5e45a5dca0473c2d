"""Catenary conductors between consecutive towers of a span (NED, metres)."""

from __future__ import annotations

import math

import numpy as np

from configs.world import ConductorSpan, ElectricTower
from sitl.world import mesh as M


def catenary_points(p0, p1, sag_m: float, n: int = 24) -> np.ndarray:
    """(n+1, 3) points of a catenary from ``p0`` to ``p1`` (NED) hanging ``sag_m`` below the chord at mid-span.

    ``z(s) = a*(cosh((s - L/2)/a) - cosh(L/2/a))`` with ``a`` solved so that the mid-span drop is ``sag_m``;
    the chord's slope is added linearly (a good approximation for level-ish spans).
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    L = float(np.hypot(*(p1 - p0)[:2]))
    # solve a*(cosh(L/(2a)) - 1) = sag for a by bisection on log a
    lo, hi = 1e-2, 1e7
    for _ in range(100):
        a = math.sqrt(lo * hi)
        drop = a * (math.cosh(min(L / (2 * a), 700.0)) - 1.0)
        if drop > sag_m:
            lo = a
        else:
            hi = a
    s = np.linspace(0.0, 1.0, n + 1)
    chord = p0[None, :] + s[:, None] * (p1 - p0)[None, :]
    x = s * L
    sag = a * (np.cosh((x - L / 2) / a) - math.cosh(L / (2 * a)))  # <= 0, 0 at the ends
    chord[:, 2] -= sag  # NED: sagging means larger D
    return chord


def mesh(span: ConductorSpan, towers: dict[str, ElectricTower]) -> M.Mesh:
    """All conductors of a span as thin tubes."""
    parts = []
    for a_name, b_name in zip(span.towers[:-1], span.towers[1:]):
        for pa, pb in zip(towers[a_name].attachment_points_ned_m(), towers[b_name].attachment_points_ned_m()):
            parts.append(M.tube_polyline(catenary_points(pa, pb, span.sag_m), 0.5 * span.diameter_m, span.color))
    return M.merge(parts)
