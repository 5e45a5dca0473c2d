"""Offboard setpoint decoding, PX4 semantics, and the proof-of-life monitor.

Pure functions: MAVLink field values in, typed setpoints (:mod:`sitl.autopilot.types`) out. Frames: local NED
about home; body FRD; quaternions ``[w, x, y, z]`` body->NED; SI units, radians.

Refusals (``setpoint`` None, ``error`` set) produce no proof of life. Beyond PX4, values that are not finite in a
used field, or absurd (see :class:`SetpointBounds`), are refused so that a corrupted stream cannot fly the vehicle
away.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sitl.dynamics.rotation import quat_to_dcm
from sitl.autopilot.types import AttitudeSetpoint, RatesSetpoint, Setpoint, TrajectorySetpoint

# MAV_FRAME
FRAME_LOCAL_NED = 1
FRAME_BODY_NED = 8

# POSITION_TARGET_TYPEMASK bits ("ignore")
PT_X, PT_Y, PT_Z = 1, 2, 4
PT_VX, PT_VY, PT_VZ = 8, 16, 32
PT_AX, PT_AY, PT_AZ = 64, 128, 256
PT_FORCE = 512
PT_YAW = 1024
PT_YAW_RATE = 2048

# ATTITUDE_TARGET_TYPEMASK bits
AT_ROLL_RATE = 1
AT_PITCH_RATE = 2
AT_YAW_RATE = 4
AT_THRUST_BODY = 32
AT_THROTTLE = 64
AT_ATTITUDE = 128


@dataclass(frozen=True)
class SetpointBounds:
    """Sanity limits on decoded setpoints (protocol-level safety bounds, not tuning)."""

    pos_m: float = 10_000.0
    vel_mps: float = 50.0
    acc_mps2: float = 50.0
    yaw_rate_radps: float = 20.0
    body_rate_radps: float = 30.0
    quat_norm_tol: float = 0.1


DEFAULT_BOUNDS = SetpointBounds()


@dataclass(frozen=True)
class Decoded:
    """Outcome of decoding one setpoint message: a setpoint, or ``None`` with the reason."""

    setpoint: Setpoint | None
    error: str | None = None


def _masked(values: tuple[float, float, float], mask: int, bits: tuple[int, int, int]) -> np.ndarray:
    return np.array([float("nan") if mask & b else float(v) for v, b in zip(values, bits)])


def _bad(vec: np.ndarray, limit: float) -> str | None:
    used = vec[~np.isnan(vec)]
    if np.isinf(used).any():
        return "non-finite value"
    if used.size and float(np.max(np.abs(used))) > limit:
        return f"magnitude above {limit:g}"
    return None


def decode_position_target_local_ned(
    type_mask: int,
    coordinate_frame: int,
    pos: tuple[float, float, float],
    vel: tuple[float, float, float],
    acc: tuple[float, float, float],
    yaw: float,
    yaw_rate: float,
    q_wxyz_now: np.ndarray,
    bounds: SetpointBounds = DEFAULT_BOUNDS,
) -> Decoded:
    """SET_POSITION_TARGET_LOCAL_NED -> :class:`TrajectorySetpoint`, PX4 rules.

    Each axis separately: an ignore bit makes that axis NaN (unset). LOCAL_NED: used as given. BODY_NED: position
    ignored, velocity x/y rotated by the current yaw only (z passes as NED down), acceleration rotated by the full
    current attitude ``q_wxyz_now``. Other frames, FORCE with acceleration, or nothing of position / velocity /
    acceleration present: refused. A used field that is NaN/inf or beyond ``bounds``: refused.
    """
    mask = int(type_mask)
    if coordinate_frame not in (FRAME_LOCAL_NED, FRAME_BODY_NED):
        return Decoded(None, f"coordinate frame {coordinate_frame} unsupported")
    p = _masked(pos, mask, (PT_X, PT_Y, PT_Z))
    v = _masked(vel, mask, (PT_VX, PT_VY, PT_VZ))
    a = _masked(acc, mask, (PT_AX, PT_AY, PT_AZ))
    # a used field must be a number: a NaN where the mask says "use" is corruption, not "unset"
    for name, vec, bits in (("position", p, (PT_X, PT_Y, PT_Z)), ("velocity", v, (PT_VX, PT_VY, PT_VZ)),
                            ("acceleration", a, (PT_AX, PT_AY, PT_AZ))):
        used = np.array([not (mask & b) for b in bits])
        if used.any() and not np.isfinite(vec[used]).all():
            return Decoded(None, f"non-finite {name}")
    if (mask & PT_FORCE) and not np.isnan(a).all():
        return Decoded(None, "force setpoints unsupported")
    for name, vec, lim in (("position", p, bounds.pos_m), ("velocity", v, bounds.vel_mps),
                           ("acceleration", a, bounds.acc_mps2)):
        err = _bad(vec, lim)
        if err:
            return Decoded(None, f"{name} {err}")
    yaw_sp = float("nan") if mask & PT_YAW else float(yaw)
    yaw_rate_sp = float("nan") if mask & PT_YAW_RATE else float(yaw_rate)
    if not (mask & PT_YAW) and not math.isfinite(yaw_sp):
        yaw_sp = float("nan")  # PX4: a NaN yaw means "keep heading"
    if not (mask & PT_YAW_RATE) and not math.isfinite(yaw_rate_sp):
        yaw_rate_sp = float("nan")
    if math.isfinite(yaw_sp) and abs(yaw_sp) > 4 * math.pi:
        return Decoded(None, "yaw out of range")
    if math.isfinite(yaw_rate_sp) and abs(yaw_rate_sp) > bounds.yaw_rate_radps:
        return Decoded(None, f"yaw rate magnitude above {bounds.yaw_rate_radps:g}")
    if coordinate_frame == FRAME_BODY_NED:
        q = np.asarray(q_wxyz_now, float)
        R = quat_to_dcm(q / np.linalg.norm(q))
        psi = math.atan2(R[1, 0], R[0, 0])
        c, s = math.cos(psi), math.sin(psi)
        p = np.full(3, np.nan)
        v = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        a = R @ a if not np.isnan(a).all() else a
    if np.isnan(p).all() and np.isnan(v).all() and np.isnan(a).all():
        return Decoded(None, "invalid: no position, velocity or acceleration")
    return Decoded(TrajectorySetpoint(pos_ned_m=p, vel_ned_mps=v, acc_ned_mps2=a,
                                      yaw_rad=yaw_sp, yawspeed_radps=yaw_rate_sp))


FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT_INT = 5, 6, 11


def decode_position_target_global_int(
    type_mask: int,
    coordinate_frame: int,
    lat_int: int,
    lon_int: int,
    alt_m: float,
    vel: tuple[float, float, float],
    acc: tuple[float, float, float],
    yaw: float,
    yaw_rate: float,
    q_wxyz_now: np.ndarray,
    geodetic_to_ned: Callable[[float, float, float], np.ndarray],
    home_alt_amsl_m: float,
    bounds: SetpointBounds = DEFAULT_BOUNDS,
) -> Decoded:
    """SET_POSITION_TARGET_GLOBAL_INT -> :class:`TrajectorySetpoint` (MAVSDK ``set_position_global``).

    Position (lat/lon 1e7 deg, altitude m: AMSL in GLOBAL_INT, above home in GLOBAL_RELATIVE_ALT_INT and, the world
    being flat, in GLOBAL_TERRAIN_ALT_INT) is converted to local NED about home with ``geodetic_to_ned(lat, lon,
    alt_amsl)``; it must be given whole (all three bits clear) or not at all. Velocity, acceleration and yaw follow
    :func:`decode_position_target_local_ned` in LOCAL_NED.
    """
    mask = int(type_mask)
    if coordinate_frame not in (FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT_INT):
        return Decoded(None, f"coordinate frame {coordinate_frame} unsupported")
    pos_bits = mask & (PT_X | PT_Y | PT_Z)
    if pos_bits not in (0, PT_X | PT_Y | PT_Z):
        return Decoded(None, "global position must be given whole")
    if pos_bits == 0:
        lat, lon = lat_int * 1e-7, lon_int * 1e-7
        if not (math.isfinite(alt_m) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return Decoded(None, "invalid global position")
        alt_amsl = alt_m if coordinate_frame == FRAME_GLOBAL_INT else alt_m + home_alt_amsl_m
        pos = tuple(float(c) for c in geodetic_to_ned(lat, lon, alt_amsl))
    else:
        pos = (0.0, 0.0, 0.0)
    return decode_position_target_local_ned(mask, FRAME_LOCAL_NED, pos, vel, acc, yaw, yaw_rate, q_wxyz_now,
                                            bounds)


def decode_attitude_target(
    type_mask: int,
    q_wxyz: tuple[float, float, float, float],
    body_rates_frd_radps: tuple[float, float, float],
    thrust: float,
    thrust_body: tuple[float, float, float] | None = None,
    bounds: SetpointBounds = DEFAULT_BOUNDS,
) -> Decoded:
    """SET_ATTITUDE_TARGET -> :class:`AttitudeSetpoint` or :class:`RatesSetpoint`, PX4 rules.

    Attitude branch (bit 128 clear): ``q`` body->NED, yaw rate feed-forward unless bit 4. Thrust: ``thrust_body``
    z (negated, multicopter) when bit 32 is set, else scalar ``thrust`` 0..1 unless bit 64. Rates branch (attitude
    ignored, roll and pitch rates used): body rates (rad/s, FRD) + thrust. Attitude and roll/pitch rates all
    ignored: nothing (refused, no proof of life). Thrust outside 0..1 or missing, non-unit quaternion: refused.
    """
    mask = int(type_mask)
    if mask & AT_THRUST_BODY:
        if thrust_body is None:
            return Decoded(None, "thrust_body requested but absent")
        t = -float(thrust_body[2])
    elif mask & AT_THROTTLE:
        return Decoded(None, "thrust ignored: unsupported for a multicopter")
    else:
        t = float(thrust)
    if not math.isfinite(t) or not -1e-6 <= t <= 1.0 + 1e-6:
        return Decoded(None, f"thrust {t!r} outside 0..1")
    t = min(max(t, 0.0), 1.0)
    rates = np.array([float(r) for r in body_rates_frd_radps])
    if not (mask & AT_ATTITUDE):
        q = np.array([float(c) for c in q_wxyz])
        n = float(np.linalg.norm(q)) if np.isfinite(q).all() else float("nan")
        if not math.isfinite(n) or abs(n - 1.0) > bounds.quat_norm_tol:
            return Decoded(None, "attitude quaternion not unit length")
        q = q / n
        if q[0] < 0:
            q = -q
        yff = float("nan") if mask & AT_YAW_RATE else float(rates[2])
        if math.isfinite(yff) and abs(yff) > bounds.yaw_rate_radps:
            return Decoded(None, "yaw rate feed-forward out of range")
        if not (mask & AT_YAW_RATE) and not math.isfinite(yff):
            return Decoded(None, "non-finite yaw rate")
        return Decoded(AttitudeSetpoint(q_wxyz=q, thrust_norm=t, yawspeed_ff_radps=yff))
    if (mask & AT_ROLL_RATE) or (mask & AT_PITCH_RATE):
        return Decoded(None, "attitude and body rates ignored: nothing to do")
    r = np.array([rates[0], rates[1], 0.0 if mask & AT_YAW_RATE else rates[2]])
    if not np.isfinite(r).all() or float(np.max(np.abs(r))) > bounds.body_rate_radps:
        return Decoded(None, "body rates non-finite or out of range")
    return Decoded(RatesSetpoint(rates_frd_radps=r, thrust_norm=t))


class OffboardStream:
    """Proof of life of the external setpoint stream (PX4 ``offboard_control_mode`` heartbeat).

    Every accepted setpoint counts, in any mode; the latest is kept. Times are the simulator clock (s).
    """

    def __init__(self) -> None:
        self.last_t_s = -math.inf
        self.setpoint: Setpoint | None = None
        self.count = 0

    def on_setpoint(self, t_s: float, setpoint: Setpoint) -> None:
        self.last_t_s = t_s
        self.setpoint = setpoint
        self.count += 1

    def age_s(self, t_s: float) -> float:
        return t_s - self.last_t_s

    def alive(self, t_s: float, timeout_s: float) -> bool:
        """True while the last setpoint is no older than ``timeout_s``."""
        return self.setpoint is not None and self.age_s(t_s) <= timeout_s

    def clear(self) -> None:
        self.__init__()
