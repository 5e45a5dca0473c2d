"""Rotation helpers shared by the SITL: quaternions ``[w, x, y, z]`` rotating body (FRD) to NED, Euler ZYX.

Plain-float math (no small-array numpy calls in the hot paths: they cost ~1 us each at 400 Hz).
"""

from __future__ import annotations

import math

import numpy as np


def wrap_pi(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    w = math.fmod(a + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi


def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] (body->NED) -> 3x3 matrix R with ``v_ned = R @ v_body``."""
    w, x, y, z = (float(c) for c in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def dcm_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (body->NED) -> unit quaternion [w, x, y, z] with w >= 0 (Shepperd's method)."""
    return np.array(dcm_to_quat_f(*(float(c) for c in np.asarray(R, dtype=float).reshape(9))))


def dcm_to_quat_f(r00: float, r01: float, r02: float, r10: float, r11: float, r12: float, r20: float, r21: float,
                  r22: float) -> tuple[float, float, float, float]:
    """:func:`dcm_to_quat` on the nine elements (row by row) in plain floats: (w, x, y, z), w >= 0."""
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        w, x, y, z = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        w, x, y, z = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        w, x, y, z = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        w, x, y, z = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return w / n, x / n, y / n, z / n


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a*b (apply b first, then a)."""
    aw, ax, ay, az = (float(c) for c in a)
    bw, bx, by, bz = (float(c) for c in b)
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]], dtype=float)


def quat_from_rotvec(v: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, rad) -> unit quaternion."""
    x, y, z = (float(c) for c in v)
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-12:
        return np.array([1.0, 0.5 * x, 0.5 * y, 0.5 * z]) / math.sqrt(1.0 + 0.25 * (x * x + y * y + z * z))
    s = math.sin(0.5 * a) / a
    return np.array([math.cos(0.5 * a), x * s, y * s, z * s])


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Unit quaternion -> rotation vector of the shortest equivalent rotation (angle <= pi)."""
    w, x, y, z = (float(c) for c in q)
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return np.array([2.0 * x, 2.0 * y, 2.0 * z])
    a = 2.0 * math.atan2(s, w)
    return np.array([x, y, z]) * (a / s)


def quat_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Euler ZYX (yaw, then pitch, then roll) -> quaternion [w, x, y, z] body->NED."""
    return np.array(quat_from_euler_f(roll_rad, pitch_rad, yaw_rad))


def quat_from_euler_f(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """:func:`quat_from_euler` in plain floats."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """Quaternion [w, x, y, z] -> (roll, pitch, yaw) ZYX, yaw in (-pi, pi]."""
    w, x, y, z = (float(c) for c in q)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = wrap_pi(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
    return np.array([roll, pitch, yaw])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product (``np.cross`` costs ~20 us on 3-vectors; this ~1 us)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
