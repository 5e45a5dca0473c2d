"""Controller outputs become the bridge's setpoint types; fallbacks never carry a non-finite value."""

import math

import numpy as np

from companion.control.types import ControlFlags, ControlOutput, OutputMode
from companion.io.setpoints import bridge_target
from mavlink_bridge import AttitudeTarget, PositionTarget, VelocityTarget

Q10 = np.array([math.cos(0.05), math.sin(0.05), 0.0, 0.0])  # 5.7 deg roll


def test_attitude_output_with_and_without_rates() -> None:
    t = bridge_target(ControlOutput(OutputMode.ATTITUDE, q_wxyz=Q10, thrust_norm=0.47,
                                    rates_ff_frd_radps=np.array([0.0, 0.1, -0.2])))
    assert isinstance(t, AttitudeTarget)
    np.testing.assert_allclose(t.q_wxyz, Q10)
    assert t.thrust_norm == 0.47
    np.testing.assert_allclose(t.rates_frd_radps, [0.0, 0.1, -0.2])
    t2 = bridge_target(ControlOutput(OutputMode.ATTITUDE, q_wxyz=Q10, thrust_norm=0.47))
    assert t2.rates_frd_radps is None


def test_position_output_and_its_fallback() -> None:
    t = bridge_target(ControlOutput(OutputMode.POSITION, pos_ned_m=np.array([1.0, 2.0, -5.0]),
                                    vel_ned_mps=np.array([0.5, 0.0, 0.0]), acc_ned_mps2=np.zeros(3),
                                    yaw_rad=0.3, yawspeed_radps=0.0))
    assert isinstance(t, PositionTarget)
    np.testing.assert_allclose(t.pos_ned_m, [1.0, 2.0, -5.0])
    assert t.yaw_rad == 0.3
    fb = bridge_target(ControlOutput(OutputMode.POSITION, flags=ControlFlags.NAN_STATE))
    assert isinstance(fb, VelocityTarget)
    assert np.all(np.isfinite(fb.vel_ned_mps)) and fb.yaw_rad is None
