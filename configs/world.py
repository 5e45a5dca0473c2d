"""World files (``configs/worlds/*.yaml``): home, targets, distractors, appearance.

Frames: world local NED about home (metres); the ground is the flat plane ``D = 0`` (home altitude). Objects
stand on the ground: ``position_ned_m`` is ``[N, E]`` or ``[N, E, 0]`` (a positive D is underground and refused).
Headings (``*_yaw_deg``) are clockwise from north, as NED yaw.

Truth heights are computed from the geometry as properties, never typed twice:

- wind turbine: ``tip_height_m = hub_height_m + blade_length_m`` (upper blade tip with the rotor at the
  'Mercedes' orientation, one blade straight up; the rotor plane is vertical);
- electric tower: ``top_height_m = height_m`` (the peak of the lattice).

Blade phase convention: the rotor angle is ``psi(t) = rotor_phase + omega * t`` (``t`` in seconds since boot),
``psi = 0`` puts blade 0 straight up ('Mercedes'); ``psi`` grows clockwise as seen from upwind (from in front of
the hub, the way real turbines turn for positive ``rotor_speed_rpm``); blade ``k`` is at ``psi + k*120 deg``.
The rotor is at a 'Mercedes' orientation whenever ``psi mod 120 deg == 0``.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from configs.loader import Strict, load_model

RGB = Annotated[list[float], Field(min_length=3, max_length=3)]

#: minimum horizontal clearance between the footprints of two objects (m)
MIN_GAP_M = 1.0
#: minimum clearance from home (where the vehicle stands) to any object's footprint (m)
HOME_CLEARANCE_M = 5.0


def _check_rgb(v: list[float]) -> list[float]:
    if any(not (0.0 <= c <= 1.0) for c in v):
        raise ValueError(f"colour components must lie in [0, 1], got {v}")
    return v




class Home(Strict):
    """Home: the local NED origin (geodetic WGS84) and the vehicle's initial heading."""

    lat_deg: float = Field(ge=-89.0, le=89.0)
    lon_deg: float = Field(ge=-180.0, le=180.0)
    alt_amsl_m: float = Field(0.0, ge=-400.0, le=8000.0, description="ground altitude at home")
    yaw_deg: float = Field(0.0, ge=-180.0, le=360.0, description="initial heading (0 = north)")


class _Grounded(Strict):
    """An object standing on the ground at ``position_ned_m`` = [N, E] or [N, E, 0]."""

    name: str = Field(min_length=1)
    position_ned_m: list[float] = Field(min_length=2, max_length=3)

    @field_validator("position_ned_m")
    @classmethod
    def _on_ground(cls, v: list[float]) -> list[float]:
        if len(v) == 3:
            if v[2] > 0.01:
                raise ValueError(f"D = {v[2]} m is underground (objects stand on the ground, D = 0)")
            if v[2] < -0.01:
                raise ValueError(f"D = {v[2]} m floats above the ground (objects stand on the ground, D = 0)")
        if any(abs(c) > 20000.0 for c in v[:2]):
            raise ValueError("N and E must lie within 20 km of home")
        return [float(v[0]), float(v[1]), 0.0]

    @property
    def base_ned_m(self) -> tuple[float, float, float]:
        """Foot of the object on the ground (NED, m)."""
        return (self.position_ned_m[0], self.position_ned_m[1], 0.0)

    def footprint_radius_m(self) -> float:  # pragma: no cover - overridden
        raise NotImplementedError


