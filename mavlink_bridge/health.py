"""Link health: loss of the autopilot's heartbeat, its return, and flight-mode changes, as events.

Pure bookkeeping: callers pass the time (``now_s``, a monotonic clock) and the heartbeat contents; it returns
the events to report. The :class:`~mavlink_bridge.vehicle.Vehicle` acts on them (stops the setpoint stream when
the pilot or a ground station takes the vehicle out of OFFBOARD / GUIDED).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LinkEvent:
    """``kind``: connected, link_lost, link_restored, mode_changed, offboard_lost, armed, disarmed, statustext
    (``detail`` = the autopilot's text, ``severity`` = MAV_SEVERITY 0 emergency .. 7 debug), disarmed_on_ground
    (the bridge disarmed after a failed step of its own), telemetry_rejected (a message the vehicle could not have
    sent, dropped: said once per message type)."""

    kind: str
    t_s: float  # monotonic time of detection
    detail: str
    mode: str = ""
    severity: int | None = None


class LinkHealth:
    """Heartbeat-loss detection (``timeout_s`` of silence) and mode / arming transitions."""

    def __init__(self, timeout_s: float = 3.0) -> None:
        self.timeout_s = timeout_s
        self.last_heartbeat_s = -math.inf
        self.lost = False
        self.ever_connected = False
        self.mode = ""
        self.armed: bool | None = None
        self.lost_at_s = math.nan

    def on_heartbeat(self, now_s: float, mode: str, armed: bool) -> list[LinkEvent]:
        ev: list[LinkEvent] = []
        if not self.ever_connected:
            ev.append(LinkEvent("connected", now_s, f"autopilot heartbeat, mode {mode}", mode))
            self.ever_connected = True
        elif self.lost:
            ev.append(LinkEvent("link_restored", now_s,
                                f"heartbeat back after {now_s - self.last_heartbeat_s:.2f} s", mode))
        self.lost = False
        self.last_heartbeat_s = now_s
        if self.mode and mode != self.mode:
            ev.append(LinkEvent("mode_changed", now_s, f"{self.mode} -> {mode}", mode))
        self.mode = mode
        if self.armed is not None and armed != self.armed:
            ev.append(LinkEvent("armed" if armed else "disarmed", now_s, mode, mode))
        self.armed = armed
        return ev

    def poll(self, now_s: float) -> list[LinkEvent]:
        """Check for heartbeat silence; returns a ``link_lost`` event once per loss."""
        if self.ever_connected and not self.lost and now_s - self.last_heartbeat_s > self.timeout_s:
            self.lost = True
            self.lost_at_s = now_s
            return [LinkEvent("link_lost", now_s,
                              f"no autopilot heartbeat for {now_s - self.last_heartbeat_s:.2f} s", self.mode)]
        return []

    def age_s(self, now_s: float) -> float:
        return now_s - self.last_heartbeat_s
