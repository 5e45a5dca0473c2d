"""The SITL's MAVLink 2 endpoint (docs/sitl_vehicle.md): UDP links, telemetry streams, commands, parameters."""

from sitl.mavlink.endpoint import MavlinkEndpoint
from sitl.mavlink.link import LinkSpec, parse_link_url
from sitl.mavlink.telemetry import VehicleSnapshot

__all__ = ["MavlinkEndpoint", "LinkSpec", "parse_link_url", "VehicleSnapshot"]
