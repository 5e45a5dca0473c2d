"""CRC-valid fuzzed MAVLink 2 frames, for the fuzzing tests and ``bench/faults.py``.

Two kinds, both accepted by a MAVLink parser as sent (the CRC, with the message's CRC_EXTRA, is right):

- :func:`random_message`: a message of a given type whose fields are drawn from their extremes (integer limits,
  0, NaN, +-inf, +-3.4e38, denormals) or at random; ``fixed`` pins fields (a target id, a command number);
- :func:`mutate_payload`: a packed frame with random payload bytes and the CRC recomputed (bit patterns no field
  choice gives: NaN payloads, half-written integers).

and the two fuzzing runs built on them: :func:`fuzz_tracker` (the bridge's telemetry decoding) and
:func:`fuzz_sitl` (an in-process SITL's MAVLink endpoint, over UDP on 127.0.0.1).
"""

from __future__ import annotations

import math
import random
import socket
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mavlink_bridge.connection import mavlink

FLOATS = (0.0, -0.0, math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e-45, 1.0, -1.0, 1e7, 123.456)
INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767), "uint16_t": (0, 65535),
              "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1),
              "uint64_t": (0, 2**64 - 1)}


def _value(rng: random.Random, ftype: str, length: int) -> Any:
    base = ftype.split("[")[0]
    if base == "char":
        return bytes(rng.choice((0x78, 0x00, 0xFF, rng.randrange(256))) for _ in range(rng.randint(0, max(length, 1))))

    def one() -> Any:
        if base in ("float", "double"):
            return rng.choice(FLOATS) if rng.random() < 0.7 else rng.gauss(0.0, 1e3)
        lo, hi = INT_RANGES[base]
        return rng.choice((lo, hi, 0, 1, rng.randint(lo, hi)))

    return [one() for _ in range(length)] if length else one()


def message_class(name: str) -> type:
    """The pymavlink class of message ``name`` (e.g. ``"COMMAND_LONG"``)."""
    return mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")]


def random_message(rng: random.Random, name: str, fixed: dict[str, Any] | None = None) -> Any:
    """A ``name`` message with fuzzed fields (``fixed`` overrides some by name)."""
    cls = message_class(name)
    fixed = fixed or {}
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))  # array lengths are in wire order
    args = [fixed[f] if f in fixed else _value(rng, t, lengths[f]) for f, t in zip(cls.fieldnames, cls.fieldtypes)]
    return cls(*args)


def pack(msg: Any, mav: mavlink.MAVLink) -> bytes | None:
    """The frame of ``msg`` from ``mav``'s system, or None where pymavlink refuses to pack it (a value its wire
    type cannot hold: nothing a sender could put on the wire)."""
    try:
        return msg.pack(mav)
    except (struct.error, OverflowError, TypeError, ValueError):
        return None


def mutate_payload(rng: random.Random, frame: bytes, n_bytes: int = 4) -> bytes:
    """A MAVLink 2 frame with up to ``n_bytes`` random payload bytes and a recomputed CRC (unsigned frames)."""
    b = bytearray(frame)
    n = b[1]
    for _ in range(rng.randint(1, n_bytes)):
        if n:
            b[10 + rng.randrange(n)] = rng.randrange(256)
    msgid = b[7] | (b[8] << 8) | (b[9] << 16)
    crc = mavlink.x25crc(bytes(b[1:10 + n]))
    crc.accumulate(struct.pack("B", mavlink.mavlink_map[msgid].crc_extra))
    b[10 + n:12 + n] = struct.pack("<H", crc.crc)
    return bytes(b)


def parse_one(frame: bytes) -> Any:
    """The first message a MAVLink parser makes of ``frame`` (None for none or bad data)."""
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    msgs = [m for m in p.parse_buffer(frame) or [] if m.get_type() != "BAD_DATA"]
    return msgs[0] if msgs else None


# ---------------------------------------------------------------------------------------------- the bridge

#: every message the bridge's state tracker folds into the vehicle's state
TRACKER_TYPES = ("HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE", "ATTITUDE_QUATERNION", "HIGHRES_IMU", "SCALED_IMU",
                 "SCALED_IMU2", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "HOME_POSITION", "EXTENDED_SYS_STATE",
                 "BATTERY_STATUS", "EKF_STATUS_REPORT", "ESTIMATOR_STATUS", "SYS_STATUS")


