"""Dialect adapters: what differs between PX4 and ArduPilot Copter on the wire.

Mode names <-> PX4 main/sub modes or Copter mode numbers, DO_SET_MODE parameters, unset command parameters (NaN
for PX4, 0 for ArduPilot), takeoff semantics, force-arm magic, parameter encoding (PX4 bytewise, ArduPilot
cast), and the GUIDED setpoint rules (complete 3-axis vectors, thrust as climb rate unless ``GUID_OPTIONS``
bit 3, position targets one-shot, the rest expiring after ``GUID_TIMEOUT``).
"""

from __future__ import annotations

import math
import struct

from mavlink_bridge.errors import ModeError, SetpointError, UnsupportedAutopilot
from mavlink_bridge.setpoints import AttitudeTarget, PositionTarget, RatesTarget, Target

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

# MAV_PARAM_TYPE -> struct code of the integer held bytewise in the float (PX4)
_INT_TYPES = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}
MAV_PARAM_TYPE_REAL32 = 9

PX4_MAIN = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7,
            "RATTITUDE": 8}
PX4_AUTO_SUB = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6, "RTGS": 7,
                "FOLLOW_TARGET": 8, "PRECLAND": 9}
PX4_ALIASES = {"HOLD": "AUTO.LOITER", "LOITER": "AUTO.LOITER", "RTL": "AUTO.RTL", "RETURN": "AUTO.RTL",
               "LAND": "AUTO.LAND", "TAKEOFF": "AUTO.TAKEOFF", "MISSION": "AUTO.MISSION",
               "POSITION": "POSCTL", "ALTITUDE": "ALTCTL"}

COPTER_MODES = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
                "CIRCLE": 7, "LAND": 9, "DRIFT": 11, "SPORT": 13, "FLIP": 14, "AUTOTUNE": 15, "POSHOLD": 16,
                "BRAKE": 17, "THROW": 18, "AVOID_ADSB": 19, "GUIDED_NOGPS": 20, "SMART_RTL": 21,
                "FLOWHOLD": 22, "FOLLOW": 23, "ZIGZAG": 24, "SYSTEMID": 25, "AUTOROTATE": 26, "AUTO_RTL": 27,
                "TURTLE": 28}
COPTER_NAMES = {v: k for k, v in COPTER_MODES.items()}
COPTER_ALIASES = {"HOLD": "LOITER", "RETURN": "RTL", "OFFBOARD": "GUIDED"}


class Dialect:
    """Common interface; one subclass per autopilot. Stateless except for the ArduPilot GUIDED options."""

    name = "generic"
    autopilot_id = -1
    offboard_mode = ""
    offboard_needs_stream = False  # the offboard mode is accepted only while setpoints stream (PX4)
    hold_mode = ""
    return_mode = ""
    land_mode = ""
    no_arm_modes: tuple[str, ...] = ()
    force_arm_value = 21196.0
    force_disarm_value = 21196.0
    unset = math.nan  # value of an unused COMMAND_LONG parameter

    # --- modes
    def mode_name(self, custom_mode: int, base_mode: int) -> str:
        raise NotImplementedError

    def set_mode_params(self, name: str, armed: bool) -> list[float]:
        """The 7 parameters of MAV_CMD_DO_SET_MODE (176) for ``name``. Raises :class:`ModeError`."""
        raise NotImplementedError

    def canonical_mode(self, name: str) -> str:
        raise NotImplementedError

    def is_offboard(self, mode: str) -> bool:
        return mode == self.offboard_mode

    # --- commands
    def params(self, *given: float) -> list[float]:
        """Pad command parameters to 7 with this dialect's 'unset' value."""
        p = list(given) + [self.unset] * (7 - len(given))
        return [self.unset if (isinstance(v, float) and math.isnan(v)) else float(v) for v in p]

    # --- parameters
    def encode_param(self, value: float, mav_type: int) -> float:
        raise NotImplementedError

    def decode_param(self, raw: float, mav_type: int) -> float:
        raise NotImplementedError

    # --- setpoints
    def check_setpoint(self, t: Target) -> None:
        """Raise :class:`SetpointError` for a setpoint this autopilot would misread or reject silently."""

    def thrust_field(self, t: Target) -> float | None:
        """Value for SET_ATTITUDE_TARGET.thrust (None for position targets)."""
        if isinstance(t, AttitudeTarget):
            return t.thrust_norm
        if isinstance(t, RatesTarget):
            return t.thrust_norm
        return None

    def resend_period_s(self, t: Target) -> float | None:
        """How often the stream re-sends an unchanged target; None = every tick."""
        return None


