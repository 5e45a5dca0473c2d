"""A ground station without the link's signing key, for tests and the demo: a third MAVLink client of the SITL
(system 254) that, every ``period_s``, commands a landing and a forced disarm, once unsigned and once signed with
a wrong key. On a link that requires signing, none of it may be answered or obeyed; it records what was.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
FORCE_DISARM = 21196.0
#: DO_SET_MODE (param1 custom, param2, param3) for a landing: PX4 AUTO (4) / LAND (6); ArduCopter LAND (9)
LAND = {"px4": (1.0, 4.0, 6.0), "ardupilot": (1.0, 9.0, 0.0)}
WRONG_KEY = bytes(range(32))


@dataclass
class IntruderLog:
    """What the intruder did: commands sent, COMMAND_ACKs it got (each ``"command result"``), frames heard from the
    SITL, an error that stopped it."""

    sent: int = 0
    acked: list[str] = field(default_factory=list)
    heard: int = 0
    error: str | None = None


def run_intruder(port: int, autopilot: str, stop: threading.Event, log: IntruderLog, period_s: float = 2.0) -> None:
    """Listen on 127.0.0.1:``port`` (a ``--mavlink-out`` of the SITL); once the SITL is heard, send the commands
    every ``period_s`` until ``stop``."""
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254, source_component=190)
    try:
        t_next = 0.0
        while not stop.is_set():
            msg = m.recv_match(blocking=True, timeout=0.2)
            if msg is not None:
                log.heard += 1
                if msg.get_type() == "COMMAND_ACK":
                    log.acked.append(f"{msg.command} {msg.result}")
            if log.heard and time.monotonic() >= t_next:
                t_next = time.monotonic() + period_s
                for key in (None, WRONG_KEY):
                    if key is not None:
                        m.setup_signing(key, sign_outgoing=True)
                    m.mav.command_long_send(1, 1, MAV_CMD_DO_SET_MODE, 0, *LAND[autopilot], 0, 0, 0, 0)
                    m.mav.command_long_send(1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.0, FORCE_DISARM, 0, 0, 0, 0, 0)
                    log.sent += 2
                    # no key again: unsigned out, and every frame in is read (an ACK signed by the SITL included)
                    m.mav.signing.secret_key = None
                    m.mav.signing.sign_outgoing = False
    except Exception as exc:  # the log says it; the demo goes on
        log.error = f"{type(exc).__name__}: {exc}"
    finally:
        m.close()


def start_intruder(port: int, autopilot: str, stop: threading.Event) -> tuple[IntruderLog, threading.Thread]:
    log = IntruderLog()
    th = threading.Thread(target=run_intruder, args=(port, autopilot, stop, log), name="intruder", daemon=True)
    th.start()
    return log, th
