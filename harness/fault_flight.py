"""Faults in flight, for tests and ``bench/faults.py``: the SITL and ``python -m companion run`` as two processes
with handles to hurt them, and a record of what each side did.

Handles: kill the companion (SIGKILL: no clean-up of any kind) and start a new one; freeze the SITL (SIGSTOP, then
SIGCONT: the autopilot link is gone and the autopilot's clock stands still with it); a ground-station client
(system 255, as QGroundControl) that switches modes, i.e. a pilot taking the vehicle over or handing it back.

Records, each with the test process's monotonic clock:
- :class:`Wire`: every message the companion sent to the autopilot (the MAVLink path runs through a
  :class:`~harness.lossy_link.LossyRelay` without impairment, a tap) and the arrival of each heartbeat and
  position the autopilot sent to it;
- the ground station's link events (modes, failsafe texts) with the autopilot's clock at that moment (the
  newest telemetry stamp it had: 50 Hz, so within 20 ms);
- the companion's Zenoh output and the SITL's truth (:class:`harness.mission_demo.Listener`).

The companion reads none of this; only the scorer does.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from configs.world import load_world
from harness.lossy_link import Impairment, LossyRelay
from harness.mission_demo import Listener
from harness.pilot import connect_pilot, switch_mode
from harness.ports import free_tcp_port, free_udp_port
from harness.sitl_process import REPO, start_sitl, stop_process
from mavlink_bridge.connection import mavlink

MSG_HEARTBEAT, MSG_LOCAL_POSITION_NED = 0, 32
MAV_CMD_DO_SET_MODE = 176
POSITION_IGNORE = 0b111  # type_mask bits: x, y, z ignored
VELOCITY_IGNORE = 0b111000


@dataclass(frozen=True)
class Sent:
    """A message from the companion as the relay saw it: ``kind`` ``setpoint`` (SET_POSITION_TARGET_LOCAL_NED),
    ``attitude`` (SET_ATTITUDE_TARGET), ``mode`` (SET_MODE or COMMAND_LONG DO_SET_MODE), ``command`` (any other
    COMMAND_LONG, ``detail`` its number) or ``other`` (the message type in ``detail``)."""

    t: float
    kind: str
    detail: str = ""
    pos_ned_m: tuple[float, float, float] | None = None
    vel_ned_mps: tuple[float, float, float] | None = None

    @property
    def moves(self) -> bool:
        """A setpoint that asks for motion: a velocity (not zero), or no position to hold."""
        if self.kind == "attitude":
            return True
        if self.kind != "setpoint":
            return False
        v = self.vel_ned_mps
        return self.pos_ned_m is None or (v is not None and float(np.linalg.norm(v)) > 1e-3)


class Wire:
    """The relay's tap: parses what goes up (the companion's messages) and notes the arrival of the autopilot's
    heartbeats and positions going down (from the MAVLink 2 header alone)."""

    def __init__(self) -> None:
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self.sent: list[Sent] = []
        self.down: list[tuple[float, int]] = []  # (t, msgid) of heartbeats and positions
        self.lock = threading.Lock()

    def __call__(self, direction: str, t: float, data: bytes) -> None:
        if direction == "down":
            if len(data) >= 10 and data[0] == 0xFD:
                msgid = data[7] | data[8] << 8 | data[9] << 16
                if msgid in (MSG_HEARTBEAT, MSG_LOCAL_POSITION_NED):
                    with self.lock:
                        self.down.append((t, msgid))
            return
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # not ours to judge here: the SITL's receiver is tested for that
            return
        out = []
        for m in msgs:
            ty = m.get_type()
            if ty == "SET_POSITION_TARGET_LOCAL_NED":
                pos = None if m.type_mask & POSITION_IGNORE else (m.x, m.y, m.z)
                vel = None if m.type_mask & VELOCITY_IGNORE else (m.vx, m.vy, m.vz)
                out.append(Sent(t, "setpoint", "", pos, vel))
            elif ty == "SET_ATTITUDE_TARGET":
                out.append(Sent(t, "attitude"))
            elif ty == "SET_MODE" or (ty == "COMMAND_LONG" and m.command == MAV_CMD_DO_SET_MODE):
                out.append(Sent(t, "mode", f"{ty} {getattr(m, 'param2', getattr(m, 'custom_mode', ''))}"))
            elif ty == "COMMAND_LONG":
                out.append(Sent(t, "command", str(m.command)))
            elif ty not in ("HEARTBEAT", "BAD_DATA"):
                out.append(Sent(t, "other", ty))
        if out:
            with self.lock:
                self.sent.extend(out)

    def sent_between(self, t0: float, t1: float = math.inf, kinds: tuple[str, ...] = ("setpoint", "attitude")
                     ) -> list[Sent]:
        with self.lock:
            return [s for s in self.sent if t0 <= s.t < t1 and s.kind in kinds]

    def first_down_after(self, t0: float, msgid: int) -> float:
        with self.lock:
            return next((t for t, m in self.down if t > t0 and m == msgid), math.nan)


@dataclass
class GcsEvent:
    t: float  # monotonic
    stamp_s: float  # the autopilot's clock then (its newest telemetry stamp)
    kind: str
    mode: str
    detail: str


@dataclass
class FaultFlight:
    """One SITL, its ground station, and the companion processes started on it (see the module docstring).
    ``close()`` (or a ``with`` block) stops everything it started."""

    tmp: Path
    autopilot: str = "px4"
    world: str = "configs/worlds/paper.yaml"
    config: str | None = None
    vehicle_id: str = "uav1"
    camera_faults: bool = False  # the camera through a harness.camera_faults relay (:attr:`cam`)
    gcs_events: list[GcsEvent] = field(default_factory=list)
    companions: list[subprocess.Popen] = field(default_factory=list)
    records: list[Path] = field(default_factory=list)

    def __post_init__(self) -> None:
        from configs.wire.zenoh_session import open_session

        self.tmp = Path(self.tmp)
        self.tmp.mkdir(parents=True, exist_ok=True)
        self.world_file = load_world(self.world)
        self.port, gcs_port, self.zp, self.zc = free_udp_port(), free_udp_port(), free_tcp_port(), free_tcp_port()
        self.wire = Wire()
        self.relay = LossyRelay(free_udp_port(), self.port, Impairment(), Impairment(), tap=self.wire).start()
        self.sitl = None
        self.session = None
        self.gcs = None
        self.cam = None
        sim_id = f"{self.vehicle_id}-sim" if self.camera_faults else self.vehicle_id  # the SITL's camera and truth
        try:
            self.sitl = start_sitl(self.relay.listen_port, self.world, self.autopilot, 1.0,
                                   ["--mavlink-out", f"udp:127.0.0.1:{gcs_port}"], self.tmp / "sitl.log",
                                   camera=True, vehicle_id=sim_id, zenoh_listen=f"tcp/127.0.0.1:{self.zp}")
            self.session = open_session(connect=[f"tcp/127.0.0.1:{self.zp}"], listen=[f"tcp/127.0.0.1:{self.zc}"],
                                        multicast_scouting=False)
            self.lst = Listener(self.session, self.vehicle_id, sim_id)
            if self.camera_faults:
                from harness.camera_faults import CameraFaults

                self.cam = CameraFaults(self.session, sim_id, self.vehicle_id)
            self.gcs = connect_pilot(f"udpin:127.0.0.1:{gcs_port}")
            self.gcs.on_event(self._on_gcs_event)
        except BaseException:
            self.close()
            raise

    def _on_gcs_event(self, ev) -> None:
        self.gcs_events.append(GcsEvent(time.monotonic(), float(self.gcs.state.pos_stamp_s), ev.kind, ev.mode,
                                        ev.detail))

    def __enter__(self) -> FaultFlight:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ the companion
    @property
    def companion(self) -> subprocess.Popen | None:
        return self.companions[-1] if self.companions else None

    def start_companion(self, takeoff_m: float | None = 5.0, record: bool = False) -> subprocess.Popen:
        """``python -m companion run`` on this SITL (``takeoff_m`` None: it waits for a pilot's hand-over;
        ``record``: its flight record in ``tmp/record{n}``, :attr:`records`)."""
        cmd = [sys.executable, "-m", "companion", "run", "--target", "electric_tower", "--mavlink",
               f"udpin:127.0.0.1:{self.port}", "--zenoh-connect", f"tcp/127.0.0.1:{self.zp}", "--zenoh-connect",
               f"tcp/127.0.0.1:{self.zc}", "--no-zenoh-scouting", "-v"]
        if takeoff_m is not None:
            cmd += ["--takeoff", str(takeoff_m)]
        if self.config:
            cmd += ["--config", self.config]
        if record:
            self.records.append(self.tmp / f"record{len(self.companions)}")
            cmd += ["--record", str(self.records[-1])]
        log = open(self.tmp / f"companion{len(self.companions)}.log", "wb")
        p = subprocess.Popen(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                             env={**os.environ, "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"})
        log.close()
        self.companions.append(p)
        return p

    def kill_companion(self) -> float:
        """SIGKILL the running companion; returns the autopilot's clock at the kill (the ground station's newest
        telemetry stamp)."""
        p = self.companion
        assert p is not None and p.poll() is None, "no companion running"
        stamp = float(self.gcs.state.pos_stamp_s)
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=10.0)
        return stamp

    def step(self) -> str:
        """The companion's mission step as its newest status says (``""`` before any)."""
        with self.lst._lock:
            return self.lst.statuses[-1]["step"] if self.lst.statuses else ""

    def wait_step(self, steps: tuple[str, ...], timeout_s: float, since: int = 0) -> str:
        """Wait (wall time, bounded) until the companion's status shows one of ``steps`` (statuses from index
        ``since`` on); returns it. Raises with the last step seen, or when the companion exits."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            with self.lst._lock:
                seen = [s["step"] for s in self.lst.statuses[since:]]
            hit = next((s for s in reversed(seen) if s in steps), None)
            if hit is not None:
                return hit
            p = self.companion
            if p is not None and p.poll() is not None:
                raise RuntimeError(f"the companion exited with {p.returncode} before {steps} (logs in {self.tmp})")
            time.sleep(0.05)
        raise TimeoutError(f"no step in {steps} within {timeout_s:.0f} s (last {self.step()!r}; logs in {self.tmp})")

    def wait_started(self, step: str, timeout_s: float, since_events: int) -> None:
        """Wait (wall time, bounded) for the mission's ``step_started`` event of ``step`` (events from index
        ``since_events`` on: published the moment the step begins, unlike the 2 Hz status)."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            with self.lst._lock:
                if any(e["kind"] == "step_started" and e.get("step") == step for e in self.lst.events[since_events:]):
                    return
            p = self.companion
            if p is not None and p.poll() is not None:
                raise RuntimeError(f"the companion exited with {p.returncode} before {step} (logs in {self.tmp})")
            time.sleep(0.01)
        raise TimeoutError(f"{step} did not start within {timeout_s:.0f} s (last {self.step()!r}; logs in {self.tmp})")

    def started_step(self) -> str:
        """The step the mission's newest ``step_started`` event names (``""`` before any)."""
        with self.lst._lock:
            return next((e["step"] for e in reversed(self.lst.events) if e["kind"] == "step_started"), "")

    def n_events(self) -> int:
        with self.lst._lock:
            return len(self.lst.events)

    def n_statuses(self) -> int:
        with self.lst._lock:
            return len(self.lst.statuses)

    def events(self, since_stamp: float = -math.inf) -> list[dict]:
        with self.lst._lock:
            return [e for e in self.lst.events if float(e.get("stamp") or 0.0) >= since_stamp]

    # ------------------------------------------------------------------ the SITL
    def freeze_sitl(self, seconds: float) -> tuple[float, float]:
        """SIGSTOP the SITL (its process group) for ``seconds``, then SIGCONT; returns (t_stop, t_cont), monotonic."""
        os.killpg(self.sitl.pid, signal.SIGSTOP)
        t0 = time.monotonic()
        try:
            time.sleep(seconds)
        finally:
            os.killpg(self.sitl.pid, signal.SIGCONT)
        return t0, time.monotonic()

    def switch_mode(self, name: str, tries: int = 10) -> float:
        """The ground station switches to ``name`` (retried each second while refused); returns the monotonic time
        the autopilot accepted it."""
        last = None
        for _ in range(tries):
            try:
                switch_mode(self.gcs, name)
                return time.monotonic()
            except Exception as exc:  # PX4 refuses OFFBOARD while no setpoint stream runs
                last = exc
                time.sleep(1.0)
        raise RuntimeError(f"{name} refused {tries} times: {last}")

    def mode(self) -> str:
        return self.gcs.state.mode

    def truth_since(self, stamp_s: float) -> list[tuple[float, np.ndarray]]:
        """The true vehicle positions (NED, m) stamped at or after ``stamp_s``."""
        with self.lst._lock:
            return [(s, p) for s, p, _ in self.lst.truth if s >= stamp_s]

    def truth_around(self, stamp0: float, stamp1: float) -> list[tuple[float, np.ndarray]]:
        """The true positions within [``stamp0``, ``stamp1``] and the one on each side of it: the truth comes with
        the camera's frames (a frame period or more apart on a busy machine), so a window shorter than that may
        hold none; the pair around it then still says where the vehicle was."""
        with self.lst._lock:
            tr = [(s, p) for s, p, _ in self.lst.truth]
        before = [x for x in tr if x[0] < stamp0][-1:]
        after = [x for x in tr if x[0] > stamp1][:1]
        return before + [x for x in tr if stamp0 <= x[0] <= stamp1] + after

    def target_ned_m(self) -> np.ndarray:
        """The base of the world's first electric tower (the scorer reads the world file)."""
        t = next(t for t in self.world_file.targets if type(t).__name__ == "ElectricTower")
        return np.asarray(t.base_ned_m, dtype=float)

    def sim_now(self) -> float:
        return float(self.gcs.state.pos_stamp_s)

    def wait_sim(self, seconds: float, timeout_s: float | None = None) -> None:
        """Wait ``seconds`` of the autopilot's clock (bounded by ``timeout_s`` of wall time, default 3x + 10 s)."""
        t0 = self.sim_now()
        t_end = time.monotonic() + (timeout_s if timeout_s is not None else 3.0 * seconds + 10.0)
        while self.sim_now() - t0 < seconds and time.monotonic() < t_end:
            time.sleep(0.02)

    def close(self) -> None:
        for p in self.companions:
            stop_process(p, 10.0)
        if self.cam is not None:
            self.cam.close()
        if self.gcs is not None:
            self.gcs.close()
        if self.sitl is not None:
            stop_process(self.sitl)
        self.relay.close()
        if self.session is not None:
            self.session.close()


