"""The MAVLink mission microservice (https://mavlink.io/en/services/mission.html) as PX4 answers it: a typed store
of the mission, fence and rally lists and a pure protocol state machine, no sockets.

The endpoint turns received MISSION_* messages into calls on :class:`MissionProtocol` and sends what they return
(:data:`Out` values). Time is the caller's clock in seconds (the endpoint passes wall time, which is what the
partner's own timeouts run on); nothing here reads a clock.

- Upload: MISSION_COUNT -> MISSION_REQUEST_INT for seq 0..n-1 (MISSION_REQUEST once the partner has sent a
  legacy MISSION_ITEM), a re-request after :attr:`MissionProtocol.retry_s` without the item, at most
  :attr:`MissionProtocol.max_retries` times, then the upload is cancelled. An item out of sequence gets the
  expected one re-requested. The last item validated, MISSION_ACK ACCEPTED, and only then the new list replaces
  the old one; any refusal (MISSION_ACK with the MAV_MISSION_RESULT, plus a STATUSTEXT), a cancel by the partner
  or a timeout keeps the previous list. A second partner's MISSION_COUNT during an upload: MAV_MISSION_DENIED.
  A count of 0 clears the list (as PX4).
- Download: MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT / MISSION_REQUEST for any stored seq ->
  MISSION_ITEM_INT / MISSION_ITEM; the partner drives it (its MISSION_ACK ends it, nothing to time out here).
- MISSION_CLEAR_ALL (one type or MAV_MISSION_TYPE_ALL) -> MISSION_ACK; MISSION_SET_CURRENT -> MISSION_CURRENT. The
  current item itself is the flight's (the commander's ``mission_seq``); the protocol only checks the range.
- ``home_first`` (ArduPilot): item 0 of the mission list is home. Uploaded item 0 is validated and stored like any
  item (the flight starts at item 1), and a download answers item 0 with home (:func:`home_item`, from
  :attr:`MissionProtocol.home_lla`) once home is known, as ArduPilot's ``AP_Mission`` reads command 0.

Item coordinates are kept as MISSION_ITEM_INT carries them: x/y latitude/longitude in 1e-7 deg for the global
frames, z in m (AMSL in MAV_FRAME_GLOBAL(_INT), above home in MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT)).
"""

from __future__ import annotations

from collections.abc import Callable

import math
from collections.abc import Hashable
from dataclasses import dataclass, field

from sitl.autopilot.commander import SEV_CRITICAL, SEV_INFO
from sitl.autopilot.geofence import (
    FENCE_CIRCLE_EXCLUSION,
    FENCE_CIRCLE_INCLUSION,
    FENCE_POLYGON_EXCLUSION,
    FENCE_POLYGON_INCLUSION,
    FENCE_RETURN_POINT,
)
from sitl.autopilot.mission_flight import (
    DO_CHANGE_SPEED,
    INT32_MAX,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
)

# MAV_MISSION_TYPE
MISSION, FENCE, RALLY, ALL_TYPES = 0, 1, 2, 255
TYPE_NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}

# MAV_MISSION_RESULT
ACCEPTED, ERROR, UNSUPPORTED_FRAME, UNSUPPORTED, NO_SPACE, INVALID = 0, 1, 2, 3, 4, 5
INVALID_PARAM1, INVALID_PARAM2, INVALID_PARAM5_X, INVALID_PARAM6_Y, INVALID_PARAM7 = 6, 7, 10, 11, 12
INVALID_SEQUENCE, DENIED, OPERATION_CANCELLED = 13, 14, 15

# MAV_FRAME
FRAME_GLOBAL, FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT = 0, 2, 3, 5, 6
GLOBAL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT})

