"""The autopilot's parameter table: names, types, defaults and ranges from ``configs/autopilot/*.yaml``.

Types follow MAVLink ``MAV_PARAM_TYPE``: ``INT32`` (6) and ``REAL32`` (9). Values are validated on set;
out-of-range or non-finite values are refused (the MAVLink endpoint then re-sends the current value, as PX4 does).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from configs.loader import load_model

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


class ParamSpec(BaseModel):
    """One parameter as written in the YAML table."""

    model_config = ConfigDict(extra="forbid")

    type: Literal["INT32", "REAL32"]
    default: float
    min: float = -math.inf
    max: float = math.inf
    unit: str = ""
    description: str = ""

    @model_validator(mode="after")
    def _check(self) -> "ParamSpec":
        if not self.min <= self.default <= self.max:
            raise ValueError(f"default {self.default} outside [{self.min}, {self.max}]")
        if self.type == "INT32" and self.default != int(self.default):
            raise ValueError("INT32 default must be a whole number")
        return self


class ParamTable(BaseModel):
    """A personality's parameter file."""

    model_config = ConfigDict(extra="forbid")

    personality: Literal["px4", "ardupilot"]
    params: dict[str, ParamSpec] = Field(min_length=1)

    @model_validator(mode="after")
    def _names(self) -> "ParamTable":
        for name in self.params:
            if len(name) > 16 or not name.isascii():
                raise ValueError(f"parameter name {name!r} must be ASCII, at most 16 characters (MAVLink param_id)")
        return self


class ParamError(ValueError):
    """A parameter that does not exist or a value it does not allow."""


@dataclass
class _Entry:
    spec: ParamSpec
    value: float


class ParamStore:
    """Ordered parameter table with typed, range-checked values and change listeners.

    ``index`` order is the file order (stable, as MAVLink ``param_index`` needs).
    """

    def __init__(self, table: ParamTable) -> None:
        self.personality = table.personality
        self._entries: dict[str, _Entry] = {n: _Entry(s, float(s.default)) for n, s in table.params.items()}
        self._names = list(self._entries)
        self._listeners: list[Callable[[str, float], None]] = []

    @classmethod
    def from_file(cls, path: str | Path) -> "ParamStore":
        return cls(load_model(ParamTable, path, kind="autopilot"))

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: str) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def names(self) -> list[str]:
        return list(self._names)

    def index(self, name: str) -> int:
        try:
            return self._names.index(name)
        except ValueError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def name_at(self, index: int) -> str:
        if not 0 <= index < len(self._names):
            raise ParamError(f"parameter index {index} out of range 0..{len(self._names) - 1}")
        return self._names[index]

    def spec(self, name: str) -> ParamSpec:
        return self._entry(name).spec

    def get(self, name: str) -> float:
        """Current value (INT32 values are returned as whole-number floats)."""
        return self._entry(name).value

    def get_int(self, name: str) -> int:
        return int(self._entry(name).value)

    def set(self, name: str, value: float) -> float:
        """Set a value after checking type and range; returns the stored value. Raises :class:`ParamError`."""
        e = self._entry(name)
        v = float(value)
        if not math.isfinite(v):
            raise ParamError(f"{name}: value must be finite, got {value!r}")
        if e.spec.type == "INT32":
            if v != round(v):
                raise ParamError(f"{name}: INT32 parameter needs a whole number, got {value!r}")
            v = float(round(v))
        if not e.spec.min <= v <= e.spec.max:
            raise ParamError(f"{name}: {v:g} outside allowed range [{e.spec.min:g}, {e.spec.max:g}]")
        e.value = v
        for fn in list(self._listeners):
            fn(name, v)
        return v

    def on_change(self, fn: Callable[[str, float], None]) -> None:
        self._listeners.append(fn)

    def mav_type(self, name: str) -> int:
        return MAV_PARAM_TYPE_INT32 if self._entry(name).spec.type == "INT32" else MAV_PARAM_TYPE_REAL32

    def _entry(self, name: str) -> _Entry:
        try:
            return self._entries[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None
