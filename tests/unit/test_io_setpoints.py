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


def test_setpoint_message_of_each_kind_meets_its_schema() -> None:
    """The ``setpoint`` message says what went to the bridge: a carrot (position and velocity, acceleration unset),
    a trajectory sample, the velocity fallback and an attitude; unset fields are null, and each message meets the
    schema (a NaN feed-forward as ``[null, null, null]`` did not: the flight record dropped those messages)."""
    import jsonschema

    from companion.io.setpoints import setpoint_fields
    from configs.schemas import load_schema
    from configs.wire.companion import message

    validator = jsonschema.Draft202012Validator(load_schema("uav.companion_setpoint/1"))
    carrot = ControlOutput(OutputMode.POSITION, pos_ned_m=np.array([1.0, 2.0, -5.0]),
                           vel_ned_mps=np.array([0.5, 0.0, 0.0]), yaw_rad=0.3, yawspeed_radps=math.nan)
    traj = ControlOutput(OutputMode.POSITION, pos_ned_m=np.array([1.0, 2.0, -5.0]), vel_ned_mps=np.zeros(3),
                         acc_ned_mps2=np.array([0.0, 0.2, 0.0]), yaw_rad=0.3)
    fallback = ControlOutput(OutputMode.POSITION, flags=ControlFlags.NAN_STATE)
    att = ControlOutput(OutputMode.ATTITUDE, q_wxyz=Q10, thrust_norm=0.47)
    got = {}
    for name, out in (("carrot", carrot), ("traj", traj), ("fallback", fallback), ("att", att)):
        m = message("setpoint", "uav1", 12.5, step="approach", **setpoint_fields(bridge_target(out)))
        validator.validate(m)
        got[name] = m
    assert got["carrot"]["kind"] == "position" and got["carrot"]["acc_ned_mps2"] is None
    assert got["carrot"]["vel_ned_mps"] == [0.5, 0.0, 0.0] and got["carrot"]["yaw_rad"] == 0.3
    assert got["traj"]["acc_ned_mps2"] == [0.0, 0.2, 0.0]
    assert got["fallback"]["kind"] == "velocity" and got["fallback"]["pos_ned_m"] is None
    assert got["fallback"]["vel_ned_mps"] == [0.0, 0.0, 0.0]
    assert got["att"]["kind"] == "attitude" and got["att"]["thrust_norm"] == 0.47
    assert got["att"]["pos_ned_m"] is None and len(got["att"]["q_wxyz"]) == 4