class Px4Dialect(Dialect):
    name = "px4"
    autopilot_id = MAV_AUTOPILOT_PX4
    offboard_mode = "OFFBOARD"
    offboard_needs_stream = True
    hold_mode = "AUTO.LOITER"
    return_mode = "AUTO.RTL"
    land_mode = "AUTO.LAND"
    no_arm_modes = ("AUTO.MISSION", "AUTO.RTL", "AUTO.LAND")
    force_arm_value = 21196.0
    force_disarm_value = 21196.0
    unset = math.nan

    def mode_name(self, custom_mode: int, base_mode: int) -> str:
        if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return "UNKNOWN"
        main = (custom_mode >> 16) & 0xFF
        sub = (custom_mode >> 24) & 0xFF
        mains = {v: k for k, v in PX4_MAIN.items()}
        if main not in mains:
            return f"PX4_{main}_{sub}"
        if main == PX4_MAIN["AUTO"]:
            subs = {v: k for k, v in PX4_AUTO_SUB.items()}
            return f"AUTO.{subs.get(sub, str(sub))}"
        return mains[main]

    def canonical_mode(self, name: str) -> str:
        n = PX4_ALIASES.get(name.upper(), name.upper())
        if n.startswith("AUTO."):
            if n[5:] not in PX4_AUTO_SUB:
                raise ModeError(f"PX4 has no mode {name!r} (AUTO sub modes: {', '.join(PX4_AUTO_SUB)})")
        elif n not in PX4_MAIN or n == "AUTO":
            raise ModeError(f"PX4 has no mode {name!r} (modes: {', '.join(sorted(set(PX4_MAIN) - {'AUTO'}))}, "
                            f"AUTO.<{'|'.join(PX4_AUTO_SUB)}>, aliases {', '.join(PX4_ALIASES)})")
        return n

    def set_mode_params(self, name: str, armed: bool) -> list[float]:
        n = self.canonical_mode(name)
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        if n.startswith("AUTO."):
            main, sub = PX4_MAIN["AUTO"], PX4_AUTO_SUB[n[5:]]
        else:
            main, sub = PX4_MAIN[n], 0
        return [float(base), float(main), float(sub), 0.0, 0.0, 0.0, 0.0]

    @staticmethod
    def custom_mode(name: str) -> int:
        """HEARTBEAT custom_mode of a PX4 mode: ``(main << 16) | (sub << 24)``."""
        n = Px4Dialect().canonical_mode(name)
        if n.startswith("AUTO."):
            return (PX4_MAIN["AUTO"] << 16) | (PX4_AUTO_SUB[n[5:]] << 24)
        return PX4_MAIN[n] << 16

    def encode_param(self, value: float, mav_type: int) -> float:
        if mav_type in _INT_TYPES:  # bytewise: the integer's bytes in the float's place
            fmt = _INT_TYPES[mav_type]
            raw = struct.pack(fmt, int(value)).ljust(4, b"\0")
            return struct.unpack("<f", raw)[0]
        return float(value)

    def decode_param(self, raw: float, mav_type: int) -> float:
        if mav_type in _INT_TYPES:
            b = struct.pack("<f", raw)
            fmt = _INT_TYPES[mav_type]
            return float(struct.unpack(fmt, b[: struct.calcsize(fmt)])[0])
        return float(raw)

    def check_setpoint(self, t: Target) -> None:
        if isinstance(t, AttitudeTarget) and t.climb_norm is not None:
            raise SetpointError("PX4 SET_ATTITUDE_TARGET thrust is normalised thrust; climb_norm is ArduPilot's")


