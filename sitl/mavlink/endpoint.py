"""The autopilot's MAVLink endpoint: heartbeat, streams, commands with ACKs, parameters, setpoints, PING.

Dialect-free: everything PX4- or ArduPilot-specific comes from the :class:`~sitl.autopilot.personality.Personality`.
Single-threaded: the simulation calls :meth:`MavlinkEndpoint.poll` from its loop with a fresh snapshot (or a
function that builds one: then it is built only when something is due or has arrived); nothing here blocks. A
poll with nothing due and nothing readable (one ``select`` on the links' sockets) returns at once. Stream rates and time stamps use the simulator clock; the heartbeat also goes out at least once per
wall-clock second so that a slow simulation never looks disconnected, and at once on every link when the mode,
arming or failsafe state changes.

Handled on every link: HEARTBEAT (ground stations' feed the data-link-loss failsafe), COMMAND_LONG / COMMAND_INT
(flight commands via the personality; SET_MESSAGE_INTERVAL 511, REQUEST_MESSAGE 512 (AUTOPILOT_VERSION 148,
HOME_POSITION 242, HEARTBEAT 0, MISSION_CURRENT 42, any streamable message), REQUEST_AUTOPILOT_CAPABILITIES 520,
GET_HOME_POSITION 410 here; anything else UNSUPPORTED), SET_MODE, SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT, SET_ATTITUDE_TARGET, PARAM_REQUEST_LIST /
PARAM_REQUEST_READ / PARAM_SET, PING (echoed to the sender), TIMESYNC (answered with the simulator clock),
REQUEST_DATA_STREAM (personalities that have groups), MANUAL_CONTROL (virtual sticks, to the commander
when the personality takes them), FOLLOW_TARGET (the follow-me target, to the commander), the log protocol
with no logs (LOG_REQUEST_LIST / _DATA / _END, LOG_ERASE), and the mission protocol (:mod:`sitl.mavlink.mission`:
MISSION_COUNT / _ITEM_INT / _ITEM / _REQUEST_LIST / _REQUEST_INT / _REQUEST / _ACK / _CLEAR_ALL / _SET_CURRENT and
MAV_CMD_DO_SET_MISSION_CURRENT 224; MISSION_CURRENT 42 is streamable and requestable; its retries run on the wall
clock, the partner's own timeouts' clock; an accepted mission goes to the commander, whose AUTO.MISSION progress
goes out as MISSION_ITEM_REACHED and MISSION_CURRENT; an accepted fence goes to the commander's geofence).
Everything else, and frames addressed to another system or component, is ignored.

Commands are acknowledged to the sender (target ids = sender ids). A retransmission of an accepted command (same
sender, command and params within :data:`DUPLICATE_WINDOW_S` wall seconds, or ``confirmation`` > 0) gets the first
ACK again without running twice; a refused command is evaluated afresh. Requests without side effects
(:data:`ALWAYS_ANSWERED`: REQUEST_MESSAGE, SET_MESSAGE_INTERVAL and their legacy forms) are answered every time.
"""

from __future__ import annotations

import math
import select
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sitl.autopilot.commander import Commander, FlightMode, MavResult, Outcome, SEV_CRITICAL, SEV_INFO, SEV_WARNING
from sitl.autopilot.params import ParamError, ParamStore
from sitl.autopilot.personality import (
    MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    CommandRequest,
    Personality,
)
from sitl.geo import NedFrame
from sitl.mavlink import mission as ms
from sitl.mavlink.link import LinkSpec, UdpLink, mavlink
from sitl.mavlink.mission import MissionProtocol
from sitl.mavlink.telemetry import BUILDER_IDS, BUILDERS, Builder, VehicleSnapshot

