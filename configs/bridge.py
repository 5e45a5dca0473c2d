"""Bridge configuration (``configs/bridge/*.yaml``): link URL, ids, rates, timeouts, limits, signing, recording.

Defaults live in ``configs/bridge/default.yaml``; this module only holds the schema and its ranges.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from configs.loader import load_model


class CommandConfig(BaseModel):
    """COMMAND_LONG retries (MAVSDK's rule: 0.5 s timeout, 3 retries, IN_PROGRESS extends to 3 s)."""

    model_config = ConfigDict(extra="forbid")

    timeout_s: float = Field(gt=0.01, le=10.0)
    retries: int = Field(ge=0, le=10)
    in_progress_timeout_s: float = Field(gt=0.1, le=60.0)


class ParamConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    timeout_s: float = Field(gt=0.01, le=10.0)
    retries: int = Field(ge=0, le=10)


class LimitsConfig(BaseModel):
    """Bounds every setpoint must respect before it is sent (a violation is refused, never clamped)."""

    model_config = ConfigDict(extra="forbid")

    max_distance_m: float = Field(gt=0.0, le=100000.0, description="|position| about home")
    max_speed_mps: float = Field(gt=0.0, le=100.0)
    max_accel_mps2: float = Field(gt=0.0, le=100.0)
    max_rate_radps: float = Field(gt=0.0, le=50.0)


class SetpointConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    rate_hz: float = Field(ge=2.0, le=500.0, description="stream rate (PX4 needs >= 2 Hz)")
    offboard_prestream_s: float = Field(ge=0.0, le=10.0, description="stream this long before asking for OFFBOARD")
    ardupilot_position_resend_hz: float = Field(ge=0.0, le=50.0, description="re-send of one-shot GUIDED positions")
    gil_switch_interval_ms: float | None = Field(
        None, ge=0.1, le=10.0,
        description="sys.setswitchinterval for the process (null = leave Python's 5 ms): how long the stream "
                    "thread may wait for a busy Python thread to hand over the interpreter")
    limits: LimitsConfig


class TelemetryConfig(BaseModel):
    """Message rates requested with SET_MESSAGE_INTERVAL (message name -> Hz), per autopilot on top of ``rates_hz``."""

    model_config = ConfigDict(extra="forbid")

    rates_hz: dict[str, float]
    px4: dict[str, float] = Field(default_factory=dict)
    ardupilot: dict[str, float] = Field(default_factory=dict)
    ardupilot_stream_rate_hz: int = Field(ge=1, le=50, description="REQUEST_DATA_STREAM fallback rate")
    home_request_interval_s: float = Field(gt=0.1, le=60.0)

    @field_validator("rates_hz", "px4", "ardupilot")
    @classmethod
    def _rates(cls, v: dict[str, float]) -> dict[str, float]:
        for name, hz in v.items():
            if not re.fullmatch(r"[A-Z0-9_]+", name):
                raise ValueError(f"{name!r} is not a MAVLink message name")
            if not 0.0 < hz <= 400.0:
                raise ValueError(f"{name}: rate {hz} Hz outside (0, 400]")
        return v


class SigningConfig(BaseModel):
    """MAVLink 2 signing: a 32-byte key (64 hex digits); ``incoming``: ``require`` refuses unsigned frames,
    ``allow_unsigned`` accepts them (wrongly signed frames are always refused)."""

    model_config = ConfigDict(extra="forbid")

    key_hex: str | None = None
    incoming: Literal["require", "allow_unsigned"] = "require"
    link_id: int = Field(0, ge=0, le=255)

    @field_validator("key_hex")
    @classmethod
    def _key(cls, v: str | None) -> str | None:
        if v is not None and not re.fullmatch(r"[0-9a-fA-F]{64}", v):
            raise ValueError("signing key must be 64 hex digits (32 bytes)")
        return v

    @property
    def key(self) -> bytes | None:
        return bytes.fromhex(self.key_hex) if self.key_hex else None


def read_signing_key(key_hex: str | None = None, key_file: str | Path | None = None) -> bytes | None:
    """The 32-byte MAVLink 2 signing key of a command line: 64 hex digits, or a file holding 32 raw bytes or 64 hex
    digits (a key in a file stays out of the process list); None for neither. ValueError naming the fault."""
    if key_hex and key_file:
        raise ValueError("give the signing key or its file, not both")
    if key_file:
        try:
            raw = Path(key_file).read_bytes()
        except OSError as exc:
            raise ValueError(f"signing key file: {exc}") from None
        key_hex = raw.hex() if len(raw) == 32 else raw.decode("ascii", errors="replace").strip()
    if not key_hex:
        return None
    if not re.fullmatch(r"[0-9a-fA-F]{64}", key_hex):
        raise ValueError("the signing key must be 64 hex digits (32 bytes)")
    return bytes.fromhex(key_hex)


class BridgeConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    url: str = Field(min_length=3, description="pymavlink URL: udpin:/udpout:/tcp:/tcpin:host:port or serial device")
    baud: int = Field(ge=1200, le=12000000)
    source_system: int = Field(ge=1, le=255)
    source_component: int = Field(ge=1, le=255)
    target_system: int = Field(ge=0, le=255, description="0 = the first autopilot heard")
    target_component: int = Field(ge=1, le=255)
    connect_timeout_s: float = Field(gt=0.0, le=600.0)
    heartbeat_rate_hz: float = Field(gt=0.0, le=10.0)
    heartbeat_timeout_s: float = Field(gt=0.2, le=60.0)
    takeoff_altitude_m: float = Field(gt=0.5, le=100.0)
    command: CommandConfig
    param: ParamConfig
    setpoint: SetpointConfig
    telemetry: TelemetryConfig
    signing: SigningConfig = Field(default_factory=SigningConfig)
    tlog: str | None = Field(None, description="path of the .tlog recording (every frame in and out); null = off")

    @model_validator(mode="after")
    def _check(self) -> "BridgeConfig":
        if self.source_system == self.target_system and self.source_component == self.target_component:
            raise ValueError("the companion's ids must differ from the autopilot's")
        return self


def load_bridge(path: str = "default") -> BridgeConfig:
    """Load ``configs/bridge/<path>.yaml`` (or a file path) and validate it."""
    return load_model(BridgeConfig, path, kind="bridge")
