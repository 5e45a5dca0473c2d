"""WGS84 geodetic <-> ECEF <-> local NED about an origin. Pure numpy, SI units, degrees only at the API edge.

Geodetic: latitude/longitude in degrees (geodetic, not geocentric), height above the WGS84 ellipsoid in metres
(this project treats it as AMSL: no geoid). ECEF: metres, Earth-centred Earth-fixed. NED: metres, north/east/down
about the origin, the tangent plane of the ellipsoid normal at the origin (exact, no flat-Earth approximation).
"""

from __future__ import annotations

import numpy as np

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
WGS84_EP2 = WGS84_E2 / (1.0 - WGS84_E2)
EARTH_RATE_RADPS = 7.292115e-5


def geodetic_to_ecef(lat_deg: float | np.ndarray, lon_deg: float | np.ndarray, alt_m: float | np.ndarray) -> np.ndarray:
    """Geodetic (deg, deg, m above ellipsoid) -> ECEF (..., 3) in metres."""
    lat = np.radians(lat_deg)
    lon = np.radians(lon_deg)
    s, c = np.sin(lat), np.cos(lat)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * s * s)
    h = np.asarray(alt_m, dtype=float)
    return np.stack([(n + h) * c * np.cos(lon), (n + h) * c * np.sin(lon), (n * (1.0 - WGS84_E2) + h) * s], axis=-1)


def ecef_to_geodetic(ecef_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ECEF (..., 3) metres -> (lat_deg, lon_deg, alt_m). Bowring's start then two Newton-style refinements.

    Accurate to well below 1 mm for points between -10 km and +100 km altitude.
    """
    e = np.asarray(ecef_m, dtype=float)
    x, y, z = e[..., 0], e[..., 1], e[..., 2]
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    theta = np.arctan2(z * WGS84_A_M, p * WGS84_B_M)
    lat = np.arctan2(z + WGS84_EP2 * WGS84_B_M * np.sin(theta) ** 3, p - WGS84_E2 * WGS84_A_M * np.cos(theta) ** 3)
    for _ in range(2):
        s = np.sin(lat)
        n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * s * s)
        h = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + h)))
    s, c = np.sin(lat), np.cos(lat)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * s * s)
    # height along the normal, well conditioned at all latitudes
    h = p * c + z * s - WGS84_A_M * np.sqrt(1.0 - WGS84_E2 * s * s)
    return np.degrees(lat), np.degrees(lon), h


def ecef_to_ned_rotation(lat_deg: float, lon_deg: float) -> np.ndarray:
    """3x3 rotation R such that ``v_ned = R @ v_ecef`` at the given geodetic position."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-sl * co, -sl * so, cl], [-so, co, 0.0], [-cl * co, -cl * so, -sl]])


class NedFrame:
    """Local NED about a geodetic origin: converts ECEF / geodetic points to NED metres and back."""

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        self.lat_deg, self.lon_deg, self.alt_m = float(lat_deg), float(lon_deg), float(alt_m)
        self.origin_ecef_m = geodetic_to_ecef(lat_deg, lon_deg, alt_m)
        self.R_ecef2ned = ecef_to_ned_rotation(lat_deg, lon_deg)

    def ecef_to_ned(self, ecef_m: np.ndarray) -> np.ndarray:
        return (np.asarray(ecef_m, dtype=float) - self.origin_ecef_m) @ self.R_ecef2ned.T

    def ned_to_ecef(self, ned_m: np.ndarray) -> np.ndarray:
        return np.asarray(ned_m, dtype=float) @ self.R_ecef2ned + self.origin_ecef_m

    def geodetic_to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        return self.ecef_to_ned(geodetic_to_ecef(lat_deg, lon_deg, alt_m))

    def ned_to_geodetic(self, ned_m: np.ndarray) -> tuple[float, float, float]:
        lat, lon, alt = ecef_to_geodetic(self.ned_to_ecef(ned_m))
        return float(lat), float(lon), float(alt)


def normal_gravity_mps2(lat_deg: float, alt_m: float) -> float:
    """WGS84 normal gravity (Somigliana, gravitation + centrifugal) with the free-air height term, m/s^2.

    About 9.8069 at 47.4 deg N, 488 m: what JSBSim's rotating WGS84 Earth gives a body at rest.
    """
    s2 = np.sin(np.radians(lat_deg)) ** 2
    g0 = 9.7803253359 * (1.0 + 0.00193185265241 * s2) / np.sqrt(1.0 - WGS84_E2 * s2)
    return float(g0 * (1.0 - 2.0 / WGS84_A_M * (1.0 + WGS84_F + 0.00344978600308 - 2.0 * WGS84_F * s2) * alt_m
                       + 3.0 / WGS84_A_M**2 * alt_m**2))


def radii_of_curvature_m(lat_deg: float) -> tuple[float, float]:
    """(meridian M, prime-vertical N) radii of curvature of WGS84 at a geodetic latitude, metres.

    A small north offset dn moves the latitude by dn / (M + h) rad; an east offset de the longitude by
    de / ((N + h) cos lat) rad.
    """
    s2 = np.sin(np.radians(lat_deg)) ** 2
    d = 1.0 - WGS84_E2 * s2
    return float(WGS84_A_M * (1.0 - WGS84_E2) / d**1.5), float(WGS84_A_M / np.sqrt(d))
