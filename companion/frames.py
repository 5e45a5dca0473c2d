"""Rotations and frame conversions of the companion (one module for perception, estimation, planning, control).

Conventions (README, "Frames"): quaternions ``[w, x, y, z]`` rotate body (FRD) to world (NED); ``R`` (3x3) maps
body to world, ``v_ned = R @ v_frd``; Euler angles ZYX (yaw, pitch, roll), ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
Names follow pytransform3d (``matrix_from_quaternion``, ``quaternion_from_matrix``). Small-vector helpers work in
plain floats because numpy's per-call overhead dominates at this size. The SITL has its own hot-path copies in
``sitl/dynamics/rotation.py`` (the companion never imports the simulator) and ``mavlink_bridge.state`` decodes
MAVLink's attitude fields itself (the link layer does not import the application).
"""

from __future__ import annotations

import math

import numpy as np


def matrix_from_quaternion(q_wxyz: np.ndarray) -> np.ndarray:
    """Quaternion ``[w, x, y, z]`` (body -> NED; normalised here) -> rotation matrix ``R`` (body -> NED).

    Raises ``ValueError`` for a non-finite or zero quaternion (callers in control loops check first).
    """
    w, x, y, z = (float(c) for c in np.asarray(q_wxyz, dtype=float).reshape(4))
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"quaternion must be finite and non-zero, got {[w, x, y, z]}")
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quaternion_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (body -> NED) -> unit quaternion ``[w, x, y, z]`` with ``w >= 0`` (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    if q[0] < 0.0:
        q = -q
    return q / math.sqrt(float(q @ q))


def matrix_from_euler_zyx(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """ZYX Euler angles -> ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (body -> NED)."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def euler_zyx_from_matrix(R: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in radians, ZYX, from body -> NED ``R``."""
    roll = math.atan2(R[2, 1], R[2, 2])
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    yaw = math.atan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


def quaternion_from_euler_zyx(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """ZYX Euler angles -> quaternion ``[w, x, y, z]`` (body -> NED), ``w >= 0``."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    q = np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                  cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])
    return -q if q[0] < 0.0 else q


def skew(w: np.ndarray) -> np.ndarray:
    """``Omega = w^``: the 3x3 skew-symmetric matrix with ``skew(w) @ p == cross(w, p)`` (eq. 12)."""
    x, y, z = (float(a) for a in np.asarray(w, dtype=float).reshape(3))
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def wrap_pi(angle_rad: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    w = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi


def cross3(a, b) -> tuple[float, float, float]:
    """Cross product of two 3-vectors as plain floats (``np.cross`` costs ~10 us per call on small arrays)."""
    ax, ay, az = float(a[0]), float(a[1]), float(a[2])
    bx, by, bz = float(b[0]), float(b[1]), float(b[2])
    return (ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx)


def norm3(a) -> float:
    """Euclidean norm of a 3-vector (plain floats)."""
    return math.sqrt(float(a[0]) ** 2 + float(a[1]) ** 2 + float(a[2]) ** 2)