DUPLICATE_WINDOW_S = 1.5
MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_DO_SET_MISSION_CURRENT = 224
MISSION_CURRENT_ID = 42
# Requests whose only effect is an answer (or a stream rate): run every time, retransmission or not, as PX4 does.
# MAVSDK asks for AUTOPILOT_VERSION twice within a second from two plugins; answering the second with an ACK only
# left the plugin that waited for the message without it.
ALWAYS_ANSWERED = frozenset({MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE,
                             MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, MAV_CMD_GET_HOME_POSITION})
MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL = 3, 4, 5


@dataclass
class _Stream:
    interval_s: float
    next_t_s: float = 0.0


class _LinkState:
    def __init__(self, link: UdpLink, streams: dict[str, float]) -> None:
        self.link = link
        self.default_rates = dict(streams)
        self.streams: dict[str, _Stream] = {n: _Stream(1.0 / hz) for n, hz in streams.items() if hz > 0}
        self.hb_interval_s = 1.0  # HEARTBEAT is a stream too (PX4): SET_MESSAGE_INTERVAL(0, ...) changes it
        self.hb_next_t = 0.0
        self.hb_wall = 0.0

    def set_interval(self, name: str, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: -1 stop, 0 default rate, > 0 the interval."""
        if interval_us < 0:
            self.streams.pop(name, None)
            return True
        if interval_us == 0:
            hz = self.default_rates.get(name, 0.0)
            if hz > 0:
                self.streams[name] = _Stream(1.0 / hz)
            else:
                self.streams.pop(name, None)
            return True
        interval_s = max(interval_us * 1e-6, 1e-3)
        self.streams[name] = _Stream(interval_s)
        return True


class MavlinkEndpoint:
    """MAVLink endpoint of one simulated vehicle.

    ``outs``: links to open (PX4 defaults: 14540 onboard, 14550 normal). ``signing_key``: optional 32-byte key;
    outgoing frames are then signed and incoming signed frames checked; unsigned frames are accepted unless
    ``accept_unsigned`` is False. ``on_log``: one-line log sink.
    """

    def __init__(self, personality: Personality, commander: Commander, params: ParamStore,
                 outs: list[LinkSpec], sysid: int = 1, compid: int = 1, signing_key: bytes | None = None,
                 accept_unsigned: bool = True, on_log: Callable[[str], None] | None = None) -> None:
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError("MAVLink signing key must be 32 bytes")
        self.personality = personality
        self.commander = commander
        self.params = params
        self.sysid = int(sysid)
        self.compid = int(compid)
        self._log = on_log or (lambda s: None)
        self.links: list[_LinkState] = []
        for i, spec in enumerate(outs):
            link = UdpLink(spec, self.sysid, self.compid, link_id=i, signing_key=signing_key,
                           accept_unsigned=accept_unsigned)
            link.on_new_peer = (lambda addr, s=spec: self._log(f"mavlink: new peer {addr[0]}:{addr[1]} on {s}"))
            self.links.append(_LinkState(link, personality.default_streams(spec.profile)))
        self._hb_state: tuple | None = None
        self._hb_wall = 0.0
        self._last_cmd: dict[tuple[int, int], tuple[float, tuple, int, MavResult]] = {}
        self._last_reject_text: dict[str, float] = {}
        self._snap: VehicleSnapshot | None = None
        self._socks = [ls.link.sock for ls in self.links]
        self._next_due_t = -math.inf  # simulator time at which the next stream or heartbeat is due
        self._next_wall_hb = -math.inf  # wall time at which a heartbeat is due on some link
        self.missions = MissionProtocol(home_first=personality.mission_home_first)
        self.missions.fence_check = self._fence_refusal
        # the lists the commander has (its mission and its fence)
        self._given: dict[int, list[ms.MissionItem]] = {t: self.missions.store.items(t) for t in (ms.MISSION, ms.FENCE)}
        # telemetry's builders plus those of state kept here (the mission store)
        self._builders: dict[str, Builder] = {**BUILDERS, "MISSION_CURRENT": self._mission_current}
        self._builder_ids: dict[int, str] = {**BUILDER_IDS, MISSION_CURRENT_ID: "MISSION_CURRENT"}
        self.rx_count = 0
        self.setpoints_rejected = 0
        self.build_errors = 0

    @property
    def local_ports(self) -> list[int]:
        return [ls.link.local_port for ls in self.links]

    def close(self) -> None:
        for ls in self.links:
            ls.link.close()

    # --- main entry ---------------------------------------------------------------------------------------
    def poll(self, snap: VehicleSnapshot | Callable[[], VehicleSnapshot], t_s: float | None = None) -> None:
        """Handle every pending frame, then send what is due (heartbeat, streams, status texts).

        ``snap``: the snapshot, or a function returning it (called only when there is something to do); ``t_s``:
        the simulator time, needed with a function.
        """
        c = self.commander
        if callable(snap):
            t = float(t_s) if t_s is not None else snap().t_s
        else:
            t = snap.t_s
        state = (c.mode, c.armed, c.failsafe is not None)
        readable = self._readable()
        if (not readable and t + 1e-9 < self._next_due_t and state == self._hb_state and not c._texts
                and not c.has_mission_progress
                and time.monotonic() < min(self._next_wall_hb, self.missions.deadline_s())):
            return  # nothing arrived, nothing due
        if callable(snap):
            snap = snap()
        self._snap = snap
        if readable:
            for ls in self.links:
                for msg, addr in ls.link.recv():
                    self.rx_count += 1
                    try:
                        self._handle(ls, msg, snap)
                    except Exception as exc:  # a message we fail to handle is dropped, never fatal
                        self._log(f"mavlink: dropped {msg.get_type()}: {type(exc).__name__}: {exc}")
        if self.missions.uploading:
            self._mission_send(self.missions.tick(time.monotonic()))
        if c.has_mission_progress:
            self._mission_progress()
        for sev, text in self.commander.pop_status_texts():
            self.statustext(sev, text)
        wall = time.monotonic()
        hb = None
        state = (snap.mode, snap.armed, snap.in_failsafe)
        changed = state != self._hb_state  # a mode / arming / failsafe change goes out at once
        self._hb_state = state
        next_due = math.inf
        for ls in self.links:
            if changed or t >= ls.hb_next_t or wall - ls.hb_wall >= 1.0:
                ls.hb_next_t = t + ls.hb_interval_s
                ls.hb_wall = wall
                hb = hb or self._heartbeat(snap)
                ls.link.send(hb)
            next_due = min(next_due, ls.hb_next_t)
        for ls in self.links:
            for name, st in ls.streams.items():
                if t + 1e-9 >= st.next_t_s:
                    st.next_t_s = st.next_t_s + st.interval_s if t - st.next_t_s < st.interval_s else t + st.interval_s
                    self._send_built(ls, name, snap)
                if st.next_t_s < next_due:
                    next_due = st.next_t_s
        self._next_due_t = next_due
        self._next_wall_hb = min(ls.hb_wall for ls in self.links) + 1.0 if self.links else math.inf

    def _readable(self) -> bool:
        """Is a datagram waiting on any link (one ``select`` with zero timeout)?"""
        if not self._socks:
            return False
        try:
            r, _, _ = select.select(self._socks, [], [], 0.0)
        except (OSError, ValueError):  # a closed socket: let recv() report what it can
            return True
        return bool(r)

    # --- outgoing helpers ---------------------------------------------------------------------------------
    def _send_built(self, ls: _LinkState, name: str, snap: VehicleSnapshot) -> None:
        try:
            msg = self._builders[name](snap, ls.link.mav)
        except (ValueError, OverflowError, TypeError) as exc:  # e.g. a non-finite estimate: skip, say so once
            self.build_errors += 1
            if self.build_errors == 1 or self.build_errors % 1000 == 0:
                self._log(f"mavlink: cannot build {name} ({self.build_errors} errors so far): {exc}")
            return
        if msg is not None:
            ls.link.send(msg)

    def _heartbeat(self, snap: VehicleSnapshot) -> mavlink.MAVLink_message:
        p = self.personality
        status = MAV_STATE_STANDBY if not snap.armed else (MAV_STATE_CRITICAL if snap.in_failsafe else MAV_STATE_ACTIVE)
        return self.links[0].link.mav.heartbeat_encode(p.vehicle_type, p.autopilot_type,
                                                       p.base_mode(snap.mode, snap.armed),
                                                       p.custom_mode(snap.mode), status, 3)

    def statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT on every link (50 characters a frame; longer texts are cut)."""
        self._log(f"statustext: {text}")
        for ls in self.links:
            ls.link.send(ls.link.mav.statustext_encode(severity, text.encode()[:50]))

    def _broadcast(self, msg_factory: Callable[[mavlink.MAVLink], mavlink.MAVLink_message]) -> None:
        for ls in self.links:
            ls.link.send(msg_factory(ls.link.mav))

    # --- incoming -----------------------------------------------------------------------------------------
    def _for_us(self, msg: mavlink.MAVLink_message) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def _handle(self, ls: _LinkState, msg: mavlink.MAVLink_message, snap: VehicleSnapshot) -> None:
        t = msg.get_type()
        if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == self.compid:
            return  # our own frames echoed back
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            if self._for_us(msg):
                self._command(ls, msg, snap)
        elif t in ("SET_POSITION_TARGET_LOCAL_NED", "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_GLOBAL_INT"):
            if self._for_us(msg):
                self._setpoint(msg, snap)
        elif t == "PARAM_REQUEST_LIST":
            if self._for_us(msg):
                for i, name in enumerate(self.params.names()):
                    ls.link.send(self._param_value(ls.link.mav, name, i))
        elif t == "PARAM_REQUEST_READ":
            if self._for_us(msg):
                self._param_read(ls, msg)
        elif t == "PARAM_SET":
            if self._for_us(msg):
                self._param_set(ls, msg)
        elif t == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS:
                self.commander.gcs_heartbeat(snap.t_s)
        elif t == "TIMESYNC":
            if msg.tc1 == 0:  # a request: answer with our clock (simulator time, ns), as PX4 does
                ls.link.send(ls.link.mav.timesync_encode(int(snap.t_s * 1e9), msg.ts1))
        elif t == "PING":
            if msg.target_system == 0 and msg.target_component == 0:
                ls.link.send(ls.link.mav.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                     msg.get_srcComponent()))
        elif t == "SET_MODE":
            if msg.target_system == self.sysid:
                mode = self.personality.mode_from_set_mode(msg.base_mode, msg.custom_mode)
                text = f"Unknown mode {msg.base_mode}/{msg.custom_mode}"
                outcome = Outcome(MavResult.DENIED, text) if mode is None else self.commander.set_mode(snap.t_s, mode)
                ack = self.personality.set_mode_ack_command
                if ack is not None:  # PX4 runs SET_MODE as a DO_SET_MODE command and acknowledges it as one
                    self._ack(ls, ack, outcome.result, (msg.get_srcSystem(), msg.get_srcComponent()))
                if outcome.text and not self._text_already_queued(outcome.text):
                    self.statustext(SEV_CRITICAL, outcome.text)
        elif t == "MANUAL_CONTROL":
            if msg.target in (0, self.sysid):
                sticks = self.personality.decode_manual_control(msg, self.params)
                if sticks is not None:
                    self.commander.manual_input(snap.t_s, sticks)
        elif t == "FOLLOW_TARGET":  # a follow-me beacon (any sender): position and velocity to the commander
            lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
            if abs(lat) <= 90.0 and abs(lon) <= 180.0 and math.isfinite(msg.alt):
                home = NedFrame(snap.home_lat_deg, snap.home_lon_deg, snap.home_alt_amsl_m)
                self.commander.follow_target(snap.t_s, home.geodetic_to_ned(lat, lon, msg.alt),
                                             np.array(msg.vel[:3], float))
        elif t in ("LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_REQUEST_END", "LOG_ERASE"):
            if self._for_us(msg):
                self._log_request(ls, msg)
        elif t == "REQUEST_DATA_STREAM":  # ArduPilot's group rates; PX4 personalities list no groups
            if self._for_us(msg):
                on = bool(msg.start_stop) and msg.req_message_rate > 0
                for name in self.personality.data_stream_messages(int(msg.req_stream_id)):
                    ls.set_interval(name, 1e6 / msg.req_message_rate if on else -1.0)
        elif t.startswith("MISSION_"):
            if self._for_us(msg):
                self._mission(ls, msg)

    # --- commands -----------------------------------------------------------------------------------------
    def _command(self, ls: _LinkState, msg: mavlink.MAVLink_message, snap: VehicleSnapshot) -> None:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.get_type() == "COMMAND_INT":
            params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
            req = CommandRequest(msg.command, tuple(float(v) for v in params), True, msg.frame)
        else:
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
            req = CommandRequest(msg.command, tuple(float(v) for v in params))
        key = (req.command, tuple(np.nan_to_num(req.params, nan=1.2345e-30)))  # NaN == NaN for duplicates
        wall = time.monotonic()
        last = self._last_cmd.get(src)
        if req.command not in ALWAYS_ANSWERED and last is not None and last[1] == key \
                and wall - last[0] <= DUPLICATE_WINDOW_S \
                and (last[3] == MavResult.ACCEPTED or getattr(msg, "confirmation", 0) > 0):
            # a retransmission of a command already run: the same ACK, not a second run. A refused command is
            # evaluated again (its condition may have cleared), which is what a sender retrying it wants.
            self._ack(ls, req.command, last[3], src)
            return
        outcome, after = self._run_command(ls, req, src, snap)
        self._last_cmd[src] = (wall, key, req.command, outcome.result)
        self._ack(ls, req.command, outcome.result, src)
        if outcome.result != MavResult.ACCEPTED:
            self._log(f"command {req.command} from {src[0]}/{src[1]}: {outcome.result.name} {outcome.text}")
            if outcome.text and not self._text_already_queued(outcome.text):
                self.statustext(SEV_CRITICAL, outcome.text)
        for sev, text in self.commander.pop_status_texts():
            self.statustext(sev, text)
        if after is not None:
            after()  # the requested message goes out after its ACK

    def _text_already_queued(self, text: str) -> bool:
        return any(t == text for _, t in self.commander._texts)

    def _ack(self, ls: _LinkState, command: int, result: MavResult, src: tuple[int, int]) -> None:
        ls.link.send(ls.link.mav.command_ack_encode(command, int(result), 0, 0, src[0], src[1]))

    def _run_command(self, ls: _LinkState, req: CommandRequest, src: tuple[int, int],
                     snap: VehicleSnapshot) -> tuple[Outcome, Callable[[], None] | None]:
        c, p = req.command, req.params
        if c == MAV_CMD_SET_MESSAGE_INTERVAL:
            if math.isfinite(p[0]) and int(p[0]) == 0 and math.isfinite(p[1]):  # HEARTBEAT (at least 1 Hz wall)
                ls.hb_interval_s = 1.0 if p[1] <= 0 else min(max(p[1] * 1e-6, 0.02), 1.0)
                return Outcome(MavResult.ACCEPTED), None
            if not math.isfinite(p[0]) or int(p[0]) not in self._builder_ids or not math.isfinite(p[1]):
                return Outcome(MavResult.UNSUPPORTED, f"Message {p[0]!r} cannot be streamed"), None
            ls.set_interval(self._builder_ids[int(p[0])], p[1])
            return Outcome(MavResult.ACCEPTED), None
        if c in (MAV_CMD_REQUEST_MESSAGE, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, MAV_CMD_GET_HOME_POSITION):
            msg_id = 148 if c == MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES else (
                242 if c == MAV_CMD_GET_HOME_POSITION else (int(p[0]) if math.isfinite(p[0]) else -1))
            factory = self._one_shot(msg_id, snap)
            if factory is None:
                return Outcome(MavResult.UNSUPPORTED, f"Message {msg_id} not available"), None
            return Outcome(MavResult.ACCEPTED), lambda: ls.link.send(factory(ls.link.mav))
        if c == MAV_CMD_DO_SET_MISSION_CURRENT:
            ok, out = self._set_mission_current(int(p[0]) if math.isfinite(p[0]) else -1)
            outcome = Outcome(MavResult.ACCEPTED) if ok else Outcome(MavResult.DENIED, "")
            return outcome, lambda: self._mission_send(out)
        outcome = self.personality.handle_command(req, self.commander, snap.t_s)
        if outcome is None:
            return Outcome(MavResult.UNSUPPORTED, ""), None
        return outcome, None

    def _one_shot(self, msg_id: int, snap: VehicleSnapshot) -> Callable[[mavlink.MAVLink], object] | None:
        p = self.personality
        if msg_id == 148:
            return lambda mav: mav.autopilot_version_encode(p.capabilities, p.flight_sw_version, 0, 0, 0,
                                                            [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid)
        if msg_id == 0:
            return lambda mav: self._heartbeat(snap)
        name = self._builder_ids.get(msg_id)
        if name is None:
            return None
        build = self._builders[name]
        if build(snap, self.links[0].link.mav) is None:
            return None
        return lambda mav: build(snap, mav)

    # --- logs ---------------------------------------------------------------------------------------------
    def _log_request(self, ls: _LinkState, msg: mavlink.MAVLink_message) -> None:
        """The log protocol with no logs on board (the SITL keeps none): LOG_REQUEST_LIST -> one LOG_ENTRY with
        ``num_logs`` 0 (what PX4's log handler sends with an empty log directory, so a requester is told at once);
        LOG_REQUEST_DATA -> LOG_DATA with ``count`` 0 at the offset asked (the end of the log: PX4 stays silent,
        which leaves a requester to time out); LOG_REQUEST_END and LOG_ERASE: nothing to stop or erase, no
        answer (the protocol has none)."""
        t = msg.get_type()
        if t == "LOG_REQUEST_LIST":
            ls.link.send(ls.link.mav.log_entry_encode(0, 0, 0, 0, 0))
        elif t == "LOG_REQUEST_DATA":
            ls.link.send(ls.link.mav.log_data_encode(msg.id, msg.ofs, 0, [0] * 90))

    # --- missions -----------------------------------------------------------------------------------------
    def _mission(self, ls: _LinkState, msg: mavlink.MAVLink_message) -> None:
        """A MISSION_* message -> the mission protocol; what it answers goes out at once."""
        t = msg.get_type()
        partner = (self.links.index(ls), msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", 0))
        now = time.monotonic()
        mp = self.missions
        mp.home_lla = self.commander.home_lla if self._snap is not None and self._snap.health.global_position else None
        if t == "MISSION_COUNT":
            out = mp.on_count(partner, int(msg.count), mtype, now)
        elif t == "MISSION_ITEM_INT":
            out = mp.on_item(partner, ms.MissionItem(
                msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2, msg.param3,
                msg.param4, msg.x, msg.y, msg.z, mtype), True, now)
        elif t == "MISSION_ITEM":
            out = mp.on_item(partner, ms.item_from_float(
                msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2, msg.param3,
                msg.param4, msg.x, msg.y, msg.z, mtype), False, now)
        elif t == "MISSION_REQUEST_LIST":
            out = mp.on_request_list(partner, mtype)
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            out = mp.on_request(partner, int(msg.seq), mtype, t == "MISSION_REQUEST_INT")
        elif t == "MISSION_ACK":
            out = mp.on_ack(partner, int(msg.type), mtype)
        elif t == "MISSION_CLEAR_ALL":
            out = mp.on_clear_all(partner, mtype)
        elif t == "MISSION_SET_CURRENT":
            out = self._set_mission_current(int(msg.seq))[1]
        else:
            return
        self._mission_send(out)

    def _fence_refusal(self, items: list[ms.MissionItem]) -> str | None:
        """Why an uploaded fence cannot be taken now: the vehicle is outside it (the protocol's ``fence_check``)."""
        return "the vehicle is outside it" if self.commander.outside_fence_of(items) else None

    def _set_mission_current(self, seq: int) -> tuple[bool, list[ms.Out]]:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: checked by the protocol, kept by the commander."""
        ok, out = self.missions.set_current(seq)
        if ok:
            self.commander.set_mission_seq(seq)
        return ok, out

    def _mission_progress(self) -> None:
        """AUTO.MISSION's progress: MISSION_ITEM_REACHED per completed item, MISSION_CURRENT when it moves on."""
        reached, seq = self.commander.pop_mission_progress()
        for r in reached:
            self._broadcast(lambda mav, r=r: mav.mission_item_reached_encode(r))
        if seq is not None:
            self._broadcast(lambda mav: self._mission_current(self._snap, mav))

    def _mission_send(self, out: list[ms.Out]) -> None:
        """Encode and send what the mission protocol returned: replies to their partner's link, MISSION_CURRENT
        and texts to every link. A mission or fence list that changed goes to the commander."""
        for mtype, give in ((ms.MISSION, self.commander.set_mission), (ms.FENCE, self.commander.set_fence)):
            items = self.missions.store.items(mtype)
            if items is not self._given[mtype]:
                self._given[mtype] = items
                give(items)
        for o in out:
            if isinstance(o, ms.SayText):
                self.statustext(o.severity, o.text)
                continue
            if isinstance(o, ms.SendCurrent):
                self._broadcast(lambda mav: self._mission_current(self._snap, mav))
                continue
            link_index, sysid, compid = o.partner
            link = self.links[link_index].link
            mav = link.mav
            if isinstance(o, ms.SendCount):
                link.send(mav.mission_count_encode(sysid, compid, o.count, o.mission_type))
            elif isinstance(o, ms.SendRequest):
                enc = mav.mission_request_int_encode if o.as_int else mav.mission_request_encode
                link.send(enc(sysid, compid, o.seq, o.mission_type))
            elif isinstance(o, ms.SendAck):
                link.send(mav.mission_ack_encode(sysid, compid, o.result, o.mission_type))
            elif isinstance(o, ms.SendItem):
                i = o.item
                if o.as_int:
                    link.send(mav.mission_item_int_encode(sysid, compid, i.seq, i.frame, i.command, i.current,
                                                          i.autocontinue, i.param1, i.param2, i.param3, i.param4,
                                                          i.x, i.y, i.z, i.mission_type))
                else:
                    x, y = ms.float_xy(i)
                    link.send(mav.mission_item_encode(sysid, compid, i.seq, i.frame, i.command, i.current,
                                                      i.autocontinue, i.param1, i.param2, i.param3, i.param4,
                                                      x, y, i.z, i.mission_type))

    def _mission_current(self, snap: VehicleSnapshot | None, mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
        """MISSION_CURRENT: the commander's current item, the mission's item count, its state (MISSION_STATE) and
        whether AUTO.MISSION flies, as the personality numbers them."""
        c = self.commander
        cur = self.personality.mission_current(c.mission_seq, len(self.missions.store.items(ms.MISSION)),
                                               snap is not None and snap.mode == FlightMode.AUTO_MISSION,
                                               c.mission_complete)
        return mav.mission_current_encode(cur.seq, cur.total, cur.state, cur.mode)

    # --- setpoints ----------------------------------------------------------------------------------------
    def _setpoint(self, msg: mavlink.MAVLink_message, snap: VehicleSnapshot) -> None:
        if "MAV_FWDEXTSP" in self.params and self.params.get_int("MAV_FWDEXTSP") == 0:
            return
        if not self.personality.accepts_setpoints_in(self.commander.mode):
            return
        mtype = msg.get_type()
        if mtype == "SET_POSITION_TARGET_LOCAL_NED":
            dec = self.personality.decode_position_target_local_ned(msg, snap.est.q_wxyz)
        elif mtype == "SET_POSITION_TARGET_GLOBAL_INT":
            home = (snap.home_lat_deg, snap.home_lon_deg, snap.home_alt_amsl_m)
            dec = self.personality.decode_position_target_global_int(msg, snap.est.q_wxyz, home)
        else:
            dec = self.personality.decode_attitude_target(msg)
        if dec.setpoint is None:
            self.setpoints_rejected += 1
            now = time.monotonic()
            key = f"{msg.get_type()}: {dec.error}"
            if now - self._last_reject_text.get(key, -1e9) > 2.0:  # at most one text per reason per 2 s
                self._last_reject_text[key] = now
                self.statustext(SEV_WARNING, f"Offboard: {dec.error}")
            return
        self.commander.external_setpoint(snap.t_s, dec.setpoint)

    # --- parameters ---------------------------------------------------------------------------------------
    def _param_value(self, mav: mavlink.MAVLink, name: str, index: int | None = None) -> mavlink.MAVLink_message:
        idx = self.params.index(name) if index is None else index
        typ = self.params.mav_type(name)
        wire = self.personality.encode_param(self.params.get(name), typ)
        return mav.param_value_encode(name.encode(), wire, typ, len(self.params), idx)

    @staticmethod
    def _param_name(raw: object) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode("ascii", errors="replace")
        return str(raw).split("\x00", 1)[0]

    def _param_read(self, ls: _LinkState, msg: mavlink.MAVLink_message) -> None:
        name = "" if msg.param_index >= 0 else self._param_name(msg.param_id)
        try:
            if msg.param_index >= 0:
                name = self.params.name_at(msg.param_index)
            else:
                self.params.index(name)
        except ParamError:
            if self.personality.sends_param_error:  # ArduPilot stays silent; its requester times out
                self._unknown_param(ls, msg, name, int(msg.param_index) if msg.param_index >= 0 else -1)
            return
        ls.link.send(self._param_value(ls.link.mav, name))

    def _unknown_param(self, ls: _LinkState, msg: mavlink.MAVLink_message, name: str, index: int) -> None:
        """PX4: PARAM_ERROR (DOES_NOT_EXIST) to the requester at once, so it need not time out; otherwise (and
        for the log) a STATUSTEXT. The name goes back as received, non-ASCII bytes replaced, at most 16."""
        what = name if index < 0 else f"#{index}"
        if self.personality.sends_param_error:
            ls.link.send(ls.link.mav.param_error_encode(msg.get_srcSystem(), msg.get_srcComponent(),
                                                        name.encode("ascii", errors="replace")[:16], index,
                                                        mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST))
            self._log(f"param {what}: does not exist")
        else:
            self.statustext(SEV_WARNING, f"Unknown parameter {what}"[:50])

    def _param_set(self, ls: _LinkState, msg: mavlink.MAVLink_message) -> None:
        name = self._param_name(msg.param_id)
        if name not in self.params:
            self._unknown_param(ls, msg, name, -1)
            return
        try:
            value = self.personality.decode_param(msg.param_value, msg.param_type)
            self.params.set(name, value)
            self._log(f"param {name} = {self.params.get(name):g}")
        except (ParamError, ValueError, OverflowError) as exc:
            self.statustext(SEV_CRITICAL, f"Param set refused: {exc}"[:50])
            self._log(f"param set refused: {exc}")
        # the (new or unchanged) value goes to everyone, as PX4 does
        self._broadcast(lambda mav: self._param_value(mav, name))


__all__ = ["MavlinkEndpoint", "SEV_INFO"]
