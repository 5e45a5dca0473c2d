"""Commander: arming checks, refusals with the right MAV_RESULT, offboard loss -> COM_OBL_RC_ACT, geofence ->
GF_ACTION, land detector and auto-disarm; PX4 personality encodings (modes, commands, bytewise params)."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from sitl.autopilot.commander import Commander, FlightMode, Health, LandedState, MavResult
from sitl.autopilot.params import ParamStore
from sitl.autopilot.personality import CommandRequest, get_personality
from sitl.autopilot.types import EstimatedState, TrajectorySetpoint
from sitl.geo import radii_of_curvature_m
from sitl.mavlink.mission import MissionItem

PX4 = get_personality("px4")
DT = 0.0025
NAN = float("nan")


def est(t: float, pos=(0.0, 0.0, -0.1), vel=(0.0, 0.0, 0.0)) -> EstimatedState:
    return EstimatedState(t, np.array(pos, float), np.array(vel, float), np.array([1.0, 0, 0, 0]), np.zeros(3),
                          np.zeros(3), 47.0, 8.0, 488.0 - pos[2])


def make(**params: float) -> tuple[Commander, ParamStore, list[str]]:
    store = ParamStore.from_file(PX4.param_file)
    for k, v in params.items():
        store.set(k, v)
    events: list[str] = []
    c = Commander(PX4.commander_settings(store), on_event=events.append)
    store.on_change(lambda n, v: c.apply_settings(PX4.commander_settings(store)))
    return c, store, events


def cmd(c: Commander, t: float, command: int, *p: float) -> MavResult:
    params = tuple(list(p) + [NAN] * (7 - len(p)))
    out = PX4.handle_command(CommandRequest(command, params), c, t)
    assert out is not None
    return out.result


def fly_to(c: Commander, t: float, pos, steps: int = 10, thrust: float = 0.5) -> float:
    """Feed the commander estimates at ``pos`` for a few steps (as if the vehicle were there)."""
    for _ in range(steps):
        c.update(t, est(t, pos), DT, thrust_norm=thrust)
        t += DT
    return t


def airborne(c: Commander, t: float = 0.0, alt: float = 5.0, **_) -> float:
    c.update(t, est(t), DT)
    assert cmd(c, t, 400, 1.0) == MavResult.ACCEPTED
    assert cmd(c, t, 22) == MavResult.ACCEPTED
    t = fly_to(c, t + DT, (0.0, 0.0, -alt))
    assert c.landed_state in (LandedState.TAKEOFF, LandedState.IN_AIR)
    return t


def offboard_sp() -> TrajectorySetpoint:
    return TrajectorySetpoint(pos_ned_m=np.array([0.0, 0.0, -5.0]))


# --- arming ---------------------------------------------------------------------------------------------------
def test_arm_refused_without_gps_temporarily_rejected_and_text():
    c, _, _ = make()
    c.update(0.0, est(0.0), DT, health=Health(gps=False, global_position=False))
    assert cmd(c, 0.0, 400, 1.0) == MavResult.TEMPORARILY_REJECTED
    assert not c.armed
    assert any("GPS" in t for _, t in c.pop_status_texts())
    assert cmd(c, 0.0, 400, 1.0, 21196) == MavResult.ACCEPTED and c.armed  # forced


def test_arm_without_gps_allowed_by_param():
    c, _, _ = make(COM_ARM_WO_GPS=1)
    c.update(0.0, est(0.0), DT, health=Health(gps=False, global_position=False))
    assert cmd(c, 0.0, 400, 1.0) == MavResult.ACCEPTED


def test_bad_arm_param_denied_and_takeoff_disarmed_rejected():
    c, _, _ = make()
    c.update(0.0, est(0.0), DT)
    assert cmd(c, 0.0, 400, 3.0) == MavResult.DENIED
    assert cmd(c, 0.0, 22) == MavResult.TEMPORARILY_REJECTED
    assert c.mode == FlightMode.AUTO_LOITER


def test_disarm_in_air_refused_unless_forced():
    c, _, _ = make()
    t = airborne(c)
    assert cmd(c, t, 400, 0.0) == MavResult.TEMPORARILY_REJECTED and c.armed
    assert cmd(c, t, 400, 0.0, 21196) == MavResult.ACCEPTED and not c.armed


def test_takeoff_targets_mis_takeoff_alt_and_switches_to_loiter():
    c, store, events = make(MIS_TAKEOFF_ALT=4.0)
    c.update(0.0, est(0.0), DT)
    cmd(c, 0.0, 400, 1.0)
    assert cmd(c, 0.0, 22) == MavResult.ACCEPTED and c.mode == FlightMode.AUTO_TAKEOFF
    t, z_sp = DT, []
    for _ in range(2000):  # the vehicle follows the ramp perfectly
        sp = c.update(t, est(t, (0.0, 0.0, z_sp[-1] if z_sp else -0.1)), DT, thrust_norm=0.5)
        z_sp.append(sp.pos_ned_m[2])
        t += DT
        if c.mode != FlightMode.AUTO_TAKEOFF:
            break
    assert c.mode == FlightMode.AUTO_LOITER
    assert z_sp[-1] == pytest.approx(-4.0, abs=1e-6)
    # the climb ramp respects MPC_TKO_SPEED (1.5 m/s)
    assert max(abs(np.diff(z_sp))) <= 1.5 * DT + 1e-9
    assert any("takeoff complete" in e for e in events)


def test_takeoff_with_amsl_param7():
    c, _, _ = make()
    c.update(0.0, est(0.0), DT)
    cmd(c, 0.0, 400, 1.0)
    assert cmd(c, 0.0, 22, NAN, NAN, NAN, NAN, NAN, NAN, 488.0 + 7.0) == MavResult.ACCEPTED
    assert c.nav._target[2] == pytest.approx(-7.0)
    c2, _, _ = make()
    c2.update(0.0, est(0.0), DT)
    cmd(c2, 0.0, 400, 1.0)
    assert cmd(c2, 0.0, 22, NAN, NAN, NAN, NAN, NAN, NAN, 5.0) == MavResult.DENIED  # 483 m below home


# --- modes ---------------------------------------------------------------------------------------------------
def test_offboard_needs_a_fresh_stream():
    c, _, events = make()
    c.update(0.0, est(0.0), DT)
    assert cmd(c, 0.0, 176, 129, 6, 0) == MavResult.TEMPORARILY_REJECTED
    assert c.mode == FlightMode.AUTO_LOITER
    c.external_setpoint(0.0, offboard_sp())
    assert cmd(c, 1.0, 176, 129, 6, 0) == MavResult.TEMPORARILY_REJECTED  # 1 s old: not a >= 2 Hz stream
    c.external_setpoint(1.0, offboard_sp())
    assert cmd(c, 1.1, 176, 129, 6, 0) == MavResult.ACCEPTED and c.mode == FlightMode.OFFBOARD
    assert any("OFFBOARD" in e for e in events)


def test_unknown_or_unsupported_modes():
    c, _, _ = make()
    c.update(0.0, est(0.0), DT)
    assert cmd(c, 0.0, 176, 129, 9, 0) == MavResult.DENIED  # no main mode 9
    assert cmd(c, 0.0, 176, 0, 6, 0) == MavResult.DENIED  # custom-mode flag missing
    assert cmd(c, 0.0, 176, 1, 4, 4) == MavResult.TEMPORARILY_REJECTED  # AUTO.MISSION without a mission
    assert any("no valid mission" in t for _, t in c.pop_status_texts())
    assert cmd(c, 0.0, 176, 1, 1, 0) == MavResult.TEMPORARILY_REJECTED  # MANUAL needs sticks
    assert cmd(c, 0.0, 176, 1, 4, 6) == MavResult.ACCEPTED and c.mode == FlightMode.AUTO_LAND


def test_px4_custom_mode_table():
    assert PX4.custom_mode(FlightMode.OFFBOARD) == 393216
    assert PX4.custom_mode(FlightMode.AUTO_LOITER) == 50593792
    assert PX4.custom_mode(FlightMode.AUTO_TAKEOFF) == 33816576
    assert PX4.custom_mode(FlightMode.AUTO_RTL) == 84148224
    assert PX4.custom_mode(FlightMode.AUTO_LAND) == 100925440
    assert PX4.custom_mode(FlightMode.POSCTL) == 196608
    for m in FlightMode:
        assert PX4.mode_from_set_mode(1, PX4.custom_mode(m)) == m
        assert PX4.base_mode(m, True) & 129 == 129 and PX4.base_mode(m, False) & 128 == 0


def test_px4_bytewise_int_params():
    wire = PX4.encode_param(4, 6)
    assert struct.pack("<f", wire) == struct.pack("<i", 4)
    assert PX4.decode_param(wire, 6) == 4.0
    assert PX4.encode_param(2.5, 9) == 2.5 and PX4.decode_param(2.5, 9) == 2.5


# --- offboard loss -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("action,mode", [(0, FlightMode.POSCTL), (1, FlightMode.ALTCTL), (3, FlightMode.AUTO_RTL),
                                         (4, FlightMode.AUTO_LAND), (5, FlightMode.AUTO_LOITER)])
def test_offboard_loss_runs_com_obl_rc_act(action, mode):
    c, _, events = make(COM_OBL_RC_ACT=action, COM_OF_LOSS_T=0.5)
    t = airborne(c)
    c.external_setpoint(t, offboard_sp())
    assert c.set_mode(t, FlightMode.OFFBOARD).ok
    # stream keeps coming for 1 s: stays in offboard
    for _ in range(400):
        c.external_setpoint(t, offboard_sp())
        sp = c.update(t, est(t, (0, 0, -5)), DT, thrust_norm=0.5)
        t += DT
    assert c.mode == FlightMode.OFFBOARD and sp.pos_ned_m[2] == -5.0
    last = t - DT
    while t - last <= 0.5 - DT:
        c.update(t, est(t, (0, 0, -5)), DT, thrust_norm=0.5)
        t += DT
        assert c.mode == FlightMode.OFFBOARD
    for _ in range(3):
        c.update(t, est(t, (0, 0, -5)), DT, thrust_norm=0.5)
        t += DT
    assert c.mode == mode
    assert c.failsafe == "offboard signal lost"
    assert any("offboard signal lost" in e for e in events)


@pytest.mark.parametrize("action", [6, 7])
def test_offboard_loss_terminate_or_disarm(action):
    c, _, _ = make(COM_OBL_RC_ACT=action, COM_OF_LOSS_T=0.2)
    t = airborne(c)
    c.external_setpoint(t, offboard_sp())
    c.set_mode(t, FlightMode.OFFBOARD)
    t = fly_to(c, t, (0, 0, -5), steps=200)
    assert not c.armed
    assert c.update(t, est(t, (0, 0, -5)), DT) is None  # motors off


def test_setpoints_only_applied_in_offboard():
    c, _, _ = make()
    t = airborne(c)
    c.set_mode(t, FlightMode.AUTO_LOITER)
    c.external_setpoint(t, TrajectorySetpoint(pos_ned_m=np.array([50.0, 0.0, -5.0])))
    sp = c.update(t, est(t, (0, 0, -5)), DT)
    assert abs(sp.pos_ned_m[0]) < 1.0  # still holding, not flying to x = 50


# --- geofence ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("action,mode", [(2, FlightMode.AUTO_LOITER), (3, FlightMode.AUTO_RTL),
                                         (5, FlightMode.AUTO_LAND)])
def test_geofence_horizontal_breach(action, mode):
    c, _, _ = make(GF_ACTION=action, GF_MAX_HOR_DIST=20.0)
    t = airborne(c)
    c.external_setpoint(t, offboard_sp())
    c.set_mode(t, FlightMode.OFFBOARD)
    t = fly_to(c, t, (15.0, 0.0, -5.0), steps=5)
    c.external_setpoint(t, offboard_sp())
    assert c.mode == FlightMode.OFFBOARD and c.failsafe is None
    c.external_setpoint(t, offboard_sp())
    t = fly_to(c, t, (15.0, 15.0, -5.0), steps=2)  # 21.2 m from home
    assert c.mode == mode and c.failsafe == "geofence violated"


def test_geofence_altitude_terminate():
    c, _, _ = make(GF_ACTION=4, GF_MAX_VER_DIST=10.0)
    t = airborne(c)
    t = fly_to(c, t, (0.0, 0.0, -9.5), steps=3)
    assert c.armed
    fly_to(c, t, (0.0, 0.0, -10.5), steps=2)
    assert not c.armed


def test_geofence_warning_only_keeps_mode():
    c, _, _ = make(GF_ACTION=1, GF_MAX_VER_DIST=10.0)
    t = airborne(c)
    mode = c.mode
    fly_to(c, t, (0.0, 0.0, -12.0), steps=3)
    assert c.mode == mode and c.armed
    assert any("geofence" in txt for _, txt in c.pop_status_texts())


def u_fence(c) -> None:
    """Home 47 N 8 E; an inclusion U opening north (n -10..30, e -15..15), its notch n 0..30, e -5..5 outside."""
    c.home_lla = (47.0, 8.0, 488.0)
    m_r, n_r = radii_of_curvature_m(47.0)
    ne = [(-10, -15), (30, -15), (30, -5), (0, -5), (0, 5), (30, 5), (30, 15), (-10, 15)]
    c.set_fence([MissionItem(i, 6, 5001, 0, 1, len(ne), 0.0, 0.0, 0.0,
                             round((47.0 + math.degrees(n / m_r)) * 1e7),
                             round((8.0 + math.degrees(e / (n_r * math.cos(math.radians(47.0))))) * 1e7), 0.0, 1)
                 for i, (n, e) in enumerate(ne)])


@pytest.mark.parametrize("action,mode", [(2, FlightMode.AUTO_LOITER), (3, FlightMode.AUTO_RTL)])
def test_uploaded_fence_breach_runs_gf_action_once(action, mode):
    c, _, events = make(GF_ACTION=action)
    u_fence(c)
    t = airborne(c)
    c.external_setpoint(t, offboard_sp())
    c.set_mode(t, FlightMode.OFFBOARD)
    t = fly_to(c, t, (20.0, -10.0, -5.0), steps=3)  # in the left arm
    assert c.mode == FlightMode.OFFBOARD and c.failsafe is None
    c.external_setpoint(t, offboard_sp())
    t = fly_to(c, t, (20.0, -4.0, -5.0), steps=2)  # in the notch
    assert c.mode == mode and c.failsafe == "geofence violated"
    assert any("geofence violated" in txt for _, txt in c.pop_status_texts())
    c.external_setpoint(t, offboard_sp())
    assert c.set_mode(t, FlightMode.OFFBOARD).ok  # the pilot takes over and flies on outside, then back in
    t = fly_to(c, t, (20.0, 0.0, -5.0), steps=3)
    t = fly_to(c, t, (20.0, 10.0, -5.0), steps=3)
    assert c.mode == FlightMode.OFFBOARD  # not turned round again while outside or on the way back
    assert sum("failsafe geofence" in e for e in events) == 1
    c.external_setpoint(t, offboard_sp())
    fly_to(c, t, (20.0, 4.0, -5.0), steps=2)  # a new breach: the action again
    assert c.mode == mode and sum("failsafe geofence" in e for e in events) == 2


def test_uploaded_fence_warning_only_keeps_mode_and_allows_reposition():
    c, _, events = make(GF_ACTION=1)
    u_fence(c)
    t = airborne(c)
    assert c.reposition(t, np.array([20.0, 0.0, -5.0])).ok  # outside, but the fence only warns (PX4)
    mode = c.mode
    t = fly_to(c, t, (20.0, 0.0, -5.0), steps=3)
    assert c.mode == mode and c.armed and c.failsafe == "geofence violated"
    assert [txt for _, txt in c.pop_status_texts()] == ["Failsafe: geofence violated, action warn"]
    fly_to(c, t, (20.0, 0.0, -5.0), steps=20)
    assert not c.pop_status_texts()  # once per breach


def test_uploaded_fence_refuses_reposition_outside_and_ignores_the_ground():
    c, _, events = make(GF_ACTION=2)
    u_fence(c)
    c.update(0.0, est(0.0, (20.0, 0.0, -0.1)), DT)
    assert cmd(c, 0.0, 400, 1.0) == MavResult.ACCEPTED
    fly_to(c, DT, (20.0, 0.0, -0.1))
    assert c.failsafe is None  # on the ground (in the notch): no breach
    c2, _, _ = make(GF_ACTION=2)
    u_fence(c2)
    t = airborne(c2)
    assert c2.reposition(t, np.array([20.0, 0.0, -5.0])).result == MavResult.DENIED
    assert c2.reposition(t, np.array([20.0, 10.0, -5.0])).ok


def test_fence_uploaded_while_outside_is_taken_and_breached_at_once():
    c, _, _ = make(GF_ACTION=3)
    t = airborne(c)
    t = fly_to(c, t, (20.0, 0.0, -5.0), steps=2)
    u_fence(c)
    fly_to(c, t, (20.0, 0.0, -5.0), steps=2)
    assert c.mode == FlightMode.AUTO_RTL
    c.set_fence([])  # cleared: no constraint
    assert not c.outside_geofence(np.array([1e4, 1e4, -5.0]))


# --- land detector and auto-disarm ---------------------------------------------------------------------------
def test_land_detect_and_auto_disarm_after_com_disarm_land():
    c, _, events = make(COM_DISARM_LAND=2.0, LNDMC_TRIG_TIME=1.0)
    t = airborne(c)
    assert cmd(c, t, 21) == MavResult.ACCEPTED and c.mode == FlightMode.AUTO_LAND
    t = fly_to(c, t, (0.0, 0.0, -3.0), steps=4)
    assert c.landed_state == LandedState.LANDING
    t_touch = t
    while c.landed_state != LandedState.ON_GROUND and t < t_touch + 3.0:  # on the ground, low thrust
        c.update(t, est(t, (0.0, 0.0, -0.1)), DT, thrust_norm=0.2)
        t += DT
    assert c.landed_state == LandedState.ON_GROUND
    assert t - t_touch == pytest.approx(1.0, abs=0.02)  # LNDMC_TRIG_TIME
    assert c.armed
    t_land = t
    while c.armed and t < t_land + 5.0:
        c.update(t, est(t, (0.0, 0.0, -0.1)), DT, thrust_norm=0.0)
        t += DT
    assert not c.armed and t - t_land == pytest.approx(2.0, abs=0.02)  # COM_DISARM_LAND
    assert any("auto: landed" in e for e in events)


def _land_and_disarm(c: Commander, t: float) -> float:
    assert cmd(c, t, 21) == MavResult.ACCEPTED and c.mode == FlightMode.AUTO_LAND
    t = fly_to(c, t, (0.0, 0.0, -3.0), steps=4)
    for _ in range(int(6.0 / DT)):
        c.update(t, est(t, (0.0, 0.0, -0.1)), DT, thrust_norm=0.0)
        t += DT
        if not c.armed:
            return t
    raise AssertionError("did not auto-disarm")


def test_disarm_returns_to_the_last_mode_that_allows_arming():
    """PX4's user mode intention: after an auto-landing the vehicle is back in Hold (or the mode the user chose
    last that allows arming), so the next arm is accepted without a mode change (MAVSDK's takeoff_and_land.py
    run twice in a row)."""
    c, _, _ = make(COM_DISARM_LAND=1.0)
    t = airborne(c)
    t = _land_and_disarm(c, t)
    assert c.mode == FlightMode.AUTO_LOITER
    assert cmd(c, t, 400, 1.0) == MavResult.ACCEPTED  # armed again where it landed
    assert cmd(c, t, 22) == MavResult.ACCEPTED
    t = fly_to(c, t + DT, (0.0, 0.0, -5.0))
    assert cmd(c, t, 176, 1, 3, 0) == MavResult.ACCEPTED and c.mode == FlightMode.POSCTL  # the user picks POSCTL
    assert cmd(c, t, 20) == MavResult.ACCEPTED and c.mode == FlightMode.AUTO_RTL  # RTL prevents arming: not kept
    t = _land_and_disarm(c, t)
    assert c.mode == FlightMode.POSCTL


def test_no_landing_while_descending_fast_or_holding_thrust():
    c, _, _ = make()
    t = airborne(c)
    for _ in range(1000):  # 2.5 s hovering at MIS_TAKEOFF_ALT with hover thrust: never "landed"
        c.update(t, est(t, (0.0, 0.0, -2.5)), DT, thrust_norm=0.5)
        t += DT
    assert c.landed_state == LandedState.IN_AIR and c.armed


def test_preflight_auto_disarm():
    c, _, _ = make(COM_DISARM_PRFLT=3.0)
    c.update(0.0, est(0.0), DT)
    cmd(c, 0.0, 400, 1.0)
    t = DT
    while c.armed and t < 6.0:
        assert c.update(t, est(t), DT) is None  # idle on the ground
        t += DT
    assert not c.armed and t == pytest.approx(3.0, abs=0.01)


# --- return to launch ----------------------------------------------------------------------------------------
def test_rtl_climbs_returns_at_cruise_speed_descends_and_lands():
    c, _, events = make(RTL_RETURN_ALT=12.0, RTL_DESCEND_ALT=6.0, MPC_XY_CRUISE=4.0, RTL_LAND_DELAY=0.5)
    t = airborne(c)
    t = fly_to(c, t, (20.0, -10.0, -3.0), steps=4)
    assert cmd(c, t, 20) == MavResult.ACCEPTED and c.mode == FlightMode.AUTO_RTL
    pos = np.array([20.0, -10.0, -3.0])
    track, phases = [pos.copy()], []
    for _ in range(int(60 / DT)):  # perfect tracking of the position setpoint
        sp = c.update(t, est(t, tuple(pos)), DT, thrust_norm=0.5)
        t += DT
        phases.append(c.nav.phase.value)
        if np.isfinite(sp.pos_ned_m).all():
            pos = sp.pos_ned_m.copy()
        else:  # landing: x/y held, descending at the commanded speed
            pos = np.array([sp.pos_ned_m[0], sp.pos_ned_m[1], pos[2] + sp.vel_ned_mps[2] * DT])
        track.append(pos.copy())
        if pos[2] > -0.1:
            break
    order = list(dict.fromkeys(phases))
    assert order == ["rtl_climb", "rtl_return", "rtl_descend", "rtl_loiter", "land"]
    track = np.array(track)
    assert track[:, 2].min() == pytest.approx(-12.0, abs=1e-6)  # RTL_RETURN_ALT
    v = np.diff(track, axis=0) / DT
    assert np.hypot(v[:, 0], v[:, 1]).max() <= 4.0 + 1e-6  # MPC_XY_CRUISE
    assert -v[:, 2].max() <= 3.0 + 1e-6 and v[:, 2].max() <= 1.5 + 1e-6  # MPC_Z_VEL_MAX_UP / DN
    i_loiter = phases.index("rtl_loiter")
    assert track[i_loiter + 1, 2] == pytest.approx(-6.0, abs=0.01)  # RTL_DESCEND_ALT
    assert (phases.index("land") - i_loiter) * DT == pytest.approx(0.5, abs=0.01)  # RTL_LAND_DELAY
    assert np.hypot(*track[-1, :2]) < 1e-6  # over home
    assert c.landed_state == LandedState.LANDING


def test_rtl_above_return_alt_keeps_altitude():
    c, _, _ = make(RTL_RETURN_ALT=5.0)
    t = airborne(c)
    t = fly_to(c, t, (10.0, 0.0, -20.0), steps=4)
    c.return_to_launch(t)
    sp = c.update(t, est(t, (10.0, 0.0, -20.0)), DT)
    assert sp.pos_ned_m[2] == pytest.approx(-20.0)


# --- reposition (MAVSDK goto_location) -----------------------------------------------------------------------
def test_do_reposition_command_int_flies_there_at_cruise_speed_and_holds():
    from sitl.geo import NedFrame

    c, _, _ = make(MPC_XY_CRUISE=4.0)
    home = (47.0, 8.0, 488.0)
    c.home_lla = home
    t = airborne(c)
    t = fly_to(c, t, (0.0, 0.0, -5.0), steps=4)
    frame = NedFrame(*home)
    lat, lon, alt = frame.ned_to_geodetic(np.array([30.0, -20.0, -8.0]))
    # yaw in radians, as PX4's navigator reads param 4 (and MAVSDK's goto_location sends it); 3 pi/2 wraps
    req = CommandRequest(192, (-1.0, 1.0, 0.0, 1.5 * math.pi, float(round(lat * 1e7)), float(round(lon * 1e7)),
                               alt), is_int=True, frame=0)  # MAV_FRAME_GLOBAL: AMSL
    assert PX4.handle_command(req, c, t).result == MavResult.ACCEPTED
    assert c.mode == FlightMode.AUTO_LOITER
    pos, track = np.array([0.0, 0.0, -5.0]), []
    for _ in range(int(20 / DT)):
        sp = c.update(t, est(t, tuple(pos)), DT, thrust_norm=0.5)
        t += DT
        pos = sp.pos_ned_m.copy()
        track.append(pos)
    track = np.array(track)
    np.testing.assert_allclose(track[-1], [30.0, -20.0, -8.0], atol=0.02)  # 1e-7 deg ~ 1 cm
    v = np.diff(track, axis=0) / DT
    assert np.hypot(v[:, 0], v[:, 1]).max() <= 4.0 + 1e-6
    assert sp.yaw_rad == pytest.approx(-0.5 * math.pi)  # facing west
    assert c.nav.phase.value == "hold"


def test_do_reposition_refusals():
    c, _, _ = make(GF_MAX_HOR_DIST=50.0)
    c.home_lla = (47.0, 8.0, 488.0)
    c.update(0.0, est(0.0), DT)
    rel = CommandRequest(192, (-1.0, 1.0, 0.0, NAN, NAN, NAN, 10.0), frame=3)  # COMMAND_LONG, keep lat/lon
    assert PX4.handle_command(rel, c, 0.0).result == MavResult.TEMPORARILY_REJECTED  # on the ground
    t = airborne(c)
    far = CommandRequest(192, (-1.0, 1.0, 0.0, NAN, 47.001, 8.0, 10.0), frame=3)  # 111 m north
    assert PX4.handle_command(far, c, t).result == MavResult.DENIED  # outside GF_MAX_HOR_DIST
    assert PX4.handle_command(rel, c, t).result == MavResult.ACCEPTED
    assert c.nav._target[2] == pytest.approx(-10.0)  # relative frame: 10 m above home


# --- data link loss (NAV_DLL_ACT) ----------------------------------------------------------------------------
def test_datalink_loss_runs_nav_dll_act_and_needs_a_link_first():
    c, _, events = make(NAV_DLL_ACT=3, COM_DL_LOSS_T=5.0)
    t = airborne(c)
    t = fly_to(c, t, (0.0, 0.0, -2.5), steps=int(8.0 / DT))  # no GCS ever seen: no failsafe
    assert c.mode != FlightMode.AUTO_LAND and c.failsafe is None
    c.gcs_heartbeat(t)
    t0 = t
    while c.mode != FlightMode.AUTO_LAND and t < t0 + 10.0:
        c.update(t, est(t, (0.0, 0.0, -2.5)), DT, thrust_norm=0.5)
        t += DT
    assert c.mode == FlightMode.AUTO_LAND and c.failsafe == "data link lost"
    assert t - t0 == pytest.approx(5.0, abs=0.01)
    c.gcs_heartbeat(t)
    assert any("data link regained" in e for e in events)


def test_datalink_loss_disabled_by_default():
    c, _, _ = make()
    t = airborne(c)
    c.gcs_heartbeat(t)
    fly_to(c, t, (0.0, 0.0, -2.5), steps=int(15.0 / DT))
    assert c.failsafe is None
