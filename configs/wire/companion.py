"""The companion's messages on Zenoh: keys, schema ids, a JSON-safe builder, encode / decode.

Every message is a JSON object ``{"schema": "uav.companion_<name>/1", "vehicle_id", "stamp", ...}`` published on
``uav/{vehicle_id}/companion/<name>``; its JSON Schema is ``configs/schemas/uav.companion_<name>.v1.json``.
``stamp`` is the autopilot's clock: seconds since its boot (MAVLink ``time_boot_ms / 1000``), the clock of the
camera frames' ``stamp``. Positions are NED metres from the autopilot's local origin unless a field says otherwise.
"""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

NAMES: tuple[str, ...] = ("status", "detection", "track", "estimate", "setpoint", "event", "report", "telemetry")

# MAVLink MAV_SEVERITY, in its order: index == MAV_SEVERITY value (0 = emergency .. 7 = debug).
SEVERITIES: tuple[str, ...] = ("emergency", "alert", "critical", "error", "warning", "notice", "info", "debug")

_SCHEMA_PREFIX = "uav.companion_"
_SCHEMA_VERSION = 1


def schema_id(name: str) -> str:
    """``"status"`` -> ``"uav.companion_status/1"``. ValueError for a name not in :data:`NAMES`."""
    _check_name(name)
    return f"{_SCHEMA_PREFIX}{name}/{_SCHEMA_VERSION}"


def name_of(schema: str) -> str:
    """Inverse of :func:`schema_id`: ``"uav.companion_track/1"`` -> ``"track"``; ValueError if not a companion id."""
    if isinstance(schema, str) and schema.startswith(_SCHEMA_PREFIX):
        name, sep, version = schema[len(_SCHEMA_PREFIX):].partition("/")
        if sep and name in NAMES and version == str(_SCHEMA_VERSION):
            return name
    raise ValueError(f"not a companion schema id: {schema!r} (expected 'uav.companion_<name>/{_SCHEMA_VERSION}' "
                     f"with <name> in {', '.join(NAMES)})")


def key(vehicle_id: str, name: str) -> str:
    """Zenoh key of one message kind: ``uav/{vehicle_id}/companion/{name}``."""
    _check_name(name)
    return f"uav/{vehicle_id}/companion/{name}"


def key_all(vehicle_id: str) -> str:
    """Zenoh key expression of every companion message of one vehicle: ``uav/{vehicle_id}/companion/**``."""
    return f"uav/{vehicle_id}/companion/**"


def severity_name(mav_severity: int) -> str:
    """MAVLink MAV_SEVERITY (0..7) -> its name in :data:`SEVERITIES`; out-of-range values clamp to the ends."""
    i = int(mav_severity)
    return SEVERITIES[min(max(i, 0), len(SEVERITIES) - 1)]


def message(name: str, vehicle_id: str, stamp: float, **fields: Any) -> dict[str, Any]:
    """A JSON-safe companion message: ``{"schema", "vehicle_id", "stamp", **fields}``.

    ``stamp``: s since autopilot boot. Fields are converted recursively: numpy arrays -> lists, numpy scalars ->
    Python numbers, tuples -> lists, enums -> their value, NaN / inf -> ``None`` (a quantity not known). It does
    not validate against the schema (the flight record and the tests do). ValueError for an unknown name, a
    ``schema`` field or a non-finite stamp; TypeError for a value JSON cannot carry.
    """
    sid = schema_id(name)
    if "schema" in fields:
        raise ValueError("'schema' is set by message() from the name; do not pass it as a field")
    t = float(stamp)
    if not math.isfinite(t):
        raise ValueError(f"{name}: stamp must be finite, got {stamp!r}")
    out: dict[str, Any] = {"schema": sid, "vehicle_id": str(vehicle_id), "stamp": t}
    for k, v in fields.items():
        out[k] = to_json_safe(v, path=k)
    return out


def to_json_safe(x: Any, path: str = "") -> Any:
    """Recursively convert ``x`` to values ``json.dumps(..., allow_nan=False)`` accepts (see :func:`message`)."""
    if x is None or isinstance(x, (bool, str)):
        return x
    if isinstance(x, enum.Enum):
        return to_json_safe(x.value, path)
    if isinstance(x, int):  # after bool (a bool is an int) and enum (an IntEnum is an int)
        return int(x)
    if isinstance(x, float):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.ndarray):
        return to_json_safe(x.tolist(), path)
    if isinstance(x, np.generic):  # numpy scalars: float32, int64, bool_ ...
        return to_json_safe(x.item(), path)
    if isinstance(x, Mapping):
        return {_key_str(k): to_json_safe(v, f"{path}.{_key_str(k)}") for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_json_safe(v, f"{path}[{i}]") for i, v in enumerate(x)]
    raise TypeError(f"field {path or '<value>'}: {type(x).__name__} cannot go into a JSON message")


def _key_str(k: Any) -> str:
    if isinstance(k, enum.Enum):
        k = k.value
    return k if isinstance(k, str) else str(k)


def encode(msg: dict[str, Any]) -> bytes:
    """Compact UTF-8 JSON; ValueError on NaN / inf (build messages with :func:`message` to avoid them)."""
    return json.dumps(msg, separators=(",", ":"), allow_nan=False, ensure_ascii=False).encode("utf-8")


def decode(payload: bytes | bytearray | memoryview | str) -> dict[str, Any]:
    """Parse one payload into a message dict; ValueError if it is not a JSON object with a companion schema id.

    Only the schema id is checked here (cheap, for every subscriber); ``configs.schemas.validate_message`` checks
    the fields.
    """
    try:
        text = payload if isinstance(payload, str) else bytes(payload).decode("utf-8")
        msg = json.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError, TypeError) as exc:
        raise ValueError(f"companion payload is not UTF-8 JSON: {exc}") from None
    if not isinstance(msg, dict):
        raise ValueError(f"companion payload is JSON {type(msg).__name__}, expected an object")
    if "schema" not in msg:
        raise ValueError("companion payload has no 'schema' field")
    name_of(msg["schema"])
    return msg


def _check_name(name: str) -> None:
    if name not in NAMES:
        raise ValueError(f"unknown companion message {name!r}; expected one of {', '.join(NAMES)}")
