"""mavlink_bridge: the companion's MAVLink 2 link to a PX4 or ArduPilot Copter autopilot.

Entry point: :class:`mavlink_bridge.vehicle.Vehicle`. Setpoints: :mod:`mavlink_bridge.setpoints`.
"""

from mavlink_bridge.errors import (BridgeError, CommandRefused, CommandTimeout, LinkError, ModeError, NotReady,
                                   ParamFailure, SetpointError, UnsupportedAutopilot)
from mavlink_bridge.readiness import Readiness
from mavlink_bridge.setpoints import AttitudeTarget, PositionTarget, RatesTarget, VelocityTarget
from mavlink_bridge.state import LandedState, VehicleState
from mavlink_bridge.vehicle import Vehicle

__all__ = [
    "AttitudeTarget", "BridgeError", "CommandRefused", "CommandTimeout", "LandedState", "LinkError", "ModeError",
    "NotReady", "ParamFailure", "PositionTarget", "RatesTarget", "Readiness", "SetpointError",
    "UnsupportedAutopilot", "Vehicle", "VehicleState", "VelocityTarget",
]
