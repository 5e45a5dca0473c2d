"""Typed messages between the autopilot's modules (in the manner of PX4's uORB topics).

Frames and units: world = local NED about home (m, m/s, m/s^2), body = FRD, quaternions ``[w, x, y, z]``
rotating body to NED, angles in radians. ``NaN`` in a setpoint field means "not set" (PX4's convention for
``trajectory_setpoint``): the controller then does not control that quantity directly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NAN3 = (float("nan"),) * 3


def _nan3() -> np.ndarray:
    return np.array(NAN3)


@dataclass(slots=True)
class EstimatedState:
    """The autopilot's estimate of the vehicle (what it controls on and what MAVLink telemetry reports).

    Read-only by convention (a new object every IMU sample; slots rather than frozen because a frozen dataclass
    costs ~1.5 us more to build, at 400 Hz).

    ``t_s``: autopilot time since boot (the simulator clock). ``pos_ned_m`` about home.
    """

    t_s: float
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    q_wxyz: np.ndarray
    rates_frd_radps: np.ndarray
    accel_frd_mps2: np.ndarray
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


@dataclass(frozen=True)
class TrajectorySetpoint:
    """Position / velocity / acceleration setpoint, per-axis ``NaN`` = unset (PX4 ``trajectory_setpoint``).

    Position set on an axis: position control there, velocity and acceleration used as feed-forward.
    Position unset and velocity set: velocity control. Only acceleration set: acceleration control.
    ``yaw_rad`` NaN and ``yawspeed_radps`` finite: yaw-rate control; both NaN: hold the current heading.
    """

    pos_ned_m: np.ndarray = field(default_factory=_nan3)
    vel_ned_mps: np.ndarray = field(default_factory=_nan3)
    acc_ned_mps2: np.ndarray = field(default_factory=_nan3)
    yaw_rad: float = float("nan")
    yawspeed_radps: float = float("nan")


@dataclass(frozen=True)
class AttitudeSetpoint:
    """Attitude (body to NED quaternion) and collective thrust normalised 0..1 (PX4 SET_ATTITUDE_TARGET).

    ``yawspeed_ff_radps`` NaN = no yaw-rate feed-forward.
    """

    q_wxyz: np.ndarray
    thrust_norm: float
    yawspeed_ff_radps: float = float("nan")


@dataclass(frozen=True)
class RatesSetpoint:
    """Body rates (FRD, rad/s) and collective thrust normalised 0..1."""

    rates_frd_radps: np.ndarray
    thrust_norm: float


Setpoint = TrajectorySetpoint | AttitudeSetpoint | RatesSetpoint


@dataclass(slots=True)
class ControllerOutput:
    """What the controller produced this step: motor commands 0..1 (PX4 quad-X order) and diagnostics.

    Read-only by convention (built every rate-loop step, as :class:`EstimatedState`)."""

    motor_cmd_norm: np.ndarray
    thrust_norm: float
    saturated: bool
    att_sp_q_wxyz: np.ndarray | None = None
