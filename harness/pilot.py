"""A pilot at a ground station, for tests and the demo: a second MAVLink client of the SITL (system 255, component
190, as QGroundControl) that takes off and hands the hover over to the companion, or takes the vehicle back.

The hand-over as a PX4 pilot does it: arm, take off (AUTO_TAKEOFF; the vehicle then holds in AUTO_LOITER), and
once the companion streams setpoints switch to OFFBOARD (PX4 refuses OFFBOARD while no setpoint stream runs, so
the switch is tried again each second until accepted). ArduPilot: GUIDED take-off (its only take-off mode), LOITER,
then GUIDED. The companion takes a hover only on a switch into OFFBOARD/GUIDED that it saw while it waited.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

from mavlink_bridge import Vehicle

MAV_CMD_DO_SET_MODE = 176


@dataclass
class PilotLog:
    """What the pilot did, for the test to read (wall-clock seconds since the pilot started)."""

    steps: list[tuple[float, str]] = field(default_factory=list)
    error: str | None = None
    done: threading.Event = field(default_factory=threading.Event)

    def note(self, t0: float, what: str) -> None:
        self.steps.append((time.monotonic() - t0, what))


def connect_pilot(url: str, timeout_s: float = 60.0, signing_key_hex: str | None = None) -> Vehicle:
    """A ground-station link: its own system/component ids, so the autopilot sees a second client (signing with
    ``signing_key_hex`` where the link requires it)."""
    signing = {"signing": {"key_hex": signing_key_hex, "incoming": "require"}} if signing_key_hex else {}
    return Vehicle(url=url, source_system=255, source_component=190, **signing).connect(timeout_s=timeout_s)


def switch_mode(v: Vehicle, name: str) -> None:
    """DO_SET_MODE as a ground station sends it (no setpoint stream of ours; raises CommandRefused)."""
    d = v.dialect
    canon = d.canonical_mode(name)
    v.command_long(MAV_CMD_DO_SET_MODE, *d.set_mode_params(canon, v.state.armed), name=f"DO_SET_MODE {canon}")


def hand_over(v: Vehicle, altitude_m: float, log: PilotLog, timeout_s: float = 180.0,
              stop: threading.Event | None = None) -> None:
    """Take off to ``altitude_m`` and switch to OFFBOARD/GUIDED once the autopilot accepts it; ``log`` records
    each step (and the error, if any). Bounded by ``timeout_s`` of wall time."""
    t0 = time.monotonic()
    stop = stop or threading.Event()
    try:
        v.wait_ready(60.0)
        v.arm()
        log.note(t0, "armed")
        v.takeoff(altitude_m)
        v.wait_for(lambda s: -s.pos_ned_m[2] > altitude_m - 0.5 and abs(s.vel_ned_mps[2]) < 0.3, 90.0)
        log.note(t0, f"hovering at {-v.state.pos_ned_m[2]:.1f} m in {v.state.mode}")
        offboard = "OFFBOARD" if v.autopilot == "px4" else "GUIDED"
        if v.dialect.is_offboard(v.state.mode):  # ArduPilot takes off in GUIDED: hold in LOITER, then hand over
            switch_mode(v, "LOITER")
            v.wait_for(lambda s: not v.dialect.is_offboard(s.mode), 5.0)
            log.note(t0, f"holding in {v.state.mode}")
            stop.wait(2.0)
        while not stop.is_set() and time.monotonic() - t0 < timeout_s:
            if v.dialect.is_offboard(v.state.mode):
                break
            try:
                switch_mode(v, offboard)
            except Exception as exc:  # refused while the companion does not stream yet: try again
                log.note(t0, f"{offboard} refused: {type(exc).__name__}")
            stop.wait(1.0)
        if v.dialect.is_offboard(v.state.mode):
            log.note(t0, f"handed over in {v.state.mode}")
        else:
            log.error = f"no hand-over within {timeout_s:.0f} s"
    except Exception as exc:  # the test reads it
        log.error = f"{type(exc).__name__}: {exc}"
    finally:
        log.done.set()
