"""Hand-over of a controller output (``companion.control.ControlOutput``) to the MAVLink bridge's setpoint types.

Attitude output -> ``AttitudeTarget`` (q body->NED + normalised thrust, feed-forward body rates when finite);
position output -> ``PositionTarget`` (position + velocity + acceleration feed-forward where finite, yaw). A position output
whose position is not finite (the controller's fallback) becomes a velocity target, so nothing non-finite is
ever offered to the bridge (which validates again before sending).
"""

from __future__ import annotations

import math

import numpy as np

from companion.control.types import ControlOutput, OutputMode
from mavlink_bridge import AttitudeTarget, PositionTarget, VelocityTarget


def bridge_target(out: ControlOutput) -> AttitudeTarget | PositionTarget | VelocityTarget:
    """The bridge setpoint that carries ``out`` (fallbacks included)."""
    if out.mode is OutputMode.ATTITUDE:
        rates = out.rates_ff_frd_radps if np.all(np.isfinite(out.rates_ff_frd_radps)) else None
        return AttitudeTarget(out.q_wxyz, thrust_norm=float(out.thrust_norm), rates_frd_radps=rates)
    yaw = out.yaw_rad if math.isfinite(out.yaw_rad) else None
    if not np.all(np.isfinite(out.pos_ned_m)):
        vel = out.vel_ned_mps if np.all(np.isfinite(out.vel_ned_mps)) else np.zeros(3)
        return VelocityTarget(vel, yaw_rad=yaw, yaw_rate_radps=0.0)
    vel = out.vel_ned_mps if np.all(np.isfinite(out.vel_ned_mps)) else None  # unset feed-forward: not sent
    acc = out.acc_ned_mps2 if np.all(np.isfinite(out.acc_ned_mps2)) else None
    return PositionTarget(out.pos_ned_m, vel, acc, yaw_rad=yaw,
                          yaw_rate_radps=out.yawspeed_radps if math.isfinite(out.yawspeed_radps) else None)


def setpoint_fields(target: AttitudeTarget | PositionTarget | VelocityTarget) -> dict:
    """The ``setpoint`` message's fields for what went to the bridge: its kind (``position``, ``velocity`` or
    ``attitude``) and each field it sets, None where it leaves one unset (a feed-forward not sent)."""
    f: dict = {"kind": "attitude", "pos_ned_m": None, "vel_ned_mps": None, "acc_ned_mps2": None, "yaw_rad": None,
               "q_wxyz": None, "thrust_norm": None}
    if isinstance(target, AttitudeTarget):
        f.update(q_wxyz=target.q_wxyz, thrust_norm=target.thrust_norm)
        return f
    f.update(kind="position" if isinstance(target, PositionTarget) else "velocity", vel_ned_mps=target.vel_ned_mps,
             acc_ned_mps2=target.acc_ned_mps2, yaw_rad=target.yaw_rad)
    if isinstance(target, PositionTarget):
        f["pos_ned_m"] = target.pos_ned_m
    return f


_SENT_FIELDS = ("q_wxyz", "thrust_norm", "rates_ff_frd_radps", "pos_ned_m", "vel_ned_mps", "acc_ned_mps2", "yaw_rad",
                "yawspeed_radps")


def same_output(a: ControlOutput | None, b: ControlOutput | None) -> bool:
    """Whether ``a`` and ``b`` give the same bridge setpoint: same mode and every sent field equal (NaN equals
    NaN: an unset feed-forward)."""
    if a is None or b is None:
        return a is b
    if a.mode is not b.mode:
        return False
    return all(np.array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), equal_nan=True)
               for f in _SENT_FIELDS)
