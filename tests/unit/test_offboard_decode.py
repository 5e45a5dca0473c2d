"""Offboard decoding per type mask and frame (PX4 rules), bounds, and the proof-of-life monitor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.autopilot.offboard import (
    FRAME_BODY_NED,
    FRAME_LOCAL_NED,
    OffboardStream,
    decode_attitude_target,
    decode_position_target_local_ned,
)
from sitl.autopilot.types import AttitudeSetpoint, RatesSetpoint, TrajectorySetpoint
from sitl.dynamics.rotation import quat_from_euler

Q_LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
POS, VEL, ACC = (1.0, 2.0, -3.0), (0.5, -0.25, 0.1), (0.2, 0.3, -0.4)


def pt(mask: int, frame: int = FRAME_LOCAL_NED, q=Q_LEVEL, pos=POS, vel=VEL, acc=ACC, yaw=0.7, yaw_rate=0.1):
    return decode_position_target_local_ned(mask, frame, pos, vel, acc, yaw, yaw_rate, q)


def nanpat(v: np.ndarray) -> list[bool]:
    return [bool(math.isnan(x)) for x in v]


def test_mavsdk_position_mask_2552():
    d = pt(2552)  # MAVSDK set_position_ned: x,y,z + yaw
    sp = d.setpoint
    assert isinstance(sp, TrajectorySetpoint) and d.error is None
    np.testing.assert_allclose(sp.pos_ned_m, POS)
    assert nanpat(sp.vel_ned_mps) == [True] * 3 and nanpat(sp.acc_ned_mps2) == [True] * 3
    assert sp.yaw_rad == pytest.approx(0.7) and math.isnan(sp.yawspeed_radps)


def test_mavsdk_velocity_mask_2503_and_pos_vel_2496_and_full_2048():
    sp = pt(2503).setpoint
    assert nanpat(sp.pos_ned_m) == [True] * 3
    np.testing.assert_allclose(sp.vel_ned_mps, VEL)
    sp = pt(2496).setpoint
    np.testing.assert_allclose(sp.pos_ned_m, POS)
    np.testing.assert_allclose(sp.vel_ned_mps, VEL)
    assert nanpat(sp.acc_ned_mps2) == [True] * 3
    sp = pt(2048).setpoint
    np.testing.assert_allclose(sp.acc_ned_mps2, ACC)
    assert sp.yaw_rad == pytest.approx(0.7) and math.isnan(sp.yawspeed_radps)


def test_each_axis_separately():
    # ignore y position and vx only: PX4 handles each axis on its own
    sp = pt(2 | 8 | 64 | 128 | 256 | 1024 | 2048).setpoint
    assert nanpat(sp.pos_ned_m) == [False, True, False]
    assert nanpat(sp.vel_ned_mps) == [True, False, False]
    assert sp.pos_ned_m[0] == 1.0 and sp.pos_ned_m[2] == -3.0 and sp.vel_ned_mps[1] == -0.25
    assert math.isnan(sp.yaw_rad) and math.isnan(sp.yawspeed_radps)


def test_acceleration_only_3135():
    sp = pt(3135).setpoint
    assert nanpat(sp.pos_ned_m) == [True] * 3 and nanpat(sp.vel_ned_mps) == [True] * 3
    np.testing.assert_allclose(sp.acc_ned_mps2, ACC)


def test_body_ned_rotates_velocity_by_yaw_only_and_drops_position():
    q = quat_from_euler(0.2, -0.1, math.radians(90.0))  # heading east, tilted
    sp = pt(1479 & ~7 | 7, frame=FRAME_BODY_NED, q=q, vel=(1.0, 0.0, 0.5)).setpoint  # velocity + yaw rate
    assert nanpat(sp.pos_ned_m) == [True] * 3
    # forward 1 m/s while facing east -> east 1 m/s; z passes through as NED down (no tilt applied)
    np.testing.assert_allclose(sp.vel_ned_mps, [0.0, 1.0, 0.5], atol=1e-9)
    assert sp.yawspeed_radps == pytest.approx(0.1)


def test_body_ned_positions_ignored_even_if_set():
    d = pt(3576, frame=FRAME_BODY_NED)  # only position set: position ignored in BODY_NED -> nothing left
    assert d.setpoint is None and "invalid" in d.error


def test_body_ned_acceleration_uses_full_attitude():
    q = quat_from_euler(0.0, math.radians(90.0), 0.0)  # nose up: body x points up (-z NED)
    sp = pt(0b110000111111, frame=FRAME_BODY_NED, q=q, acc=(1.0, 0.0, 0.0)).setpoint
    np.testing.assert_allclose(sp.acc_ned_mps2, [0.0, 0.0, -1.0], atol=1e-9)


@pytest.mark.parametrize("frame", [0, 6, 7, 9, 11])
def test_other_frames_rejected(frame):
    d = pt(2552, frame=frame)
    assert d.setpoint is None and "frame" in d.error


def test_force_with_acceleration_rejected_and_yaw_only_invalid():
    assert pt(3135 | 512).setpoint is None
    d = pt(0b001111111111 & ~1024)  # only yaw
    assert d.setpoint is None and "invalid" in d.error


@pytest.mark.parametrize("field,value", [("pos", (float("nan"), 0.0, -2.0)), ("pos", (1e9, 0.0, -2.0)),
                                         ("pos", (float("inf"), 0, 0))])
def test_nan_and_absurd_positions_refused(field, value):
    d = pt(2552, pos=value)
    assert d.setpoint is None and d.error


def test_nan_in_ignored_field_is_fine_and_absurd_velocity_refused():
    assert pt(2552, vel=(float("nan"),) * 3).setpoint is not None
    assert pt(2503, vel=(500.0, 0.0, 0.0)).setpoint is None
    assert pt(2552, yaw_rate=float("nan")).setpoint is not None  # yaw rate ignored by 2552


def test_attitude_mask_7_from_mavsdk():
    q = (0.99905, 0.04362, 0.0, 0.0)  # set_attitude(5 deg, 0, 0, 0.6)
    d = decode_attitude_target(7, q, (0.0, 0.0, 0.0), 0.6)
    sp = d.setpoint
    assert isinstance(sp, AttitudeSetpoint)
    assert sp.thrust_norm == pytest.approx(0.6)
    assert np.linalg.norm(sp.q_wxyz) == pytest.approx(1.0)
    assert math.degrees(2 * math.asin(sp.q_wxyz[1])) == pytest.approx(5.0, abs=0.01)
    assert math.isnan(sp.yawspeed_ff_radps)  # bit 4 set: no yaw feed-forward


def test_attitude_yaw_rate_feed_forward_when_bit4_clear():
    sp = decode_attitude_target(3, (1.0, 0, 0, 0), (9.0, 9.0, 0.3), 0.5).setpoint
    assert sp.yawspeed_ff_radps == pytest.approx(0.3)


def test_rates_mask_128():
    sp = decode_attitude_target(128, (0.0, 0.0, 0.0, 0.0), (0.1, -0.2, 0.3), 0.55).setpoint
    assert isinstance(sp, RatesSetpoint)
    np.testing.assert_allclose(sp.rates_frd_radps, [0.1, -0.2, 0.3])
    assert sp.thrust_norm == pytest.approx(0.55)


def test_nothing_to_do_and_bad_thrust_and_bad_quaternion():
    assert decode_attitude_target(128 | 1 | 2, (1, 0, 0, 0), (0, 0, 0), 0.5).setpoint is None
    assert decode_attitude_target(7, (1, 0, 0, 0), (0, 0, 0), 1.5).setpoint is None
    assert decode_attitude_target(7, (1, 0, 0, 0), (0, 0, 0), -0.2).setpoint is None
    assert decode_attitude_target(7, (1, 0, 0, 0), (0, 0, 0), float("nan")).setpoint is None
    assert decode_attitude_target(7, (0, 0, 0, 0), (0, 0, 0), 0.5).setpoint is None
    assert decode_attitude_target(7, (float("nan"), 0, 0, 0), (0, 0, 0), 0.5).setpoint is None
    assert decode_attitude_target(7 | 64, (1, 0, 0, 0), (0, 0, 0), 0.5).setpoint is None
    assert decode_attitude_target(128, (0, 0, 0, 0), (100.0, 0, 0), 0.5).setpoint is None


def test_thrust_body_bit32_uses_negated_z():
    sp = decode_attitude_target(7 | 32, (1, 0, 0, 0), (0, 0, 0), 0.0, thrust_body=(0.0, 0.0, -0.4)).setpoint
    assert sp.thrust_norm == pytest.approx(0.4)


def test_proof_of_life():
    s = OffboardStream()
    assert not s.alive(0.0, 1.0)
    sp = pt(2552).setpoint
    s.on_setpoint(10.0, sp)
    assert s.alive(10.9, 1.0) and s.alive(11.0, 1.0) and not s.alive(11.01, 1.0)
    assert s.count == 1 and s.setpoint is sp


def test_global_int_position_converted_about_home():
    from sitl.autopilot.offboard import decode_position_target_global_int
    from sitl.geo import NedFrame

    home = NedFrame(47.397742, 8.545594, 488.0)
    lat, lon, alt = home.ned_to_geodetic(np.array([12.0, -7.0, -5.0]))
    li, lo = round(lat * 1e7), round(lon * 1e7)
    d = decode_position_target_global_int(2552, 5, li, lo, alt, VEL, ACC, 0.3, 0.0, Q_LEVEL,
                                          home.geodetic_to_ned, 488.0)
    np.testing.assert_allclose(d.setpoint.pos_ned_m, [12.0, -7.0, -5.0], atol=0.02)  # 1e-7 deg ~ 1 cm
    rel = decode_position_target_global_int(2552, 6, li, lo, 5.0, VEL, ACC, 0.3, 0.0, Q_LEVEL,
                                            home.geodetic_to_ned, 488.0)  # 5 m above home
    assert rel.setpoint.pos_ned_m[2] == pytest.approx(-5.0, abs=0.02)
    assert decode_position_target_global_int(2552 | 1, 5, li, lo, alt, VEL, ACC, 0, 0, Q_LEVEL,
                                             home.geodetic_to_ned, 488.0).setpoint is None  # partial position
    assert decode_position_target_global_int(2552, 1, li, lo, alt, VEL, ACC, 0, 0, Q_LEVEL,
                                             home.geodetic_to_ned, 488.0).setpoint is None  # not a global frame
    assert decode_position_target_global_int(2552, 5, li, lo, float("nan"), VEL, ACC, 0, 0, Q_LEVEL,
                                             home.geodetic_to_ned, 488.0).setpoint is None
    v = decode_position_target_global_int(2503, 5, 0, 0, 0.0, VEL, ACC, 0, 0, Q_LEVEL, home.geodetic_to_ned, 488.0)
    np.testing.assert_allclose(v.setpoint.vel_ned_mps, VEL)  # velocity only: position unset
    assert np.isnan(v.setpoint.pos_ned_m).all()
