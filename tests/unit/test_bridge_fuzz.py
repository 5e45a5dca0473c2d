"""Fuzzing the bridge's telemetry decoding: CRC-valid MAVLink 2 frames of every message the state tracker folds in,
with fields at their extremes, NaN and infinities, and with random payload bytes (the CRC recomputed, so the
parser accepts them). Nothing raises, and a message the vehicle could not have sent changes nothing: every field
the companion flies on stays finite and within what telemetry can say."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from harness.mavlink_fuzz import mutate_payload, pack, random_message
from mavlink_bridge.connection import mavlink
from mavlink_bridge.dialects import ArduPilotDialect, Px4Dialect
from mavlink_bridge.state import StateTracker, implausible

TYPES = ("HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE", "ATTITUDE_QUATERNION", "HIGHRES_IMU", "SCALED_IMU",
         "SCALED_IMU2", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "HOME_POSITION", "EXTENDED_SYS_STATE", "BATTERY_STATUS",
         "EKF_STATUS_REPORT", "ESTIMATOR_STATUS", "SYS_STATUS")


def _valid_baseline(tr: StateTracker, mav: mavlink.MAVLink) -> None:
    """A vehicle hovering 5 m up near Zurich: every field the fuzzing checks is finite first."""
    for m in (mav.heartbeat_encode(2, 12, 157, 393216, 4, 3),
              mav.local_position_ned_encode(1000, 1.0, 2.0, -5.0, 0.1, 0.0, 0.0),
              mav.attitude_quaternion_encode(1000, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
              mav.attitude_encode(1000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
              mav.highres_imu_encode(1_000_000, 0.0, 0.0, -9.8, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0),
              mav.global_position_int_encode(1000, 473977420, 85455940, 493000, 5000, 0, 0, 0, 0),
              mav.home_position_encode(473977420, 85455940, 488000, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0),
              mav.sys_status_encode(0, 0, 0, 500, 12000, 100, 80, 0, 0, 0, 0, 0, 0)):
        assert tr.update(m), m.get_type()


def _checked(s) -> dict:
    return {"pos_ned_m": s.pos_ned_m, "vel_ned_mps": s.vel_ned_mps, "euler_rpy_rad": s.euler_rpy_rad,
            "rates_frd_radps": s.rates_frd_radps, "q_wxyz": s.q_wxyz, "lat_deg": s.lat_deg, "lon_deg": s.lon_deg,
            "alt_amsl_m": s.alt_amsl_m, "rel_alt_m": s.rel_alt_m, "accel_frd_mps2": s.accel_frd_mps2,
            "gyro_frd_radps": s.gyro_frd_radps, "home": s.home, "battery_voltage_v": s.battery_voltage_v}


@pytest.mark.parametrize("dialect", [Px4Dialect(), ArduPilotDialect()], ids=["px4", "ardupilot"])
def test_fuzzed_telemetry_never_raises_and_never_corrupts_the_state(dialect) -> None:
    rng = random.Random(20261217)
    tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    tr = StateTracker(dialect.mode_name)
    _valid_baseline(tr, tx)
    rx = mavlink.MAVLink(None)
    rx.robust_parsing = True
    parsed = changed = refused = 0
    for i in range(6000):
        frame = pack(random_message(rng, TYPES[i % len(TYPES)]), tx)
        if frame is None:
            continue
        if i % 2:
            frame = mutate_payload(rng, frame)
        for got in rx.parse_buffer(frame) or []:
            if got.get_type() == "BAD_DATA":
                continue
            parsed += 1
            before = tr.snapshot()
            if tr.update(got):
                changed += 1
            elif tr.snapshot() is not before:
                pytest.fail(f"{got.get_type()} changed the state while refused")
            after = _checked(tr.snapshot())
            home = after.pop("home")
            assert implausible(after) is None, (got, implausible(after))
            assert home is not None and implausible({"home": home}) is None, got
    refused = sum(tr.rejected.values())
    assert parsed > 5000 and changed > 500 and refused > 1000, (parsed, changed, refused)
    assert tr.first_rejection is not None


def test_a_nan_position_is_refused_whole_and_counted() -> None:
    """LOCAL_POSITION_NED with one NaN: neither its position nor its velocity nor its stamp is taken."""
    tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    tr = StateTracker(Px4Dialect().mode_name)
    _valid_baseline(tr, tx)
    s0 = tr.snapshot()
    assert not tr.update(tx.local_position_ned_encode(2000, math.nan, 2.0, -5.0, 9.0, 9.0, 9.0))
    assert tr.snapshot() is s0 and tr.rejected == {"LOCAL_POSITION_NED": 1}
    assert "pos_ned_m" in tr.first_rejection
    assert not tr.update(tx.attitude_quaternion_encode(2000, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))  # |q| = 0.5
    assert tr.update(tx.attitude_quaternion_encode(2000, 1.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))  # float32 rounding
    np.testing.assert_allclose(tr.snapshot().q_wxyz, [1.0, 0.0, 0.0, 0.0])  # normalised
    assert tr.update(tx.local_position_ned_encode(2100, 1.5, 2.0, -5.0, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(tr.snapshot().pos_ned_m, [1.5, 2.0, -5.0])
