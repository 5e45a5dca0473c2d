"""The autopilot personality interface: everything that differs between PX4 and ArduPilot on the wire.

The core (:mod:`sitl.autopilot.commander`, :mod:`sitl.autopilot.navigator`, the controllers and the MAVLink
endpoint) is dialect-free. A :class:`Personality` supplies:

- identity: ``HEARTBEAT.autopilot`` (MAV_AUTOPILOT), firmware version, AUTOPILOT_VERSION capabilities;
- modes: :class:`FlightMode` <-> ``custom_mode`` / ``base_mode``, DO_SET_MODE and SET_MODE decoding;
- command semantics: COMMAND_LONG / COMMAND_INT -> commander requests (arm magic numbers, takeoff altitude, ...);
- setpoint decoding: SET_POSITION_TARGET_LOCAL_NED / SET_ATTITUDE_TARGET -> typed setpoints, and in which modes
  they are accepted;
- parameters: the table file (``configs/autopilot/<name>.yaml``), the PARAM_VALUE float encoding (PX4 bytewise,
  ArduPilot numeric) and the mapping of its parameters onto :class:`CommanderSettings`;
- telemetry: the default stream rates per link profile (an ArduPilot personality would return none until asked).

To add a personality: subclass, implement the abstract methods, register it in :data:`PERSONALITIES`.
"""

from __future__ import annotations

import struct
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sitl.autopilot.commander import Commander, CommanderSettings, FlightMode, MavResult, Outcome
from sitl.autopilot.offboard import Decoded
from sitl.autopilot.params import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32, ParamStore
from sitl.autopilot.sticks import Sticks


@dataclass(frozen=True)
class CommandRequest:
    """A COMMAND_LONG or COMMAND_INT, reduced to numbers (COMMAND_INT x/y are the raw int32 values)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    is_int: bool = False
    frame: int = 0


# MAV_CMD numbers the personalities share
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_REPOSITION = 192
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
MAV_CMD_MISSION_START = 300
# MISSION_CURRENT.mission_state (MISSION_STATE) and .mission_mode
MISSION_STATE_NO_MISSION, MISSION_STATE_NOT_STARTED, MISSION_STATE_ACTIVE, MISSION_STATE_COMPLETE = 1, 2, 3, 5
MISSION_MODE_UNKNOWN, MISSION_MODE_IN_MISSION, MISSION_MODE_SUSPENDED = 0, 1, 2


@dataclass(frozen=True)
class MissionCurrent:
    """MISSION_CURRENT's fields: seq, total (items), mission_state (MISSION_STATE), mission_mode."""

    seq: int
    total: int
    state: int
    mode: int


def mission_state(total: int, in_mission: bool, complete: bool) -> int:
    """MISSION_STATE of a mission of ``total`` items: none, complete (last item flown), active (flown in the
    mission mode) or not started."""
    if not total:
        return MISSION_STATE_NO_MISSION
    if complete:
        return MISSION_STATE_COMPLETE
    return MISSION_STATE_ACTIVE if in_mission else MISSION_STATE_NOT_STARTED


def float_bits_of_int(value: int) -> float:
    """PX4 bytewise encoding: the int32's bytes reinterpreted as a float32 (PARAM_VALUE.param_value)."""
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def int_of_float_bits(value: float) -> int:
    """Inverse of :func:`float_bits_of_int`."""
    return struct.unpack("<i", struct.pack("<f", float(value)))[0]


