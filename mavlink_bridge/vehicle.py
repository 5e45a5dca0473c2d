"""The :class:`Vehicle` facade: one autopilot (PX4 or ArduPilot Copter) behind one MAVLink 2 link.

It finds the autopilot from its heartbeat, keeps a typed :class:`~mavlink_bridge.state.VehicleState`, requests
the telemetry it needs, sends commands with acknowledgement and retries, reads and writes parameters, streams
setpoints from its own thread, sends the companion's heartbeat, and watches the link: heartbeat loss, its
return, and a pilot or ground station taking the vehicle out of OFFBOARD / GUIDED (the stream stops at once and
stays stopped until the application calls :meth:`Vehicle.start_offboard` again: the companion never fights the
pilot).

Threads: the link's reader (state, acks, mode-change detection), the setpoint stream, the heartbeat, and a
monitor (heartbeat loss, reconnect, home requests). The application's thread only calls in.
"""

from __future__ import annotations

import collections
import logging
import math
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from configs.bridge import BridgeConfig, load_bridge
from mavlink_bridge.commands import CommandResult, CommandSender
from mavlink_bridge.connection import Connection, mavlink
from mavlink_bridge.dialects import ArduPilotDialect, Dialect, dialect_for
from mavlink_bridge.errors import (BridgeError, CommandRefused, CommandTimeout, LinkError, ModeError,
                                   ModeNotConfirmed, NotReady, SetpointError, UnsupportedAutopilot)
from mavlink_bridge.health import LinkEvent, LinkHealth
from mavlink_bridge.heartbeat import HeartbeatSender
from mavlink_bridge.params import ParamClient, ParamValue
from mavlink_bridge.setpoints import SetpointStreamer, Target, check_limits, encode
from mavlink_bridge.state import StateTracker, VehicleState
from mavlink_bridge.statustext import StatusTextAssembler

log = logging.getLogger("mavlink_bridge")

MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MSG_ID_HOME_POSITION = 242

# REQUEST_DATA_STREAM groups (ArduPilot's fallback): RAW_SENSORS, EXTENDED_STATUS, POSITION, EXTRA1..3
_AP_STREAM_GROUPS = (1, 2, 6, 10, 11, 12)
# heartbeat types that are not vehicles (pymavlink's probably_vehicle_heartbeat)
_NOT_VEHICLE_TYPES = {6, 26, 27, 18}
# a refusal's reason: STATUSTEXT from this long before the command was sent, or until this long after the ACK
REASON_BEFORE_S = 0.2
REASON_AFTER_S = 0.3
# a mode change shows in the next heartbeat (requested at 5 Hz; real autopilots send 1-5 Hz)
MODE_CONFIRM_S = 3.0


