"""Geofence geometry: the uploaded fence (PX4 ``navigator/geofence``) as polygons and circles on a tangent plane.

Pure: the fence items (mission type FENCE, x/y latitude/longitude in 1e-7 deg, param1 the vertex count of a
polygon or the radius of a circle in m) are projected once onto the local NED plane of a :class:`~sitl.geo.NedFrame`
(home); points are then checked in metres north/east of its origin. Straight edges on that plane: exact enough for
fences of a few km.

PX4's rule: a point is inside the fence when it lies inside at least one inclusion area (if there is any) and
outside every exclusion area. ArduPilot's (``AC_PolyFence_loader::breached``): inside every inclusion area, unless
FENCE_OPTIONS bit 1 asks for PX4's union. A fence without areas (empty, or a return point only) constrains
nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sitl.geo import NedFrame

# MAV_CMD of the fence items
FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION = 5000, 5001, 5002
FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION = 5003, 5004


class FenceItemLike(Protocol):
    command: int
    param1: float
    x: int
    y: int


@dataclass(frozen=True)
class FencePolygon:
    """A polygon, vertices (n, 2) in m north/east of the plane's origin, in order (either sense)."""

    vertices_ne_m: np.ndarray
    inclusion: bool

    def contains(self, north_m: float, east_m: float) -> bool:
        return point_in_polygon(north_m, east_m, self.vertices_ne_m)


@dataclass(frozen=True)
class FenceCircle:
    """A circle: centre in m north/east of the plane's origin, radius in m."""

    north_m: float
    east_m: float
    radius_m: float
    inclusion: bool

    def contains(self, north_m: float, east_m: float) -> bool:
        return math.hypot(north_m - self.north_m, east_m - self.east_m) <= self.radius_m


FenceArea = FencePolygon | FenceCircle


def point_in_polygon(north_m: float, east_m: float, vertices_ne_m: np.ndarray) -> bool:
    """Even-odd rule (a ray cast towards +east); convex or concave, any vertex order. Points on an edge may fall
    either side."""
    v = np.asarray(vertices_ne_m, float)
    n0, e0 = v[:, 0], v[:, 1]
    n1, e1 = np.roll(n0, -1), np.roll(e0, -1)
    straddles = (n0 > north_m) != (n1 > north_m)
    with np.errstate(divide="ignore", invalid="ignore"):
        e_cross = e0 + (north_m - n0) * (e1 - e0) / (n1 - n0)
    return bool(np.count_nonzero(straddles & (east_m < e_cross)) % 2)


@dataclass(frozen=True)
class Fence:
    """The uploaded fence's areas on one tangent plane."""

    areas: tuple[FenceArea, ...] = ()

    @property
    def empty(self) -> bool:
        return not self.areas

    def contains(self, north_m: float, east_m: float, inclusion_union: bool = True) -> bool:
        """Outside every exclusion area and inside at least one inclusion area, if any (PX4; ``inclusion_union``
        False: inside every inclusion area, ArduPilot's default)."""
        inclusions = [a.contains(north_m, east_m) for a in self.areas if a.inclusion]
        if any(a.contains(north_m, east_m) for a in self.areas if not a.inclusion):
            return False
        return not inclusions or (any(inclusions) if inclusion_union else all(inclusions))


def fence_from_items(items: list[FenceItemLike], frame: NedFrame) -> Fence:
    """The areas of a stored fence list (already validated: each polygon is ``param1`` consecutive vertices),
    projected onto ``frame``'s tangent plane. Return points constrain nothing and are skipped."""
    def ne(item: FenceItemLike) -> tuple[float, float]:
        p = frame.geodetic_to_ned(item.x * 1e-7, item.y * 1e-7, frame.alt_m)
        return float(p[0]), float(p[1])

    areas: list[FenceArea] = []
    i = 0
    while i < len(items):
        it = items[i]
        if it.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
            n = max(int(it.param1), 1)
            areas.append(FencePolygon(np.array([ne(v) for v in items[i:i + n]], float),
                                      it.command == FENCE_POLYGON_INCLUSION))
            i += n
            continue
        if it.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
            north, east = ne(it)
            areas.append(FenceCircle(north, east, float(it.param1), it.command == FENCE_CIRCLE_INCLUSION))
        i += 1
    return Fence(tuple(areas))


__all__ = ["Fence", "FenceCircle", "FencePolygon", "FenceItemLike", "fence_from_items", "point_in_polygon",
           "FENCE_RETURN_POINT", "FENCE_POLYGON_INCLUSION", "FENCE_POLYGON_EXCLUSION", "FENCE_CIRCLE_INCLUSION",
           "FENCE_CIRCLE_EXCLUSION"]
