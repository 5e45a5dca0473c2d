"""Randomisation interface for training data: random worlds, poses and camera effects.

Ranges come from ``configs/randomize/*.yaml`` (:class:`RandomizeConfig`). Every draw uses the caller's
``numpy.random.Generator``, so a scene is reproducible from its seed. Usage::

    rng = np.random.default_rng(seed)
    world = sample_world(rng, cfg)                       # valid World: targets, distractors, light, colours
    pos, q, t_s = sample_pose(rng, world, world.targets[0], cfg)
    frame = renderer.render(pos, q, t_s)                 # Renderer(world, camera) or renderer.set_world(world)
    rgb = camera_effects(frame.rgb, rng, cfg)            # noise and blur (exposure is in world.light)
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from configs.loader import load_model
from configs.world import ElectricTower, Turbine, World
from sitl.dynamics.rotation import quat_from_euler

Range = tuple[float, float]


class RandomizeConfig(BaseModel):
    """Uniform ranges ``[lo, hi]`` of every randomised quantity."""

    model_config = ConfigDict(extra="forbid")

    turbine_tip_height_m: Range = (50.0, 150.0)
    tower_height_m: Range = (20.0, 60.0)
    hub_fraction: Range = (0.56, 0.70)
    rotor_speed_rpm: Range = (0.0, 20.0)
    turning_share: float = Field(0.6, ge=0.0, le=1.0)
    target_distance_m: Range = (60.0, 600.0)
    sun_azimuth_deg: Range = (0.0, 360.0)
    sun_elevation_deg: Range = (10.0, 80.0)
    ambient: Range = (0.25, 0.55)
    diffuse: Range = (0.45, 0.85)
    exposure: Range = (0.7, 1.35)
    haze_density_per_m: Range = (0.0, 0.0015)
    turbine_grey: Range = (0.7, 0.97)
    tower_grey: Range = (0.3, 0.7)
    ground_green: Range = (0.3, 0.55)
    sky_zenith_blue: Range = (0.7, 0.95)
    trees: tuple[int, int] = (0, 30)
    buildings: tuple[int, int] = (0, 4)
    distractor_radius_m: Range = (40.0, 600.0)
    camera_height_m: Range = (5.0, 120.0)
    camera_roll_deg: Range = (-8.0, 8.0)
    camera_pitch_deg: Range = (-15.0, 20.0)
    camera_yaw_offset_deg: Range = (-35.0, 35.0)
    noise_sigma_dn: Range = (0.0, 4.0)
    blur_sigma_px: Range = (0.0, 1.2)

    @model_validator(mode="after")
    def _ordered(self) -> "RandomizeConfig":
        for name in type(self).model_fields:
            v = getattr(self, name)
            if isinstance(v, tuple) and v[0] > v[1]:
                raise ValueError(f"{name}: lower bound {v[0]} exceeds upper bound {v[1]}")
        if self.turbine_tip_height_m[0] < 15.0 or self.tower_height_m[0] < 8.0:
            raise ValueError("turbine_tip_height_m must start at >= 15 m and tower_height_m at >= 8 m")
        if self.hub_fraction[0] <= 0.5 or self.hub_fraction[1] >= 0.95:
            raise ValueError("hub_fraction must lie in (0.5, 0.95): the blades must clear the ground")
        return self


def load_randomize(path: str = "default") -> RandomizeConfig:
    """Load ``configs/randomize/<path>.yaml``."""
    return load_model(RandomizeConfig, path, kind="randomize")


def _u(rng: np.random.Generator, r: Range) -> float:
    return float(rng.uniform(r[0], r[1]))


def _grey(rng: np.random.Generator, r: Range, spread: float = 0.03) -> list[float]:
    g = _u(rng, r)
    return [float(np.clip(g + rng.uniform(-spread, spread), 0.0, 1.0)) for _ in range(3)]


def turbine_params(rng: np.random.Generator, tip_height_m: float, cfg: RandomizeConfig) -> dict:
    """Proportioned turbine dimensions for a Mercedes tip height (hub share, blade, tower, nacelle, chords)."""
    hub = tip_height_m * _u(rng, cfg.hub_fraction)
    L = tip_height_m - hub
    tower_top_r = float(np.clip(0.045 * L, 0.3, 4.0))
    nac_h = float(np.clip(0.12 * L, 1.0, 9.0))
    overhang = float(np.clip(0.2 * L, tower_top_r + 1.0, 19.0))
    return {
        "tower_height_m": hub - 0.5 * nac_h, "hub_height_m": hub, "blade_length_m": L,
        "tower_top_radius_m": tower_top_r, "tower_base_radius_m": float(np.clip(tower_top_r * 1.7, 0.4, 6.0)),
        "blade_root_chord_m": float(np.clip(0.085 * L, 0.3, 8.0)), "blade_tip_chord_m": float(np.clip(0.02 * L, 0.1, 3.0)),
        "hub_radius_m": float(np.clip(0.05 * L, 0.3, 4.5)), "nacelle_length_m": float(np.clip(0.33 * L, 2.0, 24.0)),
        "nacelle_width_m": float(np.clip(0.12 * L, 0.8, 9.0)), "nacelle_height_m": nac_h,
        "rotor_overhang_m": overhang,
    }


def tower_params(rng: np.random.Generator, height_m: float) -> dict:
    """Proportioned lattice tower: base and top widths, bracing, 1-3 cross-arms with insulators."""
    n_arms = int(rng.integers(1, 4))
    tops = np.sort(rng.uniform(0.64, 0.9, n_arms))[::-1]
    arms = [{"height_m": float(h * height_m), "half_length_m": float(height_m * rng.uniform(0.1, 0.2)),
             "insulator_length_m": float(min(0.065 * height_m, 0.6 * h * height_m - 2.0))} for h in tops]
    return {"height_m": height_m, "base_width_m": float(height_m * rng.uniform(0.16, 0.26)),
            "top_width_m": float(height_m * rng.uniform(0.04, 0.07)), "waist_fraction": float(rng.uniform(0.5, 0.7)),
            "bracing_panels": int(rng.integers(4, 12)), "bracing": str(rng.choice(["x", "k"])),
            "member_width_m": float(np.clip(height_m * 0.009, 0.1, 0.6)), "cross_arms": arms}


def _place(rng: np.random.Generator, radius_m: float, placed: list[tuple[float, float, float]],
           r_range: Range, bearing_deg: Range = (-180.0, 180.0), tries: int = 200) -> tuple[float, float] | None:
    """A random ground point at ``r_range`` from home, clear of ``placed`` (n, e, radius) discs and home."""
    for _ in range(tries):
        r = _u(rng, r_range)
        b = math.radians(_u(rng, bearing_deg))
        n, e = r * math.cos(b), r * math.sin(b)
        if math.hypot(n, e) < radius_m + 6.0:
            continue
        if all(math.hypot(n - pn, e - pe) >= radius_m + pr + 1.5 for pn, pe, pr in placed):
            return n, e
    return None


def sample_world(rng: np.random.Generator, cfg: RandomizeConfig | None = None, n_turbines: int | None = None,
                 n_towers: int | None = None, name: str = "random") -> World:
    """A valid random :class:`World`: targets at 60-600 m from home, distractors, light, colours, haze."""
    cfg = cfg or RandomizeConfig()
    if n_turbines is None and n_towers is None:
        n_turbines, n_towers = [(1, 0), (0, 1), (2, 0), (0, 2), (1, 1), (3, 0)][int(rng.integers(0, 6))]
    n_turbines, n_towers = n_turbines or 0, n_towers or 0
    placed: list[tuple[float, float, float]] = []
    turbines, towers = [], []
    far = (cfg.target_distance_m[0], cfg.target_distance_m[1])
    for i in range(n_turbines):
        p = turbine_params(rng, _u(rng, cfg.turbine_tip_height_m), cfg)
        turning = rng.random() < cfg.turning_share
        d = dict(name=f"wt{i + 1}", position_ned_m=[0.0, 0.0], **p, nacelle_yaw_deg=_u(rng, (0.0, 360.0)),
                 rotor_speed_rpm=_u(rng, cfg.rotor_speed_rpm) if turning else 0.0,
                 rotor_phase_deg=_u(rng, (0.0, 360.0)), color=_grey(rng, cfg.turbine_grey))
        rad = Turbine.model_validate(dict(d, position_ned_m=[1e3, 0.0])).footprint_radius_m()
        pos = _place(rng, rad, placed, far, (-60.0, 60.0))
        if pos is None:
            continue
        d["position_ned_m"] = list(pos)
        placed.append((*pos, rad))
        turbines.append(d)
    for i in range(n_towers):
        d = dict(name=f"et{i + 1}", position_ned_m=[0.0, 0.0], **tower_params(rng, _u(rng, cfg.tower_height_m)),
                 yaw_deg=_u(rng, (0.0, 180.0)), color=_grey(rng, cfg.tower_grey))
        rad = ElectricTower.model_validate(dict(d, position_ned_m=[1e3, 0.0])).footprint_radius_m()
        pos = _place(rng, rad, placed, far, (-60.0, 60.0))
        if pos is None:
            continue
        d["position_ned_m"] = list(pos)
        placed.append((*pos, rad))
        towers.append(d)
    trees, buildings = [], []
    for i in range(int(rng.integers(cfg.trees[0], cfg.trees[1] + 1))):
        h, cr = _u(rng, (5.0, 22.0)), _u(rng, (1.5, 5.0))
        pos = _place(rng, cr, placed, cfg.distractor_radius_m)
        if pos is not None:
            placed.append((*pos, cr))
            g = _u(rng, (0.22, 0.42))
            trees.append({"name": f"tree{i}", "position_ned_m": list(pos), "height_m": h, "crown_radius_m": cr,
                          "color": [g * _u(rng, (0.4, 0.7)), g, g * _u(rng, (0.3, 0.5))]})
    for i in range(int(rng.integers(cfg.buildings[0], cfg.buildings[1] + 1))):
        size = [_u(rng, (6.0, 30.0)), _u(rng, (5.0, 15.0)), _u(rng, (3.0, 10.0))]
        rad = 0.5 * math.hypot(size[0], size[1])
        pos = _place(rng, rad, placed, cfg.distractor_radius_m)
        if pos is not None:
            placed.append((*pos, rad))
            buildings.append({"name": f"bldg{i}", "position_ned_m": list(pos), "size_m": size,
                              "roof_height_m": _u(rng, (0.0, 5.0)), "yaw_deg": _u(rng, (0.0, 180.0)),
                              "color": _grey(rng, (0.5, 0.85), 0.08), "roof_color": _grey(rng, (0.2, 0.5), 0.1)})
    green = _u(rng, cfg.ground_green)
    zen_b = _u(rng, cfg.sky_zenith_blue)
    data = {
        "name": name, "seed": int(rng.integers(0, 2**31 - 1)),
        "home": {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_amsl_m": 488.0, "yaw_deg": 0.0},
        "turbines": turbines, "electric_towers": towers, "trees": trees, "buildings": buildings,
        "ground": {"color_a": [green * _u(rng, (0.55, 0.95)), green, green * _u(rng, (0.3, 0.6))],
                   "color_b": [_u(rng, (0.35, 0.6)), _u(rng, (0.33, 0.5)), _u(rng, (0.18, 0.32))],
                   "detail": _u(rng, (0.2, 0.8)), "texture_scale_m": _u(rng, (20.0, 80.0))},
        "sky": {"zenith": [zen_b * _u(rng, (0.25, 0.5)), zen_b * _u(rng, (0.5, 0.7)), zen_b],
                "horizon": [_u(rng, (0.7, 0.9)), _u(rng, (0.78, 0.92)), _u(rng, (0.85, 0.98))]},
        "light": {"sun_azimuth_deg": _u(rng, cfg.sun_azimuth_deg), "sun_elevation_deg": _u(rng, cfg.sun_elevation_deg),
                  "ambient": _u(rng, cfg.ambient), "diffuse": _u(rng, cfg.diffuse), "exposure": _u(rng, cfg.exposure)},
        "haze": {"density_per_m": _u(rng, cfg.haze_density_per_m)},
    }
    return World.model_validate(data)


def sample_pose(rng: np.random.Generator, world: World, target: Turbine | ElectricTower | None,
                cfg: RandomizeConfig | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """A camera pose ``(pos_ned_m, q_wxyz, t_s)``: at home's neighbourhood and a random height, looking towards
    ``target`` (yaw offset, pitch and roll within the configured ranges); ``target=None``: any heading."""
    cfg = cfg or RandomizeConfig()
    h = _u(rng, cfg.camera_height_m)
    pos = np.array([_u(rng, (-20.0, 20.0)), _u(rng, (-20.0, 20.0)), -h])
    if target is None:
        yaw = _u(rng, (-math.pi, math.pi))
        pitch = math.radians(_u(rng, cfg.camera_pitch_deg))
    else:
        n, e, _ = target.base_ned_m
        yaw = math.atan2(e - pos[1], n - pos[0]) + math.radians(_u(rng, cfg.camera_yaw_offset_deg))
        dist = math.hypot(n - pos[0], e - pos[1])
        mid = 0.5 * target.height_m
        pitch = math.atan2(mid - h, dist) + math.radians(_u(rng, cfg.camera_pitch_deg)) * 0.5
    roll = math.radians(_u(rng, cfg.camera_roll_deg))
    return pos, quat_from_euler(roll, pitch, yaw), _u(rng, (0.0, 600.0))


def camera_effects(rgb: np.ndarray, rng: np.random.Generator, cfg: RandomizeConfig | None = None) -> np.ndarray:
    """Gaussian blur (sigma in ``blur_sigma_px``) then Gaussian read noise (sigma in ``noise_sigma_dn``)."""
    cfg = cfg or RandomizeConfig()
    out = rgb
    blur = _u(rng, cfg.blur_sigma_px)
    if blur > 0.25:
        out = cv2.GaussianBlur(out, (0, 0), blur)
    sigma = _u(rng, cfg.noise_sigma_dn)
    if sigma > 0.0:
        noisy = out.astype(np.float32) + rng.normal(0.0, sigma, out.shape).astype(np.float32)
        out = np.clip(noisy + 0.5, 0, 255).astype(np.uint8)
    return out
