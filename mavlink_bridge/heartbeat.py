"""The companion's own HEARTBEAT (MAVLink heartbeat service): 1 Hz, MAV_TYPE_ONBOARD_CONTROLLER, autopilot
INVALID, sent from component 191. The application withholds it while it is unhealthy, so the autopilot and the
ground station see the companion as gone rather than as working."""

from __future__ import annotations

import threading
from typing import Any

MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4


class HeartbeatSender:
    """A thread sending our HEARTBEAT every ``1/rate_hz`` s through ``conn`` while not withheld."""

    def __init__(self, conn: Any, rate_hz: float = 1.0) -> None:
        if not 0.0 < rate_hz <= 50.0:
            raise ValueError(f"heartbeat rate {rate_hz} Hz outside (0, 50]")
        self._conn = conn
        self.period_s = 1.0 / rate_hz
        self._withheld = threading.Event()
        self._stop = threading.Event()
        self.sent = 0
        self._thread = threading.Thread(target=self._run, name="mavlink-heartbeat", daemon=True)
        self._thread.start()

    def withhold(self, withhold: bool = True) -> None:
        """Stop (True) or resume (False) sending."""
        if withhold:
            self._withheld.set()
        else:
            self._withheld.clear()

    @property
    def withheld(self) -> bool:
        return self._withheld.is_set()

    def send_now(self) -> None:
        if self._withheld.is_set():
            return
        msg = self._conn.mav.heartbeat_encode(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0,
                                              MAV_STATE_ACTIVE)
        self._conn.send(msg)
        self.sent += 1

    def close(self) -> None:
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.send_now()
            except Exception:  # link closed or not yet able to send: try again next period
                pass
            self._stop.wait(self.period_s)
