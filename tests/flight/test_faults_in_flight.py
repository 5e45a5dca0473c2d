"""Faults in flight on the tower mission: the SITL and the companion as two processes (``harness/fault_flight.py``),
one flight per personality that goes through the faults in turn; ``bench/faults.py --in-flight`` tries the link,
kill and takeover faults at every step of the mission.

1. The autopilot link lost: the SITL frozen (SIGSTOP; its clock stops with it), resumed after 2 s (PX4) or 10 s
   (ArduPilot). The mission pauses (a ``telemetry`` fault on Zenoh) and streams a hold of the last known position;
   once telemetry is back no motion setpoint goes out before the state was read again (a position, then a
   heartbeat); then the mission resumes (``safety.on_link_restored: resume``).
2. The companion killed (SIGKILL). PX4 leaves OFFBOARD within ``COM_OF_LOSS_T`` + 0.5 s of the autopilot's clock
   (its failsafe; default 1 s); ArduPilot's GUIDED has no such failsafe: the velocity expires after ``GUID_TIMEOUT``
   (3 s) and it holds the last position target. Until then the autopilot flies the last setpoint, as it is meant
   to (at most the mission's 3 m/s for that time); from then on the vehicle stays within 2 m of where it was, and
   neither climbs nor closes on the target by more than 1 m (the autopilot's brake from 3 m/s and its hold).
3. A new companion (no ``--takeoff``) on that vehicle does not take control back by itself: no mode switch, no
   motion setpoint, the mode and the position (within 0.5 m) unchanged over 5 s.
4. After the pilot hands the hover back, the pilot takes the vehicle over (PX4 POSCTL, ArduPilot LOITER): the
   companion's last setpoint on the wire is at most 0.5 s after the pilot's request (wall time: the heartbeat that
   shows the mode comes at 5 Hz, 0.2 s, the rest is the autopilot's answer and scheduling), it publishes the
   ``offboard`` fault, sends no mode switch, and exits with 1 (no report of a measurement); the pilot's mode stays.
5. (PX4, in the approach, between 1 and 2) Camera faults, each for 3 s then 4 s of good frames, through the relay
   of ``harness/camera_faults.py``: frames stop, come 1 s late, out of order, repeated, as a bad JPEG, with a size
   the image does not have, from another camera, without a header, with a header its schema refuses. A fault event
   within 1.3 s (the camera rule's 1 s, a frame period and the telemetry step); where no good frame comes the
   mission holds as soon, sends no motion, and clears the hold when good frames are back; repeated and reordered
   frames leave every other frame good: refused with the event, and no hold. The companion never exits.
6. (PX4, after the hand-back) Load: both cores busy with a hog of the test's own for 10 s of the autopilot's
   clock while the mission starts again: the companion stays alive, the stream has no gap of half COM_OF_LOSS_T,
   setpoints within the speed limit, and the mission goes on or says why it holds (the mission under load from
   start to end, with its accuracy: ``bench/faults.py --load``).
"""

from __future__ import annotations

import pytest

from harness.camera_faults import KINDS
from harness.fault_flight import (FaultFlight, camera_fault, camera_problems, freeze, freeze_problems, hand_back,
                                  kill, kill_problems, load, load_problems, restart, restart_problems, takeover,
                                  takeover_problems)

pytestmark = pytest.mark.flight


def _flight(tmp_path, autopilot: str, freeze_s: float, freeze_step: str, kill_step: tuple[str, ...], takeover_step: str,
            camera: bool = False):
    """The faults in turn on one SITL; each check's bounds (and their reasons) are harness/fault_flight.py's."""
    cams: list[dict] = []
    with FaultFlight(tmp_path, autopilot, camera_faults=camera) as ff:
        ff.start_companion(5.0)
        ff.wait_step((freeze_step,), 150.0)
        ff.wait_sim(1.0)
        fr = freeze(ff, freeze_s)
        print("freeze", fr)
        for kind in KINDS if camera else ():
            cams.append(camera_fault(ff, kind))
            print("camera", cams[-1])
        ff.wait_step(kill_step, 150.0)
        ff.wait_sim(2.0)
        kl = kill(ff)
        print("kill", kl)
        rs = restart(ff)
        print("restart", rs)
        n = ff.n_statuses()
        hand_back(ff)
        ld = load(ff, 10.0) if camera else None  # the PX4 flight: both cores busy while the mission starts again
        print("load", ld)
        ff.wait_step((takeover_step,), 120.0, since=n)
        ff.wait_sim(1.0)
        tk = takeover(ff)
        print("takeover", tk)
    assert not freeze_problems(fr), fr
    assert fr["reread_before_motion_s"] > 0.0, fr  # the mission moved again, after the state was read again
    assert not kill_problems(kl, autopilot), kl
    assert not restart_problems(rs, autopilot), rs
    assert not takeover_problems(tk), tk
    for c in cams:
        assert not camera_problems(c), c
    if ld is not None:
        assert not load_problems(ld, autopilot), ld
    return fr, kl, rs, tk, cams


def test_px4_link_frozen_camera_faults_companion_killed_restarted_and_pilot_takeover(tmp_path) -> None:
    fr, kl, rs, tk, cams = _flight(tmp_path, "px4", 2.0, "approach", ("approach", "measure", "climb"), "align",
                                   camera=True)
    assert kl["mode_after"] == "POSCTL"  # COM_OBL_RC_ACT 0: position mode
    assert [c["kind"] for c in cams] == list(KINDS)
    by = {c["kind"]: c for c in cams}
    assert "stale_frames" in by["late"]["faults"] and "camera_input" in by["bad_jpeg"]["faults"]


def test_ardupilot_link_frozen_companion_killed_restarted_and_pilot_takeover(tmp_path) -> None:
    fr, kl, rs, tk, _ = _flight(tmp_path, "ardupilot", 10.0, "hover", ("approach",), "approach")
    assert fr["link_lost_event"] and rs["setpoints"] == 0