class Turbine(_Grounded):
    """A three-bladed horizontal-axis wind turbine: tapered tubular tower, nacelle, hub, tapered blades."""

    kind: Literal["wind_turbine"] = "wind_turbine"
    tower_height_m: float = Field(ge=10.0, le=200.0, description="top of the tubular tower above ground")
    tower_base_radius_m: float = Field(2.0, gt=0.2, le=6.0)
    tower_top_radius_m: float = Field(1.2, gt=0.1, le=5.0)
    hub_height_m: float = Field(ge=10.0, le=220.0, description="rotor axis above ground")
    blade_length_m: float = Field(ge=5.0, le=120.0, description="rotor radius: rotor centre to blade tip")
    blade_root_chord_m: float = Field(2.6, gt=0.1, le=8.0)
    blade_tip_chord_m: float = Field(0.6, gt=0.05, le=4.0)
    hub_radius_m: float = Field(1.4, gt=0.2, le=5.0)
    nacelle_length_m: float = Field(9.0, gt=1.0, le=25.0)
    nacelle_width_m: float = Field(3.2, gt=0.5, le=10.0)
    nacelle_height_m: float = Field(3.4, gt=0.5, le=10.0)
    rotor_overhang_m: float = Field(5.5, gt=0.5, le=20.0, description="tower axis to rotor plane, horizontal")
    nacelle_yaw_deg: float = Field(0.0, ge=-360.0, le=360.0, description="heading the hub faces (upwind)")
    rotor_speed_rpm: float = Field(0.0, ge=-40.0, le=40.0, description="0 = stationary; + = clockwise from upwind")
    rotor_phase_deg: float = Field(0.0, ge=-360.0, le=360.0, description="rotor angle at t = 0 (0 = Mercedes)")
    color: RGB = [0.86, 0.87, 0.88]

    check_color = field_validator("color")(_check_rgb)

    @model_validator(mode="after")
    def _geometry(self) -> "Turbine":
        if self.tower_top_radius_m > self.tower_base_radius_m:
            raise ValueError("tower_top_radius_m must not exceed tower_base_radius_m (the tower tapers upwards)")
        if not (self.tower_height_m < self.hub_height_m <= self.tower_height_m + self.nacelle_height_m):
            raise ValueError(
                "hub_height_m must lie above tower_height_m and within the nacelle "
                f"({self.tower_height_m} < hub_height_m <= {self.tower_height_m + self.nacelle_height_m})"
            )
        if self.blade_tip_chord_m > self.blade_root_chord_m:
            raise ValueError("blade_tip_chord_m must not exceed blade_root_chord_m (blades taper)")
        if self.hub_radius_m >= self.blade_length_m:
            raise ValueError("hub_radius_m must be smaller than blade_length_m")
        if self.lowest_tip_height_m < 2.0:
            raise ValueError(
                f"blade tips reach {self.lowest_tip_height_m:.2f} m above ground (underground or grazing); "
                "need hub_height_m - blade_length_m >= 2 m"
            )
        if self.rotor_overhang_m <= self.tower_top_radius_m + 0.3:
            raise ValueError("rotor_overhang_m must clear the tower top (> tower_top_radius_m + 0.3 m)")
        return self

    # --- truth, computed from the geometry ---
    @property
    def tip_height_m(self) -> float:
        """Truth height: upper blade tip at the 'Mercedes' orientation above ground (m)."""
        return self.hub_height_m + self.blade_length_m

    @property
    def lowest_tip_height_m(self) -> float:
        """Lowest height a blade tip sweeps (m)."""
        return self.hub_height_m - self.blade_length_m

    @property
    def omega_radps(self) -> float:
        """Rotor speed (rad/s), positive clockwise as seen from upwind."""
        return self.rotor_speed_rpm * 2.0 * math.pi / 60.0

    @property
    def axis_ned(self) -> tuple[float, float, float]:
        """Unit rotor axis pointing upwind (the way the hub faces), NED."""
        y = math.radians(self.nacelle_yaw_deg)
        return (math.cos(y), math.sin(y), 0.0)

    @property
    def hub_ned_m(self) -> tuple[float, float, float]:
        """Rotor centre (NED, m): tower axis + overhang along the rotor axis, at hub height."""
        n, e, _ = self.base_ned_m
        a = self.axis_ned
        return (n + self.rotor_overhang_m * a[0], e + self.rotor_overhang_m * a[1], -self.hub_height_m)

    @property
    def top_ned_m(self) -> tuple[float, float, float]:
        """Truth top point: the upper blade tip at the 'Mercedes' orientation (NED, m)."""
        h = self.hub_ned_m
        return (h[0], h[1], -self.tip_height_m)

    def rotor_angle_rad(self, t_s: float) -> float:
        """Rotor angle ``psi(t) = phase + omega*t`` (rad), not wrapped."""
        return math.radians(self.rotor_phase_deg) + self.omega_radps * t_s

    def footprint_radius_m(self) -> float:
        """Horizontal radius about the tower axis that the turbine may sweep (rotor at any nacelle yaw)."""
        return max(self.tower_base_radius_m, self.rotor_overhang_m + self.hub_radius_m,
                   math.hypot(self.rotor_overhang_m, self.blade_length_m), self.nacelle_length_m)

    @property
    def height_m(self) -> float:
        """Truth height of this target (m): the Mercedes tip height."""
        return self.tip_height_m


