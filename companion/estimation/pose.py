"""The vehicle's pose (:class:`Pose`) and its value at a camera frame's stamp, interpolated from a short buffer
of telemetry samples.

Telemetry (LOCAL_POSITION_NED, ATTITUDE) and frames are stamped on the same clock (the autopilot's
``time_boot_ms``); a frame rendered or exposed between two samples gets the pose linearly interpolated between them
(slerp for the attitude). A stamp older than the buffer or newer than the last sample by more than
``max_extrapolation_s`` has no pose: the mission does not use such a frame for geometry.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from companion.frames import euler_zyx_from_matrix, matrix_from_quaternion


@dataclass(frozen=True)
class Pose:
    """The vehicle's estimated pose and motion at ``stamp_s`` (from telemetry, interpolated to a frame's stamp)."""

    stamp_s: float
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    q_wxyz: np.ndarray
    rates_frd_radps: np.ndarray

    @property
    def R(self) -> np.ndarray:
        """Body FRD -> NED rotation matrix."""
        return matrix_from_quaternion(self.q_wxyz)

    @property
    def yaw_rad(self) -> float:
        return float(euler_zyx_from_matrix(self.R)[2])

    @property
    def tilt_rad(self) -> float:
        """Angle between the body's down axis and the world's (roll and pitch together)."""
        return math.acos(max(-1.0, min(1.0, float(self.R[2, 2]))))

    @property
    def altitude_m(self) -> float:
        """Above home (the local origin): ``-z``."""
        return -float(self.pos_ned_m[2])


def slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """Spherical interpolation of unit quaternions ``[w, x, y, z]`` (shortest arc), ``t`` in [0, 1]."""
    a = np.asarray(q0, dtype=float)
    b = np.asarray(q1, dtype=float)
    d = float(np.dot(a, b))
    if d < 0.0:
        b, d = -b, -d
    if d > 0.9995:
        q = a + t * (b - a)
        return q / np.linalg.norm(q)
    th = math.acos(min(1.0, d))
    s = math.sin(th)
    return (math.sin((1.0 - t) * th) * a + math.sin(t * th) * b) / s


class PoseBuffer:
    """The last ``maxlen`` poses in stamp order (out-of-order and repeated stamps are dropped)."""

    def __init__(self, maxlen: int = 200, max_extrapolation_s: float = 0.05) -> None:
        self._poses: deque[Pose] = deque(maxlen=maxlen)
        self._stamps: deque[float] = deque(maxlen=maxlen)
        self.max_extrapolation_s = float(max_extrapolation_s)

    def __len__(self) -> int:
        return len(self._poses)

    @property
    def latest(self) -> Pose | None:
        return self._poses[-1] if self._poses else None

    def add(self, pose: Pose) -> bool:
        """Append a sample; False (ignored) when it is not newer than the last or not finite."""
        if not (math.isfinite(pose.stamp_s) and np.all(np.isfinite(pose.pos_ned_m))
                and np.all(np.isfinite(pose.q_wxyz))):
            return False
        if self._stamps and pose.stamp_s <= self._stamps[-1]:
            return False
        self._poses.append(pose)
        self._stamps.append(pose.stamp_s)
        return True

    def covers(self, stamp_s: float) -> bool:
        """Whether a sample at or after ``stamp_s`` is in (so :meth:`at` interpolates, not extrapolates)."""
        return bool(self._stamps) and self._stamps[-1] >= stamp_s

    def at(self, stamp_s: float) -> Pose | None:
        """The pose at ``stamp_s`` (interpolated), or None when the buffer does not cover it."""
        if not self._poses or not math.isfinite(stamp_s):
            return None
        st = self._stamps
        if stamp_s < st[0]:
            return None
        if stamp_s >= st[-1]:
            if stamp_s - st[-1] > self.max_extrapolation_s:
                return None
            p = self._poses[-1]
            return Pose(stamp_s, p.pos_ned_m + p.vel_ned_mps * (stamp_s - p.stamp_s), p.vel_ned_mps, p.q_wxyz,
                        p.rates_frd_radps)
        i = bisect.bisect_right(list(st), stamp_s)
        a, b = self._poses[i - 1], self._poses[i]
        t = (stamp_s - a.stamp_s) / (b.stamp_s - a.stamp_s)
        lerp = lambda x, y: (1.0 - t) * np.asarray(x) + t * np.asarray(y)  # noqa: E731
        return Pose(stamp_s, lerp(a.pos_ned_m, b.pos_ned_m), lerp(a.vel_ned_mps, b.vel_ned_mps),
                    slerp(a.q_wxyz, b.q_wxyz, t), lerp(a.rates_frd_radps, b.rates_frd_radps))
