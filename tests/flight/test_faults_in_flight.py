"""Faults in flight on the tower mission: the SITL and the companion as two processes (``harness/fault_flight.py``),
one flight per personality that goes through four faults in turn; ``bench/faults.py --in-flight`` tries each at
every step of the mission.

1. The autopilot link lost: the SITL frozen (SIGSTOP; its clock stops with it), resumed after 2 s (PX4) or 10 s
   (ArduPilot). The mission pauses (a ``telemetry`` fault on Zenoh) and streams a hold of the last known position;
   once telemetry is back no motion setpoint goes out before the state was read again (a position, then a
   heartbeat); then the mission resumes (``safety.on_link_restored: resume``).
2. The companion killed (SIGKILL). PX4 leaves OFFBOARD within ``COM_OF_LOSS_T`` + 0.5 s of the autopilot's clock
   (its failsafe; default 1 s); ArduPilot's GUIDED has no such failsafe: the velocity expires after ``GUID_TIMEOUT``
   (3 s) and it holds the last position target. Either way the vehicle stays within 2 m of where it was and does
   not climb (0.5 m: the altitude hold's own error).
3. A new companion (no ``--takeoff``) on that vehicle does not take control back by itself: no mode switch, no
   motion setpoint, the mode and the position (within 0.5 m) unchanged over 5 s.
4. After the pilot hands the hover back, the pilot takes the vehicle over (PX4 POSCTL, ArduPilot LOITER): the
   companion's last setpoint on the wire is at most 0.5 s after the pilot's request (wall time: the heartbeat that
   shows the mode comes at 5 Hz, 0.2 s, the rest is the autopilot's answer and scheduling), it publishes the
   ``offboard`` fault, sends no mode switch, and exits with 1 (no report of a measurement); the pilot's mode stays.
"""

from __future__ import annotations

import pytest

from harness.fault_flight import (HOLD_WINDOW_S, FaultFlight, freeze, hand_back, kill, restart, takeover)

pytestmark = pytest.mark.flight

COM_OF_LOSS_T = 1.0  # configs/autopilot/px4.yaml default
GUID_TIMEOUT = 3.0  # configs/autopilot/ardupilot.yaml default
LINK_LOST_HOLD_S = 0.5  # configs/mission/default.yaml safety.link_lost_hold_s


def _flight(tmp_path, autopilot: str, freeze_s: float, freeze_step: str, kill_step: str, takeover_step: str):
    with FaultFlight(tmp_path, autopilot) as ff:
        ff.start_companion(5.0)
        ff.wait_step((freeze_step,), 150.0)
        ff.wait_sim(1.0)
        fr = freeze(ff, freeze_s, LINK_LOST_HOLD_S)
        print("freeze", fr)
        ff.wait_step((kill_step,), 150.0)
        ff.wait_sim(2.0)
        kl = kill(ff)
        print("kill", kl)
        rs = restart(ff)
        print("restart", rs)
        n = ff.n_statuses()
        hand_back(ff)
        ff.wait_step((takeover_step,), 120.0, since=n)
        ff.wait_sim(1.0)
        tk = takeover(ff)
        print("takeover", tk)
    return fr, kl, rs, tk


def _check_freeze(fr: dict) -> None:
    assert fr["paused"] and fr["cleared"] and fr["resumed"] and not fr["aborted"], fr["events"]
    assert fr["hold_after_s"] <= LINK_LOST_HOLD_S + HOLD_WINDOW_S, fr
    assert fr["setpoints_in_pause"] > 0 and fr["moving_in_pause"] == 0, fr
    assert fr["hold_spread_m"] < 1e-3, fr
    assert fr["reread_before_motion_s"] > 0.0, fr
    assert fr["excursion_m"] < 1.0, fr


def _check_restart_and_takeover(rs: dict, tk: dict) -> None:
    assert rs["waiting"], rs
    assert rs["mode_after"] == rs["mode_before"] and rs["mode_commands"] == 0 and rs["moving_setpoints"] == 0, rs
    assert rs["motion_m"] < 0.5, rs
    assert tk["stop_s"] <= 0.5, tk
    assert tk["published"] and tk["mode_commands_after"] == 0, tk
    assert tk["exit"] == 1 and tk["mode_after"] == tk["requested"], tk


def test_px4_link_frozen_companion_killed_restarted_and_pilot_takeover(tmp_path) -> None:
    fr, kl, rs, tk = _flight(tmp_path, "px4", 2.0, "approach", "approach", "align")
    _check_freeze(fr)
    assert kl["mode_after"] != "OFFBOARD" and kl["safe_after_s"] <= COM_OF_LOSS_T + 0.5, kl
    assert kl["failsafe_text"] and "offboard" in kl["failsafe_text"], kl
    assert kl["excursion_m"] <= 2.0 and kl["hold_excursion_m"] <= 2.0 and kl["climb_m"] <= 0.5, kl
    _check_restart_and_takeover(rs, tk)


def test_ardupilot_link_frozen_companion_killed_restarted_and_pilot_takeover(tmp_path) -> None:
    fr, kl, rs, tk = _flight(tmp_path, "ardupilot", 10.0, "hover", "approach", "approach")
    _check_freeze(fr)
    assert fr["link_lost_event"], fr["events"]  # 10 s: the bridge's heartbeat timeout (3 s) said so too
    assert kl["mode_after"] == "GUIDED" and kl["safe_after_s"] <= GUID_TIMEOUT + 1.0, kl
    assert kl["end_speed_mps"] < 0.1, kl
    assert kl["excursion_m"] <= 2.0 and kl["climb_m"] <= 0.5, kl
    assert rs["setpoints"] == 0, rs  # in GUIDED every position target would be flown: none at all
    _check_restart_and_takeover(rs, tk)
