"""CRC-valid fuzzed MAVLink 2 frames, for the fuzzing tests and ``bench/faults.py``.

Two kinds, both accepted by a MAVLink parser as sent (the CRC, with the message's CRC_EXTRA, is right):

- :func:`random_message`: a message of a given type whose fields are drawn from their extremes (integer limits,
  0, NaN, +-inf, +-3.4e38, denormals) or at random; ``fixed`` pins fields (a target id, a command number);
- :func:`mutate_payload`: a packed frame with random payload bytes and the CRC recomputed (bit patterns no field
  choice gives: NaN payloads, half-written integers).
"""

from __future__ import annotations

import math
import random
import struct
from typing import Any

from mavlink_bridge.connection import mavlink

FLOATS = (0.0, -0.0, math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e-45, 1.0, -1.0, 1e7, 123.456)
INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767), "uint16_t": (0, 65535),
              "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1),
              "uint64_t": (0, 2**64 - 1)}


def _value(rng: random.Random, ftype: str, length: int) -> Any:
    base = ftype.split("[")[0]
    if base == "char":
        return bytes(rng.choice((0x78, 0x00, 0xFF, rng.randrange(256))) for _ in range(rng.randint(0, max(length, 1))))

    def one() -> Any:
        if base in ("float", "double"):
            return rng.choice(FLOATS) if rng.random() < 0.7 else rng.gauss(0.0, 1e3)
        lo, hi = INT_RANGES[base]
        return rng.choice((lo, hi, 0, 1, rng.randint(lo, hi)))

    return [one() for _ in range(length)] if length else one()


def message_class(name: str) -> type:
    """The pymavlink class of message ``name`` (e.g. ``"COMMAND_LONG"``)."""
    return mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")]


def random_message(rng: random.Random, name: str, fixed: dict[str, Any] | None = None) -> Any:
    """A ``name`` message with fuzzed fields (``fixed`` overrides some by name)."""
    cls = message_class(name)
    fixed = fixed or {}
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))  # array lengths are in wire order
    args = [fixed[f] if f in fixed else _value(rng, t, lengths[f]) for f, t in zip(cls.fieldnames, cls.fieldtypes)]
    return cls(*args)


def pack(msg: Any, mav: mavlink.MAVLink) -> bytes | None:
    """The frame of ``msg`` from ``mav``'s system, or None where pymavlink refuses to pack it (a value its wire
    type cannot hold: nothing a sender could put on the wire)."""
    try:
        return msg.pack(mav)
    except (struct.error, OverflowError, TypeError, ValueError):
        return None


def mutate_payload(rng: random.Random, frame: bytes, n_bytes: int = 4) -> bytes:
    """A MAVLink 2 frame with up to ``n_bytes`` random payload bytes and a recomputed CRC (unsigned frames)."""
    b = bytearray(frame)
    n = b[1]
    for _ in range(rng.randint(1, n_bytes)):
        if n:
            b[10 + rng.randrange(n)] = rng.randrange(256)
    msgid = b[7] | (b[8] << 8) | (b[9] << 16)
    crc = mavlink.x25crc(bytes(b[1:10 + n]))
    crc.accumulate(struct.pack("B", mavlink.mavlink_map[msgid].crc_extra))
    b[10 + n:12 + n] = struct.pack("<H", crc.crc)
    return bytes(b)
