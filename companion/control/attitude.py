"""Desired attitude and normalised thrust from a desired acceleration (Lee-Leok-McClamroch, NED/FRD form).

World NED (gravity ``+g e3``), body FRD, thrust along body ``-z``. For a desired acceleration ``a_cmd`` the specific
force the rotors must produce is ``f = a_cmd - g e3`` (hover: ``[0, 0, -g]``); with ``f = -c b3`` the desired body
z axis is ``b3 = -f/|f|``. With the desired yaw ``psi`` and ``b1c = [cos psi, sin psi, 0]``:
``b2 = (b3 x b1c)/|b3 x b1c|``, ``b1 = b2 x b3``, ``R_d = [b1 b2 b3]`` (body -> NED).
Collective: ``c = f . (-R e3)`` (Lee: the force projected on the current thrust axis), normalised with the hover
thrust ``h``: ``thrust_norm = h c / g`` (thrust linear in the command, as PX4 assumes). Mass does not appear: gains
act on accelerations.

Limits (PX4 order of priority): the vertical part of ``f`` is kept within the thrust range, the tilt within
``tilt_max`` by scaling the horizontal part, then the magnitude within ``thrust_max`` by scaling the horizontal part.
"""

from __future__ import annotations

import math

import numpy as np

from companion.frames import cross3, norm3
from companion.control.types import ControlFlags

G_MPS2 = 9.80665


def limit_specific_force(
    f_ned: np.ndarray, hover_thrust: float, thrust_min: float, thrust_max: float, tilt_max_rad: float
) -> tuple[tuple[float, float, float], ControlFlags]:
    """Clamp the specific force ``f`` (m/s^2, NED, upward = negative z) to the thrust range and the tilt limit.

    Plain floats (the controllers call it every step); returns the limited force as a 3-tuple and the flags.
    """
    flags = 0
    c_min = G_MPS2 * thrust_min / hover_thrust
    c_max = G_MPS2 * thrust_max / hover_thrust
    fx, fy, up = float(f_ned[0]), float(f_ned[1]), -float(f_ned[2])
    if up < c_min:
        up, flags = c_min, flags | ControlFlags.THRUST_LIMITED_LOW.value
    if up > c_max:
        up, flags = c_max, flags | ControlFlags.THRUST_LIMITED_HIGH.value
    nxy = math.hypot(fx, fy)
    max_xy = up * math.tan(tilt_max_rad)
    if nxy > max_xy:
        k = max_xy / nxy
        fx, fy, nxy = fx * k, fy * k, max_xy
        flags |= ControlFlags.TILT_LIMITED.value
    room = math.sqrt(max(c_max * c_max - up * up, 0.0))
    if nxy > room:
        k = room / nxy
        fx, fy = fx * k, fy * k
        flags |= ControlFlags.THRUST_LIMITED_HIGH.value
    return (fx, fy, -up), ControlFlags(flags)


def _rd_columns(f_ned, yaw_rad: float):
    """Columns ``b1, b2, b3`` (3-tuples) of ``R_d`` for force ``f`` and heading ``yaw_rad`` (module doc)."""
    nf = norm3(f_ned)
    b3 = (-float(f_ned[0]) / nf, -float(f_ned[1]) / nf, -float(f_ned[2]) / nf)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    b2 = cross3(b3, (cy, sy, 0.0))
    n2 = norm3(b2)
    if n2 < 1e-6:  # thrust axis horizontal along the heading (cannot happen within a tilt limit < 90 deg)
        b2 = (-sy, cy, 0.0)
    else:
        b2 = (b2[0] / n2, b2[1] / n2, b2[2] / n2)
    return cross3(b2, b3), b2, b3


def attitude_from_force(f_ned: np.ndarray, yaw_rad: float) -> np.ndarray:
    """Desired ``R_d`` (body->NED) whose ``-z`` axis points along ``f`` and whose heading is ``yaw_rad``."""
    b1, b2, b3 = _rd_columns(f_ned, yaw_rad)
    return np.array([[b1[0], b2[0], b3[0]], [b1[1], b2[1], b3[1]], [b1[2], b2[2], b3[2]]])


def feedforward_rates(R_d: np.ndarray, c_mps2: float, jerk_ned_mps3: np.ndarray, yawspeed_radps: float) -> np.ndarray:
    """Body rates (FRD, rad/s) that realise the reference jerk at ``R_d`` (differential flatness).

    From ``f = -c b3`` and ``d/dt b3 = q b1 - p b2``: ``p = (j . b2)/c``, ``q = -(j . b1)/c``; yaw from the ZYX
    kinematics ``psi_dot = (q sin(phi) + r cos(phi))/cos(theta)``.
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(R_d, dtype=float).tolist()
    jx, jy, jz = (float(c) for c in jerk_ned_mps3)
    p = (jx * r01 + jy * r11 + jz * r21) / c_mps2
    q = -(jx * r00 + jy * r10 + jz * r20) / c_mps2
    phi = math.atan2(r21, r22)
    theta = -math.asin(max(-1.0, min(1.0, r20)))
    cphi = math.cos(phi)
    r = (yawspeed_radps * math.cos(theta) - q * math.sin(phi)) / cphi if abs(cphi) > 1e-3 else 0.0
    return np.array([p, q, r])


def attitude_thrust_setpoint(
    a_cmd_ned_mps2: np.ndarray,
    yaw_rad: float,
    R_now: np.ndarray,
    hover_thrust: float,
    thrust_min: float,
    thrust_max: float,
    tilt_max_rad: float,
) -> tuple[np.ndarray, float, tuple[float, float, float], ControlFlags]:
    """The chain of the module doc: ``a_cmd`` -> limited ``f`` -> ``R_d`` and normalised thrust.

    Returns ``(R_d, thrust_norm, f_ned_limited, flags)``; the thrust is the limited force projected on the current
    thrust axis ``-R_now e3``, normalised with ``hover_thrust`` and clamped to ``[thrust_min, thrust_max]``.
    """
    f0 = (float(a_cmd_ned_mps2[0]), float(a_cmd_ned_mps2[1]), float(a_cmd_ned_mps2[2]) - G_MPS2)
    f, flags = limit_specific_force(f0, hover_thrust, thrust_min, thrust_max, tilt_max_rad)
    R_d = attitude_from_force(f, yaw_rad)
    c_proj = -float(f[0] * R_now[0, 2] + f[1] * R_now[1, 2] + f[2] * R_now[2, 2])
    thrust = min(max(hover_thrust * c_proj / G_MPS2, thrust_min), thrust_max)
    return R_d, thrust, f, flags
