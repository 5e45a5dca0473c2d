"""Randomised worlds and camera poses for the detector's and ActivePerceptionNet's data (SITL camera).

Two disjoint appearance/dimension sets: ``train`` (used for the train/val/test splits) and ``novel`` (turbine
tip heights, tower heights, colours and light outside every training range; a generalisation test set).
All draws come from a ``numpy.random.Generator`` seeded per world, so a dataset is reproducible from its seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from configs.world import World

RANGES = {
    "train": dict(
        tip_m=[(50.0, 150.0)], tower_m=[(20.0, 60.0)], sun_el_deg=(15.0, 75.0), exposure=(0.75, 1.3),
        turbine_grey=(0.72, 0.97), tower_grey=(0.35, 0.7), ground_hue="green", sky="blue", haze=(0.0, 0.0012),
    ),
    "novel": dict(
        tip_m=[(40.0, 50.0), (150.0, 175.0)], tower_m=[(15.0, 20.0), (60.0, 70.0)], sun_el_deg=(5.0, 13.0),
        exposure=(1.35, 1.6), turbine_grey=(0.6, 0.7), tower_grey=(0.2, 0.33), ground_hue="desert", sky="overcast",
        haze=(0.0014, 0.002),
    ),
}


def _u(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    return float(rng.uniform(*lo_hi))


def _u_union(rng: np.random.Generator, ranges: list[tuple[float, float]]) -> float:
    w = np.array([b - a for a, b in ranges])
    i = int(rng.choice(len(ranges), p=w / w.sum()))
    return _u(rng, ranges[i])


def _tint(rng: np.random.Generator, grey: float, spread: float = 0.04) -> list[float]:
    return [float(np.clip(grey + rng.uniform(-spread, spread), 0, 1)) for _ in range(3)]


def _appearance(rng: np.random.Generator, r: dict) -> dict:
    if r["ground_hue"] == "green":
        a = [rng.uniform(0.18, 0.4), rng.uniform(0.3, 0.5), rng.uniform(0.1, 0.25)]
        b = [rng.uniform(0.35, 0.55), rng.uniform(0.35, 0.5), rng.uniform(0.2, 0.32)]
    else:  # desert / sand, never in training
        a = [rng.uniform(0.7, 0.8), rng.uniform(0.6, 0.68), rng.uniform(0.42, 0.5)]
        b = [rng.uniform(0.8, 0.9), rng.uniform(0.7, 0.78), rng.uniform(0.5, 0.58)]
    if r["sky"] == "blue":
        zen = [rng.uniform(0.2, 0.45), rng.uniform(0.4, 0.62), rng.uniform(0.75, 0.95)]
        hor = [rng.uniform(0.7, 0.88), rng.uniform(0.78, 0.9), rng.uniform(0.88, 0.98)]
    else:  # overcast grey-yellow
        g = rng.uniform(0.55, 0.65)
        zen = [g + 0.05, g, g - 0.08]
        hor = [g + 0.2, g + 0.15, g + 0.05]
    ground = {"color_a": [float(v) for v in a], "color_b": [float(v) for v in b], "detail": _u(rng, (0.2, 0.8)),
              "texture_scale_m": _u(rng, (20.0, 80.0))}
    light = {"sun_azimuth_deg": _u(rng, (0.0, 360.0)), "sun_elevation_deg": _u(rng, r["sun_el_deg"]),
             "ambient": _u(rng, (0.3, 0.55)), "diffuse": _u(rng, (0.45, 0.8)), "exposure": _u(rng, r["exposure"])}
    return {"ground": ground, "sky": {"zenith": [float(v) for v in zen], "horizon": [float(v) for v in hor]},
            "light": light, "haze": {"density_per_m": _u(rng, r["haze"])}}


def turbine_dict(rng: np.random.Generator, name: str, n_m: float, e_m: float, tip_m: float, grey: tuple, yaw_deg: float,
                 rpm: float, phase_deg: float) -> dict:
    """A turbine of upper-tip height ``tip_m`` with plausible proportions (blade 28-42 % of the tip height)."""
    blade = tip_m * _u(rng, (0.28, 0.42))
    hub = tip_m - blade
    s = tip_m / 77.0
    return {
        "name": name, "position_ned_m": [n_m, e_m], "tower_height_m": hub - 2.0 * s,
        "tower_base_radius_m": float(np.clip(2.1 * s, 0.3, 5.5)), "tower_top_radius_m": float(np.clip(1.25 * s, 0.2, 4.5)),
        "hub_height_m": hub, "blade_length_m": blade, "blade_root_chord_m": float(np.clip(2.6 * s, 0.3, 7.5)),
        "blade_tip_chord_m": float(np.clip(0.6 * s, 0.1, 3.5)), "hub_radius_m": float(np.clip(1.4 * s, 0.3, 4.5)),
        "nacelle_length_m": float(np.clip(9 * s, 2, 24)), "nacelle_width_m": float(np.clip(3.2 * s, 1, 9)),
        "nacelle_height_m": float(np.clip(3.4 * s, 1, 9)), "rotor_overhang_m": float(np.clip(5.5 * s, 1, 19)),
        "nacelle_yaw_deg": yaw_deg, "rotor_speed_rpm": rpm, "rotor_phase_deg": phase_deg, "color": _tint(rng, _u(rng, grey)),
    }


def tower_dict(rng: np.random.Generator, name: str, n_m: float, e_m: float, h_m: float, grey: tuple) -> dict:
    """A lattice tower of height ``h_m``: base 15-28 % of the height, 1-3 cross-arm levels."""
    base = h_m * _u(rng, (0.15, 0.28))
    top = base * _u(rng, (0.2, 0.35))
    n_arms = int(rng.integers(1, 4))
    arms = []
    for k in range(n_arms):
        f = 0.62 + 0.1 * k + _u(rng, (0.0, 0.04))
        arms.append({"height_m": f * h_m, "half_length_m": float(np.clip(h_m * _u(rng, (0.1, 0.2)) * (1 - 0.15 * k), 0.6, 19)),
                     "insulator_length_m": float(np.clip(h_m * 0.06, 0.3, 7))})
    return {
        "name": name, "position_ned_m": [n_m, e_m], "height_m": h_m, "base_width_m": base, "top_width_m": top,
        "waist_fraction": _u(rng, (0.5, 0.7)), "bracing_panels": int(rng.integers(5, 12)), "bracing": str(rng.choice(["x", "k"])),
        "member_width_m": float(np.clip(h_m * 0.009, 0.1, 1.2)), "yaw_deg": _u(rng, (0, 180)), "cross_arms": arms,
        "color": _tint(rng, _u(rng, grey)),
    }


@dataclass
class Pose:
    pos_ned_m: np.ndarray
    q_wxyz: np.ndarray
    t_s: float


def q_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ZYX Euler (rad) -> quaternion [w, x, y, z] body->NED."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def sample_world(rng: np.random.Generator, name: str, world_set: str, d_min_m: float, d_max_m: float,
                 max_targets: int = 3) -> World:
    """A random world: 1..max_targets targets 60 m to ``d_max_m`` from home, all north-ish (bearing within
    +-70 deg of north), plus trees and buildings as distractors. A draw the world schema refuses (overlap) is
    drawn again from the same generator."""
    from pydantic import ValidationError

    for _ in range(50):
        try:
            return _sample_world(rng, name, world_set, d_min_m, d_max_m, max_targets)
        except ValidationError:
            continue
    raise RuntimeError("no valid random world in 50 draws")


def _sample_world(rng: np.random.Generator, name: str, world_set: str, d_min_m: float, d_max_m: float,
                  max_targets: int) -> World:
    r = RANGES[world_set]
    n_t = int(rng.integers(1, max_targets + 1))
    placed: list[tuple[float, float, float]] = []
    turbines, towers = [], []
    for k in range(n_t):
        is_turbine = bool(rng.random() < 0.4)  # towers are smaller, seen in fewer views
        for _ in range(30):
            d = float(np.exp(rng.uniform(np.log(max(60.0, d_min_m)), np.log(d_max_m))))
            b = math.radians(rng.uniform(-70, 70))
            n, e = d * math.cos(b), d * math.sin(b)
            rad = 45.0 if is_turbine else 15.0
            if all(math.hypot(n - pn, e - pe) > rad + pr + 5 for pn, pe, pr in placed):
                placed.append((n, e, rad))
                break
        else:
            continue
        if is_turbine:
            rpm = _u(rng, (6.0, 20.0)) * (1 if rng.random() < 0.9 else 0)
            turbines.append(turbine_dict(rng, f"wt{k}", n, e, _u_union(rng, r["tip_m"]), r["turbine_grey"],
                                         _u(rng, (0, 360)), rpm, _u(rng, (0, 360))))
        else:
            towers.append(tower_dict(rng, f"et{k}", n, e, _u_union(rng, r["tower_m"]), r["tower_grey"]))
    trees, buildings = [], []
    for k in range(int(rng.integers(0, 7))):
        d, b = _u(rng, (20, 300)), math.radians(rng.uniform(-90, 90))
        n, e = d * math.cos(b), d * math.sin(b)
        if all(math.hypot(n - pn, e - pe) > pr + 6 for pn, pe, pr in placed):
            placed.append((n, e, 4.0))
            trees.append({"name": f"tree{k}", "position_ned_m": [n, e], "height_m": _u(rng, (5, 20)), "crown_radius_m": _u(rng, (1.5, 4.5))})
    for k in range(int(rng.integers(0, 3))):
        d, b = _u(rng, (30, 300)), math.radians(rng.uniform(-90, 90))
        n, e = d * math.cos(b), d * math.sin(b)
        if all(math.hypot(n - pn, e - pe) > pr + 16 for pn, pe, pr in placed):
            placed.append((n, e, 12.0))
            buildings.append({"name": f"bld{k}", "position_ned_m": [n, e], "size_m": [_u(rng, (6, 25)), _u(rng, (5, 12)), _u(rng, (3, 8))],
                              "roof_height_m": _u(rng, (0, 4)), "yaw_deg": _u(rng, (0, 180))})
    d = {"name": name, "seed": 0, "home": {"lat_deg": 47.4, "lon_deg": 8.5, "alt_amsl_m": 488.0},
         "turbines": turbines, "electric_towers": towers, "trees": trees, "buildings": buildings}
    d.update(_appearance(rng, r))
    return World.model_validate(d)


def sample_pose(rng: np.random.Generator, world: World, empty: bool, d_min_m: float = 30.0, d_max_m: float = 400.0) -> Pose:
    """Camera pose: altitude 2-60 m, small roll/pitch, ``d_min_m``-``d_max_m`` (log-uniform) from a random
    target, aimed at it with a yaw offset (up to +-50 deg, so partial views at the image edge happen); or at home
    looking south, away from every target, when ``empty``."""
    alt = _u(rng, (2.0, 60.0))
    tg = world.targets
    if empty or not tg:
        pos = np.array([_u(rng, (-10, 10)), _u(rng, (-10, 10)), -alt])
        yaw = math.radians(rng.uniform(110, 250))  # looking south: every target stands north (+-70 deg)
    else:
        t = tg[int(rng.integers(0, len(tg)))]
        d = float(np.exp(rng.uniform(np.log(d_min_m), np.log(d_max_m))))
        tn, te = t.position_ned_m[0], t.position_ned_m[1]
        b = math.atan2(te, tn) + math.radians(rng.uniform(-40, 40))
        pos = np.array([tn - d * math.cos(b), te - d * math.sin(b), -alt])
        yaw = b + math.radians(rng.uniform(-50, 50) if rng.random() < 0.3 else rng.uniform(-25, 25))
    pitch = math.radians(rng.uniform(-5, 20))  # positive pitch looks up (FRD, nose up)
    roll = math.radians(rng.uniform(-6, 6))
    return Pose(pos, q_from_euler(roll, pitch, yaw), _u(rng, (0.0, 100.0)))