# MAV_CMD of the items stored (the mission's: sitl.autopilot.mission_flight; the fence's: sitl.autopilot.geofence)
RALLY_POINT = 5100
#: commands with a position (x/y/z), per mission type
POSITIONED = {
    MISSION: frozenset({NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF}),
    FENCE: frozenset({FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION, FENCE_CIRCLE_INCLUSION,
                      FENCE_CIRCLE_EXCLUSION}),
    RALLY: frozenset({RALLY_POINT}),
}
#: commands without a position (any global frame or MAV_FRAME_MISSION)
UNPOSITIONED = {MISSION: frozenset({NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED}), FENCE: frozenset(), RALLY: frozenset()}
#: takeoff and land may leave the position unset (0/0 or INT32_MAX): "where the vehicle is"
POSITION_OPTIONAL = frozenset({NAV_TAKEOFF, NAV_LAND})
DEFAULT_MAX_ITEMS = {MISSION: 500, FENCE: 64, RALLY: 16}

Partner = Hashable  # who a message came from / goes to (the endpoint uses (link index, sysid, compid))


@dataclass(frozen=True)
class MissionItem:
    """One stored item, as MISSION_ITEM_INT carries it (x/y: 1e-7 deg in the global frames, the raw int32
    otherwise; z in m; params in the command's units)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MISSION

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7


def item_from_float(seq: int, frame: int, command: int, current: int, autocontinue: int, p1: float, p2: float,
                    p3: float, p4: float, x: float, y: float, z: float, mission_type: int = MISSION) -> MissionItem:
    """A legacy MISSION_ITEM (x/y in deg for the global frames) as a stored item; a non-finite x/y becomes
    INT32_MAX (unset)."""
    def to_int(v: float) -> int:
        if not math.isfinite(v):
            return INT32_MAX
        v = v * 1e7 if frame in GLOBAL_FRAMES else v
        return int(max(-2**31, min(INT32_MAX, round(v))))
    return MissionItem(seq, frame, command, current, autocontinue, p1, p2, p3, p4, to_int(x), to_int(y), z,
                       mission_type)


def float_xy(item: MissionItem) -> tuple[float, float]:
    """x/y for a legacy MISSION_ITEM: degrees in the global frames, NaN where unset."""
    def to_float(v: int) -> float:
        if v == INT32_MAX:
            return math.nan
        return v * 1e-7 if item.frame in GLOBAL_FRAMES else float(v)
    return to_float(item.x), to_float(item.y)


def home_item(home_lla: tuple[float, float, float]) -> MissionItem:
    """Home as ArduPilot downloads mission item 0: NAV_WAYPOINT in MAV_FRAME_GLOBAL (altitude AMSL, m)."""
    lat, lon, alt = home_lla
    return MissionItem(0, FRAME_GLOBAL, NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7),
                       float(alt))


@dataclass
class MissionStore:
    """The three lists (mission, fence, rally)."""

    lists: dict[int, list[MissionItem]] = field(default_factory=lambda: {MISSION: [], FENCE: [], RALLY: []})

    def items(self, mission_type: int) -> list[MissionItem]:
        return self.lists[mission_type]

    def replace(self, mission_type: int, items: list[MissionItem]) -> None:
        self.lists[mission_type] = list(items)

    def clear(self, mission_type: int) -> None:
        for t in (MISSION, FENCE, RALLY) if mission_type == ALL_TYPES else (mission_type,):
            self.replace(t, [])


# --- what the protocol sends ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class SendCount:
    partner: Partner
    count: int
    mission_type: int


@dataclass(frozen=True)
class SendRequest:
    """MISSION_REQUEST_INT (``as_int``) or MISSION_REQUEST."""

    partner: Partner
    seq: int
    mission_type: int
    as_int: bool


@dataclass(frozen=True)
class SendItem:
    """MISSION_ITEM_INT (``as_int``) or MISSION_ITEM."""

    partner: Partner
    item: MissionItem
    as_int: bool


@dataclass(frozen=True)
class SendAck:
    partner: Partner
    result: int
    mission_type: int


@dataclass(frozen=True)
class SendCurrent:
    """MISSION_CURRENT to every link (its fields are the flight's: the endpoint fills them in)."""


@dataclass(frozen=True)
class SayText:
    """STATUSTEXT to every link."""

    severity: int
    text: str


Out = SendCount | SendRequest | SendItem | SendAck | SendCurrent | SayText


@dataclass
class _Upload:
    partner: Partner
    mission_type: int
    count: int
    as_int: bool = True
    items: list[MissionItem] = field(default_factory=list)
    deadline_s: float = 0.0
    retries: int = 0


def validate_item(item: MissionItem, mission_type: int) -> tuple[int, str]:
    """(MAV_MISSION_RESULT, reason) of one item of a list of ``mission_type``; ACCEPTED and "" if it may be
    stored."""
    cmd = item.command
    if item.mission_type != mission_type:
        return ERROR, f"item {item.seq} is of type {item.mission_type}, not {mission_type}"
    positioned = cmd in POSITIONED[mission_type]
    if not positioned and cmd not in UNPOSITIONED[mission_type]:
        return UNSUPPORTED, f"command {cmd} unsupported in a {TYPE_NAMES[mission_type]} list"
    if positioned and item.frame not in GLOBAL_FRAMES:
        return UNSUPPORTED_FRAME, f"frame {item.frame} unsupported for command {cmd}"
    if not positioned and item.frame not in GLOBAL_FRAMES | {FRAME_MISSION}:
        return UNSUPPORTED_FRAME, f"frame {item.frame} unsupported for command {cmd}"
    if positioned:
        unset = (item.x == 0 and item.y == 0) or item.x == INT32_MAX or item.y == INT32_MAX
        if not (unset and cmd in POSITION_OPTIONAL):
            if not -900_000_000 <= item.x <= 900_000_000:
                return INVALID_PARAM5_X, f"latitude {item.x * 1e-7:g} out of range"
            if not -1_800_000_000 <= item.y <= 1_800_000_000:
                return INVALID_PARAM6_Y, f"longitude {item.y * 1e-7:g} out of range"
        if not math.isfinite(item.z) and cmd not in POSITION_OPTIONAL:
            return INVALID_PARAM7, f"altitude {item.z!r} not finite"

    def nonneg_or_nan(v: float) -> bool:
        return math.isnan(v) or (math.isfinite(v) and v >= 0.0)
    if cmd == NAV_WAYPOINT:
        if not nonneg_or_nan(item.param1):
            return INVALID_PARAM1, f"hold time {item.param1!r} s invalid"
        if not nonneg_or_nan(item.param2):
            return INVALID_PARAM2, f"acceptance radius {item.param2!r} m invalid"
    elif cmd == NAV_LOITER_TIME:
        if not (math.isfinite(item.param1) and item.param1 >= 0.0):
            return INVALID_PARAM1, f"loiter time {item.param1!r} s invalid"
    elif cmd == DO_CHANGE_SPEED:
        if not (math.isfinite(item.param2) and (item.param2 >= 0.0 or item.param2 in (-1.0, -2.0))):
            return INVALID_PARAM2, f"speed {item.param2!r} m/s invalid"
    elif cmd in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
        if not (math.isfinite(item.param1) and item.param1 >= 3.0 and item.param1 == int(item.param1)):
            return INVALID_PARAM1, f"polygon vertex count {item.param1!r} invalid"
    elif cmd in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
        if not (math.isfinite(item.param1) and item.param1 > 0.0):
            return INVALID_PARAM1, f"circle radius {item.param1!r} m invalid"
    return ACCEPTED, ""


def validate_polygons(items: list[MissionItem]) -> tuple[int, str]:
    """Every fence polygon is ``param1`` consecutive vertices of one command with the same ``param1``."""
    i = 0
    while i < len(items):
        it = items[i]
        if it.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
            n = int(it.param1)
            group = items[i:i + n]
            if len(group) != n or any(g.command != it.command or g.param1 != it.param1 for g in group):
                return INVALID, f"polygon at item {i}: {n} vertices announced, not {n} in a row"
            i += n
        else:
            i += 1
    return ACCEPTED, ""


class MissionProtocol:
    """The mission microservice's state: one upload at a time (any mission type), downloads answered on demand.

    ``max_items``: the most items each type may hold (a larger MISSION_COUNT: MAV_MISSION_NO_SPACE).
    ``home_first``: ArduPilot's numbering, item 0 of the mission is home (see the module docstring).
    """

    def __init__(self, store: MissionStore | None = None, max_items: dict[int, int] | None = None,
                 retry_s: float = 0.5, max_retries: int = 5, home_first: bool = False) -> None:
        self.store = store if store is not None else MissionStore()
        self.home_first = bool(home_first)
        #: home (lat deg, lon deg, alt AMSL m) once known: item 0 of a download when ``home_first``
        self.home_lla: tuple[float, float, float] | None = None
        #: why a complete fence upload cannot be taken now (the vehicle is outside it), or None: set by the caller
        self.fence_check: Callable[[list[MissionItem]], str | None] | None = None
        self.max_items = dict(DEFAULT_MAX_ITEMS if max_items is None else max_items)
        self.retry_s = float(retry_s)
        self.max_retries = int(max_retries)
        self._upload: _Upload | None = None

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    def deadline_s(self) -> float:
        """When :meth:`tick` has something to do (inf: nothing pending)."""
        return self._upload.deadline_s if self._upload is not None else math.inf

    # --- upload -------------------------------------------------------------------------------------------
    def on_count(self, partner: Partner, count: int, mission_type: int, now_s: float) -> list[Out]:
        """MISSION_COUNT: start an upload of ``count`` items of ``mission_type``."""
        if mission_type not in TYPE_NAMES:
            return self._refuse(partner, UNSUPPORTED, mission_type, f"mission type {mission_type} unsupported")
        up = self._upload
        if up is not None and up.partner != partner:
            return self._refuse(partner, DENIED, mission_type, "upload denied: another transfer in progress")
        self._upload = None  # the same partner starting again restarts its upload
        if count > self.max_items[mission_type]:
            return self._refuse(partner, NO_SPACE, mission_type,
                                f"{TYPE_NAMES[mission_type]}: {count} items, at most {self.max_items[mission_type]}")
        if count <= 0:
            self.store.replace(mission_type, [])
            out: list[Out] = [SendAck(partner, ACCEPTED, mission_type)]
            return out + ([SendCurrent()] if mission_type == MISSION else [])
        self._upload = _Upload(partner, mission_type, int(count), deadline_s=now_s + self.retry_s)
        return [SendRequest(partner, 0, mission_type, True)]

    def on_item(self, partner: Partner, item: MissionItem, as_int: bool, now_s: float) -> list[Out]:
        """MISSION_ITEM_INT (``as_int``) or a legacy MISSION_ITEM already converted by :func:`item_from_float`."""
        up = self._upload
        if up is None or up.partner != partner:
            return []  # not uploading (a late duplicate): PX4 ignores it too
        if not as_int:
            up.as_int = False  # answer a legacy partner in its own language from now on
        expected = len(up.items)
        if item.seq < expected:
            return []  # a duplicate of an item already stored
        if item.seq > expected:
            up.deadline_s = now_s + self.retry_s
            return [SendRequest(partner, expected, up.mission_type, up.as_int)]
        result, why = validate_item(item, up.mission_type)
        if result != ACCEPTED:
            return self._fail(result, f"{TYPE_NAMES[up.mission_type]} item {item.seq}: {why}")
        up.items.append(item)
        up.retries = 0
        if len(up.items) < up.count:
            up.deadline_s = now_s + self.retry_s
            return [SendRequest(partner, len(up.items), up.mission_type, up.as_int)]
        if up.mission_type == FENCE:
            result, why = validate_polygons(up.items)
            if result != ACCEPTED:
                return self._fail(result, f"fence: {why}")
            why = self.fence_check(up.items) if self.fence_check is not None else None
            if why is not None:  # taken, it would breach at once: refused, the fence in force kept
                return self._fail(ERROR, f"fence refused: {why}")
        self._upload = None
        self.store.replace(up.mission_type, up.items)
        out: list[Out] = [SendAck(partner, ACCEPTED, up.mission_type),
                          SayText(SEV_INFO, f"{TYPE_NAMES[up.mission_type]} uploaded: {up.count} items")]
        return out + ([SendCurrent()] if up.mission_type == MISSION else [])

    def tick(self, now_s: float) -> list[Out]:
        """Re-request the item awaited if its deadline has passed; cancel the upload after ``max_retries``."""
        up = self._upload
        if up is None or now_s < up.deadline_s:
            return []
        if up.retries >= self.max_retries:
            return self._fail(OPERATION_CANCELLED, f"{TYPE_NAMES[up.mission_type]} upload timed out at item "
                                                   f"{len(up.items)}")
        up.retries += 1
        up.deadline_s = now_s + self.retry_s
        return [SendRequest(up.partner, len(up.items), up.mission_type, up.as_int)]

    def _fail(self, result: int, text: str) -> list[Out]:
        up = self._upload
        assert up is not None
        self._upload = None
        return [SendAck(up.partner, result, up.mission_type), SayText(SEV_CRITICAL, text)]

    @staticmethod
    def _refuse(partner: Partner, result: int, mission_type: int, text: str) -> list[Out]:
        return [SendAck(partner, result, mission_type), SayText(SEV_CRITICAL, text)]

    # --- download, ack, clear, current ---------------------------------------------------------------------
    def on_request_list(self, partner: Partner, mission_type: int) -> list[Out]:
        """MISSION_REQUEST_LIST -> MISSION_COUNT of the stored list."""
        if mission_type not in TYPE_NAMES:
            return self._refuse(partner, UNSUPPORTED, mission_type, f"mission type {mission_type} unsupported")
        return [SendCount(partner, len(self.store.items(mission_type)), mission_type)]

    def on_request(self, partner: Partner, seq: int, mission_type: int, as_int: bool) -> list[Out]:
        """MISSION_REQUEST_INT (``as_int``) / MISSION_REQUEST -> the stored item."""
        if mission_type not in TYPE_NAMES:
            return self._refuse(partner, UNSUPPORTED, mission_type, f"mission type {mission_type} unsupported")
        items = self.store.items(mission_type)
        if not 0 <= seq < len(items):
            return self._refuse(partner, INVALID_SEQUENCE, mission_type,
                                f"{TYPE_NAMES[mission_type]} item {seq} requested, {len(items)} stored")
        if seq == 0 and mission_type == MISSION and self.home_first and self.home_lla is not None:
            return [SendItem(partner, home_item(self.home_lla), as_int)]
        return [SendItem(partner, items[seq], as_int)]

    def on_ack(self, partner: Partner, result: int, mission_type: int) -> list[Out]:
        """The partner's MISSION_ACK: ends its download; during its upload, a cancel (the old list kept)."""
        up = self._upload
        if up is not None and up.partner == partner and up.mission_type == mission_type:
            self._upload = None
            return [SayText(SEV_INFO, f"{TYPE_NAMES[mission_type]} upload cancelled by the sender")]
        return []

    def on_clear_all(self, partner: Partner, mission_type: int) -> list[Out]:
        """MISSION_CLEAR_ALL of one type or of all (255) -> MISSION_ACK."""
        if mission_type not in TYPE_NAMES and mission_type != ALL_TYPES:
            return self._refuse(partner, UNSUPPORTED, mission_type, f"mission type {mission_type} unsupported")
        self.store.clear(mission_type)
        out: list[Out] = [SendAck(partner, ACCEPTED, mission_type)]
        return out + ([SendCurrent()] if mission_type in (MISSION, ALL_TYPES) else [])

    def set_current(self, seq: int) -> tuple[bool, list[Out]]:
        """MISSION_SET_CURRENT / MAV_CMD_DO_SET_MISSION_CURRENT: (``seq`` is an item of the mission, what to send).
        Out of range: refused with a STATUSTEXT; MISSION_CURRENT goes out either way. The caller moves the flight's
        current item when accepted."""
        n = len(self.store.items(MISSION))
        if not 0 <= seq < n:
            return False, [SayText(SEV_CRITICAL, f"mission item {seq} does not exist ({n} items)"), SendCurrent()]
        return True, [SendCurrent()]


__all__ = ["MissionItem", "MissionStore", "MissionProtocol", "item_from_float", "float_xy", "home_item",
           "validate_item", "validate_polygons", "Out", "SendCount", "SendRequest", "SendItem", "SendAck", "SendCurrent",
           "SayText"]
