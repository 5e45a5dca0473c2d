"""Wind turbine geometry: tapered tubular tower, nacelle, hub and three tapered blades.

Static parts are built in NED (metres). The rotor (hub + blades) is built in the rotor frame
``(a, r, up)``: ``a`` the rotor axis pointing upwind (the way the hub faces), ``r`` the right-hand side of a
viewer standing upwind and looking at the hub, ``up`` = -D. Blade 0 points along ``up``; blade ``k`` at
``k*120 deg`` clockwise as that viewer sees it. :func:`rotor_model_matrix` turns it by the rotor angle
``psi(t) = phase + omega*t`` (see :mod:`configs.world` for the convention).
"""

from __future__ import annotations

import math

import numpy as np

from configs.world import Turbine
from sitl.world import mesh as M


def rotor_basis_ned(t: Turbine) -> np.ndarray:
    """3x3 matrix whose columns are the rotor frame's axes ``a, r, up`` in NED."""
    a = np.array(t.axis_ned)
    r = np.array([a[1], -a[0], 0.0])
    up = np.array([0.0, 0.0, -1.0])
    return np.column_stack([a, r, up])


def rotor_rotation(psi_rad: float) -> np.ndarray:
    """Rotation about the rotor axis ``a`` by ``psi`` (clockwise seen from upwind), in the rotor frame."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def rotor_model_matrix(t: Turbine, t_s: float) -> np.ndarray:
    """4x4 model matrix: rotor-frame points -> NED at time ``t_s`` (s since boot)."""
    Mx = np.eye(4)
    Mx[:3, :3] = rotor_basis_ned(t) @ rotor_rotation(t.rotor_angle_rad(t_s))
    Mx[:3, 3] = t.hub_ned_m
    return Mx


def blade_tips_ned_m(t: Turbine, t_s: float) -> np.ndarray:
    """(3,3) NED positions of the three blade tips at ``t_s``."""
    Mx = rotor_model_matrix(t, t_s)
    local = np.array([[0.0, math.sin(k * 2 * math.pi / 3), math.cos(k * 2 * math.pi / 3)] for k in range(3)])
    return (local * t.blade_length_m) @ Mx[:3, :3].T + Mx[:3, 3]


def static_mesh(t: Turbine) -> M.Mesh:
    """Tower and nacelle in NED."""
    n, e, _ = t.base_ned_m
    col = t.color
    tower = M.frustum([n, e, 0.0], [n, e, -t.tower_height_m], t.tower_base_radius_m, t.tower_top_radius_m,
                      col, segments=20)
    a = np.array(t.axis_ned)
    r = np.array([a[1], -a[0], 0.0])
    R = np.column_stack([a, r, [0.0, 0.0, 1.0]])  # nacelle box axes: length along a, width along r, height D
    # the nacelle spans from behind the tower to the rotor plane minus the hub's depth
    front = t.rotor_overhang_m - 0.6 * t.hub_radius_m
    back = front - t.nacelle_length_m
    centre_along = 0.5 * (front + back)
    bottom = -t.tower_height_m
    half_h = 0.5 * t.nacelle_height_m
    centre = np.array([n, e, 0.0]) + centre_along * a + np.array([0.0, 0.0, bottom - half_h])
    nacelle = M.box(centre, [0.5 * t.nacelle_length_m, 0.5 * t.nacelle_width_m, half_h], [c * 0.97 for c in col], R)
    return M.merge([tower, nacelle])


def _blade(t: Turbine, color) -> M.Mesh:
    """One blade along +up of the rotor frame: root cylinder, chord peak at 22 % span, tapered to the tip."""
    R = t.blade_length_m
    r_root = t.hub_radius_m * 0.8
    spans = [r_root, t.hub_radius_m + 0.06 * R, 0.22 * R, 0.6 * R, R]
    c_root = min(t.blade_root_chord_m * 0.55, 2 * t.hub_radius_m * 0.6)
    c_max, c_tip = t.blade_root_chord_m, t.blade_tip_chord_m
    chords = [c_root, 0.8 * c_max, c_max, 0.5 * (c_max + c_tip), c_tip]
    thick = [c_root * 0.9, 0.45 * c_max, 0.28 * c_max, 0.2 * (0.5 * (c_max + c_tip)), 0.18 * c_tip]
    # cross-section: a flattened hexagon, chord along r, thickness along a, slight twist towards the tip
    k = np.arange(6) * np.pi / 3.0
    secs, nrms = [], []
    for s, c, th, tw in zip(spans, chords, thick, np.linspace(0.25, 0.0, len(spans))):
        y = 0.5 * c * np.cos(k)
        x = 0.5 * th * np.sin(k)
        ct, st = math.cos(tw), math.sin(tw)
        xs, ys = ct * x - st * y, st * x + ct * y
        secs.append(np.column_stack([xs, ys, np.full(6, s)]))
        nn = np.column_stack([np.sin(k) / max(th, 1e-3), np.cos(k) / max(c, 1e-3), np.zeros(6)])
        nn = np.column_stack([ct * nn[:, 0] - st * nn[:, 1], st * nn[:, 0] + ct * nn[:, 1], nn[:, 2]])
        nrms.append(nn / np.linalg.norm(nn, axis=1, keepdims=True))
    return M.loft(secs, nrms, color)


def rotor_mesh(t: Turbine) -> M.Mesh:
    """Hub (spinner) and three blades in the rotor frame."""
    col = t.color
    hub = M.merge([
        M.frustum([-1.2 * t.hub_radius_m, 0, 0], [0.4 * t.hub_radius_m, 0, 0], t.hub_radius_m * 0.9,
                  t.hub_radius_m, col, segments=16),
        M.frustum([0.4 * t.hub_radius_m, 0, 0], [1.6 * t.hub_radius_m, 0, 0], t.hub_radius_m, 0.15,
                  col, segments=16),
    ])
    parts = [hub]
    blade = _blade(t, col)
    for k in range(3):
        ang = k * 2.0 * math.pi / 3.0
        # blade k at angle k*120 deg clockwise from up (seen from upwind)
        parts.append(blade.transformed(rotor_rotation(ang), np.zeros(3)))
    return M.merge(parts)
