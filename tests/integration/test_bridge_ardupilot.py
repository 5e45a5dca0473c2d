"""mavlink_bridge against the SITL's ArduPilot Copter personality: the same flight as PX4's (takeoff in GUIDED with
param7 in metres, position square with one-shot targets, attitude hold with the climb-rate thrust), streams only
on request, numeric parameter encoding, GUID_TIMEOUT expiry of velocity targets, GUID_OPTIONS bit 3."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from companion.square import FlightPlan, fly_square
from harness.ports import free_udp_port
from harness.sitl_process import connect_to_sitl
from mavlink_bridge import AttitudeTarget, CommandRefused, NotReady, PositionTarget, SetpointError, VelocityTarget
from mavlink_bridge.connection import mavutil
from mavlink_bridge.state import LandedState, quat_from_euler

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]


def connect(sitl, **overrides):
    return connect_to_sitl(sitl.proc, {"url": f"udpin:127.0.0.1:{sitl.port}", **overrides}, 60.0)


@pytest.fixture(scope="module")
def ap(module_sitl_factory):
    gcs_port = free_udp_port()
    s = module_sitl_factory("--autopilot", "ardupilot", "--mavlink-out", f"udp:127.0.0.1:{gcs_port}:normal",
                            name="ardupilot")
    s.gcs_port = gcs_port
    return s


def test_streams_only_on_request_and_numeric_params(ap):
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ap.gcs_port}", source_system=255, source_component=190)
    try:
        hb = gcs.wait_heartbeat(timeout=60)
        assert hb is not None and hb.autopilot == 3 and hb.type == 2
        assert hb.custom_mode == 0  # STABILIZE after boot, as real ArduCopter
        # LOCAL_POSITION_NED exists only once the EKF uses GPS: wait for it to say so (8 s of simulator time)
        t_end = time.monotonic() + 60.0  # wall bound for a start-up on a loaded machine
        while time.monotonic() < t_end:
            st = gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
            if st is not None and "is using GPS" in st.text:
                break
        else:
            raise AssertionError("no 'EKF3 IMU0 is using GPS' within 60 s")
        types = set()
        t_end = time.monotonic() + 2.5
        while time.monotonic() < t_end:
            m = gcs.recv_match(blocking=True, timeout=0.2)
            if m is not None:
                types.add(m.get_type())
        assert "ATTITUDE" not in types and "LOCAL_POSITION_NED" not in types and "HEARTBEAT" in types
        gcs.mav.command_long_send(1, 1, 511, 0, 30, 1e5, 0, 0, 0, 0, 0)  # ATTITUDE at 10 Hz
        gcs.mav.request_data_stream_send(1, 1, 6, 5, 1)  # POSITION group at 5 Hz
        gcs.mav.command_long_send(1, 1, 511, 0, 26, 1e5, 0, 0, 0, 0, 0)  # SCALED_IMU at 10 Hz (the bridge's IMU)
        stamps: dict[str, list[float]] = {"ATTITUDE": [], "LOCAL_POSITION_NED": [], "SCALED_IMU": []}
        zacc_mg: list[float] = []
        time.sleep(0.3)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 3.0:
            m = gcs.recv_match(type=list(stamps), blocking=True, timeout=0.2)
            if m is not None:
                stamps[m.get_type()].append(m.time_boot_ms * 1e-3)
                if m.get_type() == "SCALED_IMU":
                    zacc_mg.append(m.zacc)

        def rate_hz(ts: list[float]) -> float:  # in simulator time: independent of the machine's load
            return (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 2 else 0.0

        assert rate_hz(stamps["ATTITUDE"]) == pytest.approx(10.0, rel=0.15)
        assert rate_hz(stamps["LOCAL_POSITION_NED"]) == pytest.approx(5.0, rel=0.15)
        assert rate_hz(stamps["SCALED_IMU"]) == pytest.approx(10.0, rel=0.15)
        assert float(np.median(zacc_mg)) == pytest.approx(-1000.0, abs=30.0)  # at rest: 1 g up, in mG (FRD)
        gcs.mav.param_request_read_send(1, 1, b"DISARM_DELAY", -1)
        pv = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        assert pv is not None and pv.param_type == 6 and pv.param_value == 10.0  # cast, not bytewise
    finally:
        gcs.close()


def test_flight_square_attitude_hold_guided(ap):
    v = connect(ap)
    try:
        assert v.autopilot == "ardupilot" and v.dialect.guid_options == 0
        plan = FlightPlan(altitude_m=5.0, side_m=10.0, attitude_hold_s=2.0)
        sm = fly_square(v, plan)
    finally:
        v.close()
    assert sm.result == "ok", sm.error
    for leg in sm.legs:
        assert leg.samples > 50 and leg.hold_max_error_m < 0.5 and leg.time_s < 15.0
    assert sm.rms_error_m < 0.35
    assert sm.attitude_hold["max_tilt_deg"] < 3.0 and sm.attitude_hold["max_altitude_change_m"] < 1.0
    assert sm.final_distance_to_home_m < 1.5
    # one-shot position targets (+1 Hz re-send) during the square, 50 Hz only for the expiring attitude target
    assert 90 < sm.setpoints_sent < 50 * plan.attitude_hold_s + 1.5 * sm.times_s["square"] + 15


def test_guid_timeout_and_thrust_options(ap):
    v = connect(ap)
    try:
        v.wait_ready(60)
        v.wait_for(lambda s: not s.armed and s.landed_state == LandedState.ON_GROUND, 60)
        assert v.set_param("GUID_TIMEOUT", 1.0) == pytest.approx(1.0)
        v.arm()
        v.takeoff(6.0)
        s = v.wait_for(lambda s: -s.pos_ned_m[2] > 5.7 and abs(s.vel_ned_mps[2]) < 0.3, 40)
        assert -s.pos_ned_m[2] == pytest.approx(6.0, abs=0.4)  # param7 in metres above home
        assert s.mode == "GUIDED"
        v.start_offboard(VelocityTarget([1.5, 0, 0], yaw_rad=0.0))
        v.wait_for(lambda s: s.vel_ned_mps[0] > 1.3, 10)
        v.stop_offboard(hold=False)  # no more updates: GUID_TIMEOUT runs
        t0 = v.state.stamp_s  # autopilot time: the SITL's clock, whatever the machine's load
        time.sleep(0.5)  # at --speedup 1 the SITL's clock runs at most as fast as the wall clock
        assert v.state.vel_ned_mps[0] > 1.2  # still flying the velocity before the timeout
        s = v.wait_for(lambda s: np.linalg.norm(s.vel_ned_mps) < 0.2, 20)
        # GUID_TIMEOUT (set to 1 s above) after the last target (velocity targets go out every tick), then a
        # braking stop from 1.5 m/s
        assert 0.9 < s.stamp_s - t0 < 5.0 and s.mode == "GUIDED"  # stopped, no failsafe
        # thrust is a climb rate by default: the bridge refuses a normalised thrust, accepts after GUID_OPTIONS 8
        q = quat_from_euler(0, 0, s.yaw_rad)
        with pytest.raises(SetpointError, match="climb-rate"):
            v.set_setpoint(AttitudeTarget(q, thrust_norm=0.46))
        assert v.set_param("GUID_OPTIONS", 8) == 8
        z0 = v.state.pos_ned_m[2]
        v.start_offboard(AttitudeTarget(q, thrust_norm=float(v.get_param("MOT_THST_HOVER"))))
        time.sleep(1.5)
        assert abs(v.state.pos_ned_m[2] - z0) < 1.0 and math.degrees(abs(v.state.euler_rpy_rad[0])) < 3
        v.land()
        v.wait_for(lambda s: not s.armed, 60)
        v.set_param("GUID_OPTIONS", 0)
    finally:
        v.close()


def test_cold_start_readme_example(sitl_factory):
    """The README's example against the ArduPilot personality from a cold start, as it fails on real ArduCopter
    without a wait for a position: between "origin set" and "using GPS" arming in STABILIZE is accepted, GUIDED
    refused with FAILED and the autopilot's reason, and the bridge's takeoff refuses and disarms what it armed.
    After ``wait_ready`` the example flies."""
    s = sitl_factory("--autopilot", "ardupilot", name="cold")
    v = connect_to_sitl(s.proc, {"url": f"udpin:127.0.0.1:{s.port}"}, 60.0)
    try:
        # origin set: fix and home known, but no position estimate yet
        st = v.wait_for(lambda st: st.gps_fix_type >= 3 and st.home is not None, 30.0)
        assert not st.readiness.position_estimate and "position estimate" in " ".join(st.readiness.missing)
        assert st.mode == "STABILIZE" and not np.isfinite(st.pos_ned_m).any()  # no LOCAL_POSITION_NED yet
        with pytest.raises(CommandRefused) as err:
            v.set_mode("GUIDED")
        assert err.value.result_name == "FAILED"
        assert err.value.reasons == ("Mode change to GUIDED failed: requires position",)
        v.arm()  # accepted in STABILIZE, as real ArduCopter does in this gap
        assert v.wait_for(lambda st: st.armed, 5.0).mode == "STABILIZE"
        with pytest.raises(NotReady, match="disarmed the vehicle on the ground"):
            v.takeoff(5.0)
        v.wait_for(lambda st: not st.armed, 5.0)
        # the README's example
        v.wait_ready(60)
        log = s.log()  # the SITL logs every STATUSTEXT it sends
        assert log.index("statustext: EKF3 IMU0 origin set") < log.index("statustext: EKF3 IMU0 is using GPS")
        assert any(e.kind == "statustext" and e.detail == "EKF3 IMU0 is using GPS" for e in v.events)
        v.arm()
        v.takeoff(5.0)
        v.wait_for(lambda st: -st.pos_ned_m[2] > 4.7, 30)
        v.start_offboard(PositionTarget([10, 0, -5], yaw_rad=0.0))
        v.wait_for(lambda st: np.linalg.norm(st.pos_ned_m - np.array([10.0, 0.0, -5.0])) < 0.5, 30)
        v.land()
        assert v.state.mode == "LAND"
        v.wait_for(lambda st: not st.armed, 60)
    finally:
        v.close()
