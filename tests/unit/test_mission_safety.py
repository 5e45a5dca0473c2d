"""``bound_setpoint`` (companion/mission/safety.py): the envelope every mission setpoint is held to.

Independent answers: the clipped point's distance and bearing from home, the band's edges, the speed's norm.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control.types import ControlOutput, OutputMode
from companion.mission.safety import bound_setpoint, hold_output
from configs.mission import SafetyConfig

CFG = SafetyConfig(geofence_radius_m=400.0, max_altitude_m=120.0, min_altitude_m=2.0, max_speed_mps=4.0)
HOLD = np.array([10.0, -20.0, -30.0])


def _pos(p, v=(0.0, 0.0, 0.0), a=(0.1, 0.2, 0.3), yaw=0.4) -> ControlOutput:
    return ControlOutput(OutputMode.POSITION, pos_ned_m=np.array(p, float), vel_ned_mps=np.array(v, float),
                         acc_ned_mps2=np.array(a, float), yaw_rad=yaw, yawspeed_radps=0.05)


def test_inside_the_envelope_passes_unchanged():
    out, clipped = bound_setpoint(_pos((100.0, -50.0, -30.0), (1.0, 2.0, -0.5)), CFG, HOLD)
    assert clipped == []
    np.testing.assert_array_equal(out.pos_ned_m, [100.0, -50.0, -30.0])
    np.testing.assert_array_equal(out.vel_ned_mps, [1.0, 2.0, -0.5])
    np.testing.assert_array_equal(out.acc_ned_mps2, [0.1, 0.2, 0.3])
    assert out.yaw_rad == 0.4 and out.yawspeed_radps == 0.05


def test_outside_the_geofence_is_clipped_onto_the_circle():
    p = np.array([-500.0, 300.0, -40.0])  # 583 m from home
    out, clipped = bound_setpoint(_pos(p, (3.0, 0.0, 0.0)), CFG, HOLD)
    assert clipped == ["geofence"]
    assert math.hypot(*out.pos_ned_m[:2]) == pytest.approx(400.0, rel=1e-12)
    assert math.atan2(out.pos_ned_m[1], out.pos_ned_m[0]) == pytest.approx(math.atan2(300.0, -500.0), abs=1e-12)
    assert out.pos_ned_m[2] == -40.0  # altitude untouched
    np.testing.assert_array_equal(out.vel_ned_mps, 0.0)  # a clipped position must not be flown through
    assert np.all(np.isnan(out.acc_ned_mps2))
    assert out.yaw_rad == 0.4


@pytest.mark.parametrize("z, z_want", [(-150.0, -120.0), (-1.0, -2.0), (0.5, -2.0)])
def test_altitude_outside_the_band_is_clipped_to_its_edge(z, z_want):
    out, clipped = bound_setpoint(_pos((5.0, 6.0, z), (0.5, 0.0, -1.0)), CFG, HOLD)
    assert clipped == ["altitude"]
    assert out.pos_ned_m[2] == z_want
    np.testing.assert_array_equal(out.pos_ned_m[:2], [5.0, 6.0])
    np.testing.assert_array_equal(out.vel_ned_mps, 0.0)


def test_speed_above_the_limit_is_scaled_keeping_the_direction():
    out, clipped = bound_setpoint(_pos((1.0, 2.0, -10.0), (6.0, -8.0, 0.0)), CFG, HOLD)  # 10 m/s
    assert clipped == ["speed"]
    np.testing.assert_allclose(out.vel_ned_mps, [2.4, -3.2, 0.0], atol=1e-12)
    np.testing.assert_array_equal(out.pos_ned_m, [1.0, 2.0, -10.0])
    np.testing.assert_array_equal(out.acc_ned_mps2, [0.1, 0.2, 0.3])  # feed-forward kept: the position is inside
    out, clipped = bound_setpoint(_pos((1.0, 2.0, -10.0), (0.0, 0.0, -4.0)), CFG, HOLD)  # at the limit: kept
    assert clipped == []


def test_a_nan_velocity_means_unset_and_is_kept():
    out, clipped = bound_setpoint(_pos((1.0, 2.0, -10.0), (math.nan, math.nan, math.nan)), CFG, HOLD)
    assert clipped == [] and np.all(np.isnan(out.vel_ned_mps))


def test_a_non_finite_position_becomes_the_hold():
    for bad in ([math.nan, 0.0, -10.0], [0.0, math.inf, -10.0], [0.0, 0.0, math.nan]):
        out, clipped = bound_setpoint(_pos(bad), CFG, HOLD)
        assert clipped == ["non-finite position: hold"]
        np.testing.assert_array_equal(out.pos_ned_m, HOLD)
    # a hold outside the envelope is itself clipped
    out, clipped = bound_setpoint(_pos([math.nan] * 3), CFG, np.array([0.0, 0.0, -0.2]))
    assert clipped == ["non-finite position: hold", "altitude"] and out.pos_ned_m[2] == -2.0


def test_an_attitude_output_passes_unchanged():
    att = ControlOutput(OutputMode.ATTITUDE, q_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), thrust_norm=0.5,
                        pos_ned_m=np.array([900.0, 0.0, -300.0]), vel_ned_mps=np.array([20.0, 0.0, 0.0]))
    out, clipped = bound_setpoint(att, CFG, HOLD)
    assert out is att and clipped == []


def test_hold_output_is_a_zero_velocity_copy():
    p = np.array([1.0, 2.0, -3.0])
    h = hold_output(p, 0.7)
    p[0] = 99.0
    assert h.mode is OutputMode.POSITION and h.yaw_rad == 0.7
    np.testing.assert_array_equal(h.pos_ned_m, [1.0, 2.0, -3.0])
    np.testing.assert_array_equal(h.vel_ned_mps, 0.0)


def test_same_output_compares_what_the_bridge_is_sent() -> None:
    import numpy as np

    from companion.control.types import ControlOutput, OutputMode
    from companion.io.setpoints import same_output

    a = ControlOutput(OutputMode.POSITION, pos_ned_m=np.array([1.0, 2.0, -5.0]), yaw_rad=0.5)
    b = ControlOutput(OutputMode.POSITION, pos_ned_m=np.array([1.0, 2.0, -5.0]), yaw_rad=0.5)
    assert same_output(a, b) and same_output(None, None) and not same_output(a, None)
    assert not same_output(a, ControlOutput(OutputMode.POSITION, pos_ned_m=np.array([1.0, 2.0, -5.01]), yaw_rad=0.5))
    assert not same_output(a, ControlOutput(OutputMode.POSITION, pos_ned_m=np.array([1.0, 2.0, -5.0]), yaw_rad=0.6))
    assert not same_output(a, ControlOutput(OutputMode.ATTITUDE, pos_ned_m=np.array([1.0, 2.0, -5.0]), yaw_rad=0.5))
