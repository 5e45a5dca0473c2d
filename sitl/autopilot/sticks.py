"""Virtual sticks: MAVLink MANUAL_CONTROL -> PX4's stick positions -> POSCTL / ALTCTL setpoints.

Pure: stick values and the estimate in, typed setpoints out (local NED about home, m, m/s, m/s^2, rad).

- :func:`sticks_from_manual_control`: PX4's mavlink receiver mapping: pitch = x / 1000, roll = y / 1000,
  yaw = r / 1000 (each -1000..1000), throttle = z / 500 - 1 (z 0..1000, 500 centred: what MAVSDK's
  ``manual_control`` and QGroundControl send). A field outside its range (such as INT16_MAX, "unused") is not
  taken, as PX4 leaves it unwritten: it reads centred.
- :func:`expo_deadzone`: PX4's ``math::expo_deadzone`` (``MPC_HOLD_DZ``, ``MPC_*_EXPO``).
- :class:`StickFlight`: POSCTL from sticks as PX4's direct-velocity position mode: horizontal velocity in the
  heading frame up to ``MPC_VEL_MANUAL`` (forward = pitch, right = roll, the pair limited to a unit circle),
  vertical velocity up to ``MPC_Z_VEL_MAX_UP`` / ``_DN`` (throttle up = climb), yaw rate up to ``MPC_MAN_Y_MAX``;
  the velocity setpoint changes at most at ``MPC_ACC_HOR_MAX`` / ``MPC_ACC_UP_MAX`` / ``MPC_ACC_DOWN_MAX``.
  A centred axis holds: horizontally, the velocity setpoint ramps down to zero at the acceleration limit, then
  the position (plus the remaining braking distance) is locked; the altitude and the heading are captured when
  their stick comes back to centre. ALTCTL: roll / pitch tilt the vehicle (up to ``MPC_MAN_TILT_MAX``, as
  an acceleration ``g tan(tilt)`` in the heading frame; centred = level, no position hold, as PX4), throttle and
  yaw as in POSCTL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.autopilot.types import EstimatedState, TrajectorySetpoint

G = 9.80665


@dataclass(frozen=True)
class Sticks:
    """Stick positions as PX4's ``manual_control_setpoint``, each -1..1: pitch (> 0 forward), roll (> 0 right),
    throttle (> 0 up, 0 centred), yaw (> 0 clockwise seen from above)."""

    pitch: float = 0.0
    roll: float = 0.0
    throttle: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True)
class StickSettings:
    """Stick figures in SI units (PX4 parameter in brackets)."""

    vel_manual_mps: float = 10.0  # MPC_VEL_MANUAL
    z_vel_up_mps: float = 3.0  # MPC_Z_VEL_MAX_UP
    z_vel_dn_mps: float = 1.5  # MPC_Z_VEL_MAX_DN
    yaw_rate_max_radps: float = math.radians(150.0)  # MPC_MAN_Y_MAX
    deadzone: float = 0.1  # MPC_HOLD_DZ
    xy_expo: float = 0.6  # MPC_XY_MAN_EXPO
    z_expo: float = 0.6  # MPC_Z_MAN_EXPO
    yaw_expo: float = 0.6  # MPC_YAW_EXPO
    tilt_max_rad: float = math.radians(35.0)  # MPC_MAN_TILT_MAX
    acc_hor_mps2: float = 5.0  # MPC_ACC_HOR_MAX
    acc_up_mps2: float = 4.0  # MPC_ACC_UP_MAX
    acc_down_mps2: float = 3.0  # MPC_ACC_DOWN_MAX


def _axis(raw: int, lo: int, hi: int) -> float | None:
    return float(raw) if lo <= raw <= hi else None


def sticks_from_manual_control(x: int, y: int, z: int, r: int) -> Sticks:
    """MANUAL_CONTROL fields -> :class:`Sticks` (PX4's mapping, see the module text)."""
    px, ry, yr = _axis(x, -1000, 1000), _axis(y, -1000, 1000), _axis(r, -1000, 1000)
    tz = _axis(z, 0, 1000)
    return Sticks(pitch=0.0 if px is None else px / 1000.0, roll=0.0 if ry is None else ry / 1000.0,
                  throttle=0.0 if tz is None else tz / 500.0 - 1.0, yaw=0.0 if yr is None else yr / 1000.0)


def expo_deadzone(value: float, expo: float, deadzone: float) -> float:
    """PX4 ``math::expo_deadzone``: clip to -1..1, zero within ``deadzone`` (rescaled to stay continuous), then
    ``(1 - e) x + e x^3``."""
    x = min(max(float(value), -1.0), 1.0) if math.isfinite(value) else 0.0
    dz = min(max(float(deadzone), 0.0), 0.99)
    x = (x - math.copysign(dz, x)) / (1.0 - dz) if abs(x) > dz else 0.0
    e = min(max(float(expo), 0.0), 1.0)
    return (1.0 - e) * x + e * x * x * x


def _toward(cur: float, target: float, step: float) -> float:
    return cur + min(max(target - cur, -step), step)


class StickFlight:
    """POSCTL / ALTCTL setpoints from sticks (see the module text). Holds each axis's lock and the slewed
    velocity setpoint between calls; :meth:`reset` on entering the mode."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._hold_xy: np.ndarray | None = None
        self._hold_z: float | None = None
        self._hold_yaw: float | None = None
        self._vel = np.zeros(3)

    def update(self, est: EstimatedState, sticks: Sticks, yaw_rad: float, s: StickSettings, dt_s: float,
               altitude_only: bool = False) -> TrajectorySetpoint:
        """The setpoint for this step. ``yaw_rad``: the current heading (the stick frame); ``altitude_only``:
        ALTCTL (sticks tilt the vehicle) instead of POSCTL (sticks command velocity)."""
        nan = float("nan")
        p = np.asarray(est.pos_ned_m, float)
        v_now = np.asarray(est.vel_ned_mps, float)
        fwd = expo_deadzone(sticks.pitch, s.xy_expo, s.deadzone)
        right = expo_deadzone(sticks.roll, s.xy_expo, s.deadzone)
        n = math.hypot(fwd, right)
        if n > 1.0:
            fwd, right = fwd / n, right / n
        cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
        north, east = cy * fwd - sy * right, sy * fwd + cy * right
        up = expo_deadzone(sticks.throttle, s.z_expo, s.deadzone)
        yaw_in = expo_deadzone(sticks.yaw, s.yaw_expo, s.deadzone)
        pos, vel, acc = [nan, nan, nan], [nan, nan, nan], [nan, nan, nan]
        # horizontal
        if altitude_only:
            tilt = min(math.hypot(north, east), 1.0) * s.tilt_max_rad
            k = G * math.tan(tilt) / max(math.hypot(north, east), 1e-9)
            acc[0], acc[1] = north * k, east * k
            self._vel[:2] = v_now[:2]
            self._hold_xy = None
        elif north or east:
            want = np.array([north, east]) * s.vel_manual_mps
            dv = want - self._vel[:2]
            step = s.acc_hor_mps2 * dt_s
            if float(np.hypot(*dv)) > step:
                dv *= step / float(np.hypot(*dv))
            self._vel[:2] += dv
            vel[0], vel[1] = self._vel[:2]
            self._hold_xy = None
        elif self._hold_xy is None and float(np.hypot(*self._vel[:2])) > 0.0:
            # released: the velocity setpoint ramps down at the acceleration limit (PX4 brakes, then locks)
            n_v = float(np.hypot(*self._vel[:2]))
            self._vel[:2] *= max(n_v - s.acc_hor_mps2 * dt_s, 0.0) / n_v
            vel[0], vel[1] = self._vel[:2]
        else:
            if self._hold_xy is None:  # stopped (or centred from the start): hold here
                self._hold_xy = p[:2] + v_now[:2] * float(np.hypot(*v_now[:2])) / (2.0 * max(s.acc_hor_mps2, 0.5))
            pos[0], pos[1] = self._hold_xy
        # vertical (NED: down positive)
        if up:
            want_z = -up * (s.z_vel_up_mps if up > 0 else s.z_vel_dn_mps)
            step = (s.acc_up_mps2 if want_z < self._vel[2] else s.acc_down_mps2) * dt_s
            self._vel[2] = _toward(self._vel[2], want_z, step)
            vel[2] = self._vel[2]
            self._hold_z = None
        else:
            if self._hold_z is None:
                self._hold_z = float(p[2])
            pos[2] = self._hold_z
            self._vel[2] = 0.0
        # heading
        yaw_sp, yawspeed = nan, nan
        if yaw_in:
            yawspeed = yaw_in * s.yaw_rate_max_radps
            self._hold_yaw = None
        else:
            if self._hold_yaw is None:
                self._hold_yaw = float(yaw_rad)
            yaw_sp = self._hold_yaw
        return TrajectorySetpoint(pos_ned_m=np.array(pos), vel_ned_mps=np.array(vel), acc_ned_mps2=np.array(acc),
                                  yaw_rad=yaw_sp, yawspeed_radps=yawspeed)