class ArduPilotDialect(Dialect):
    name = "ardupilot"
    autopilot_id = MAV_AUTOPILOT_ARDUPILOTMEGA
    offboard_mode = "GUIDED"
    hold_mode = "LOITER"
    return_mode = "RTL"
    land_mode = "LAND"
    no_arm_modes = ("AUTO", "RTL", "LAND")
    force_arm_value = 2989.0
    force_disarm_value = 21196.0
    unset = 0.0

    def __init__(self, guid_options: int = 0, guid_timeout_s: float = 3.0, position_resend_hz: float = 1.0) -> None:
        self.guid_options = int(guid_options)
        self.guid_timeout_s = float(guid_timeout_s)
        self.position_resend_hz = float(position_resend_hz)

    @property
    def thrust_is_thrust(self) -> bool:
        """GUID_OPTIONS bit 3 (value 8): SET_ATTITUDE_TARGET thrust is real thrust, not a climb rate."""
        return bool(self.guid_options & 8)

    def mode_name(self, custom_mode: int, base_mode: int) -> str:
        return COPTER_NAMES.get(int(custom_mode), f"COPTER_{custom_mode}")

    def canonical_mode(self, name: str) -> str:
        n = COPTER_ALIASES.get(name.upper(), name.upper())
        if n not in COPTER_MODES:
            raise ModeError(f"ArduPilot Copter has no mode {name!r} (modes: {', '.join(COPTER_MODES)})")
        return n

    def set_mode_params(self, name: str, armed: bool) -> list[float]:
        n = self.canonical_mode(name)
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        return [float(base), float(COPTER_MODES[n]), 0.0, 0.0, 0.0, 0.0, 0.0]

    def encode_param(self, value: float, mav_type: int) -> float:
        return float(value)  # numeric cast

    def decode_param(self, raw: float, mav_type: int) -> float:
        if mav_type in _INT_TYPES:
            return float(round(raw))
        return float(raw)

    def check_setpoint(self, t: Target) -> None:
        # vectors are complete by construction; these are the combinations GUIDED accepts
        if isinstance(t, PositionTarget) and t.acc_ned_mps2 is not None and t.vel_ned_mps is None:
            raise SetpointError("ArduPilot GUIDED refuses position + acceleration without velocity")
        if isinstance(t, AttitudeTarget):
            if t.thrust_norm is not None and not self.thrust_is_thrust:
                raise SetpointError(
                    "ArduPilot reads SET_ATTITUDE_TARGET thrust as a climb-rate demand (GUID_OPTIONS bit 3 clear): "
                    "give climb_norm (0.5 = hold altitude) or set GUID_OPTIONS |= 8"
                )
            if t.climb_norm is not None and self.thrust_is_thrust:
                raise SetpointError("GUID_OPTIONS bit 3 set: ArduPilot reads thrust as thrust; give thrust_norm")
        if isinstance(t, RatesTarget) and not self.thrust_is_thrust:
            raise SetpointError("ArduPilot rate targets with normalised thrust need GUID_OPTIONS bit 3 (value 8)")

    def thrust_field(self, t: Target) -> float | None:
        if isinstance(t, AttitudeTarget):
            return t.climb_norm if t.climb_norm is not None else t.thrust_norm
        return super().thrust_field(t)

    def resend_period_s(self, t: Target) -> float | None:
        if isinstance(t, PositionTarget) and t.vel_ned_mps is None and t.acc_ned_mps2 is None:
            return math.inf if self.position_resend_hz <= 0 else 1.0 / self.position_resend_hz  # one-shot
        return None  # velocity, acceleration, attitude, rates expire after GUID_TIMEOUT: every tick


def dialect_for(autopilot: int, position_resend_hz: float = 1.0) -> Dialect:
    """The dialect for HEARTBEAT.autopilot. Raises :class:`UnsupportedAutopilot` for anything but 12 and 3."""
    if autopilot == MAV_AUTOPILOT_PX4:
        return Px4Dialect()
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ArduPilotDialect(position_resend_hz=position_resend_hz)
    raise UnsupportedAutopilot(
        f"heartbeat names autopilot {autopilot}; this bridge speaks PX4 (MAV_AUTOPILOT_PX4 = 12) and "
        f"ArduPilot (MAV_AUTOPILOT_ARDUPILOTMEGA = 3) only"
    )
