"""Distractors: trees and buildings (NED, metres), and calibration markers."""

from __future__ import annotations

import math

import numpy as np

from configs.world import Building, Marker, Tree
from sitl.world import mesh as M

TRUNK_COLOR = (0.36, 0.26, 0.17)


def tree_mesh(t: Tree) -> M.Mesh:
    """Trunk (a third of the height) and two stacked conical crowns."""
    n, e, _ = t.base_ned_m
    h = t.height_m
    trunk_top = 0.35 * h
    r = t.crown_radius_m
    col = np.asarray(t.color)
    return M.merge([
        M.frustum([n, e, 0.0], [n, e, -trunk_top - 0.5], max(0.08 * r, 0.12), max(0.05 * r, 0.08), TRUNK_COLOR,
                  segments=6),
        M.frustum([n, e, -trunk_top], [n, e, -0.75 * h], r, 0.55 * r, col, segments=10),
        M.frustum([n, e, -0.62 * h], [n, e, -h], 0.8 * r, 0.0, col * 1.1 if max(col) < 0.9 else col, segments=10),
    ])


def building_mesh(b: Building) -> M.Mesh:
    """A box with a gable roof along its length."""
    n, e, _ = b.base_ned_m
    L, W, H = b.size_m
    y = math.radians(b.yaw_deg)
    ex = np.array([math.cos(y), math.sin(y), 0.0])
    ey = np.array([-math.sin(y), math.cos(y), 0.0])
    R = np.column_stack([ex, ey, [0.0, 0.0, 1.0]])
    base = np.array([n, e, 0.0])
    walls = M.box(base + np.array([0, 0, -H / 2]), [L / 2, W / 2, H / 2], b.color, R)
    if b.roof_height_m <= 0.0:
        return walls
    up = np.array([0.0, 0.0, -1.0])
    c = [base + sx * L / 2 * ex + sy * W / 2 * ey + H * up for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    ridge = [base + sx * L / 2 * ex + (H + b.roof_height_m) * up for sx in (-1, 1)]
    P, N = [], []
    for quad, side in (([c[0], c[1], ridge[1], ridge[0]], -ey), ([c[3], c[2], ridge[1], ridge[0]], ey)):
        q = np.array(quad)
        nrm = np.cross(q[1] - q[0], q[3] - q[0])
        nrm /= np.linalg.norm(nrm)
        if np.dot(nrm, side + up) < 0:
            nrm = -nrm
        P += [q[0], q[1], q[2], q[0], q[2], q[3]]
        N += [nrm] * 6
    for tri, side in (([c[0], c[3], ridge[0]], -ex), ([c[1], c[2], ridge[1]], ex)):  # gables
        P += tri
        N += [side] * 3
    roof = M.from_triangles(np.array(P), np.array(N), b.roof_color)
    gable_col = M.from_triangles(np.array(P[12:]), np.array(N[12:]), b.color)
    roof = M.Mesh(roof.pos[:12], roof.nrm[:12], roof.col[:12])
    return M.merge([walls, roof, gable_col])


def marker_mesh(m: Marker) -> M.Mesh:
    """A cube of edge ``size_m`` centred on the marker's point."""
    return M.box(m.position_ned_m, [m.size_m / 2.0] * 3, m.color)
