"""A scripted MAVLink peer that plays an autopilot's protocol side (no flight dynamics), for tests of the bridge
and of applications on loopback: heartbeats, COMMAND_ACK per a script, parameters, mode changes, telemetry.

It records every frame it receives (``received``: list of (monotonic time, message)), so tests can check what
the bridge put on the wire and when.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

from mavlink_bridge.connection import mavlink, mavutil
from mavlink_bridge.dialects import ArduPilotDialect, Dialect, Px4Dialect


class FakeAutopilot:
    """``url``: where it talks (``udpout:127.0.0.1:PORT`` to a bridge listening with ``udpin``).

    ``results``: command id -> MAV_RESULT to answer, or ``None`` to stay silent; ``drop_first``: command id ->
    how many transmissions to ignore before answering; ``in_progress``: command id -> seconds of IN_PROGRESS acks
    before the final one. Commands not listed are ACCEPTED. DO_SET_MODE changes the reported mode, arm/disarm the
    armed flag; on PX4 NAV_TAKEOFF / NAV_LAND / NAV_RETURN_TO_LAUNCH switch to AUTO.TAKEOFF / AUTO.LAND / AUTO.RTL.
    ``texts``: command id -> STATUSTEXT sent with a refusal (before the ACK, as ArduPilot does).
    ``params``: name -> (value, MAV_PARAM_TYPE); ``refuse_params``: names whose writes are refused.
    ``ready``: it streams GPS_RAW_INT (3D fix), SYS_STATUS (healthy) and answers HOME_POSITION requests; False
    (before its estimator has a position): no LOCAL_POSITION_NED, GPS fix 0, no home.
    """

    def __init__(self, url: str, autopilot: str = "px4", sysid: int = 1, compid: int = 1,
                 heartbeat_hz: float = 5.0, telemetry_hz: float = 20.0, signing_key: bytes | None = None,
                 allow_unsigned: bool = True) -> None:
        self.m = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid)
        if signing_key is not None:
            self.m.setup_signing(signing_key, sign_outgoing=True,
                                 allow_unsigned_callback=(lambda *_: True) if allow_unsigned else None)
        self.autopilot = autopilot
        self.dialect: Dialect = Px4Dialect() if autopilot == "px4" else ArduPilotDialect()
        self.autopilot_id = {"px4": 12, "ardupilot": 3}.get(autopilot, 0)
        self.custom_mode = Px4Dialect.custom_mode("AUTO.LOITER") if autopilot == "px4" else 0
        self.armed = False
        self.heartbeat_hz = heartbeat_hz
        self.telemetry_hz = telemetry_hz
        self.silent = False  # stop every transmission (a link loss)
        self.results: dict[int, int | None] = {}
        self.drop_first: dict[int, int] = {}
        self.in_progress: dict[int, float] = {}
        self.params: dict[str, tuple[float, int]] = {}
        self.refuse_params: set[str] = set()
        self.received: list[tuple[float, Any]] = []
        self.rejected = 0  # frames refused by the signing check (BAD_DATA)
        self.pos_ned_m = [0.0, 0.0, 0.0]
        self.ready = True
        self.texts: dict[int, str] = {}
        self._seen_cmd: dict[int, int] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self._threads = [threading.Thread(target=self._rx, daemon=True), threading.Thread(target=self._tx, daemon=True)]
        for t in self._threads:
            t.start()

    # ------------------------------------------------------------------ control
    def set_mode(self, name: str) -> None:
        """Change mode as a pilot would (no command involved); the next heartbeat shows it."""
        if self.autopilot == "px4":
            self.custom_mode = Px4Dialect.custom_mode(name)
        else:
            from mavlink_bridge.dialects import COPTER_MODES
            self.custom_mode = COPTER_MODES[name]
        self.send_heartbeat()

    @property
    def mode(self) -> str:
        return self.dialect.mode_name(self.custom_mode, 1)

    def frames(self, msg_type: str) -> list[tuple[float, Any]]:
        with self._lock:
            return [(t, m) for t, m in self.received if m.get_type() == msg_type]

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        self.m.close()

    # ------------------------------------------------------------------ wire
    def _send(self, msg: Any) -> None:
        if not self.silent:
            with self._lock:
                self.m.mav.send(msg)

    def send_heartbeat(self) -> None:
        base = 1 | (128 if self.armed else 0)
        self._send(self.m.mav.heartbeat_encode(2, self.autopilot_id, base, self.custom_mode, 4 if self.armed else 3))

    def _tx(self) -> None:
        next_hb = next_tel = time.monotonic()
        while not self._stop.wait(0.005):
            now = time.monotonic()
            tb = int((now - self._t0) * 1000)
            if now >= next_hb:
                self.send_heartbeat()
                next_hb += 1.0 / self.heartbeat_hz
            if self.telemetry_hz > 0 and now >= next_tel:
                next_tel += 1.0 / self.telemetry_hz
                x, y, z = self.pos_ned_m
                if self.ready:
                    self._send(self.m.mav.local_position_ned_encode(tb, x, y, z, 0.0, 0.0, 0.0))
                self._send(self.m.mav.attitude_encode(tb, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0))
                self._send(self.m.mav.extended_sys_state_encode(0, 2 if self.armed else 1))
                self._send(self.m.mav.gps_raw_int_encode(tb * 1000, 3 if self.ready else 0, 473977420, 85455940,
                                                         488000, 50, 80, 0, 0, 16 if self.ready else 0))
                sensors = 1 | 2 | 4 | 8 | 32  # gyro, accel, mag, baro, GPS
                self._send(self.m.mav.sys_status_encode(sensors, sensors, sensors, 300, 16000, 1000, 80, 0, 0, 0,
                                                        0, 0, 0))

    def _rx(self) -> None:
        while not self._stop.is_set():
            try:
                self.m.select(0.02)
            except Exception:
                pass
            while not self._stop.is_set():
                try:
                    with self._lock:
                        msg = self.m.recv_msg()
                except (OSError, ValueError):  # the bridge went away (TCP reset): wait for it
                    self._stop.wait(0.1)
                    break
                if msg is None:
                    break
                if msg.get_type() == "BAD_DATA":
                    self.rejected += 1
                    continue
                with self._lock:
                    self.received.append((time.monotonic(), msg))
                try:
                    self._handle(msg)
                except Exception:  # a test peer must keep answering
                    pass

    def _ack(self, msg: Any, result: int, progress: int = 0) -> None:
        self._send(self.m.mav.command_ack_encode(msg.command, result, progress, 0, msg.get_srcSystem(),
                                                 msg.get_srcComponent()))

    def _handle(self, msg: Any) -> None:
        t = msg.get_type()
        if t == "COMMAND_LONG":
            cmd = int(msg.command)
            n = self._seen_cmd.get(cmd, 0) + 1
            self._seen_cmd[cmd] = n
            if n <= self.drop_first.get(cmd, 0):
                return
            if cmd in self.results and self.results[cmd] is None:
                return
            if cmd in self.in_progress:
                end = time.monotonic() + self.in_progress.pop(cmd)
                while time.monotonic() < end and not self._stop.is_set():
                    self._ack(msg, 5, 50)
                    time.sleep(0.4)
            result = self.results.get(cmd, 0)
            if result != 0 and cmd in self.texts:
                self._send(self.m.mav.statustext_encode(4, self.texts[cmd].encode()[:50]))
            if result == 0 and cmd == 512 and int(msg.param1) == 242 and self.ready:
                self._ack(msg, 0)
                self._send(self.m.mav.home_position_encode(473977420, 85455940, 488000, 0, 0, 0, [1, 0, 0, 0],
                                                           0, 0, 0))
                return
            if result == 0 and self.autopilot == "px4" and cmd in (20, 21, 22):
                self.custom_mode = Px4Dialect.custom_mode({20: "AUTO.RTL", 21: "AUTO.LAND", 22: "AUTO.TAKEOFF"}[cmd])
            if result == 0:
                if cmd == 176:
                    if self.autopilot == "px4":
                        main, sub = int(msg.param2), int(msg.param3)
                        self.custom_mode = (main << 16) | (sub << 24)
                    else:
                        self.custom_mode = int(msg.param2)
                elif cmd == 400:
                    self.armed = msg.param1 >= 0.5
            self._ack(msg, result)
            if result == 0 and cmd in (20, 21, 22, 176, 400):
                self.send_heartbeat()
        elif t == "PARAM_REQUEST_READ":
            name = msg.param_id
            if name in self.params:
                self._param_value(name)
        elif t == "PARAM_SET":
            name = msg.param_id
            if name in self.params:
                _, typ = self.params[name]
                if name not in self.refuse_params and math.isfinite(msg.param_value):
                    self.params[name] = (self.dialect.decode_param(msg.param_value, typ), typ)
                self._param_value(name)

    def _param_value(self, name: str) -> None:
        value, typ = self.params[name]
        names = list(self.params)
        self._send(self.m.mav.param_value_encode(name.encode(), self.dialect.encode_param(value, typ), typ,
                                                 len(names), names.index(name)))


def wait_until(pred: Callable[[], bool], timeout_s: float, step_s: float = 0.01) -> bool:
    """Poll ``pred`` until true or ``timeout_s`` passes (bounded: for tests)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step_s)
    return bool(pred())


__all__ = ["FakeAutopilot", "wait_until", "mavlink"]