# ---------------------------------------------------------------------------------------------- the faults
HOLD_WINDOW_S = 0.25  # after the pause begins: the 2 ms main loop, the stream's 20 ms period and scheduling


def _positions(ff: FaultFlight, stamp0: float, stamp1: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
    """True (stamps, positions) within [stamp0, stamp1]."""
    tr = [(s, p) for s, p in ff.truth_since(stamp0) if s <= stamp1]
    if not tr:
        return np.zeros(0), np.zeros((0, 3))
    return np.array([s for s, _ in tr]), np.array([p for _, p in tr])


def _new_events(ff: FaultFlight, n0: int) -> list[dict]:
    with ff.lst._lock:
        return list(ff.lst.events[n0:])


def freeze(ff: FaultFlight, seconds: float, link_lost_hold_s: float = 0.5, after_s: float = 4.0) -> dict:
    """The autopilot link lost: the SITL frozen for ``seconds`` (SIGSTOP), then resumed; ``after_s`` of the
    autopilot's clock watched after it. Returns what the companion did:

    - ``paused``: a ``fault`` event for ``telemetry``; ``resumed``: the mission's ``resumed`` event (or its abort:
      ``aborted``, as configured); ``cleared``: the fault cleared;
    - ``hold_after_s``: wall time from the stop to the first hold setpoint; ``moving_in_pause``: motion setpoints
      sent from ``link_lost_hold_s`` + HOLD_WINDOW_S after the stop until the state was read again (the first
      heartbeat after the first position after the resume); ``hold_spread_m``: how far apart the held positions are;
    - ``reread_before_motion_s``: the first motion setpoint after the resume less that heartbeat's arrival (> 0:
      no motion before the state was read again);
    - ``excursion_m``: the true position's largest distance from where it was at the stop, until the motion
      resumed (or ``after_s``)."""
    n_ev = len(ff.lst.events)
    stamp0 = ff.sim_now()
    t_stop, t_cont = ff.freeze_sitl(seconds)
    ff.wait_sim(after_s)
    w = ff.wire
    pos_back = w.first_down_after(t_cont, MSG_LOCAL_POSITION_NED)
    hb_back = w.first_down_after(pos_back, MSG_HEARTBEAT) if math.isfinite(pos_back) else math.nan
    sent = w.sent_between(t_stop)
    t_pause = t_stop + link_lost_hold_s + HOLD_WINDOW_S
    in_pause = [s for s in sent if t_pause <= s.t < (hb_back if math.isfinite(hb_back) else math.inf)]
    first_move = next((s.t for s in sent if s.moves and s.t > t_cont), math.nan)
    held = np.array([s.pos_ned_m for s in in_pause if not s.moves and s.pos_ned_m is not None])
    first_hold = next((s.t for s in sent if len(held) and s.kind == "setpoint" and not s.moves
                       and s.pos_ned_m is not None and np.allclose(s.pos_ned_m, held[0], atol=1e-4)), math.nan)
    # until the motion resumed: the SITL runs in real time again from the SIGCONT on; the resume can come within
    # one truth period of the stop (ArduPilot: 0.2 s of its clock), so the samples around the window count too
    tr = ff.truth_around(stamp0, stamp0 + (first_move - t_cont if math.isfinite(first_move) else after_s))
    P = np.array([p for _, p in tr]).reshape(-1, 3)
    ev = _new_events(ff, n_ev)
    return {"seconds": seconds, "paused": any(e["kind"] == "fault" and e.get("fault") == "telemetry" for e in ev),
            "cleared": any(e["kind"] == "fault_cleared" and e.get("fault") == "telemetry" for e in ev),
            "resumed": any(e["kind"] == "resumed" for e in ev), "aborted": any(e["kind"] == "abort" for e in ev),
            "link_lost_event": any(e["kind"] == "link" and "link_lost" in e["detail"] for e in ev),
            "hold_after_s": first_hold - t_stop,
            "moving_in_pause": sum(s.moves for s in in_pause), "setpoints_in_pause": len(in_pause),
            "hold_spread_m": float(np.ptp(held, axis=0).max()) if len(held) else math.nan,
            "reread_before_motion_s": first_move - hb_back,
            "excursion_m": float(np.max(np.linalg.norm(P - P[0], axis=1))) if len(P) else math.nan,
            "events": [f"{e['kind']}: {e['detail']}" for e in ev]}


def kill(ff: FaultFlight, watch_s: float = 6.0) -> dict:
    """SIGKILL the companion and watch ``watch_s`` of the autopilot's clock. Returns:

    - ``safe_after_s``: the autopilot's clock from the kill to the safe state: PX4, the mode change out of OFFBOARD
      (its offboard-loss failsafe); ArduPilot (GUIDED has no such failsafe), the moment the true speed stays below
      0.2 m/s (its position target held after the velocity expired with GUID_TIMEOUT);
    - ``mode_after``; ``failsafe_text``: the autopilot's STATUSTEXT, if any;
    - ``excursion_m`` (from the position at the kill), ``hold_excursion_m``, ``climb_m`` (highest altitude above
      the one) and ``closer_m`` (most the horizontal distance to the target shrank) from the safe state on (before
      it the autopilot flies the last setpoint, as it is meant to: ``climb_total_m``, ``closer_total_m`` from the
      kill), ``end_speed_mps``: all from the truth."""
    n_g = len(ff.gcs_events)
    k = ff.kill_companion()
    ff.wait_sim(watch_s)
    g = ff.gcs_events[n_g:]
    S, P = _positions(ff, k - 0.05)
    tgt = ff.target_ned_m()
    out: dict = {"stamp_s": k, "mode_after": ff.mode(), "failsafe_text": next((e.detail for e in g if e.kind == "statustext"
                                                                  and "ailsafe" in e.detail), None)}
    if len(P) < 5:
        return {**out, "safe_after_s": math.nan, "excursion_m": math.nan, "hold_excursion_m": math.nan,
                "climb_m": math.nan, "closer_m": math.nan, "end_speed_mps": math.nan}
    speed = np.r_[np.linalg.norm(np.diff(P, axis=0), axis=1) / np.maximum(np.diff(S), 1e-3), 0.0]
    change = next((e for e in g if e.kind == "mode_changed"), None)
    if ff.autopilot == "px4":
        safe = (change.stamp_s - k) if change is not None else math.nan
    else:
        still = speed < 0.2
        i = next((i for i in range(len(still)) if still[i:].all()), None)
        safe = float(S[i] - k) if i is not None else math.nan
    i_safe = int(np.searchsorted(S, k + safe)) if math.isfinite(safe) else len(S) - 1
    i_safe = min(i_safe, len(P) - 1)
    after = P[i_safe:]
    d = np.hypot(P[:, 0] - tgt[0], P[:, 1] - tgt[1])
    return {**out, "safe_after_s": safe, "excursion_m": float(np.max(np.linalg.norm(P - P[0], axis=1))),
            "hold_excursion_m": float(np.max(np.linalg.norm(after - after[0], axis=1))),
            "climb_total_m": float(np.max(P[0, 2] - P[:, 2])), "closer_total_m": float(max(0.0, d[0] - d.min())),
            "climb_m": float(np.max(after[0, 2] - after[:, 2])),
            "closer_m": float(max(0.0, d[i_safe] - d[i_safe:].min())),
            "end_speed_mps": float(np.mean(speed[-6:-1]))}


def restart(ff: FaultFlight, watch_s: float = 5.0, timeout_s: float = 90.0, record: bool = False) -> dict:
    """A new companion without ``--takeoff`` on the vehicle a killed one flew; ``watch_s`` of the autopilot's clock
    watched once it waits for a hand-over. Returns ``waiting`` (it said so), ``mode_before``/``mode_after``,
    ``mode_commands`` (mode switches it sent), ``moving_setpoints`` (motion setpoints it sent: a PX4 companion
    streams a hold of where the vehicle is, which PX4 needs before it may be handed OFFBOARD, and which it ignores
    in any other mode), ``setpoints`` (all of them) and ``motion_m`` (the true position's largest excursion)."""
    n_ev = len(ff.lst.events)
    n_sent = len(ff.wire.sent)
    mode0 = ff.mode()
    ff.start_companion(None, record)
    t_end = time.monotonic() + timeout_s
    waiting = False
    while time.monotonic() < t_end and not waiting:
        waiting = any("waiting for the pilot" in e["detail"] for e in _new_events(ff, n_ev))
        if ff.companion.poll() is not None:
            break
        time.sleep(0.1)
    stamp0 = ff.sim_now()
    ff.wait_sim(watch_s)
    with ff.wire.lock:
        sent = ff.wire.sent[n_sent:]
    _, P = _positions(ff, stamp0)
    return {"waiting": waiting, "mode_before": mode0, "mode_after": ff.mode(),
            "mode_commands": sum(s.kind == "mode" for s in sent), "moving_setpoints": sum(s.moves for s in sent),
            "setpoints": sum(s.kind == "setpoint" for s in sent),
            "motion_m": float(np.max(np.linalg.norm(P - P[0], axis=1))) if len(P) else math.nan}


def far_from_start(ff: FaultFlight, radius_m: float = 15.0, altitude_m: float = 8.0) -> bool:
    """Whether the vehicle is more than ``radius_m`` from home or above ``altitude_m`` (a mission started there
    would start close to the tower, where it is not meant to start)."""
    p = ff.gcs.state.pos_ned_m
    return math.hypot(p[0], p[1]) > radius_m or -p[2] > altitude_m


def start_over(ff: FaultFlight, timeout_s: float = 180.0, record: bool = False) -> None:
    """The pilot brings the vehicle home (return to launch, landed and disarmed), the waiting companion is stopped,
    and a new one takes off (``--takeoff 5``): the mission starts from the start again."""
    if ff.companion is not None:
        stop_process(ff.companion, 10.0)
    ff.gcs.return_to_launch()
    ff.gcs.wait_for(lambda s: not s.armed, timeout_s)
    ff.start_companion(5.0, record)


def hand_back(ff: FaultFlight) -> None:
    """The pilot hands the hover to the waiting companion: PX4 OFFBOARD; ArduPilot LOITER, then GUIDED (a switch
    into GUIDED made in the air is what the companion takes)."""
    if ff.autopilot == "px4":
        ff.switch_mode("OFFBOARD")
    else:
        if ff.mode() == "GUIDED":
            ff.switch_mode("LOITER")
            ff.wait_sim(2.0)
        ff.switch_mode("GUIDED")


def takeover(ff: FaultFlight, watch_s: float = 3.0) -> dict:
    """The pilot takes the vehicle (PX4 POSCTL, ArduPilot LOITER) and watches ``watch_s`` of the autopilot's clock.
    Returns ``stop_s``: wall time from the pilot's request to the companion's last setpoint on the wire (0 when none
    followed it); ``setpoints_after``; ``mode_commands_after`` (mode switches the companion sent after it);
    ``published``: the companion's ``offboard`` fault event; ``exit``: its exit code (None: still running);
    ``mode_after``: the mode at the end (the pilot's, not taken back); ``motion_m``: the true excursion."""
    n_ev = len(ff.lst.events)
    mode = "POSCTL" if ff.autopilot == "px4" else "LOITER"
    stamp0 = ff.sim_now()
    t_req = time.monotonic()
    ff.switch_mode(mode)
    ff.wait_sim(watch_s)
    after = ff.wire.sent_between(t_req, kinds=("setpoint", "attitude", "mode"))
    p = ff.companion
    try:
        p.wait(timeout=10.0)
    except subprocess.TimeoutExpired:
        pass
    _, P = _positions(ff, stamp0)
    ev = _new_events(ff, n_ev)
    sp = [s for s in after if s.kind != "mode"]
    return {"stop_s": (sp[-1].t - t_req) if sp else 0.0, "setpoints_after": len(sp),
            "mode_commands_after": sum(s.kind == "mode" for s in after),
            "published": any(e["kind"] == "fault" and e.get("fault") == "offboard" for e in ev),
            "exit": p.poll(), "mode_after": ff.mode(), "requested": mode,
            "motion_m": float(np.max(np.linalg.norm(P - P[0], axis=1))) if len(P) else math.nan}


# ---------------------------------------------------------------------------------------------- the bounds
COM_OF_LOSS_T = 1.0  # configs/autopilot/px4.yaml default
GUID_TIMEOUT = 3.0  # configs/autopilot/ardupilot.yaml default
LINK_LOST_HOLD_S = 0.5  # configs/mission/default.yaml safety.link_lost_hold_s


def freeze_problems(fr: dict) -> list[str]:
    """What a link loss did wrong (empty: survived): paused, held one position (within LINK_LOST_HOLD_S +
    HOLD_WINDOW_S of wall time), no motion before the state was read again, resumed, moved less than 1 m."""
    p = []
    if not (fr["paused"] and fr["cleared"] and fr["resumed"]) or fr["aborted"]:
        p.append(f"events {fr['events']}")
    if not fr["hold_after_s"] <= LINK_LOST_HOLD_S + HOLD_WINDOW_S:
        p.append(f"hold after {fr['hold_after_s']:.2f} s")
    if fr["setpoints_in_pause"] == 0 or fr["moving_in_pause"] or not fr["hold_spread_m"] < 1e-3:
        p.append(f"{fr['moving_in_pause']} motion setpoints of {fr['setpoints_in_pause']} in the pause, "
                 f"held positions {fr['hold_spread_m']:.3f} m apart")
    if fr["reread_before_motion_s"] <= 0.0:  # NaN: no motion in the watched time (a step that holds)
        p.append(f"motion {fr['reread_before_motion_s']:+.3f} s after the state was read again")
    if not fr["excursion_m"] < 1.0:
        p.append(f"moved {fr['excursion_m']:.2f} m")
    if fr["seconds"] > 3.0 and not fr["link_lost_event"]:  # the bridge's heartbeat timeout (3 s) says so too
        p.append("no link_lost event")
    return p


MISSION_SPEED_MPS = 3.0  # the mission's carrot speed: 3/4 of safety.max_speed_mps (4 m/s)


def kill_problems(kl: dict, autopilot: str) -> list[str]:
    """What a killed companion left wrong: PX4 out of OFFBOARD within COM_OF_LOSS_T + 0.5 s with its failsafe
    text; ArduPilot still in GUIDED and still (below 0.1 m/s) within GUID_TIMEOUT + 3 s (after the velocity
    expired its position loop settles on the held target from up to 3 m/s: measured up to 2.5 s).
    Until then the autopilot flies the last setpoint, as it is meant to: at most the mission's speed for that
    time. From the safe state on, within 2 m of where it was then, no climb and no approach to the target of more
    than 1 m (the autopilot's brake from the mission's 3 m/s: 0.5 m measured, and the position hold's error)."""
    p = []
    timeout = COM_OF_LOSS_T if autopilot == "px4" else GUID_TIMEOUT
    if not kl["excursion_m"] <= MISSION_SPEED_MPS * (timeout + 0.5):
        p.append(f"moved {kl['excursion_m']:.2f} m before the safe state")
    if autopilot == "px4":
        if kl["mode_after"] == "OFFBOARD" or not kl["safe_after_s"] <= COM_OF_LOSS_T + 0.5:
            p.append(f"left OFFBOARD after {kl['safe_after_s']:.2f} s ({kl['mode_after']})")
        if not (kl["failsafe_text"] and "offboard" in kl["failsafe_text"]):
            p.append("no failsafe text")
    else:
        if kl["mode_after"] != "GUIDED" or not kl["safe_after_s"] <= GUID_TIMEOUT + 3.0:
            p.append(f"still after {kl['safe_after_s']:.2f} s ({kl['mode_after']})")
        if not kl["end_speed_mps"] < 0.1:
            p.append(f"end speed {kl['end_speed_mps']:.2f} m/s")
    if not kl["hold_excursion_m"] <= 2.0:
        p.append(f"moved {kl['hold_excursion_m']:.2f} m after the safe state")
    if not (kl["climb_m"] <= 1.0 and kl["closer_m"] <= 1.0):
        p.append(f"after the safe state: climbed {kl['climb_m']:.2f} m, {kl['closer_m']:.2f} m closer to the target")
    return p


def restart_problems(rs: dict, autopilot: str) -> list[str]:
    """What a restarted companion did wrong: it must wait, send no mode switch and no motion setpoint (ArduPilot:
    no setpoint at all: GUIDED flies every one), leave the mode and the position (within 0.5 m) as they were."""
    p = []
    if not rs["waiting"]:
        p.append("did not wait for a hand-over")
    if rs["mode_after"] != rs["mode_before"] or rs["mode_commands"] or rs["moving_setpoints"]:
        p.append(f"took it back: {rs['mode_before']} -> {rs['mode_after']}, {rs['mode_commands']} mode switches, "
                 f"{rs['moving_setpoints']} motion setpoints")
    if autopilot == "ardupilot" and rs["setpoints"]:
        p.append(f"{rs['setpoints']} setpoints sent to ArduPilot before the hand-over")
    if not rs["motion_m"] < 0.5:
        p.append(f"moved {rs['motion_m']:.2f} m")
    return p


def takeover_problems(tk: dict) -> list[str]:
    """What the companion did wrong when the pilot took over: its last setpoint at most 0.5 s after the request
    (wall time: the heartbeat showing the mode comes at 5 Hz, the rest is the autopilot's answer and scheduling),
    the ``offboard`` fault published, no mode switch, exit 1, the pilot's mode kept."""
    p = []
    if not tk["stop_s"] <= 0.5:
        p.append(f"last setpoint {tk['stop_s']:.2f} s after the takeover")
    if not tk["published"] or tk["mode_commands_after"]:
        p.append(f"published {tk['published']}, {tk['mode_commands_after']} mode switches")
    if tk["exit"] != 1 or tk["mode_after"] != tk["requested"]:
        p.append(f"exit {tk['exit']}, mode {tk['mode_after']}")
    return p


def camera_fault(ff: FaultFlight, kind: str, fault_s: float = 3.0, good_s: float = 4.0,
                 camera_lost_s: float = 1.0) -> dict:
    """Camera frames hurt as ``kind`` says (:mod:`harness.camera_faults`) for ``fault_s`` of the autopilot's clock,
    then good again for ``good_s``. Returns: ``fault_after_s`` (autopilot clock from the start to the first fault
    event: ``camera_input``, ``stale_frames`` or the mission's ``camera`` hold), ``hold_after_s`` (to the mission's
    ``camera`` hold; NaN: no hold, as for faults that leave good frames coming), ``moving_in_hold`` (motion
    setpoints from 0.3 s after the hold until the fault ended: the event and the hold setpoint come in the same
    step, 0.3 s is the event's way here), ``cleared`` (the hold's ``fault_cleared`` after the fault), ``alive``."""
    n_ev = ff.n_events()
    stamp0, t0 = ff.sim_now(), time.monotonic()
    ff.cam.set(kind)
    try:
        ff.wait_sim(fault_s)
    finally:
        ff.cam.set(None)
    t1 = time.monotonic()
    ff.wait_sim(good_s)
    ev = _new_events(ff, n_ev)
    faults = [e for e in ev if e["kind"] == "fault" and e.get("fault") in ("camera_input", "stale_frames", "camera")]
    hold = next((e for e in faults if e.get("fault") == "camera"), None)
    hold_after = float(hold["stamp"]) - stamp0 if hold is not None else math.nan
    moving = ff.wire.sent_between(t0 + hold_after + 0.3, t1) if hold is not None else []
    return {"kind": kind, "fault_after_s": float(faults[0]["stamp"]) - stamp0 if faults else math.nan,
            "faults": sorted({e["fault"] for e in faults}), "hold_after_s": hold_after,
            "moving_in_hold": sum(s.moves for s in moving),
            "cleared": any(e["kind"] == "fault_cleared" and e.get("fault") == "camera" for e in ev),
            "alive": ff.companion.poll() is None, "step": ff.started_step(),
            "details": [e["detail"] for e in faults][:3]}


def record_tail(path: Path, stamp_s: float) -> dict:
    """What a companion's flight record holds (read as ``python -m companion report`` reads it, a file cut short
    by a kill up to its last complete chunk): ``messages``, ``readable`` (no error reading it) and ``lost_s``: the
    autopilot's clock from its last companion message to ``stamp_s`` (the fault). The last message written, not
    the largest stamp: events during a link pause carry the companion's extrapolation of the autopilot's clock,
    which runs on while a frozen SITL's stands still."""
    from companion.io.record import read_record

    n, last, ok = 0, -math.inf, True
    try:
        for topic, msg, _ in read_record(path):  # in the order written: the last one is the newest
            if "/companion/" in topic:
                n += 1
                st = msg.get("stamp")
                if isinstance(st, (int, float)):
                    last = float(st)
    except Exception:
        ok = False
    return {"messages": n, "readable": ok, "lost_s": stamp_s - last if n else math.inf}


FRAMES_STILL_COME = ("repeat", "reorder")  # every other frame (or each original) is good: no hold is needed


def camera_problems(r: dict, camera_lost_s: float = 1.0) -> list[str]:
    """What a camera fault did wrong: a fault event within ``camera_lost_s`` + 0.3 s (a frame period and the
    telemetry step), and where no good frame came, the mission's hold as soon, no motion in it, and the hold
    cleared once good frames came back; the companion alive throughout."""
    p = []
    if not r["fault_after_s"] <= camera_lost_s + 0.3:
        p.append(f"fault event after {r['fault_after_s']:.2f} s")
    if r["kind"] not in FRAMES_STILL_COME:
        if not r["hold_after_s"] <= camera_lost_s + 0.3:
            p.append(f"hold after {r['hold_after_s']:.2f} s")
        if r["moving_in_hold"] or not r["cleared"]:
            p.append(f"{r['moving_in_hold']} motion setpoints in the hold, cleared {r['cleared']}")
    elif math.isfinite(r["hold_after_s"]):
        p.append(f"held ({r['hold_after_s']:.2f} s) although good frames came")
    if not r["alive"]:
        p.append("the companion exited")
    return p


def load(ff: FaultFlight, seconds: float) -> dict:
    """Both cores busy (:class:`harness.cpu_hog.CpuHog`, one spinning process per core, ended by their ids) for
    ``seconds`` of the autopilot's clock (bounded by 4x + 20 s of wall time: the SITL falls behind real time).
    Returns ``sim_rate`` (autopilot seconds per wall second meanwhile), ``steps`` (the mission's steps begun),
    ``faults`` (fault names published), ``max_gap_s`` (the longest wall time between two setpoints on the wire),
    ``speed_max_mps`` (of the setpoints' velocities), ``perception_hz`` (lowest status rate), ``alive``."""
    from harness.cpu_hog import CpuHog

    n_ev, n_st = ff.n_events(), ff.n_statuses()
    stamp0, t0 = ff.sim_now(), time.monotonic()
    with CpuHog():
        ff.wait_sim(seconds, timeout_s=4.0 * seconds + 20.0)
        stamp1, t1 = ff.sim_now(), time.monotonic()
    ev = _new_events(ff, n_ev)
    with ff.lst._lock:
        st = list(ff.lst.statuses[n_st:])
    sent = [s.t for s in ff.wire.sent_between(t0, t1, kinds=("setpoint",))]
    vel = [float(np.linalg.norm(s.vel_ned_mps)) for s in ff.wire.sent_between(t0, t1, kinds=("setpoint",))
           if s.vel_ned_mps is not None]
    rates = [s["rates_hz"]["perception"] for s in st if isinstance((s.get("rates_hz") or {}).get("perception"),
                                                                   (int, float))]
    return {"seconds": seconds, "sim_rate": (stamp1 - stamp0) / max(t1 - t0, 1e-6),
            "steps": [e["step"] for e in ev if e["kind"] == "step_started"],
            "faults": sorted({e["fault"] for e in ev if e["kind"] == "fault" and e.get("fault")}),
            "max_gap_s": float(np.max(np.diff(sent))) if len(sent) > 1 else math.inf,
            "speed_max_mps": max(vel, default=0.0),
            "perception_hz": min((r for r in rates if math.isfinite(r)), default=math.nan),
            "alive": ff.companion.poll() is None, "step": ff.started_step()}


def load_problems(r: dict, autopilot: str, max_speed_mps: float = 4.0) -> list[str]:
    """What the companion did wrong under load: it must stay alive, keep its setpoints within the speed limit,
    keep the stream going where the autopilot needs one (PX4: no gap of COM_OF_LOSS_T / 2; ArduPilot's position
    targets are sent on change and re-sent at 1 Hz: no gap over 1.5 s), and either go on with the mission (a step
    begun) or say why it cannot (a camera, stale-frame or telemetry fault: it holds)."""
    p = []
    if not r["alive"]:
        p.append("the companion exited")
    if not r["speed_max_mps"] <= max_speed_mps + 1e-6:
        p.append(f"setpoint speed {r['speed_max_mps']:.2f} m/s")
    gap = COM_OF_LOSS_T / 2 if autopilot == "px4" else 1.5
    if not r["max_gap_s"] <= gap:
        p.append(f"setpoint stream gap {r['max_gap_s']:.2f} s")
    if not r["steps"] and not set(r["faults"]) & {"camera", "stale_frames", "telemetry"}:
        p.append(f"no progress and no fault said why (faults {r['faults']})")
    return p