def baseline_telemetry(mav: mavlink.MAVLink) -> list[Any]:
    """Valid telemetry of a vehicle hovering 5 m up near Zurich: every field the fuzzing checks is set."""
    return [mav.heartbeat_encode(2, 12, 157, 393216, 4, 3),
            mav.local_position_ned_encode(1000, 1.0, 2.0, -5.0, 0.1, 0.0, 0.0),
            mav.attitude_quaternion_encode(1000, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            mav.attitude_encode(1000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            mav.highres_imu_encode(1_000_000, 0.0, 0.0, -9.8, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0),
            mav.global_position_int_encode(1000, 473977420, 85455940, 493000, 5000, 0, 0, 0, 0),
            mav.home_position_encode(473977420, 85455940, 488000, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0),
            mav.sys_status_encode(0, 0, 0, 500, 12000, 100, 80, 0, 0, 0, 0, 0, 0)]


@dataclass
class TrackerFuzz:
    """What ``n`` fuzzed frames did to a state tracker: parsed, folded in, refused; ``bad``: the first few
    violations (a refused message that changed the state, a state no vehicle could be in)."""

    parsed: int = 0
    changed: int = 0
    refused: int = 0
    bad: list[str] = field(default_factory=list)


def fuzz_tracker(mode_name: Callable[[int, int], str], n: int, seed: int = 20261217) -> TrackerFuzz:
    """Fuzzed frames of every :data:`TRACKER_TYPES` message (half with mutated payloads) into a
    :class:`~mavlink_bridge.state.StateTracker` that holds :func:`baseline_telemetry`."""
    from mavlink_bridge.state import StateTracker, implausible

    rng = random.Random(seed)
    tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    tr = StateTracker(mode_name)
    for m in baseline_telemetry(tx):
        tr.update(m)
    rx = mavlink.MAVLink(None)
    rx.robust_parsing = True
    out = TrackerFuzz()
    for i in range(n):
        frame = pack(random_message(rng, TRACKER_TYPES[i % len(TRACKER_TYPES)]), tx)
        if frame is None:
            continue
        if i % 2:
            frame = mutate_payload(rng, frame)
        for got in rx.parse_buffer(frame) or []:
            if got.get_type() == "BAD_DATA":
                continue
            out.parsed += 1
            before = tr.snapshot()
            if tr.update(got):
                out.changed += 1
            elif tr.snapshot() is not before:
                out.bad.append(f"refused {got.get_type()} changed the state")
            s = tr.snapshot()
            fields = {"pos_ned_m": s.pos_ned_m, "vel_ned_mps": s.vel_ned_mps, "euler_rpy_rad": s.euler_rpy_rad,
                      "rates_frd_radps": s.rates_frd_radps, "q_wxyz": s.q_wxyz, "lat_deg": s.lat_deg,
                      "lon_deg": s.lon_deg, "alt_amsl_m": s.alt_amsl_m, "rel_alt_m": s.rel_alt_m,
                      "accel_frd_mps2": s.accel_frd_mps2, "gyro_frd_radps": s.gyro_frd_radps,
                      "battery_voltage_v": s.battery_voltage_v}
            if s.home is not None:
                fields["home"] = s.home
            why = implausible(fields)
            if why is not None and len(out.bad) < 10:
                out.bad.append(f"after {got.get_type()}: {why}")
    out.refused = sum(tr.rejected.values())
    return out


# ---------------------------------------------------------------------------------------------- the SITL

#: every message the SITL endpoint decodes from a ground station or companion
SITL_TYPES = ("COMMAND_LONG", "COMMAND_INT", "SET_POSITION_TARGET_LOCAL_NED", "SET_ATTITUDE_TARGET",
              "SET_POSITION_TARGET_GLOBAL_INT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "HEARTBEAT",
              "TIMESYNC", "PING", "SET_MODE", "REQUEST_DATA_STREAM", "MISSION_COUNT", "MISSION_ITEM_INT",
              "MISSION_ITEM", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_REQUEST_LIST", "MISSION_ACK",
              "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "MANUAL_CONTROL", "LOG_REQUEST_LIST", "LOG_REQUEST_DATA",
              "LOG_REQUEST_END")
#: commands tried with fuzzed parameters (what the personalities handle, and a few they do not)
SITL_COMMANDS = (400, 176, 22, 21, 20, 16, 17, 34, 179, 192, 300, 511, 512, 519, 520, 241, 420, 246, 4000, 0, 65535)


@dataclass
class SitlFuzz:
    """What fuzzing did to a SITL on the ground: frames sent misaddressed and addressed; whether the misaddressed
    ones (and valid misaddressed state changes) changed its parameters, mission, mode or arming; handler errors
    the endpoint logged; whether it ended armed or off the ground; parameters out of range; whether it still
    answered a parameter read; the frames it read."""

    personality: str
    misaddressed: int = 0
    addressed: int = 0
    changed_by_misaddressed: bool = False
    handler_errors: list[str] = field(default_factory=list)
    armed: bool = False
    altitude_m: float = 0.0
    params_out_of_range: list[str] = field(default_factory=list)
    answers: bool = False
    rx_count: int = 0
    wall_s: float = 0.0


def _fixed_fields(name: str, target: int) -> dict[str, Any]:
    cls = message_class(name)
    fixed: dict[str, Any] = {f: target for f in ("target_system", "target") if f in cls.fieldnames}
    if "target_component" in cls.fieldnames:
        fixed["target_component"] = 1 if target == 1 else 7
    return fixed


def _valid_arm(m: Any) -> bool:
    return m.get_type() in ("COMMAND_LONG", "COMMAND_INT") and m.command == 400 and m.param1 == 1.0


def _drain(sock: socket.socket) -> list[bytes]:
    out = []
    sock.setblocking(False)
    try:
        while True:
            out.append(sock.recv(65535))
    except OSError:  # BlockingIOError: nothing more
        pass
    return out


def _send_fuzzed(rng: random.Random, sim: Any, sock: socket.socket, addr: Any, target: int, n: int) -> int:
    """``n`` fuzzed frames to system ``target`` (never a valid arm; for a wrong target never one a mutation made
    ours), the simulation pumped between bursts; returns how many went out."""
    tx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sent = 0
    for i in range(n):
        name = SITL_TYPES[i % len(SITL_TYPES)]
        fixed = _fixed_fields(name, target)
        if name in ("COMMAND_LONG", "COMMAND_INT"):
            fixed["command"] = rng.choice(SITL_COMMANDS)
        frame = pack(random_message(rng, name, fixed), tx)
        if frame is None:
            continue
        if rng.random() < 0.5:
            frame = mutate_payload(rng, frame)
        m = parse_one(frame)
        if m is None or _valid_arm(m):
            continue
        if target != 1 and getattr(m, "target_system", getattr(m, "target", None)) in (0, 1):
            continue
        sock.sendto(frame, addr)
        sent += 1
        if sent % 25 == 0:
            sim.run_for(0.02)  # the endpoint reads on the simulator's MAVLink tick
            _drain(sock)
    sim.run_for(0.2)
    return sent


def _send_misaddressed(sim: Any, sock: socket.socket, addr: Any) -> None:
    """Valid messages that would change the state, addressed to system 99: a parameter set within its range, an
    arm, a mode change (SET_MODE and DO_SET_MODE), a one-item mission upload."""
    from sitl.autopilot.commander import FlightMode

    tx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    params = sim.params
    name = next(p for p in params.names() if params.spec(p).type == "REAL32" and params.spec(p).max < 1e30
                and params.spec(p).min > -1e30)
    spec = params.spec(name)
    value = spec.min if params.get(name) != spec.min else spec.max
    mode = sim.personality.custom_mode(FlightMode.POSCTL)
    for m in (tx.param_set_encode(99, 1, name.encode(), value, params.mav_type(name)),
              tx.command_long_encode(99, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
              tx.set_mode_encode(99, 1, mode),
              tx.command_long_encode(99, 1, 176, 0, 1, mode, 0, 0, 0, 0, 0),
              tx.mission_count_encode(99, 1, 1, 0)):
        sock.sendto(m.pack(tx), addr)
        sim.run_for(0.05)
    sim.run_for(0.5)


def _answers(sim: Any, sock: socket.socket, addr: Any, param: str) -> bool:
    """A PARAM_REQUEST_READ of ``param`` is answered with its PARAM_VALUE within 2 s of simulator time."""
    tx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    _drain(sock)
    sock.sendto(tx.param_request_read_encode(1, 1, param.encode(), -1).pack(tx), addr)
    rx = mavlink.MAVLink(None)
    rx.robust_parsing = True
    for _ in range(100):
        sim.run_for(0.02)
        for d in _drain(sock):
            for m in rx.parse_buffer(d) or []:
                if m.get_type() == "PARAM_VALUE" and m.param_id == param:
                    return True
    return False


def fuzz_sitl(personality: str, n: int, seed: int = 1217) -> SitlFuzz:
    """``n`` fuzzed frames misaddressed, the valid misaddressed state changes, then ``n`` addressed, over UDP into
    an in-process SITL of ``personality`` on the ground (``empty`` world), and what they did."""
    from harness.ports import free_udp_port
    from configs.world import load_world
    from sitl.mavlink.link import parse_link_url
    from sitl.sim import Simulation

    t0 = time.monotonic()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    port = free_udp_port()
    sock.bind(("127.0.0.1", port))
    sock.settimeout(5.0)
    logs: list[str] = []
    sim = Simulation(load_world("empty"), personality=personality,
                     outs=[parse_link_url(f"udp:127.0.0.1:{port}:normal")], on_log=logs.append)
    out = SitlFuzz(personality)
    try:
        sim.run_for(1.0)
        _, addr = sock.recvfrom(65535)  # the SITL's socket, where a ground station answers
        c, params = sim.commander, sim.params

        def state() -> tuple:
            return {p: params.get(p) for p in params.names()}, list(c.mission), c.mode, c.armed

        before = state()
        rng = random.Random(seed)
        out.misaddressed = _send_fuzzed(rng, sim, sock, addr, 99, n)
        _send_misaddressed(sim, sock, addr)
        out.changed_by_misaddressed = state() != before
        out.addressed = _send_fuzzed(rng, sim, sock, addr, 1, n)
        out.handler_errors = [s for s in logs if s.startswith("mavlink: dropped")]
        out.armed, out.altitude_m = bool(c.armed), float(-sim.state.pos_ned_m[2])
        out.params_out_of_range = [p for p in params.names()
                                   if not params.spec(p).min <= params.get(p) <= params.spec(p).max]
        out.rx_count = sim.endpoint.rx_count if sim.endpoint is not None else 0
        out.answers = _answers(sim, sock, addr, params.names()[0])
    finally:
        sim.close()
        sock.close()
    out.wall_s = time.monotonic() - t0
    return out