class CrossArm(Strict):
    """A horizontal cross-arm on an electric tower; conductors hang from insulators at both tips."""

    height_m: float = Field(gt=2.0, le=150.0, description="arm height above ground")
    half_length_m: float = Field(gt=0.5, le=20.0, description="tower axis to arm tip")
    insulator_length_m: float = Field(2.0, ge=0.0, le=8.0, description="insulator string hanging from the tip")


class ElectricTower(_Grounded):
    """A lattice electric (transmission) tower: four legs, cross bracing, cross-arms, insulators."""

    kind: Literal["electric_tower"] = "electric_tower"
    height_m: float = Field(ge=8.0, le=150.0, description="peak of the lattice above ground")
    base_width_m: float = Field(7.0, gt=0.5, le=30.0, description="leg spacing at the ground")
    top_width_m: float = Field(1.6, gt=0.2, le=10.0, description="leg spacing at the waist/top")
    waist_fraction: float = Field(0.62, gt=0.2, lt=0.95, description="height share where the taper ends")
    bracing_panels: int = Field(8, ge=1, le=40, description="panels of cross bracing up the tower")
    bracing: Literal["x", "k", "none"] = "x"
    member_width_m: float = Field(0.28, gt=0.02, le=1.5, description="leg/brace thickness")
    yaw_deg: float = Field(0.0, ge=-360.0, le=360.0, description="heading of the cross-arms' axis")
    cross_arms: list[CrossArm] = Field(default_factory=list, max_length=8)
    color: RGB = [0.55, 0.57, 0.58]

    check_color = field_validator("color")(_check_rgb)

    @model_validator(mode="after")
    def _geometry(self) -> "ElectricTower":
        if self.top_width_m > self.base_width_m:
            raise ValueError("top_width_m must not exceed base_width_m")
        for i, arm in enumerate(self.cross_arms):
            if arm.height_m >= self.height_m:
                raise ValueError(f"cross_arms[{i}].height_m = {arm.height_m} must lie below height_m = {self.height_m}")
            if arm.height_m - arm.insulator_length_m < 2.0:
                raise ValueError(f"cross_arms[{i}]: the insulator reaches below 2 m above ground")
        return self

    @property
    def top_height_m(self) -> float:
        """Truth height: the peak of the tower above ground (m)."""
        return self.height_m

    @property
    def top_ned_m(self) -> tuple[float, float, float]:
        """Truth top point (NED, m)."""
        n, e, _ = self.base_ned_m
        return (n, e, -self.height_m)

    def attachment_points_ned_m(self) -> list[tuple[float, float, float]]:
        """Conductor attachment points (bottom of each insulator), arm by arm, left tip then right tip (NED, m)."""
        n, e, _ = self.base_ned_m
        y = math.radians(self.yaw_deg)
        ax = (math.cos(y), math.sin(y))
        pts = []
        for arm in self.cross_arms:
            for s in (-1.0, 1.0):
                pts.append((n + s * arm.half_length_m * ax[0], e + s * arm.half_length_m * ax[1],
                            -(arm.height_m - arm.insulator_length_m)))
        return pts

    def footprint_radius_m(self) -> float:
        arms = max((a.half_length_m for a in self.cross_arms), default=0.0)
        return max(self.base_width_m / math.sqrt(2.0), arms)


