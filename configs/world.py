"""World files (``configs/worlds/*.yaml``): home, targets, appearance (design section 6).

This module holds the schema. Truth heights are computed from the geometry (never typed twice).
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from configs.loader import load_model


class Home(BaseModel):
    """Home: the local NED origin (geodetic WGS84) and the vehicle's initial heading."""

    model_config = ConfigDict(extra="forbid")

    lat_deg: float = Field(ge=-89.0, le=89.0)
    lon_deg: float = Field(ge=-180.0, le=180.0)
    alt_amsl_m: float = Field(0.0, ge=-400.0, le=8000.0, description="ground altitude at home")
    yaw_deg: float = Field(0.0, ge=-180.0, le=360.0, description="initial heading (0 = north)")


class World(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str
    seed: int = 0
    home: Home


def load_world(path: str) -> World:
    """Load ``configs/worlds/<path>.yaml`` (or a file path) and validate it."""
    return load_model(World, path, kind="worlds")
