"""Motion setpoints, their MAVLink encoding, and the stream thread that sends the latest one at a fixed rate.

Frames and units: LOCAL_NED about the autopilot's local origin (m, m/s, m/s^2), yaw rad (0 = north, clockwise),
body rates FRD rad/s, attitude quaternion ``[w, x, y, z]`` body FRD -> NED, thrust normalised 0..1.
Type masks follow MAVLink POSITION_TARGET_TYPEMASK / ATTITUDE_TARGET_TYPEMASK (bit set = field ignored), as
MAVSDK sends them: position + yaw = 2552, velocity + yaw = 2503, attitude without rates = 7.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mavlink_bridge.errors import SetpointError

MAV_FRAME_LOCAL_NED = 1

# POSITION_TARGET_TYPEMASK bits (1 = ignore)
PT_IGNORE_POS = 0b111
PT_IGNORE_VEL = 0b111 << 3
PT_IGNORE_ACC = 0b111 << 6
PT_FORCE = 1 << 9
PT_IGNORE_YAW = 1 << 10
PT_IGNORE_YAW_RATE = 1 << 11
PT_IGNORE_ALL = PT_IGNORE_POS | PT_IGNORE_VEL | PT_IGNORE_ACC | PT_IGNORE_YAW | PT_IGNORE_YAW_RATE  # 3583

# ATTITUDE_TARGET_TYPEMASK bits (1 = ignore)
AT_IGNORE_RATES = 0b111
AT_IGNORE_THROTTLE = 1 << 6
AT_IGNORE_ATTITUDE = 1 << 7


def _vec3(v: Any, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,):
        raise SetpointError(f"{name} must have 3 components, got shape {np.shape(v)}")
    if not np.all(np.isfinite(a)):
        raise SetpointError(f"{name} must be finite, got {a.tolist()}")
    return a


def _opt_vec3(v: Any, name: str) -> np.ndarray | None:
    return None if v is None else _vec3(v, name)


def _opt_scalar(v: float | None, name: str) -> float | None:
    if v is None:
        return None
    f = float(v)
    if not math.isfinite(f):
        raise SetpointError(f"{name} must be finite, got {v!r}")
    return f


def _thrust(v: float | None, name: str) -> float | None:
    f = _opt_scalar(v, name)
    if f is not None and not 0.0 <= f <= 1.0:
        raise SetpointError(f"{name} must lie in [0, 1], got {f}")
    return f


@dataclass(frozen=True, eq=False)
class PositionTarget:
    """Position in LOCAL_NED, optional velocity / acceleration feed-forward, optional yaw and/or yaw rate."""

    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray | None = None
    acc_ned_mps2: np.ndarray | None = None
    yaw_rad: float | None = None
    yaw_rate_radps: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "pos_ned_m", _vec3(self.pos_ned_m, "pos_ned_m"))
        object.__setattr__(self, "vel_ned_mps", _opt_vec3(self.vel_ned_mps, "vel_ned_mps"))
        object.__setattr__(self, "acc_ned_mps2", _opt_vec3(self.acc_ned_mps2, "acc_ned_mps2"))
        object.__setattr__(self, "yaw_rad", _opt_scalar(self.yaw_rad, "yaw_rad"))
        object.__setattr__(self, "yaw_rate_radps", _opt_scalar(self.yaw_rate_radps, "yaw_rate_radps"))


@dataclass(frozen=True, eq=False)
class VelocityTarget:
    """Velocity in LOCAL_NED, optional acceleration feed-forward, optional yaw and/or yaw rate."""

    vel_ned_mps: np.ndarray
    acc_ned_mps2: np.ndarray | None = None
    yaw_rad: float | None = None
    yaw_rate_radps: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "vel_ned_mps", _vec3(self.vel_ned_mps, "vel_ned_mps"))
        object.__setattr__(self, "acc_ned_mps2", _opt_vec3(self.acc_ned_mps2, "acc_ned_mps2"))
        object.__setattr__(self, "yaw_rad", _opt_scalar(self.yaw_rad, "yaw_rad"))
        object.__setattr__(self, "yaw_rate_radps", _opt_scalar(self.yaw_rate_radps, "yaw_rate_radps"))


@dataclass(frozen=True, eq=False)
class AttitudeTarget:
    """Attitude quaternion body -> NED with normalised collective thrust 0..1, optional body-rate feed-forward.

    ``climb_norm`` (0..1, 0.5 = hold altitude) is ArduPilot's default meaning of the thrust field;
    give exactly one of ``thrust_norm`` and ``climb_norm``. The dialect refuses the one its autopilot would
    misread.
    """

    q_wxyz: np.ndarray
    thrust_norm: float | None = None
    rates_frd_radps: np.ndarray | None = None
    climb_norm: float | None = None

    def __post_init__(self) -> None:
        q = np.asarray(self.q_wxyz, dtype=float).reshape(-1)
        if q.shape != (4,) or not np.all(np.isfinite(q)):
            raise SetpointError(f"q_wxyz must be 4 finite numbers, got {np.asarray(self.q_wxyz).tolist()}")
        n = float(np.linalg.norm(q))
        if abs(n - 1.0) > 1e-3:
            raise SetpointError(f"q_wxyz must be a unit quaternion (|q| = {n:.6f})")
        object.__setattr__(self, "q_wxyz", q / n)
        object.__setattr__(self, "thrust_norm", _thrust(self.thrust_norm, "thrust_norm"))
        object.__setattr__(self, "climb_norm", _thrust(self.climb_norm, "climb_norm"))
        object.__setattr__(self, "rates_frd_radps", _opt_vec3(self.rates_frd_radps, "rates_frd_radps"))
        if (self.thrust_norm is None) == (self.climb_norm is None):
            raise SetpointError("give exactly one of thrust_norm and climb_norm")


@dataclass(frozen=True, eq=False)
class RatesTarget:
    """Body rates FRD (rad/s) with normalised collective thrust 0..1."""

    rates_frd_radps: np.ndarray
    thrust_norm: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "rates_frd_radps", _vec3(self.rates_frd_radps, "rates_frd_radps"))
        t = _thrust(self.thrust_norm, "thrust_norm")
        if t is None:
            raise SetpointError("thrust_norm is required")
        object.__setattr__(self, "thrust_norm", t)


Target = PositionTarget | VelocityTarget | AttitudeTarget | RatesTarget


def check_limits(t: Target, max_distance_m: float, max_speed_mps: float, max_accel_mps2: float,
                 max_rate_radps: float) -> None:
    """Refuse (never clamp) a setpoint outside the configured bounds. Raises :class:`SetpointError`."""

    def lim(v: np.ndarray | None, bound: float, what: str) -> None:
        if v is not None and float(np.linalg.norm(v)) > bound:
            raise SetpointError(f"{what} |{np.round(v, 3).tolist()}| = {np.linalg.norm(v):.3f} exceeds {bound}")

    if isinstance(t, PositionTarget):
        lim(t.pos_ned_m, max_distance_m, "pos_ned_m")
    if isinstance(t, (PositionTarget, VelocityTarget)):
        lim(t.vel_ned_mps, max_speed_mps, "vel_ned_mps")
        lim(t.acc_ned_mps2, max_accel_mps2, "acc_ned_mps2")
        if t.yaw_rate_radps is not None and abs(t.yaw_rate_radps) > max_rate_radps:
            raise SetpointError(f"yaw_rate_radps {t.yaw_rate_radps} exceeds {max_rate_radps}")
    if isinstance(t, (AttitudeTarget, RatesTarget)) and t.rates_frd_radps is not None:
        if float(np.max(np.abs(t.rates_frd_radps))) > max_rate_radps:
            raise SetpointError(f"rates_frd_radps {t.rates_frd_radps.tolist()} exceed {max_rate_radps}")


def position_type_mask(pos: bool, vel: bool, acc: bool, yaw: bool, yaw_rate: bool) -> int:
    """POSITION_TARGET_TYPEMASK for the fields given (complete 3-axis vectors)."""
    m = PT_IGNORE_ALL
    if pos:
        m &= ~PT_IGNORE_POS
    if vel:
        m &= ~PT_IGNORE_VEL
    if acc:
        m &= ~PT_IGNORE_ACC
    if yaw:
        m &= ~PT_IGNORE_YAW
    if yaw_rate:
        m &= ~PT_IGNORE_YAW_RATE
    return m


def encode(mav: Any, t: Target, time_boot_ms: int, target_system: int, target_component: int,
           thrust_field: float | None = None) -> Any:
    """Build the MAVLink message for ``t`` (SET_POSITION_TARGET_LOCAL_NED or SET_ATTITUDE_TARGET).

    ``thrust_field``: the value to put in SET_ATTITUDE_TARGET.thrust (the dialect decides its meaning).
    """
    tb = int(time_boot_ms) & 0xFFFFFFFF
    if isinstance(t, (PositionTarget, VelocityTarget)):
        pos = t.pos_ned_m if isinstance(t, PositionTarget) else None
        vel = t.vel_ned_mps
        acc = t.acc_ned_mps2
        mask = position_type_mask(pos is not None, vel is not None, acc is not None,
                                  t.yaw_rad is not None, t.yaw_rate_radps is not None)
        p = pos if pos is not None else np.zeros(3)
        v = vel if vel is not None else np.zeros(3)
        a = acc if acc is not None else np.zeros(3)
        return mav.set_position_target_local_ned_encode(
            tb, target_system, target_component, MAV_FRAME_LOCAL_NED, mask,
            float(p[0]), float(p[1]), float(p[2]), float(v[0]), float(v[1]), float(v[2]),
            float(a[0]), float(a[1]), float(a[2]),
            float(t.yaw_rad or 0.0), float(t.yaw_rate_radps or 0.0),
        )
    if isinstance(t, AttitudeTarget):
        mask = 0 if t.rates_frd_radps is not None else AT_IGNORE_RATES
        r = t.rates_frd_radps if t.rates_frd_radps is not None else np.zeros(3)
        thrust = thrust_field if thrust_field is not None else t.thrust_norm
        return mav.set_attitude_target_encode(
            tb, target_system, target_component, mask, [float(x) for x in t.q_wxyz],
            float(r[0]), float(r[1]), float(r[2]), float(thrust),
        )
    if isinstance(t, RatesTarget):
        r = t.rates_frd_radps
        return mav.set_attitude_target_encode(
            tb, target_system, target_component, AT_IGNORE_ATTITUDE, [1.0, 0.0, 0.0, 0.0],
            float(r[0]), float(r[1]), float(r[2]),
            float(thrust_field if thrust_field is not None else t.thrust_norm),
        )
    raise SetpointError(f"not a setpoint: {type(t).__name__}")


class SetpointStreamer:
    """A thread that sends the latest setpoint at ``rate_hz`` on an absolute schedule, so a slow caller never
    stalls the stream. ``send_fn(target)`` does the encoding and the sending (and may raise; counted, not fatal).

    ``resend_period_fn(target)`` returns the re-send period for a target (``None`` = every tick); ArduPilot's
    one-shot position targets use it. The first frame of a new target goes out at once.
    """

    def __init__(self, send_fn: Callable[[Target], None], rate_hz: float,
                 resend_period_fn: Callable[[Target], float | None] | None = None,
                 clock: Callable[[], float] = time.monotonic, history: int = 4096) -> None:
        if not 0.0 < rate_hz <= 1000.0:
            raise ValueError(f"rate_hz {rate_hz} outside (0, 1000]")
        self.period_s = 1.0 / rate_hz
        self._send_fn = send_fn
        self._resend = resend_period_fn
        self._clock = clock
        self._lock = threading.Lock()
        self._target: Target | None = None
        self._fresh = False
        self._active = False
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._last_sent_t = -math.inf
        self.send_times: deque[float] = deque(maxlen=history)
        self.sent = 0
        self.errors = 0
        self.last_error: str | None = None
        self.stop_reason: str | None = None
        self._thread = threading.Thread(target=self._run, name="setpoint-stream", daemon=True)
        self._thread.start()

    def set(self, target: Target) -> None:
        """Replace the setpoint; if streaming, it goes out at once and then every tick."""
        with self._lock:
            self._target = target
            self._fresh = True
        self._wake.set()

    def clear(self) -> None:
        """Stop and forget the setpoint (after a landing: an old target must never be resumed on the ground)."""
        with self._lock:
            self._active = False
            self._target = None
            self.stop_reason = "cleared"
        self._wake.set()

    @property
    def target(self) -> Target | None:
        with self._lock:
            return self._target

    @property
    def active(self) -> bool:
        return self._active

    def start(self) -> None:
        """Start (or resume) streaming the current setpoint. Raises :class:`SetpointError` if none is set."""
        with self._lock:
            if self._target is None:
                raise SetpointError("no setpoint set: set one before starting the stream")
            self._fresh = True
            self._active = True
            self.stop_reason = None
        self._wake.set()

    def stop(self, reason: str = "stopped by the application") -> None:
        """Stop sending (the setpoint is kept; ``start`` resumes it)."""
        with self._lock:
            self._active = False
            self.stop_reason = reason
        self._wake.set()

    def close(self) -> None:
        self._active = False
        self._stop.set()
        self._wake.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        next_t = self._clock()
        while not self._stop.is_set():
            if not self._active:
                self._wake.wait(0.5)
                self._wake.clear()
                next_t = self._clock()
                continue
            now = self._clock()
            dt = next_t - now
            if dt > 0 and not self._fresh:
                self._wake.wait(dt)
                self._wake.clear()
                continue
            with self._lock:
                if not self._active:
                    continue
                target, fresh = self._target, self._fresh
                self._fresh = False
            now = self._clock()
            if fresh:
                next_t = now  # a new setpoint restarts the schedule
            period = self._resend(target) if (self._resend is not None and target is not None) else None
            due = fresh or period is None or now - self._last_sent_t >= period - 1e-6
            if target is not None and due:
                try:
                    self._send_fn(target)
                    self.sent += 1
                    self._last_sent_t = now
                    self.send_times.append(now)
                except Exception as exc:  # a closed link or a dialect refusal: counted, the thread goes on
                    self.errors += 1
                    self.last_error = str(exc)
            next_t += self.period_s
            if next_t < self._clock() - self.period_s:  # fell far behind (process suspended): resynchronise
                next_t = self._clock() + self.period_s
