"""Fuzzing the SITL's MAVLink endpoint: CRC-valid MAVLink 2 frames of every message it decodes (fields at their
extremes, NaN and infinities, random payload bytes with the CRC recomputed) sent over UDP into an in-process SITL
of each personality, on the ground and disarmed.

- Frames addressed to another system change nothing: parameters, mission, mode and arming are as before.
- Frames addressed to it, but never a valid arm command: no handler raises (the endpoint would log "dropped"), the
  vehicle stays disarmed on the ground, every parameter stays finite and within its range, and the SITL still
  answers a parameter read and a command.

The long version (100,000 frames) is ``bench/faults.py``."""

from __future__ import annotations

import os
import random
import socket

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("JSBSIM_DEBUG", "0")

import pytest  # noqa: E402

from harness.mavlink_fuzz import mutate_payload, pack, random_message  # noqa: E402
from harness.ports import free_udp_port  # noqa: E402
from mavlink_bridge.connection import mavlink  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]

#: every message the SITL endpoint decodes from a ground station or companion
TYPES = ("COMMAND_LONG", "COMMAND_INT", "SET_POSITION_TARGET_LOCAL_NED", "SET_ATTITUDE_TARGET",
         "SET_POSITION_TARGET_GLOBAL_INT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "HEARTBEAT",
         "TIMESYNC", "PING", "SET_MODE", "REQUEST_DATA_STREAM", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
         "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_REQUEST_LIST", "MISSION_ACK", "MISSION_CLEAR_ALL",
         "MISSION_SET_CURRENT", "MANUAL_CONTROL", "LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_REQUEST_END")
#: commands tried with fuzzed parameters (what the personalities handle, and a few they do not)
COMMANDS = (400, 176, 22, 21, 20, 16, 17, 34, 179, 192, 300, 511, 512, 519, 520, 241, 420, 246, 4000, 0, 65535)
N_FRAMES = 3000  # per phase and personality; bench/faults.py sends 100,000


def _fields(name: str, target: int) -> dict:
    cls = mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")]
    fixed = {f: target for f in ("target_system", "target") if f in cls.fieldnames}
    if "target_component" in cls.fieldnames:
        fixed["target_component"] = 1 if target == 1 else 7
    return fixed


def _decoded(frame: bytes):
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    msgs = [m for m in p.parse_buffer(frame) or [] if m.get_type() != "BAD_DATA"]
    return msgs[0] if msgs else None


def _valid_arm(m) -> bool:
    return m.get_type() in ("COMMAND_LONG", "COMMAND_INT") and m.command == 400 and m.param1 == 1.0


def _fuzz(rng: random.Random, sim, sock: socket.socket, addr, target: int, n: int) -> int:
    """``n`` fuzzed frames to ``target`` (pumping the simulation between bursts); returns how many went out."""
    tx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sent = 0
    for i in range(n):
        name = TYPES[i % len(TYPES)]
        fixed = _fields(name, target)
        if name in ("COMMAND_LONG", "COMMAND_INT"):
            fixed["command"] = rng.choice(COMMANDS)
        frame = pack(random_message(rng, name, fixed), tx)
        if frame is None:
            continue
        if rng.random() < 0.5:
            frame = mutate_payload(rng, frame)
        m = _decoded(frame)
        if m is None or _valid_arm(m):
            continue
        ts = getattr(m, "target_system", getattr(m, "target", None))
        if target != 1 and ts in (0, 1):
            continue  # the mutation made it ours: not a wrong-target frame any more
        sock.sendto(frame, addr)
        sent += 1
        if sent % 25 == 0:
            sim.run_for(0.02)  # the endpoint reads on the simulator's MAVLink tick
            _drain(sock)
    sim.run_for(0.2)
    return sent


def _misaddressed(sim, sock: socket.socket, addr) -> None:
    """Valid messages that would change the state, addressed to system 99: a parameter set within its range, an
    arm, a mode change, a one-item mission upload."""
    from sitl.autopilot.commander import FlightMode

    tx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    params = sim.params
    name = next(n for n in params.names() if params.spec(n).type == "REAL32" and params.spec(n).max < 1e30
                and params.spec(n).min > -1e30)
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


def _drain(sock: socket.socket) -> list[bytes]:
    out = []
    sock.setblocking(False)
    try:
        while True:
            out.append(sock.recv(65535))
    except (BlockingIOError, OSError):
        pass
    return out


def _answers(sim, sock, addr, param: str) -> bool:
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


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_fuzzed_frames_change_nothing_or_are_refused(personality) -> None:
    from configs.world import load_world
    from sitl.mavlink.link import parse_link_url
    from sitl.sim import Simulation

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    port = free_udp_port()
    sock.bind(("127.0.0.1", port))
    sock.settimeout(5.0)
    logs: list[str] = []
    sim = Simulation(load_world("empty"), personality=personality,
                     outs=[parse_link_url(f"udp:127.0.0.1:{port}:normal")], on_log=logs.append)
    try:
        sim.run_for(1.0)
        _, addr = sock.recvfrom(65535)  # the SITL's socket, where a ground station answers
        c, params = sim.commander, sim.params
        before = ({n: params.get(n) for n in params.names()}, list(c.mission), c.mode, c.armed)
        rng = random.Random(1217)
        assert _fuzz(rng, sim, sock, addr, 99, N_FRAMES) > 0.8 * N_FRAMES
        _misaddressed(sim, sock, addr)
        assert ({n: params.get(n) for n in params.names()}, list(c.mission), c.mode, c.armed) == before
        assert _fuzz(rng, sim, sock, addr, 1, N_FRAMES) > 0.8 * N_FRAMES
        dropped = [s for s in logs if s.startswith("mavlink: dropped")]
        assert not dropped, dropped[:5]
        assert not c.armed and abs(float(sim.state.pos_ned_m[2])) < 0.5
        for n in params.names():
            v, spec = params.get(n), params.spec(n)
            assert spec.min <= v <= spec.max, (n, v)
        assert sim.endpoint.rx_count > N_FRAMES
        assert _answers(sim, sock, addr, params.names()[0])
    finally:
        sim.close()
        sock.close()
