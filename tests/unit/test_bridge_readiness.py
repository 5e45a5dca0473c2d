"""Readiness from telemetry (pure) and STATUSTEXT reassembly: known answers, no sockets."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from mavlink_bridge.readiness import EST_CONST_POS_MODE, EST_REQUIRED, assess
from mavlink_bridge.state import Home, VehicleState
from mavlink_bridge.statustext import MAX_TEXT, StatusTextAssembler

READY = VehicleState(stamp_s=30.0, pos_ned_m=np.zeros(3), vel_ned_mps=np.zeros(3), pos_stamp_s=29.98,
                     gps_fix_type=3, home=Home(47.0, 8.0, 488.0, np.zeros(3)), sys_status_seen=True,
                     sensors_present=0b101111, sensors_enabled=0b101111, sensors_health=0b101111)


def test_ready_when_everything_is_there():
    r = READY.readiness
    assert r.ok and r.position_estimate and r.gps_fix and r.home and r.sensors_healthy and r.missing == ()


def test_each_missing_condition_is_named():
    assert assess(VehicleState()).missing == ("position estimate (no LOCAL_POSITION_NED yet)",
                                              "GPS 3D fix (fix type 0)", "home position",
                                              "sensor health (no SYS_STATUS yet)")
    stale = replace(READY, pos_stamp_s=27.5)  # 2.5 s of autopilot time old
    assert stale.readiness.missing == ("position estimate (LOCAL_POSITION_NED 2.5 s old)",)
    # a magnetometer present and enabled but unhealthy; an unhealthy sensor that is not enabled does not count
    assert replace(READY, sensors_health=0b101011).readiness.missing == ("healthy magnetometer",)
    assert replace(READY, sensors_enabled=0b101011, sensors_health=0b101011).readiness.ok


def test_estimator_flags_where_streamed():
    # ArduCopter between "origin set" and "using GPS": attitude and velocities, no absolute position yet
    early = replace(READY, estimator_flags=1 | 2 | 4 | EST_CONST_POS_MODE)
    r = early.readiness
    assert not r.position_estimate and not r.ok
    assert r.missing == ("position estimate (estimator flags 0x87: no absolute horizontal position, "
                         "no absolute vertical position, constant-position mode)",)
    assert replace(READY, estimator_flags=EST_REQUIRED | 8).readiness.ok


def _st(text: str, sev: int = 6, tid: int = 0, seq: int = 0):
    return SimpleNamespace(text=text, severity=sev, id=tid, chunk_seq=seq)


def test_statustext_chunks_reassembled_and_bounded():
    a = StatusTextAssembler(keep=3)
    text = "A" * 50 + "B" * 50 + "end"
    assert a.feed(_st(text[:50], 4, 9, 0), 1.0) == []
    assert a.feed(_st(text[50:100], 4, 9, 1), 1.1) == []
    done = a.feed(_st(text[100:], 4, 9, 2), 1.2)
    assert [(d.text, d.severity) for d in done] == [(text, 4)]
    # an end that never comes: delivered as it stands after 2 s
    a.feed(_st("C" * 50, 3, 5, 0), 2.0)
    late = a.feed(_st("next", 6), 4.5)
    assert [d.text for d in late] == ["C" * 50, "next"]
    # a hostile sender: never-ending chunks are cut at MAX_TEXT, recent texts kept to ``keep``
    out = []
    for i in range(40):
        out += a.feed(_st("D" * 50, 6, 7, i), 5.0)
    assert out and all(len(d.text) <= MAX_TEXT for d in out) and len(a.recent) == 3
    assert [d.text for d in a.since(4.5)][-1].startswith("D")


def test_the_sitls_estimator_flags_mean_ready_only_with_a_position() -> None:
    """The SITL's ESTIMATOR_STATUS / EKF_STATUS_REPORT flags, read by the bridge's readiness rule: constant-position
    mode (not ready) until the local position is usable, every required bit once the global one is too."""
    from mavlink_bridge.readiness import EST_FORBIDDEN, EST_REQUIRED
    from sitl.autopilot.commander import Health
    from sitl.mavlink.telemetry import estimator_flags

    before = estimator_flags(Health(local_position=False, global_position=False))
    local = estimator_flags(Health(local_position=True, global_position=False))
    both = estimator_flags(Health())
    assert before & EST_FORBIDDEN and EST_REQUIRED & ~before
    assert not local & EST_FORBIDDEN and EST_REQUIRED & ~local  # no absolute position yet
    assert both & EST_REQUIRED == EST_REQUIRED and not both & EST_FORBIDDEN
    assert not estimator_flags(Health(gyro=False)) & 1  # no attitude without the gyro
