"""What the controllers hand to the link (mavlink_bridge turns it into MAVLink) and the flags the mission acts on.

``ControlOutput.mode``:
- ``attitude``: ``q_wxyz`` (body FRD -> NED), ``thrust_norm`` 0..1 (PX4 SET_ATTITUDE_TARGET), ``rates_ff_frd_radps``
  feed-forward body rates (NaN = none), ``yawspeed_radps``.
- ``position``: ``pos_ned_m``, ``vel_ned_mps``, ``acc_ned_mps2``, ``yaw_rad``, ``yawspeed_radps``
  (SET_POSITION_TARGET_LOCAL_NED, per-axis NaN = unset as PX4 reads it).
Both modes fill the reference fields (for logging on ``companion/setpoint``); only the mode's own fields are to be
sent.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class ControlFlags(enum.IntFlag):
    """Conditions seen this step. ``FAULTS``: the output is a safe fallback, the mission should hold/abort."""

    NONE = 0
    NAN_STATE = 1  # position/velocity/attitude estimate not finite: fallback output (see controller docs)
    NAN_REFERENCE = 2  # reference not finite: holding the last good position
    THRUST_LIMITED_HIGH = 4  # requested thrust above thrust_max: clamped (vertical kept first)
    THRUST_LIMITED_LOW = 8  # requested thrust below thrust_min (incl. a downward force): clamped
    TILT_LIMITED = 16  # requested tilt above tilt_max: horizontal force scaled down
    INTEGRATOR_LIMITED = 32  # integral term at its limit (anti-windup)
    HOVER_THRUST_CLAMPED = 64  # the online hover-thrust estimate hit its configured range
    BAD_DT = 128  # non-finite or non-positive time step: integrators not advanced


FAULTS = ControlFlags.NAN_STATE | ControlFlags.NAN_REFERENCE


class OutputMode(str, enum.Enum):
    ATTITUDE = "attitude"
    POSITION = "position"


def _nan3() -> np.ndarray:
    return np.full(3, np.nan)


@dataclass(frozen=True)
class ControlOutput:
    """One controller step's output (see module doc). World NED, body FRD, SI units."""

    mode: OutputMode
    q_wxyz: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    thrust_norm: float = float("nan")
    rates_ff_frd_radps: np.ndarray = field(default_factory=_nan3)
    pos_ned_m: np.ndarray = field(default_factory=_nan3)
    vel_ned_mps: np.ndarray = field(default_factory=_nan3)
    acc_ned_mps2: np.ndarray = field(default_factory=_nan3)
    yaw_rad: float = float("nan")
    yawspeed_radps: float = float("nan")
    flags: ControlFlags = ControlFlags.NONE
    err_tnb_m: np.ndarray = field(default_factory=_nan3)  # position error on tangent, normal, binormal (logging)

    @property
    def is_fault(self) -> bool:
        """True when the output is a fallback (NaN state or reference): the mission should hold or abort."""
        return bool(self.flags & FAULTS)
