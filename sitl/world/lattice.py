"""Lattice electric tower geometry: four legs, cross bracing, cross-arms, insulators (NED, metres).

The legs taper from ``base_width_m`` at the ground to ``top_width_m`` at ``waist_fraction * height_m``, run
straight up to the cage top, and meet in a small pyramid whose top is the tower's peak at ``height_m``
(the truth height: no part of the mesh rises above it). Cross-arms are horizontal along the tower's ``yaw_deg``
heading; an insulator string hangs from each tip and the conductor attaches at its bottom (:meth:`ElectricTower.attachment_points_ned_m`).
"""

from __future__ import annotations

import math

import numpy as np

from configs.world import ElectricTower
from sitl.world import mesh as M

INSULATOR_COLOR = (0.42, 0.50, 0.46)


def _half_width(t: ElectricTower, h: float) -> float:
    """Half leg spacing at height ``h`` above ground (m)."""
    waist = t.waist_fraction * t.height_m
    if h <= waist:
        return 0.5 * (t.base_width_m + (t.top_width_m - t.base_width_m) * h / waist)
    return 0.5 * t.top_width_m


def _cage_top_m(t: ElectricTower) -> float:
    return t.height_m - max(1.2 * t.top_width_m, 1.0)


def _apex(t: ElectricTower, corners: list[np.ndarray], base: np.ndarray, w: float) -> list[M.Mesh]:
    """The pyramid's four beams from the cage corners, their meeting point lowered until the highest corner of
    their end faces is at ``height_m`` (beams ending at the peak itself rose 7 cm above the truth height)."""
    h = t.height_m
    for _ in range(4):  # the excess shrinks by orders of magnitude per pass (the beams' tilt barely changes)
        beams = [M.beam(c, base + np.array([0.0, 0.0, -h]), w, t.color) for c in corners]
        top = max(float(-np.asarray(b.pos).reshape(-1, 3)[:, 2].min()) for b in beams)
        h -= top - t.height_m
    return beams


def mesh(t: ElectricTower) -> M.Mesh:
    """The whole tower in NED."""
    n0, e0, _ = t.base_ned_m
    yaw = math.radians(t.yaw_deg)
    ex = np.array([math.cos(yaw), math.sin(yaw), 0.0])   # along the cross-arms
    ey = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    base = np.array([n0, e0, 0.0])
    up = np.array([0.0, 0.0, -1.0])
    w = t.member_width_m
    col = t.color

    def corner(i: int, h: float) -> np.ndarray:
        sx, sy = [(-1, -1), (1, -1), (1, 1), (-1, 1)][i]
        hw = _half_width(t, h)
        return base + sx * hw * ex + sy * hw * ey + h * up

    waist = t.waist_fraction * t.height_m
    cage = _cage_top_m(t)
    # panel levels: bracing_panels over the tapered part, then panels of ~ top_width up to the cage top
    lower = list(np.linspace(0.0, waist, t.bracing_panels + 1))
    n_upper = max(1, int(round((cage - waist) / max(t.top_width_m * 1.2, 1.0))))
    upper = list(np.linspace(waist, cage, n_upper + 1))[1:]
    levels = lower + upper
    parts: list[M.Mesh] = []
    for i in range(4):  # legs, segment by segment so they follow the taper
        for h0, h1 in zip(levels[:-1], levels[1:]):
            parts.append(M.beam(corner(i, h0), corner(i, h1), 1.6 * w, col))
    parts += _apex(t, [corner(i, cage) for i in range(4)], base, w)
    for h0, h1 in zip(levels[:-1], levels[1:]):
        for i in range(4):
            j = (i + 1) % 4
            a0, b0, a1, b1 = corner(i, h0), corner(j, h0), corner(i, h1), corner(j, h1)
            if h0 > 0.0:
                parts.append(M.beam(a0, b0, 0.7 * w, col))  # horizontal strut
            if t.bracing == "x":
                parts.append(M.beam(a0, b1, 0.6 * w, col))
                parts.append(M.beam(b0, a1, 0.6 * w, col))
            elif t.bracing == "k":
                mid = 0.5 * (a1 + b1)
                parts.append(M.beam(a0, mid, 0.6 * w, col))
                parts.append(M.beam(b0, mid, 0.6 * w, col))
    for i in range(4):
        parts.append(M.beam(corner(i, cage), corner((i + 1) % 4, cage), 0.7 * w, col))
    for arm in t.cross_arms:
        h = arm.height_m
        hw = _half_width(t, h)
        for s in (-1.0, 1.0):
            tip = base + s * arm.half_length_m * ex + h * up
            for sy in (-1.0, 1.0):  # two chords from the tower face to the tip, and a strut from below
                root = base + s * hw * ex + sy * hw * ey + h * up
                parts.append(M.beam(root, tip, 0.8 * w, col))
                below = base + s * _half_width(t, h - 2.0) * ex + sy * _half_width(t, h - 2.0) * ey + (h - 2.0) * up
                parts.append(M.beam(below, tip, 0.5 * w, col))
            if arm.insulator_length_m > 0.0:
                bottom = tip - arm.insulator_length_m * up
                parts.append(M.frustum(tip, bottom, 0.06, 0.06, INSULATOR_COLOR, segments=6, caps=True))
                for k in range(1, 5):  # insulator discs
                    c = tip - (k / 5.0) * arm.insulator_length_m * up
                    parts.append(M.frustum(c - 0.04 * up, c + 0.04 * up, 0.16, 0.16, INSULATOR_COLOR, segments=8))
    out = M.merge(parts)
    np.minimum(out.pos[:, 2], 0.0, out=out.pos[:, 2])  # leg feet: cut the members' corners at the ground
    return out