class Vehicle:
    """A PX4 or ArduPilot Copter vehicle. ``Vehicle(config).connect()``; ``close()`` (or ``with``) when done.

    ``config``: a :class:`configs.bridge.BridgeConfig` (default ``configs/bridge/default.yaml``); keyword
    overrides replace top-level keys (``url=``, ``tlog=``, ``signing={...}``) and are validated like the file.
    """

    def __init__(self, config: BridgeConfig | None = None, **overrides: Any) -> None:
        cfg = config or load_bridge()
        if overrides:
            cfg = BridgeConfig.model_validate({**cfg.model_dump(), **overrides})
        self.config = cfg
        self.conn: Connection | None = None
        self.dialect: Dialect | None = None
        self.target: tuple[int, int] = (cfg.target_system, cfg.target_component)
        self.health = LinkHealth(cfg.heartbeat_timeout_s)
        self.events: collections.deque[LinkEvent] = collections.deque(maxlen=1000)
        self._listeners: list[Callable[[LinkEvent], None]] = []
        self._tracker: StateTracker | None = None
        self._commands: CommandSender | None = None
        self._params: ParamClient | None = None
        self._streamer: SetpointStreamer | None = None
        self._heartbeat: HeartbeatSender | None = None
        self._monitor: threading.Thread | None = None
        self._stop = threading.Event()
        self._found = threading.Event()
        self._rerequest = threading.Event()
        self._found_autopilot: int | None = None
        self._state_cv = threading.Condition()
        self._offboard_engaged = False  # a heartbeat has shown OFFBOARD/GUIDED since start_offboard()
        self._offboard_requested = False
        self._t0 = time.monotonic()
        self.unavailable_streams: list[str] = []
        self.texts = StatusTextAssembler()
        self._armed_by_us = False  # an arm() of ours that has not yet been followed by flight or a disarm

    # ------------------------------------------------------------------ connection
    def connect(self, timeout_s: float | None = None) -> "Vehicle":
        """Open the link, wait for an autopilot heartbeat, set up the dialect and telemetry.

        Raises :class:`LinkError` (URL cannot be opened, no autopilot within the timeout) or
        :class:`UnsupportedAutopilot`.
        """
        cfg = self.config
        timeout = cfg.connect_timeout_s if timeout_s is None else timeout_s
        self.conn = Connection(cfg.url, baud=cfg.baud, source_system=cfg.source_system,
                               source_component=cfg.source_component, signing_key=cfg.signing.key,
                               signing_incoming=cfg.signing.incoming, signing_link_id=cfg.signing.link_id,
                               tlog_path=cfg.tlog)
        self.conn.subscribe(self._on_message)
        self.conn.open()
        try:
            self._heartbeat = HeartbeatSender(self.conn, cfg.heartbeat_rate_hz)
            if not self._found.wait(timeout):
                raise LinkError(f"no autopilot heartbeat on {cfg.url!r} within {timeout:.1f} s "
                                f"(looking for component {cfg.target_component}"
                                + (f" of system {cfg.target_system})" if cfg.target_system else ")"))
            if self.dialect is None:  # the heartbeat named another autopilot: raises UnsupportedAutopilot
                dialect_for(int(self._found_autopilot or 0))
        except BaseException:
            self.close()
            raise
        c = cfg.command
        self._commands = CommandSender(self.conn, (cfg.source_system, cfg.source_component), c.timeout_s,
                                       c.retries, c.in_progress_timeout_s)
        self._params = ParamClient(self.conn, self.dialect, self.target, cfg.param.timeout_s, cfg.param.retries)
        if cfg.setpoint.gil_switch_interval_ms is not None:  # process-wide: documented in the config
            sys.setswitchinterval(cfg.setpoint.gil_switch_interval_ms * 1e-3)
        self._streamer = SetpointStreamer(self._send_setpoint, cfg.setpoint.rate_hz, self.dialect.resend_period_s)
        self._monitor = threading.Thread(target=self._monitor_loop, name="mavlink-monitor", daemon=True)
        self._monitor.start()
        try:
            self._request_telemetry()
            if isinstance(self.dialect, ArduPilotDialect):
                self._read_guided_options()
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Stop every thread and close the link (the vehicle keeps doing what its autopilot does)."""
        self._stop.set()
        for part in (self._streamer, self._heartbeat):
            if part is not None:
                part.close()
        if self._monitor is not None and self._monitor is not threading.current_thread():
            self._monitor.join(timeout=2.0)
        if self.conn is not None:
            self.conn.close()

    def __enter__(self) -> "Vehicle":
        return self.connect() if self.conn is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def autopilot(self) -> str:
        return self.dialect.name if self.dialect else "unknown"

    @property
    def state(self) -> VehicleState:
        if self._tracker is None:
            return VehicleState()
        return self._tracker.snapshot()

    @property
    def link_ok(self) -> bool:
        return self.health.ever_connected and not self.health.lost

    @property
    def streaming(self) -> bool:
        return self._streamer is not None and self._streamer.active

    @property
    def streamer(self) -> SetpointStreamer:
        if self._streamer is None:
            raise LinkError("not connected")
        return self._streamer

    def on_event(self, fn: Callable[[LinkEvent], None]) -> None:
        """Call ``fn(event)`` for every link event (from the bridge's threads; keep it short)."""
        self._listeners.append(fn)

    def wait_for(self, pred: Callable[[VehicleState], bool], timeout_s: float) -> VehicleState:
        """Block until ``pred(state)`` holds; raises :class:`TimeoutError` after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        with self._state_cv:
            while True:
                s = self.state
                if pred(s):
                    return s
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"condition not met within {timeout_s:.1f} s (mode {s.mode}, "
                                       f"armed {s.armed}, landed {s.landed_state.name})")
                self._state_cv.wait(min(left, 0.1))

    def wait_ready(self, timeout_s: float) -> VehicleState:
        """Block until the vehicle is ready for an autonomous flight (:attr:`VehicleState.readiness`: position
        estimate, GPS fix, home, sensor health); raises :class:`NotReady` naming what is missing after
        ``timeout_s``."""
        try:
            return self.wait_for(lambda s: s.readiness.ok, timeout_s)
        except TimeoutError:
            raise NotReady(self.state.readiness.missing, timeout_s) from None

    def withhold_heartbeat(self, withhold: bool = True) -> None:
        """Stop (True) or resume our heartbeat, e.g. while the application is unhealthy."""
        if self._heartbeat is not None:
            self._heartbeat.withhold(withhold)

    # ------------------------------------------------------------------ commands
    def command_long(self, command: int, *params: float, name: str | None = None,
                     reasons: bool = True) -> CommandResult:
        """Send COMMAND_LONG to the autopilot with acks and retries; unset parameters as the dialect wants.

        A refusal raises :class:`CommandRefused` with the autopilot's texts (``reasons=False``: without waiting
        for them, for requests whose refusal is expected, such as a stream the autopilot does not have)."""
        if self._commands is None or self.dialect is None:
            raise LinkError("not connected")
        t_sent = time.monotonic()
        try:
            return self._commands.command_long(command, self.dialect.params(*params), self.target, name)
        except CommandRefused as exc:
            if not reasons:
                raise
            raise exc.with_reasons(self._reasons_since(t_sent - REASON_BEFORE_S)) from None

    def _reasons_since(self, t_s: float) -> tuple[str, ...]:
        """The autopilot's texts since ``t_s``; if none yet, wait up to ``REASON_AFTER_S`` for one (ArduPilot
        sends the text before the ACK, PX4 often after)."""
        deadline = time.monotonic() + REASON_AFTER_S
        with self._state_cv:
            while True:
                got = self.texts.since(t_s)
                left = deadline - time.monotonic()
                if got or left <= 0:
                    return tuple(st.text for st in got)
                self._state_cv.wait(left)

    def arm(self, force: bool = False) -> CommandResult:
        """Arm (only when asked). ``force`` skips the autopilot's checks (PX4 21196, ArduPilot 2989).

        As MAVSDK: from a mission, return or land mode the vehicle is first switched to its hold mode (the
        autopilots refuse to arm there, or would fly the old mode's task).
        """
        d = self._d()
        s = self.state
        if not s.armed and s.mode in d.no_arm_modes:
            self._send_mode(d.hold_mode)
            self.wait_for(lambda st: st.mode == d.hold_mode, MODE_CONFIRM_S)
        res = self.command_long(MAV_CMD_COMPONENT_ARM_DISARM, 1.0, d.force_arm_value if force else 0.0, name="ARM")
        self._armed_by_us = not s.armed and not s.in_air
        return res

    def disarm(self, force: bool = False) -> CommandResult:
        d = self._d()
        self._stop_stream("disarm requested")
        res = self.command_long(MAV_CMD_COMPONENT_ARM_DISARM, 0.0, d.force_disarm_value if force else 0.0,
                                name="DISARM")
        self._armed_by_us = False
        return res

    def _disarm_if_ours_on_ground(self, why: str) -> bool:
        """After a failed step following an arm() of ours: disarm while still on the ground, and say so. Returns
        whether it disarmed. Never in the air, never a vehicle someone else armed."""
        s = self.state
        if not (self._armed_by_us and s.armed and not s.in_air):
            return False
        try:
            self.disarm()
        except BridgeError:
            return False
        self._emit([LinkEvent("disarmed_on_ground", time.monotonic(), f"disarmed on the ground: {why}", s.mode)])
        return True

    def takeoff(self, altitude_m: float | None = None) -> CommandResult:
        """Take off to ``altitude_m`` above home (default from the config).

        PX4: MIS_TAKEOFF_ALT is set, then NAV_TAKEOFF with every parameter unset (AUTO.TAKEOFF climbs to it).
        ArduPilot: GUIDED, then NAV_TAKEOFF with param7 = altitude in metres (the vehicle must be armed).
        """
        d = self._d()
        alt = self.config.takeoff_altitude_m if altitude_m is None else float(altitude_m)
        if not math.isfinite(alt) or not 0.5 <= alt <= 100.0:
            raise SetpointError(f"takeoff altitude must be finite in [0.5, 100] m, got {altitude_m!r}")
        ready = self.state.readiness
        if not ready.ok:  # checked before anything is sent: an arm of ours is undone on the ground
            raise NotReady(ready.missing, disarmed=self._disarm_if_ours_on_ground("not ready for takeoff"))
        self._stop_stream("takeoff requested")
        self.streamer.clear()  # no old target may be resumed after the climb
        try:
            if isinstance(d, ArduPilotDialect):
                if self.state.mode != "GUIDED":
                    self._send_mode("GUIDED")  # holds where it is until the takeoff command
                res = self.command_long(MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt, name="NAV_TAKEOFF")
                self.wait_for(lambda st: st.mode == "GUIDED", MODE_CONFIRM_S)
            else:
                self.set_param("MIS_TAKEOFF_ALT", alt)
                res = self.command_long(MAV_CMD_NAV_TAKEOFF, name="NAV_TAKEOFF")
                # AUTO.TAKEOFF, or already past it (a short climb ends in AUTO.LOITER)
                self.wait_for(lambda st: st.mode == "AUTO.TAKEOFF" or st.in_air, MODE_CONFIRM_S)
        except (BridgeError, TimeoutError) as exc:
            if self._disarm_if_ours_on_ground(f"takeoff failed: {exc}"):
                exc.add_note("the bridge disarmed the vehicle on the ground")
            raise
        return res

    def land(self) -> CommandResult:
        """Land where the vehicle is (PX4 NAV_LAND, keeping yaw; ArduPilot LAND mode)."""
        d = self._d()
        self._stop_stream("land requested")
        if isinstance(d, ArduPilotDialect):
            return self.set_mode("LAND")
        res = self.command_long(MAV_CMD_NAV_LAND, name="NAV_LAND")
        self._confirm_mode(d.canonical_mode("LAND"))
        return res

    def hold(self) -> CommandResult:
        """Hold position (PX4 AUTO.LOITER, ArduPilot LOITER); returns once a heartbeat shows the mode."""
        return self.set_mode(self._d().hold_mode)

    def return_to_launch(self) -> CommandResult:
        """Return to launch; returns once a heartbeat shows the mode."""
        return self.set_mode(self._d().return_mode)

    def _confirm_mode(self, canon: str) -> None:
        """Wait (bounded) until a heartbeat shows ``canon``, so the state a caller reads next is the new one."""
        try:
            self.wait_for(lambda st: st.mode == canon, MODE_CONFIRM_S)
        except TimeoutError:
            raise ModeNotConfirmed(f"mode {canon} accepted, but no heartbeat showed it within {MODE_CONFIRM_S} s "
                                   f"(still {self.state.mode})") from None

    def set_mode(self, name: str) -> CommandResult:
        """Switch flight mode by name (PX4 main/sub names or aliases HOLD/RTL/LAND; ArduPilot Copter names).

        Switching to OFFBOARD / GUIDED goes through :meth:`start_offboard`'s rules when a setpoint is set;
        any other mode stops the setpoint stream first. Raises :class:`ModeError` for an unknown name.
        """
        d = self._d()
        canon = d.canonical_mode(name)
        if d.is_offboard(canon):
            if isinstance(d, ArduPilotDialect) and (self._streamer is None or self._streamer.target is None):
                return self._send_mode(canon)  # GUIDED without a target: the vehicle holds (takeoff needs this)
            return self.start_offboard()
        self._stop_stream(f"mode {canon} requested")
        res = self._send_mode(canon)
        self._confirm_mode(canon)
        return res

    def _send_mode(self, canon: str) -> CommandResult:
        p = self._d().set_mode_params(canon, self.state.armed)
        return self.command_long(MAV_CMD_DO_SET_MODE, *p, name=f"DO_SET_MODE {canon}")

    def request_message(self, msg_id: int) -> CommandResult:
        return self.command_long(MAV_CMD_REQUEST_MESSAGE, float(msg_id), 0, 0, 0, 0, 0, 0, name="REQUEST_MESSAGE")

    def set_message_interval(self, msg_id: int, rate_hz: float, reasons: bool = True) -> CommandResult:
        """SET_MESSAGE_INTERVAL: ``rate_hz`` > 0, 0 = the autopilot's default, < 0 = stop."""
        us = -1.0 if rate_hz < 0 else (0.0 if rate_hz == 0 else 1e6 / rate_hz)
        return self.command_long(MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), us, 0, 0, 0, 0, 0,
                                 name="SET_MESSAGE_INTERVAL", reasons=reasons)

    # ------------------------------------------------------------------ parameters
    def get_param(self, name: str) -> float:
        return self._p().get(name).value

    def set_param(self, name: str, value: float) -> float:
        """Write a parameter (its type read first) and return the value the autopilot confirmed."""
        out = self._p().set(name, value).value
        d = self.dialect
        if isinstance(d, ArduPilotDialect) and name in ("GUID_OPTIONS", "GUID_TIMEOUT"):
            if name == "GUID_OPTIONS":
                d.guid_options = int(out)
            else:
                d.guid_timeout_s = float(out)
        return out

    def param(self, name: str) -> ParamValue:
        return self._p().get(name)

    # ------------------------------------------------------------------ setpoints
    def set_setpoint(self, target: Target) -> None:
        """Validate (limits, dialect rules) and store the setpoint; while streaming it goes out at once.

        Raises :class:`SetpointError` (nothing is sent) for a setpoint the autopilot would misread.
        """
        d = self._d()
        lim = self.config.setpoint.limits
        check_limits(target, lim.max_distance_m, lim.max_speed_mps, lim.max_accel_mps2, lim.max_rate_radps)
        d.check_setpoint(target)
        self.streamer.set(target)

    def start_offboard(self, target: Target | None = None, confirm_timeout_s: float = 3.0) -> CommandResult:
        """Enter OFFBOARD (PX4) / GUIDED (ArduPilot) streaming ``target`` (or the setpoint already set).

        PX4: the stream runs for ``offboard_prestream_s`` before DO_SET_MODE OFFBOARD (proof of life first).
        ArduPilot: DO_SET_MODE GUIDED, then the stream (targets outside GUIDED would be ignored).
        Returns when a heartbeat shows the mode; on refusal the stream stops and the error is raised.
        """
        d = self._d()
        if target is not None:
            self.set_setpoint(target)
        if self.streamer.target is None:
            raise SetpointError("set a setpoint before entering offboard (the stream must run first)")
        if not self.link_ok:
            raise LinkError("autopilot link is down")
        self._offboard_engaged = d.is_offboard(self.state.mode)
        self._offboard_requested = True
        try:
            if isinstance(d, ArduPilotDialect):
                res = self._send_mode(d.offboard_mode)
                self.streamer.start()
            else:
                self.streamer.start()
                if not self._offboard_engaged:
                    self._stop.wait(self.config.setpoint.offboard_prestream_s)
                res = self._send_mode(d.offboard_mode)
            self.wait_for(lambda s: d.is_offboard(s.mode), confirm_timeout_s)
        except (CommandRefused, CommandTimeout, TimeoutError, LinkError) as exc:
            self._stop_stream("offboard entry failed")
            if self._disarm_if_ours_on_ground(f"offboard entry failed: {exc}"):
                exc.add_note("the bridge disarmed the vehicle on the ground")
            raise
        return res

    def stop_offboard(self, hold: bool = True) -> None:
        """Stop streaming; with ``hold`` switch to the hold mode (as MAVSDK's offboard stop)."""
        self._stop_stream("stopped by the application")
        if hold:
            self.hold()

    def _stop_stream(self, reason: str) -> None:
        self._offboard_requested = False
        self._offboard_engaged = False
        if self._streamer is not None and self._streamer.active:
            self._streamer.stop(reason)

    def _send_setpoint(self, target: Target) -> None:
        d = self._d()
        assert self.conn is not None
        tb = int((time.monotonic() - self._t0) * 1000.0)
        msg = encode(self.conn.mav, target, tb, self.target[0], self.target[1], d.thrust_field(target))
        self.conn.send(msg)

    # ------------------------------------------------------------------ internals
    def _d(self) -> Dialect:
        if self.dialect is None:
            raise LinkError("not connected: call connect() first")
        return self.dialect

    def _p(self) -> ParamClient:
        if self._params is None:
            raise LinkError("not connected: call connect() first")
        return self._params

    def _emit(self, events: list[LinkEvent]) -> None:
        for ev in events:
            self.events.append(ev)
            if ev.kind == "disarmed_on_ground":
                log.warning("%s", ev.detail)
            for fn in list(self._listeners):
                try:
                    fn(ev)
                except Exception as exc:  # a listener's bug must not stop the reader: counted, first one logged
                    assert self.conn is not None
                    self.conn.errors.note("event listener", exc)

    def _on_message(self, msg: Any) -> None:
        """Reader thread: discovery, state, acks, params, health and mode-change detection."""
        ts, tc = self.target
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.dialect is None:
            if msg.get_type() != "HEARTBEAT" or src[1] != tc or (ts and src[0] != ts):
                return
            if msg.type in _NOT_VEHICLE_TYPES or msg.autopilot == 8:
                return
            try:
                d = dialect_for(int(msg.autopilot), self.config.setpoint.ardupilot_position_resend_hz)
            except UnsupportedAutopilot:
                self._found_autopilot = int(msg.autopilot)
                self._found.set()
                return
            self.target = (src[0], src[1])
            self._tracker = StateTracker(d.mode_name)
            self._found_autopilot = int(msg.autopilot)
            self.dialect = d
            self._found.set()
        if src != self.target:
            return
        t = msg.get_type()
        if self._tracker is not None:
            refused_before = self._tracker.rejected.get(t, 0)
            if self._tracker.update(msg):
                with self._state_cv:
                    self._state_cv.notify_all()
            elif refused_before == 0 and self._tracker.rejected.get(t, 0) == 1:  # said once per message type
                self._emit([LinkEvent("telemetry_rejected", time.monotonic(),
                                      f"{self._tracker.last_rejection} (dropped; later ones counted)",
                                      self.health.mode, 4)])
        if t == "COMMAND_ACK" and self._commands is not None:
            self._commands.on_message(msg)
        elif t == "PARAM_VALUE" and self._params is not None:
            self._params.on_message(msg)
        elif t == "STATUSTEXT":
            done = self.texts.feed(msg, time.monotonic())
            if done:
                with self._state_cv:  # a refusal may be waiting for its reason
                    self._state_cv.notify_all()
                self._emit([LinkEvent("statustext", st.t_s, st.text, self.health.mode, st.severity) for st in done])
        elif t == "HEARTBEAT" and self.dialect is not None:
            mode = self.dialect.mode_name(int(msg.custom_mode), int(msg.base_mode))
            evs = self.health.on_heartbeat(time.monotonic(), mode, bool(msg.base_mode & 128))
            if self._offboard_requested:
                if self.dialect.is_offboard(mode):
                    self._offboard_engaged = True
                elif self._offboard_engaged:  # the pilot or a GCS took the vehicle out: never fight it
                    self._stop_stream(f"mode changed to {mode} by the pilot or a ground station")
                    evs.append(LinkEvent("offboard_lost", time.monotonic(),
                                         f"left {self.dialect.offboard_mode} for {mode}; setpoint stream stopped",
                                         mode))
            if any(e.kind == "disarmed" for e in evs):
                self._armed_by_us = False
            if any(e.kind == "disarmed" for e in evs) and self._streamer is not None:
                self._offboard_requested = self._offboard_engaged = False
                self._streamer.clear()  # a landed vehicle keeps no setpoint to resume
            if any(e.kind == "link_restored" for e in evs):
                self._rerequest.set()  # the autopilot may have rebooted: ask for the telemetry again
            self._emit(evs)

    def _monitor_loop(self) -> None:
        last_home_req = -math.inf
        last_reopen = time.monotonic()
        while not self._stop.wait(0.05):
            if self._rerequest.is_set() and self._commands is not None:
                self._rerequest.clear()
                try:
                    self._request_telemetry()
                    if isinstance(self.dialect, ArduPilotDialect):
                        self._read_guided_options()
                except BridgeError:
                    pass
            now = time.monotonic()
            lost = self.health.poll(now)
            if lost:
                self._emit(lost)
            if self.health.lost and now - last_reopen > 2.0 * self.config.heartbeat_timeout_s:
                last_reopen = now
                if self.conn is not None:
                    self.conn.reopen()
            if (self._tracker is not None and self.link_ok and not self._tracker.seen("HOME_POSITION")
                    and now - last_home_req > self.config.telemetry.home_request_interval_s):
                last_home_req = now
                try:
                    assert self.conn is not None
                    self.conn.send(self.conn.mav.command_long_encode(
                        self.target[0], self.target[1], MAV_CMD_REQUEST_MESSAGE, 0, float(MSG_ID_HOME_POSITION),
                        *self._d().params()[1:]))
                except BridgeError:
                    pass

    def _request_telemetry(self) -> None:
        """SET_MESSAGE_INTERVAL for every configured message; ArduPilot falls back to REQUEST_DATA_STREAM."""
        d = self._d()
        tel = self.config.telemetry
        rates = dict(tel.rates_hz)
        rates.update(tel.px4 if d.name == "px4" else tel.ardupilot)
        self.unavailable_streams = []
        accepted = 0
        for name, hz in rates.items():
            msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}", None)
            if msg_id is None:
                self.unavailable_streams.append(name)
                continue
            try:
                self.set_message_interval(int(msg_id), hz, reasons=False)  # a missing stream is no failure
                accepted += 1
            except CommandRefused:  # this message is not available ("IMU where streamed")
                self.unavailable_streams.append(name)
            except CommandTimeout:  # an autopilot that does not answer this command: do not wait for each
                self.unavailable_streams.extend(n for n in rates if n not in self.unavailable_streams)
                break
        if accepted == 0 and isinstance(d, ArduPilotDialect):  # older ArduPilot: group rates
            assert self.conn is not None
            for group in _AP_STREAM_GROUPS:
                self.conn.send(self.conn.mav.request_data_stream_encode(
                    self.target[0], self.target[1], group, tel.ardupilot_stream_rate_hz, 1))

    def _read_guided_options(self) -> None:
        d = self._d()
        assert isinstance(d, ArduPilotDialect)
        try:
            d.guid_options = int(self.get_param("GUID_OPTIONS"))
        except BridgeError:
            pass
        try:
            d.guid_timeout_s = float(self.get_param("GUID_TIMEOUT"))
        except BridgeError:
            pass
        period = 1.0 / self.config.setpoint.rate_hz
        if period >= d.guid_timeout_s:
            raise SetpointError(f"setpoint rate {self.config.setpoint.rate_hz} Hz is too slow for "
                                f"GUID_TIMEOUT {d.guid_timeout_s} s")


__all__ = ["Vehicle", "VehicleState", "LinkEvent", "ModeError"]