class Personality(ABC):
    """How one autopilot flavour looks on MAVLink. Instances are stateless apart from their configuration."""

    name: str = ""
    #: MAV_AUTOPILOT of HEARTBEAT.autopilot
    autopilot_type: int = 0
    #: MAV_TYPE (2 = quadrotor)
    vehicle_type: int = 2
    #: parameter table under configs/autopilot/
    param_file: str = ""
    #: AUTOPILOT_VERSION.capabilities (MAV_PROTOCOL_CAPABILITY bits)
    capabilities: int = 0
    #: AUTOPILOT_VERSION.flight_sw_version (major<<24 | minor<<16 | patch<<8 | type)
    flight_sw_version: int = 0
    #: answer a read or write of an unknown parameter with PARAM_ERROR (MAV_PARAM_ERROR_DOES_NOT_EXIST), as PX4
    #: does; False: a STATUSTEXT only
    sends_param_error: bool = False
    #: the COMMAND_ACK.command a SET_MODE message is acknowledged with (PX4: 176, DO_SET_MODE); None: no ACK
    set_mode_ack_command: int | None = None
    #: boot timeline (simulator seconds after the first 3D fix): the origin and home are set after
    #: ``origin_delay_s``, the estimator's position is usable (LOCAL_POSITION_NED sent, GUIDED / OFFBOARD possible)
    #: after ``position_delay_s``; the texts are said at those moments
    origin_delay_s: float = 0.0
    position_delay_s: float = 0.0
    origin_set_text: str = ""
    gps_in_use_text: str = ""
    #: mission item 0 is home (ArduPilot): a download answers it with home, MISSION_CURRENT's total leaves it out
    mission_home_first: bool = False

    # --- modes --------------------------------------------------------------------------------------------
    @abstractmethod
    def custom_mode(self, mode: FlightMode) -> int:
        """HEARTBEAT.custom_mode of ``mode``."""

    @abstractmethod
    def base_mode(self, mode: FlightMode, armed: bool) -> int:
        """HEARTBEAT.base_mode flags."""

    @abstractmethod
    def mode_from_set_mode(self, base_mode: int, custom_mode: int) -> FlightMode | None:
        """SET_MODE message -> mode (None: not a mode of this personality)."""

    @abstractmethod
    def mode_from_do_set_mode(self, p1: float, p2: float, p3: float) -> FlightMode | None:
        """MAV_CMD_DO_SET_MODE params 1-3 -> mode (None: not a mode of this personality)."""

    def mode_name(self, mode: FlightMode) -> str:
        return mode.value

    # --- commands -----------------------------------------------------------------------------------------
    @abstractmethod
    def handle_command(self, cmd: CommandRequest, commander: Commander, t_s: float) -> Outcome | None:
        """Run a flight command on the commander. ``None``: not a flight command (the endpoint handles it or
        answers UNSUPPORTED)."""

    # --- setpoints ----------------------------------------------------------------------------------------
    @abstractmethod
    def decode_position_target_local_ned(self, msg: object, q_wxyz_now: np.ndarray) -> Decoded:
        """SET_POSITION_TARGET_LOCAL_NED message (pymavlink object) -> setpoint."""

    @abstractmethod
    def decode_attitude_target(self, msg: object) -> Decoded:
        """SET_ATTITUDE_TARGET message (pymavlink object) -> setpoint."""

    def decode_position_target_global_int(self, msg: object, q_wxyz_now: np.ndarray,
                                          home_lla: tuple[float, float, float]) -> Decoded:
        """SET_POSITION_TARGET_GLOBAL_INT message -> setpoint (default: unsupported)."""
        return Decoded(None, "SET_POSITION_TARGET_GLOBAL_INT unsupported")

    def decode_manual_control(self, msg: object, params: ParamStore) -> Sticks | None:
        """MANUAL_CONTROL message -> stick positions (None: this personality, or its parameters, ignore it;
        the default)."""
        return None

    def accepts_setpoints_in(self, mode: FlightMode) -> bool:
        """Whether external setpoints count at all in ``mode`` (PX4: any mode; ArduPilot: guided modes only)."""
        return True

    # --- parameters ---------------------------------------------------------------------------------------
    @abstractmethod
    def encode_param(self, value: float, mav_type: int) -> float:
        """Stored value -> PARAM_VALUE.param_value."""

    @abstractmethod
    def decode_param(self, wire: float, mav_type: int) -> float:
        """PARAM_SET.param_value (of the given type) -> value to store."""

    @abstractmethod
    def commander_settings(self, params: ParamStore) -> CommanderSettings:
        """The commander's SI settings from this personality's parameters."""

    # --- telemetry ----------------------------------------------------------------------------------------
    @abstractmethod
    def default_streams(self, profile: str) -> dict[str, float]:
        """Message name -> rate (Hz, simulator time) streamed without a request on a link of ``profile``
        (``"onboard"`` for the API/companion link, ``"normal"`` for a ground station)."""

    def mission_current(self, seq: int, n_items: int, in_mission: bool, complete: bool) -> MissionCurrent:
        """MISSION_CURRENT of the flight's current item ``seq`` in a list of ``n_items`` (PX4: the count as
        stored; mission_mode in-mission in AUTO.MISSION, suspended otherwise). ``complete``: the last item flown."""
        return MissionCurrent(seq, n_items, mission_state(n_items, in_mission, complete),
                              MISSION_MODE_IN_MISSION if in_mission else MISSION_MODE_SUSPENDED)

    def data_stream_messages(self, stream_id: int) -> tuple[str, ...]:
        """REQUEST_DATA_STREAM group -> message names (ArduPilot); PX4 ignores the message: none."""
        return ()

    # --- wiring -------------------------------------------------------------------------------------------
    def load_params(self) -> ParamStore:
        """The parameter store of this personality (default: its table file)."""
        return ParamStore.from_file(self.param_file)

    def attach(self, commander: Commander) -> None:
        """Called once with the simulation's commander (a personality may install its own semantics)."""


PERSONALITIES: dict[str, Callable[[], Personality]] = {}


def register(name: str, factory: Callable[[], Personality]) -> None:
    PERSONALITIES[name] = factory


def get_personality(name: str) -> Personality:
    """The personality called ``name`` (``px4``, ``ardupilot``; others once registered)."""
    if name == "px4" and "px4" not in PERSONALITIES:
        import sitl.autopilot.px4  # noqa: F401  (registers itself)
    if name == "ardupilot" and "ardupilot" not in PERSONALITIES:
        import sitl.autopilot.ardupilot  # noqa: F401  (registers itself)
    try:
        return PERSONALITIES[name]()
    except KeyError:
        raise ValueError(f"unknown autopilot personality {name!r}; available: {sorted(PERSONALITIES)}") from None


__all__ = [
    "CommandRequest", "MissionCurrent", "Personality", "PERSONALITIES", "register", "get_personality",
    "float_bits_of_int", "int_of_float_bits", "MavResult", "MAV_PARAM_TYPE_INT32", "MAV_PARAM_TYPE_REAL32",
]