class ConductorSpan(Strict):
    """Conductors strung between consecutive towers of ``towers`` (every attachment point, catenaries)."""

    towers: list[str] = Field(min_length=2)
    sag_m: float = Field(4.0, gt=0.0, le=60.0, description="mid-span sag below the chord")
    diameter_m: float = Field(0.06, gt=0.005, le=0.5)
    color: RGB = [0.25, 0.25, 0.27]

    check_color = field_validator("color")(_check_rgb)


class Tree(_Grounded):
    """A distractor tree: trunk and a conical crown."""

    kind: Literal["tree"] = "tree"
    height_m: float = Field(10.0, gt=1.0, le=50.0)
    crown_radius_m: float = Field(2.5, gt=0.3, le=15.0)
    color: RGB = [0.17, 0.33, 0.14]

    check_color = field_validator("color")(_check_rgb)

    def footprint_radius_m(self) -> float:
        return self.crown_radius_m


class Building(_Grounded):
    """A distractor building: a box with a pitched roof."""

    kind: Literal["building"] = "building"
    size_m: list[float] = Field([12.0, 8.0, 6.0], min_length=3, max_length=3, description="length, width, wall height")
    roof_height_m: float = Field(3.0, ge=0.0, le=20.0)
    yaw_deg: float = Field(0.0, ge=-360.0, le=360.0)
    color: RGB = [0.72, 0.66, 0.58]
    roof_color: RGB = [0.52, 0.22, 0.18]

    check_color = field_validator("color", "roof_color")(_check_rgb)

    @field_validator("size_m")
    @classmethod
    def _size(cls, v: list[float]) -> list[float]:
        if any(not (0.5 <= s <= 200.0) for s in v):
            raise ValueError("each size must lie in [0.5, 200] m")
        return v

    @property
    def height_m(self) -> float:
        return self.size_m[2] + self.roof_height_m

    def footprint_radius_m(self) -> float:
        return 0.5 * math.hypot(self.size_m[0], self.size_m[1])


class Marker(Strict):
    """A small calibration cube at a known 3D point (may float; for tests and camera checks)."""

    name: str = Field(min_length=1)
    position_ned_m: list[float] = Field(min_length=3, max_length=3)
    size_m: float = Field(0.5, gt=0.01, le=10.0, description="cube edge")
    color: RGB = [1.0, 0.1, 0.1]

    check_color = field_validator("color")(_check_rgb)

    @model_validator(mode="after")
    def _above_ground(self) -> "Marker":
        if self.position_ned_m[2] + self.size_m / 2.0 > 0.0:
            raise ValueError("the marker reaches underground (needs D + size_m/2 <= 0)")
        return self


class Ground(Strict):
    """Flat textured ground (procedural, tileable, mip-mapped)."""

    size_m: float = Field(6000.0, ge=100.0, le=50000.0, description="side of the square ground plane")
    texture_scale_m: float = Field(40.0, gt=1.0, le=1000.0, description="metres per texture repeat")
    color_a: RGB = [0.30, 0.42, 0.18]
    color_b: RGB = [0.45, 0.44, 0.26]
    detail: float = Field(0.5, ge=0.0, le=1.0, description="contrast of the texture")

    check_color = field_validator("color_a", "color_b")(_check_rgb)


class Sky(Strict):
    """Sky gradient from the horizon to the zenith, with a glow around the sun."""

    zenith: RGB = [0.30, 0.50, 0.85]
    horizon: RGB = [0.78, 0.85, 0.93]

    check_color = field_validator("zenith", "horizon")(_check_rgb)


class Light(Strict):
    """Sun (directional) light: Lambert shading ``ambient + diffuse * max(n . s, 0)``."""

    sun_azimuth_deg: float = Field(200.0, ge=-360.0, le=360.0, description="heading towards the sun")
    sun_elevation_deg: float = Field(45.0, ge=1.0, le=90.0)
    ambient: float = Field(0.40, ge=0.0, le=1.5)
    diffuse: float = Field(0.65, ge=0.0, le=2.0)
    exposure: float = Field(1.0, gt=0.05, le=4.0, description="camera exposure gain")


