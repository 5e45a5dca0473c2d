"""Fuzzing the bridge's telemetry decoding (``harness.mavlink_fuzz.fuzz_tracker``): CRC-valid MAVLink 2 frames of
every message the state tracker folds in, with fields at their extremes, NaN and infinities, and with random
payload bytes (the CRC recomputed, so the parser accepts them). Nothing raises, and a message the vehicle could not have sent changes nothing: every field
the companion flies on stays finite and within what telemetry can say."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.mavlink_fuzz import baseline_telemetry, fuzz_tracker
from mavlink_bridge.connection import mavlink
from mavlink_bridge.dialects import ArduPilotDialect, Px4Dialect
from mavlink_bridge.state import StateTracker


@pytest.mark.parametrize("dialect", [Px4Dialect(), ArduPilotDialect()], ids=["px4", "ardupilot"])
def test_fuzzed_telemetry_never_raises_and_never_corrupts_the_state(dialect) -> None:
    r = fuzz_tracker(dialect.mode_name, 6000)
    assert not r.bad, r.bad
    assert r.parsed > 5000 and r.changed > 500 and r.refused > 1000, r


def test_a_nan_position_is_refused_whole_and_counted() -> None:
    """LOCAL_POSITION_NED with one NaN: neither its position nor its velocity nor its stamp is taken."""
    tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    tr = StateTracker(Px4Dialect().mode_name)
    for m in baseline_telemetry(tx):
        assert tr.update(m), m.get_type()
    s0 = tr.snapshot()
    assert not tr.update(tx.local_position_ned_encode(2000, math.nan, 2.0, -5.0, 9.0, 9.0, 9.0))
    assert tr.snapshot() is s0 and tr.rejected == {"LOCAL_POSITION_NED": 1}
    assert "pos_ned_m" in tr.first_rejection
    assert not tr.update(tx.attitude_quaternion_encode(2000, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))  # |q| = 0.5
    assert tr.update(tx.attitude_quaternion_encode(2000, 1.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))  # float32 rounding
    np.testing.assert_allclose(tr.snapshot().q_wxyz, [1.0, 0.0, 0.0, 0.0])  # normalised
    assert tr.update(tx.local_position_ned_encode(2100, 1.5, 2.0, -5.0, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(tr.snapshot().pos_ned_m, [1.5, 2.0, -5.0])
