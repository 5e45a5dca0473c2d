"""Where a vehicle starts in a world: a point of the world's ground and a heading (several vehicles, one world).

A world file's ``home`` is the origin of the world's NED frame, where its objects stand. A vehicle spawned at
``(north_m, east_m)`` from it gets its own home there: the autopilot's EKF origin, its ``HOME_POSITION`` and its
``LOCAL_POSITION_NED`` are about that point, as on a real drone switched on where it stands. The simulator's truth
and renderer work in the world's frame, so the vehicle's position is carried over exactly (through ECEF; the two
tangent planes differ by 1.3 mm and 1e-5 rad at 130 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from configs.world import Home
from sitl.geo import NedFrame


@dataclass(frozen=True)
class Spawn:
    """A vehicle's start: metres north and east of the world's home, on its ground; heading in degrees (None: the
    world's ``home.yaw_deg``)."""

    north_m: float = 0.0
    east_m: float = 0.0
    yaw_deg: float | None = None

    def __post_init__(self) -> None:
        for name in ("north_m", "east_m"):
            v = getattr(self, name)
            if not abs(v) <= 10_000.0:
                raise ValueError(f"spawn {name} {v} m is not within 10 km of the world's home")
        if self.yaw_deg is not None and not -180.0 <= self.yaw_deg <= 360.0:
            raise ValueError(f"spawn yaw {self.yaw_deg} deg is not within -180..360")

    @property
    def moved(self) -> bool:
        return self.north_m != 0.0 or self.east_m != 0.0


def parse_spawn(text: str) -> Spawn:
    """``"N,E"`` or ``"N,E,YAW_DEG"`` (metres, degrees) -> :class:`Spawn`; ValueError with the reason otherwise."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (2, 3):
        raise ValueError(f"--spawn {text!r}: expected NORTH_M,EAST_M[,YAW_DEG]")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"--spawn {text!r}: not numbers") from None
    return Spawn(vals[0], vals[1], vals[2] if len(vals) == 3 else None)


def vehicle_home(world_home: Home, spawn: Spawn) -> Home:
    """The vehicle's home: the world's ground point at the spawn offset, at the world's ground altitude."""
    if not spawn.moved:
        return world_home if spawn.yaw_deg is None else world_home.model_copy(update={"yaw_deg": spawn.yaw_deg})
    lat, lon, _ = NedFrame(world_home.lat_deg, world_home.lon_deg, world_home.alt_amsl_m).ned_to_geodetic(
        np.array([spawn.north_m, spawn.east_m, 0.0]))
    return Home(lat_deg=lat, lon_deg=lon, alt_amsl_m=world_home.alt_amsl_m,
                yaw_deg=world_home.yaw_deg if spawn.yaw_deg is None else spawn.yaw_deg)


class WorldFrame:
    """Positions in a vehicle's NED (about its home) -> the world's NED (about the world's home), exactly."""

    def __init__(self, world_home: Home, home: Home) -> None:
        self._world = NedFrame(world_home.lat_deg, world_home.lon_deg, world_home.alt_amsl_m)
        self._vehicle = NedFrame(home.lat_deg, home.lon_deg, home.alt_amsl_m)
        self.identity = (world_home.lat_deg, world_home.lon_deg, world_home.alt_amsl_m) == \
            (home.lat_deg, home.lon_deg, home.alt_amsl_m)
        self.home_ned_m = self.position(np.zeros(3))  # the vehicle's home in the world's frame

    def position(self, pos_ned_m: np.ndarray) -> np.ndarray:
        p = np.asarray(pos_ned_m, dtype=float)
        return p.copy() if self.identity else self._world.ecef_to_ned(self._vehicle.ned_to_ecef(p))


__all__ = ["Spawn", "parse_spawn", "vehicle_home", "WorldFrame"]