class Haze(Strict):
    """Optional exponential haze: ``c = mix(c, haze, 1 - exp(-density * distance))``."""

    density_per_m: float = Field(0.0, ge=0.0, le=0.05)
    color: RGB | None = Field(None, description="haze colour; default: the sky's horizon colour")

    @field_validator("color")
    @classmethod
    def _c(cls, v: list[float] | None) -> list[float] | None:
        return None if v is None else _check_rgb(v)


class World(Strict):
    """A world file: home, targets (turbines, electric towers), conductors, distractors, appearance."""

    name: str
    seed: int = 0
    home: Home
    turbines: list[Turbine] = Field(default_factory=list)
    electric_towers: list[ElectricTower] = Field(default_factory=list)
    conductors: list[ConductorSpan] = Field(default_factory=list)
    trees: list[Tree] = Field(default_factory=list)
    buildings: list[Building] = Field(default_factory=list)
    markers: list[Marker] = Field(default_factory=list)
    ground: Ground = Field(default_factory=Ground)
    sky: Sky = Field(default_factory=Sky)
    light: Light = Field(default_factory=Light)
    haze: Haze = Field(default_factory=Haze)

    @model_validator(mode="after")
    def _layout(self) -> "World":
        groups = (("turbines", self.turbines), ("electric_towers", self.electric_towers),
                  ("trees", self.trees), ("buildings", self.buildings))
        objs: list[tuple[str, _Grounded]] = [(f"{g}[{i}]", o) for g, lst in groups for i, o in enumerate(lst)]
        names: dict[str, str] = {}
        for key, o in objs + [(f"markers[{i}]", m) for i, m in enumerate(self.markers)]:
            if o.name in names:
                raise ValueError(f"{key}.name {o.name!r} is already used by {names[o.name]}")
            names[o.name] = key
        for i, (ka, a) in enumerate(objs):
            ra = a.footprint_radius_m()
            d_home = math.hypot(a.position_ned_m[0], a.position_ned_m[1])
            if d_home < ra + HOME_CLEARANCE_M:
                raise ValueError(f"{ka} ({a.name}) stands {d_home:.1f} m from home, inside its footprint "
                                 f"{ra:.1f} m + {HOME_CLEARANCE_M} m clearance")
            for kb, b in objs[i + 1:]:
                d = math.hypot(a.position_ned_m[0] - b.position_ned_m[0], a.position_ned_m[1] - b.position_ned_m[1])
                lim = ra + b.footprint_radius_m() + MIN_GAP_M
                if d < lim:
                    raise ValueError(f"{ka} ({a.name}) and {kb} ({b.name}) overlap: {d:.1f} m apart, "
                                     f"need at least {lim:.1f} m")
        towers = {t.name: t for t in self.electric_towers}
        for i, span in enumerate(self.conductors):
            for name in span.towers:
                if name not in towers:
                    raise ValueError(f"conductors[{i}].towers: no electric tower named {name!r}")
            counts = {len(towers[n].cross_arms) for n in span.towers}
            if len(counts) != 1 or 0 in counts:
                raise ValueError(f"conductors[{i}].towers: all towers need the same, non-zero number of cross_arms")
            for a_name, b_name in zip(span.towers[:-1], span.towers[1:]):
                for pa, pb in zip(towers[a_name].attachment_points_ned_m(), towers[b_name].attachment_points_ned_m()):
                    low = min(-pa[2], -pb[2]) - span.sag_m
                    if low < 2.0:
                        raise ValueError(f"conductors[{i}].sag_m: the conductor between {a_name} and {b_name} "
                                         f"sags to {low:.1f} m above ground (needs >= 2 m)")
        return self

    @property
    def targets(self) -> list[Turbine | ElectricTower]:
        """Measurable targets in instance-id order: turbines, then electric towers."""
        return [*self.turbines, *self.electric_towers]


def load_world(path: str) -> World:
    """Load ``configs/worlds/<path>.yaml`` (or a file path) and validate it."""
    return load_model(World, path, kind="worlds")
