"""Pure parts of mavlink_bridge: URL parsing, dialect encodings, type masks, setpoint checks, state decoding."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from configs.bridge import BridgeConfig, load_bridge
from configs.loader import ConfigError, validate
from mavlink_bridge.connection import mavlink, parse_url
from mavlink_bridge.dialects import ArduPilotDialect, Px4Dialect, dialect_for
from mavlink_bridge.errors import LinkError, ModeError, SetpointError, UnsupportedAutopilot
from mavlink_bridge.setpoints import (AttitudeTarget, PositionTarget, RatesTarget, VelocityTarget, check_limits,
                                      encode, position_type_mask)
from mavlink_bridge.state import LandedState, StateTracker, euler_from_quat, quat_from_euler

MAV = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)


@pytest.mark.parametrize("url,kind,device,baud", [
    ("udpin:0.0.0.0:14540", "udpin", "udpin:0.0.0.0:14540", 57600),
    ("udpin://:14540", "udpin", "udpin:0.0.0.0:14540", 57600),
    ("udpout:127.0.0.1:14580", "udpout", "udpout:127.0.0.1:14580", 57600),
    ("tcp:127.0.0.1:5762", "tcp", "tcp:127.0.0.1:5762", 57600),
    ("tcpin:0.0.0.0:5760", "tcpin", "tcpin:0.0.0.0:5760", 57600),
    ("/dev/ttyACM0", "serial", "/dev/ttyACM0", 57600),
    ("/dev/ttyUSB0,921600", "serial", "/dev/ttyUSB0", 921600),
    ("serial:///dev/ttyS1:115200", "serial", "/dev/ttyS1", 115200),
])
def test_parse_url_forms(url, kind, device, baud):
    p = parse_url(url, 57600)
    assert (p.kind, p.device, p.baud) == (kind, device, baud)


@pytest.mark.parametrize("url", ["udpin:0.0.0.0", "udpin:host:99999", "http://x:1", "14540", "tcp:a b:1"])
def test_parse_url_refuses_what_pymavlink_would_misread(url):
    with pytest.raises(LinkError, match="bad URL"):
        parse_url(url)


def test_px4_modes_match_notes_table():
    d = Px4Dialect()
    table = {"MANUAL": 65536, "ALTCTL": 131072, "POSCTL": 196608, "OFFBOARD": 393216, "STABILIZED": 458752,
             "AUTO.TAKEOFF": 33816576, "AUTO.LOITER": 50593792, "AUTO.MISSION": 67371008,
             "AUTO.RTL": 84148224, "AUTO.LAND": 100925440}
    for name, cm in table.items():
        assert Px4Dialect.custom_mode(name) == cm
        assert d.mode_name(cm, 1) == name
    # DO_SET_MODE parameters as MAVSDK sends them: OFFBOARD while armed (129, 6, 0), Hold (129, 4, 3)
    assert d.set_mode_params("OFFBOARD", armed=True)[:3] == [129.0, 6.0, 0.0]
    assert d.set_mode_params("HOLD", armed=True)[:3] == [129.0, 4.0, 3.0]
    assert d.set_mode_params("land", armed=False)[:3] == [1.0, 4.0, 6.0]
    with pytest.raises(ModeError, match="PX4 has no mode"):
        d.set_mode_params("GUIDED", armed=False)
    assert d.mode_name(393216, 0) == "UNKNOWN"  # custom mode only valid with CUSTOM_MODE_ENABLED


def test_ardupilot_modes_and_commands():
    d = ArduPilotDialect()
    assert d.set_mode_params("GUIDED", armed=False)[:2] == [1.0, 4.0]
    assert d.set_mode_params("offboard", armed=True)[:2] == [129.0, 4.0]
    assert d.mode_name(20, 1) == "GUIDED_NOGPS" and d.mode_name(9, 1) == "LAND"
    assert d.force_arm_value == 2989.0 and Px4Dialect().force_arm_value == 21196.0
    assert d.params(1.0) == [1.0, 0, 0, 0, 0, 0, 0]  # unset = 0 for ArduPilot
    assert all(math.isnan(v) for v in Px4Dialect().params()[0:7])  # NaN for PX4
    with pytest.raises(ModeError):
        d.canonical_mode("POSCTL")


def test_dialect_for_refuses_other_autopilots():
    assert dialect_for(12).name == "px4" and dialect_for(3).name == "ardupilot"
    with pytest.raises(UnsupportedAutopilot, match="autopilot 4"):
        dialect_for(4)


def test_param_encoding_bytewise_vs_cast():
    px4, ap = Px4Dialect(), ArduPilotDialect()
    raw = px4.encode_param(4001, 6)  # INT32 bytes in the float field
    assert struct.pack("<f", raw) == struct.pack("<i", 4001)
    assert px4.decode_param(raw, 6) == 4001.0
    assert px4.decode_param(px4.encode_param(-1, 6), 6) == -1.0
    assert px4.decode_param(px4.encode_param(200, 1), 1) == 200.0  # UINT8
    assert px4.encode_param(2.5, 9) == 2.5
    assert ap.encode_param(4001, 6) == 4001.0 and ap.decode_param(7.0, 2) == 7.0


def test_position_type_masks_match_mavsdk():
    assert position_type_mask(True, False, False, True, False) == 2552
    assert position_type_mask(False, True, False, True, False) == 2503
    assert position_type_mask(True, True, False, True, False) == 2496
    assert position_type_mask(True, True, True, True, False) == 2048
    m = encode(MAV, PositionTarget([1, 2, -3], yaw_rad=0.5), 1234, 1, 1)
    assert m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and m.type_mask == 2552 and m.coordinate_frame == 1
    assert (m.x, m.y, m.z, m.yaw, m.time_boot_ms) == (1.0, 2.0, -3.0, 0.5, 1234)
    v = encode(MAV, VelocityTarget([1, 0, 0], yaw_rate_radps=0.1), 0, 1, 1)
    assert v.type_mask == 0b0101_1100_0111 and v.vx == 1.0  # vel + yaw rate: ignore pos, acc, yaw


def test_attitude_encoding():
    q = quat_from_euler(math.radians(5), 0, 0)
    m = encode(MAV, AttitudeTarget(q, thrust_norm=0.6), 0, 1, 1)
    assert m.type_mask == 7 and m.thrust == pytest.approx(0.6)
    assert m.q[0] == pytest.approx(0.99905, abs=1e-5) and m.q[1] == pytest.approx(0.04362, abs=1e-5)
    r = encode(MAV, RatesTarget([0.1, -0.2, 0.3], 0.5), 0, 1, 1)
    assert r.type_mask == 128 and (r.body_roll_rate, r.body_pitch_rate, r.body_yaw_rate) == pytest.approx(
        (0.1, -0.2, 0.3))


@pytest.mark.parametrize("make", [
    lambda: PositionTarget([0, float("nan"), 0]),
    lambda: PositionTarget([0, 0]),
    lambda: VelocityTarget([0, 0, float("inf")]),
    lambda: PositionTarget([0, 0, 0], yaw_rad=float("nan")),
    lambda: AttitudeTarget([1, 0, 0, 0.1], thrust_norm=0.5),
    lambda: AttitudeTarget([1, 0, 0, 0], thrust_norm=1.5),
    lambda: AttitudeTarget([1, 0, 0, 0]),
    lambda: AttitudeTarget([1, 0, 0, 0], thrust_norm=0.5, climb_norm=0.5),
    lambda: RatesTarget([0, 0, 0], float("nan")),
])
def test_bad_setpoints_refused_at_construction(make):
    with pytest.raises(SetpointError):
        make()


def test_limits_and_guided_rules():
    with pytest.raises(SetpointError, match="exceeds"):
        check_limits(VelocityTarget([30, 0, 0]), 1000, 20, 15, 6)
    with pytest.raises(SetpointError, match="exceeds"):
        check_limits(PositionTarget([2000, 0, 0]), 1000, 20, 15, 6)
    check_limits(PositionTarget([10, 0, -5], vel_ned_mps=[1, 0, 0]), 1000, 20, 15, 6)
    ap = ArduPilotDialect(guid_options=0)
    with pytest.raises(SetpointError, match="climb-rate"):
        ap.check_setpoint(AttitudeTarget([1, 0, 0, 0], thrust_norm=0.5))
    ap.check_setpoint(AttitudeTarget([1, 0, 0, 0], climb_norm=0.5))
    with pytest.raises(SetpointError, match="without velocity"):
        ap.check_setpoint(PositionTarget([0, 0, -5], acc_ned_mps2=[0, 0, 0]))
    ap8 = ArduPilotDialect(guid_options=8)
    ap8.check_setpoint(AttitudeTarget([1, 0, 0, 0], thrust_norm=0.5))
    with pytest.raises(SetpointError):
        Px4Dialect().check_setpoint(AttitudeTarget([1, 0, 0, 0], climb_norm=0.5))
    # one-shot position targets on ArduPilot, every tick for the rest
    assert ap.resend_period_s(PositionTarget([0, 0, -5])) == pytest.approx(1.0)
    assert ap.resend_period_s(VelocityTarget([0, 0, 0])) is None
    assert Px4Dialect().resend_period_s(PositionTarget([0, 0, -5])) is None


def test_quaternion_euler_round_trip():
    for rpy in ([0.1, -0.2, 0.3], [0.0, 0.0, -3.0], [-0.5, 0.4, 2.0]):
        q = quat_from_euler(*rpy)
        assert np.linalg.norm(q) == pytest.approx(1.0)
        assert euler_from_quat(q) == pytest.approx(rpy, abs=1e-12)


def test_state_tracker_decodes_telemetry():
    tr = StateTracker(Px4Dialect().mode_name)
    tr.update(MAV.heartbeat_encode(2, 12, 129, Px4Dialect.custom_mode("OFFBOARD"), 4))
    tr.update(MAV.local_position_ned_encode(12500, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3))
    tr.update(MAV.attitude_quaternion_encode(12600, *quat_from_euler(0.1, 0.2, 0.3), 0.01, 0.02, 0.03, [0] * 4))
    tr.update(MAV.highres_imu_encode(12_700_000, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0, 0, 0, 0, 0, 0, 0, 0))
    tr.update(MAV.global_position_int_encode(12650, 473977420, 85455940, 491000, 3000, 0, 0, 0, 0))
    tr.update(MAV.gps_raw_int_encode(0, 3, 473977420, 85455940, 491000, 100, 100, 0, 0, 12))
    tr.update(MAV.home_position_encode(473977420, 85455940, 488000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
    tr.update(MAV.extended_sys_state_encode(0, 2))
    tr.update(MAV.sys_status_encode(0, 0, 0, 0, 15800, 120, 87, 0, 0, 0, 0, 0, 0))
    s = tr.snapshot()
    assert s.armed and s.mode == "OFFBOARD" and s.landed_state == LandedState.IN_AIR and s.in_air
    assert s.pos_ned_m == pytest.approx([1, 2, -3]) and s.vel_ned_mps == pytest.approx([0.1, 0.2, -0.3])
    assert s.euler_rpy_rad == pytest.approx([0.1, 0.2, 0.3], abs=1e-6)
    assert s.rates_frd_radps == pytest.approx([0.01, 0.02, 0.03])
    assert s.accel_frd_mps2 == pytest.approx([0.1, 0.2, -9.8])
    assert s.stamp_s == pytest.approx(12.7) and s.pos_stamp_s == pytest.approx(12.5)
    assert s.lat_deg == pytest.approx(47.397742) and s.rel_alt_m == pytest.approx(3.0)
    assert s.gps_fix_type == 3 and s.gps_satellites == 12
    assert s.home is not None and s.home.alt_amsl_m == pytest.approx(488.0)
    assert s.battery_voltage_v == pytest.approx(15.8) and s.battery_remaining == pytest.approx(0.87)
    # ArduPilot's SCALED_IMU in mG and mrad/s
    tr.update(MAV.scaled_imu_encode(13000, 0, 0, -1000, 10, 0, 0, 0, 0, 0, 0))
    s = tr.snapshot()
    assert s.accel_frd_mps2[2] == pytest.approx(-9.80665) and s.gyro_frd_radps[0] == pytest.approx(0.01)


def test_bridge_config_defaults_and_errors():
    cfg = load_bridge()
    assert cfg.url == "udpin:0.0.0.0:14540" and (cfg.source_system, cfg.source_component) == (1, 191)
    assert cfg.setpoint.rate_hz == 50.0 and cfg.command.timeout_s == 0.5 and cfg.command.retries == 3
    bad = cfg.model_dump()
    bad["setpoint"]["rate_hz"] = 1.0
    with pytest.raises(ConfigError, match=r"setpoint\.rate_hz.*2"):
        validate(BridgeConfig, bad, "x.yaml")
    bad = cfg.model_dump()
    bad["signing"]["key_hex"] = "abcd"
    with pytest.raises(ConfigError, match="64 hex"):
        validate(BridgeConfig, bad, "x.yaml")


def test_state_stamp_is_newest_and_follows_a_reboot():
    tr = StateTracker(Px4Dialect().mode_name)
    tr.update(MAV.attitude_encode(100_000, 0, 0, 0, 0, 0, 0))
    tr.update(MAV.local_position_ned_encode(99_990, 0, 0, 0, 0, 0, 0))  # older sample: stamp stays
    assert tr.snapshot().stamp_s == pytest.approx(100.0) and tr.snapshot().pos_stamp_s == pytest.approx(99.99)
    tr.update(MAV.attitude_encode(1_000, 0, 0, 0, 0, 0, 0))  # the autopilot rebooted
    assert tr.snapshot().stamp_s == pytest.approx(1.0)


def test_read_signing_key_from_hex_or_a_file(tmp_path):
    """The command lines' signing key: 64 hex digits, or a file of 32 raw bytes or 64 hex digits; nothing else."""
    from configs.bridge import read_signing_key

    assert read_signing_key() is None
    assert read_signing_key("aB" * 32) == bytes([0xAB]) * 32
    raw, text = tmp_path / "raw.key", tmp_path / "hex.key"
    raw.write_bytes(bytes(range(32)))
    text.write_text("0f" * 32 + "\n")
    assert read_signing_key(key_file=raw) == bytes(range(32))
    assert read_signing_key(key_file=str(text)) == bytes([0x0F]) * 32
    for args in (("ab" * 31, None), ("zz" * 32, None), ("ab" * 32, raw), (None, tmp_path / "none.key")):
        with pytest.raises(ValueError):
            read_signing_key(*args)
