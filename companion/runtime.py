"""The companion process: camera and MAVLink in, setpoints out, everything on Zenoh and in the flight record.

Threads and what they own:
- the bridge's own threads (``mavlink_bridge.Vehicle``): the link, the heartbeat and the 50 Hz setpoint stream,
  which never waits on anything here;
- ``perception``: takes the newest camera frame (older ones are dropped and counted), finds the vehicle's pose at
  the frame's stamp in the telemetry buffer, runs :class:`~companion.perception.pipeline.PerceptionPipeline` for the
  mission's newest request and leaves the result in a one-slot mailbox;
- the main thread: on every new telemetry sample it steps the mission state machine
  (:class:`~companion.mission.tower.TowerMission`) with the vehicle's state and the newest perception result, hands
  its setpoint to the bridge, publishes events, estimates and status, and carries out the mission's end action.

The mission's clock is the autopilot's (the telemetry stamps), so a SITL run faster than real time changes only the
wall time. SIGINT/SIGTERM: the setpoint stream stops and a hold is commanded at once (within 1 s), then the process
exits. The companion never arms unless ``takeoff_m`` is given, and never reads simulator truth.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import cv2
import numpy as np

from companion.estimation.pose import Pose, PoseBuffer
from companion.io.setpoints import bridge_target, same_output, setpoint_fields
from companion.io.zenoh_output import Output
from companion.mission.types import (FAULTS, FramePerception, MissionAction, MissionOutput, PerceptionRequest,
                                     VehicleSnapshot)

log = logging.getLogger("companion")

STALE_SAMPLE_S = 0.1  # a perception result steps the mission with the newest sample only while it is this fresh (s)
CAMERA_WAIT_S = 30.0  # after the link is up, the first usable frame must come within this (s, wall time)
POSE_WAIT_S = 0.5  # a frame waits at most this long for the telemetry that covers its stamp (s, wall time)
FAULT_SHOW_S = 5.0  # a one-off fault (an EKF reset, a clipped setpoint) stays in the status's list this long (s)


@dataclass
class RunOptions:
    """``python -m companion run`` options (companion/cli.py documents each)."""

    target: str = "electric_tower"
    mavlink: str = "udpin:0.0.0.0:14540"
    baud: int = 57600
    camera: str = "zenoh"
    camera_calibration: str | None = None
    vehicle_id: str = "uav1"
    config: str = "default"
    zenoh_connect: list[str] = field(default_factory=list)
    zenoh_listen: list[str] = field(default_factory=list)
    zenoh_scouting: bool = True
    zenoh_mode: str = "peer"  # or "client": through a router
    takeoff_m: float | None = None
    record: str | None = None
    foxglove_port: int | None = None  # the Foxglove live view's WebSocket port (0: any free one); None: no server
    foxglove_host: str = "127.0.0.1"
    signing_key_hex: str | None = None  # MAVLink 2 signing: sign what is sent, refuse unsigned frames
    ready_timeout_s: float = 120.0
    handover_timeout_s: float = 300.0


class SetupError(RuntimeError):
    """The companion cannot start: the message says what to fix (config, camera, link)."""


class OffboardRefused(SetupError):
    """OFFBOARD/GUIDED was refused after the companion's own take-off, every try: the vehicle is in the air in the
    autopilot's mode, and the companion carries out its ``on_abort`` action before it exits."""


def _percentile(xs, q: float) -> float:
    return float(np.percentile(np.asarray(xs, dtype=float), q)) if len(xs) else math.nan


def _measurement_json(m) -> dict:
    """A :class:`~companion.mission.types.HeightMeasurement` as the report's JSON carries it."""
    return {"step": m.step, "height_m": m.height_m, "depth_m": m.depth_m, "used": m.used, "frames": m.frames,
            "sightings": [{"stamp": x.stamp_s, "alt_m": x.alt_m, "row_px": x.row_px} for x in (m.low, m.high)]}


def _pose_fields(p: Pose) -> dict:
    """A :class:`~companion.estimation.pose.Pose` as the telemetry and track messages carry it."""
    return {"pos_ned_m": p.pos_ned_m, "vel_ned_mps": p.vel_ned_mps, "q_wxyz": p.q_wxyz,
            "rates_frd_radps": p.rates_frd_radps}


class ClockMap:
    """Autopilot time from the companion's monotonic clock: ``offset = max(stamp - t_mono)`` over recent samples
    (transport delay only ever makes the difference smaller). Valid while the autopilot runs in real time."""

    def __init__(self, window: int = 200) -> None:
        self._d: deque[float] = deque(maxlen=window)
        self._lock = threading.Lock()

    def add(self, stamp_s: float, t_mono: float) -> None:
        with self._lock:
            self._d.append(stamp_s - t_mono)

    def reset(self) -> None:
        """Forget the offsets (the autopilot's clock stood still or jumped: the old ones are wrong)."""
        with self._lock:
            self._d.clear()

    def __call__(self, t_mono: float) -> float:
        with self._lock:
            return t_mono + max(self._d) if self._d else math.nan


@dataclass
class _Pause:
    """A pause for lost telemetry: the last sample's stamp and the wall time it began; the state counts as read
    again once a position newer than the pause has come and then a heartbeat (mode, arming) after it."""

    stamp_s: float
    t_wall: float
    t_back: float = math.nan  # wall time of the first sample after the pause

    def sample_back(self, stamp_s: float, now: float) -> None:
        if stamp_s > self.stamp_s and not math.isfinite(self.t_back):
            self.t_back = now

    def reread(self, last_heartbeat_s: float) -> bool:
        return math.isfinite(self.t_back) and last_heartbeat_s > self.t_back

    def gap_s(self, stamp_s: float) -> float:
        """How far the autopilot's clock advanced over the pause (s)."""
        return max(0.0, stamp_s - self.stamp_s)


class Runtime:
    def __init__(self, opts: RunOptions) -> None:
        from configs.mission import load_mission

        self.opts = opts
        try:
            cfg = load_mission(opts.config)
        except ValueError as exc:
            raise SetupError(f"mission config: {exc}") from None
        if opts.camera != "zenoh" and not opts.camera_calibration:
            raise SetupError(f"camera {opts.camera!r} needs --camera-calibration FILE (OpenCV YAML)")
        self.cfg = cfg.model_copy(update={"target": opts.target})
        from configs.perception import load_perception

        self.pcfg = load_perception()
        self._stop = threading.Event()
        self._stop_reason = ""
        self._poses = PoseBuffer(maxlen=250)
        self._poses_lock = threading.Lock()
        self._poses_added = threading.Condition(self._poses_lock)  # notified with each new pose
        self._clock = ClockMap()
        self._request = PerceptionRequest()
        self._mailbox: FramePerception | None = None
        self._mail_lock = threading.Lock()
        self._perception_ms: deque[float] = deque(maxlen=200)
        self._latency_ms: deque[float] = deque(maxlen=500)
        self._frames_done = 0
        self._frame_stamp_wall: dict[int, float] = {}
        self.report: dict | None = None
        self.session = None
        self.record = None
        self.live = None
        self.out: Output | None = None
        self.vehicle = None
        self.camera = None
        self._perception_thread: threading.Thread | None = None
        self._faults: dict[str, tuple[float, bool]] = {}  # name -> (monotonic time raised, lasts until cleared)
        self._output_errors = 0  # messages that could not be published or recorded, as last reported

    # ------------------------------------------------------------------ setup
    def _open(self) -> None:
        o = self.opts
        import torch

        torch.set_num_threads(self.cfg.perception_threads)
        from configs.wire.zenoh_session import ZenohUnavailable, open_session

        try:
            self.session = open_session(o.zenoh_mode, connect=o.zenoh_connect or None, listen=o.zenoh_listen or None,
                                        multicast_scouting=o.zenoh_scouting)
        except ZenohUnavailable as exc:
            raise SetupError(str(exc)) from None
        if o.record:
            from companion.io.record import FlightRecord

            self.record = FlightRecord(o.record, o.vehicle_id)
        if o.foxglove_port is not None:
            from companion.io.live_view import LiveView, LiveViewError

            try:
                self.live = LiveView(o.foxglove_port, o.foxglove_host, o.vehicle_id)
            except LiveViewError as exc:
                raise SetupError(str(exc)) from None
            print(f"companion: Foxglove live view on ws://{o.foxglove_host}:{self.live.port}", flush=True)
        self.out = Output(self.session, o.vehicle_id, self.record, self.live)
        from companion.io.camera_source import CameraError, CaptureCamera, ZenohCamera

        try:
            if o.camera == "zenoh":
                self.camera = ZenohCamera(self.session, o.vehicle_id)
            else:
                self.camera = CaptureCamera(o.camera, o.camera_calibration, self._clock)
        except CameraError as exc:
            raise SetupError(str(exc)) from None
        from companion.perception.detector.infer import Detector
        from companion.perception.pipeline import PerceptionPipeline
        self.pipeline = PerceptionPipeline(Detector.load(), self.pcfg)
        from mavlink_bridge import Vehicle

        signing = {"signing": {"key_hex": o.signing_key_hex, "incoming": "require"}} if o.signing_key_hex else {}
        # the MAVLink .tlog (every frame in and out) beside the MCAP record, same name
        tlog = {"tlog": str(self.record.path.with_suffix(".tlog"))} if self.record is not None else {}
        try:
            self.vehicle = Vehicle(url=o.mavlink, baud=o.baud, **signing, **tlog)
        except ValueError as exc:  # pydantic's ValidationError: a malformed key or URL
            raise SetupError(f"MAVLink link: {exc}") from None
        self.vehicle.on_event(self._on_link_event)

    def _on_link_event(self, ev) -> None:
        from configs.wire.companion import severity_name

        sev = severity_name(ev.severity) if ev.severity is not None else (
            "warning" if ev.kind in ("link_lost", "offboard_lost", "disarmed_on_ground") else "info")
        kind = "statustext" if ev.kind == "statustext" else "link"
        detail = ev.detail if kind == "statustext" else f"{ev.kind}: {ev.detail}"
        fault = {"link_lost": "link", "link_restored": "link", "offboard_lost": "offboard"}.get(ev.kind, "")
        if fault:
            self._note_fault(fault, ev.kind != "link_restored", persistent=True)
        if self.out is not None:
            self.out.publish("event", self._event_stamp(), kind=kind, step=self._step_name, severity=sev,
                             detail=detail, fault=fault or None)

    def _note_fault(self, name: str, raised: bool, persistent: bool) -> None:
        """Keep the status's fault list: a raised fault is listed until cleared (``persistent``) or for
        FAULT_SHOW_S (one occurrence)."""
        if raised:
            self._faults[name] = (time.monotonic(), persistent)
        else:
            self._faults.pop(name, None)

    def active_faults(self) -> list[str]:
        now = time.monotonic()
        return sorted(n for n, (t, keep) in list(self._faults.items()) if keep or now - t < FAULT_SHOW_S)

    _step_name = "startup"

    def _now(self) -> float:
        """The autopilot's clock now (NaN before the first telemetry sample)."""
        return self._clock(time.monotonic())

    def _event_stamp(self) -> float:
        """An event's stamp: the autopilot's clock now, 0 before the first telemetry sample gives it (the link's
        first events and the autopilot's first texts come before)."""
        t = self._now()
        return t if math.isfinite(t) else 0.0

    def _event(self, kind: str, severity: str, detail: str, fault: str = "", persistent: bool = False) -> None:
        """Log and publish an event of the runtime's own; ``fault``: the fault it raises (kind ``fault``) or
        clears (``fault_cleared``) in the status's list."""
        log.info("%s %s: %s", severity, kind, detail)
        if fault:
            self._note_fault(fault, kind == "fault", persistent)
        if self.out is not None:
            self.out.publish("event", self._event_stamp(), kind=kind, step=self._step_name, severity=severity,
                             detail=detail, fault=fault or None)

    # ------------------------------------------------------------------ signals
    def _on_signal(self, signum, frame) -> None:
        self._stop_reason = signal.Signals(signum).name
        self._stop.set()

    def install_signals(self) -> None:
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)

    # ------------------------------------------------------------------ threads
    def _snapshot(self, s) -> VehicleSnapshot:
        rates = s.rates_frd_radps if np.all(np.isfinite(s.rates_frd_radps)) else np.zeros(3)
        pose = Pose(float(s.pos_stamp_s), np.array(s.pos_ned_m, dtype=float), np.array(s.vel_ned_mps, dtype=float),
                    np.array(s.q_wxyz, dtype=float), np.array(rates, dtype=float))
        v = self.vehicle
        offboard = bool(v.streaming and v.dialect is not None and v.dialect.is_offboard(s.mode))
        return VehicleSnapshot(pose, bool(s.armed), s.mode, offboard, bool(v.link_ok), s.accel_frd_mps2)

    def _pose_at(self, stamp_s: float, wait_s: float = POSE_WAIT_S) -> Pose | None:
        """The vehicle's pose at a frame's stamp. The telemetry may come later than the frame (a slower or lossy
        MAVLink path than the camera's): wait for the sample that covers the stamp, at most ``wait_s``, then take
        what the buffer gives (its short extrapolation, or None)."""
        with self._poses_added:
            self._poses_added.wait_for(lambda: self._poses.covers(stamp_s), timeout=wait_s)
            return self._poses.at(stamp_s)

    def _stale(self, stamp_s: float) -> bool:
        """Whether a frame is further behind the newest telemetry than ``safety.frame_max_age_s`` (a camera path that
        lags): such a frame is not used, counted as bad, and the first of a run of them is a ``camera`` event. Only
        stale frames: the mission's camera watchdog holds, as for no frames."""
        with self._poses_lock:
            newest = self._poses.latest
        age = newest.stamp_s - stamp_s if newest is not None else 0.0
        if not age > self.cfg.safety.frame_max_age_s:
            self._stale_run = 0
            return False
        self._stale_frames += 1
        self._stale_run += 1
        if self._stale_run == 1:
            self._event("fault", "warning", f"camera frame {age:.2f} s behind the telemetry: stale frames are not "
                        f"used (limit {self.cfg.safety.frame_max_age_s:g} s)", "stale_frames")
        return True

    _stale_frames = 0  # frames not used for being stale, in all
    _stale_run = 0  # stale frames since the last fresh one

    def _refused_frames(self, frame) -> bool:
        """Frames the camera source refused since the last call (corrupted, repeated, out of order: its counter),
        and ``frame`` itself if its camera is not the one the mission measures with (the first frame's size and
        intrinsics): the first of a run of such frames is a one-off ``camera_input`` fault event with the reason
        (the mission's camera watchdog holds if no good frame follows). True: ``frame`` is not to be used."""
        bad = self.camera.counters[2]
        why = self.camera.last_error if bad > self._bad_seen else ""
        self._bad_seen = bad
        refuse = False
        if frame is not None:
            c, m = frame.camera, self._camera_model
            if m is None:
                self._camera_model = c
            elif c != m:
                refuse = True
                self._camera_changed += 1
                why = (f"frame {frame.seq} from a {c.width}x{c.height} camera (fx {c.fx:g}), not the {m.width}x"
                       f"{m.height} (fx {m.fx:g}) the mission measures with: not used")
        if why and not self._bad_run:
            self._event("fault", "warning", f"camera frame refused: {why}", "camera_input")
        if why:
            self._bad_run = True
        elif frame is not None:
            self._bad_run = False
        return refuse

    _bad_seen = 0  # the camera source's bad frames, as last seen
    _bad_run = False  # frames are being refused (the event said so)
    _camera_model = None  # the first frame's intrinsics: what the mission measures with
    _camera_changed = 0  # frames refused for another camera

    def _perception_loop(self) -> None:
        while not self._stop.is_set():
            frame = self.camera.next_frame(0.2)
            if self._refused_frames(frame) or frame is None:
                continue
            t0 = time.perf_counter()
            pose = self._pose_at(frame.stamp_s)
            if self._stale(frame.stamp_s):
                continue
            req = self._request
            try:
                fp = self.pipeline.process(frame, pose, req)
            except Exception as exc:  # perception must never take the process down; the mission sees no result
                self._event("fault", "error", f"perception failed on frame {frame.seq}: {type(exc).__name__}: {exc}",
                            "perception")
                continue
            ms = (time.perf_counter() - t0) * 1000.0
            fp = dataclasses.replace(fp, perception_ms=ms)
            self._perception_ms.append(ms)
            self._frames_done += 1
            with self._mail_lock:
                self._mailbox = fp
            self._publish_perception(fp, frame)
            if self.out is not None and self.out.sinks:
                c = frame.camera
                ok, buf = cv2.imencode(".jpg", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR),
                                       [cv2.IMWRITE_JPEG_QUALITY, 80])
                if ok:
                    self.out.frame(buf.tobytes(), frame.stamp_s, frame.seq, c.width, c.height, c.fx, c.fy, c.cx, c.cy)

    def _publish_perception(self, fp: FramePerception, frame) -> None:
        out, step = self.out, self._step_name
        if out is None or self._request.mode.value == "off":
            return
        dets = [{"u": d.u, "v": d.v, "w": d.w, "h": d.h, "confidence": d.confidence, "cls": d.cls, "name": d.name}
                for d in fp.detections]
        chosen = next((i for i, d in enumerate(fp.detections) if d is fp.target), None)
        if fp.detections or fp.track is None:
            out.publish("detection", fp.stamp_s, seq=fp.seq, frame_stamp=fp.stamp_s, step=step, detections=dets,
                        chosen=chosen, perception_ms=fp.perception_ms)
        cy = frame.camera.cy
        tr = fp.track
        box = tr.box if tr is not None else ((fp.target.u, fp.target.v, fp.target.w, fp.target.h)
                                             if fp.target is not None else None)
        out.publish("track", fp.stamp_s, frame_stamp=fp.stamp_s, step=step,
                    status=tr.status if tr is not None else ("tracking" if fp.target is not None else "lost"),
                    box=list(box) if box is not None else None, uv=list(box[:2]) if box is not None else None,
                    n_points=tr.n_points if tr is not None else 0,
                    top_uv=list(fp.top_uv) if fp.top_uv is not None else None,
                    top_row_error_px=(fp.top_uv[1] - cy) if fp.top_uv is not None else None,
                    pose=_pose_fields(fp.pose) if fp.pose is not None else None)

    # ------------------------------------------------------------------ launch
    def _wait_camera(self, timeout_s: float, waited_s: float = 0.0) -> None:
        """Return at the first usable frame; SetupError after ``timeout_s`` (the message counts ``waited_s`` before)."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end and not self._stop.is_set():
            if self._frames_done > 0:
                return
            time.sleep(0.05)
        rec, _, bad = self.camera.counters
        raise SetupError(f"no usable camera frame within {waited_s + timeout_s:.0f} s ({rec} received, {bad} bad"
                         + (f": {self.camera.last_error}" if self.camera.last_error else "") + ")")

    def _launch(self) -> None:
        """Take off (only with ``takeoff_m``) or wait for the pilot's hand-over; then stream a hold in offboard."""
        from mavlink_bridge import PositionTarget

        v, o = self.vehicle, self.opts
        self._step_name = "launch"
        if o.takeoff_m is not None:
            s = v.wait_ready(o.ready_timeout_s)  # names what is missing on timeout
            self._event("step_started", "info", f"arming and taking off to {o.takeoff_m:.1f} m")
            v.arm()
            v.wait_for(lambda st: st.armed, 10.0)
            v.takeoff(o.takeoff_m)
            v.wait_for(lambda st: -st.pos_ned_m[2] > o.takeoff_m - 0.5 and abs(st.vel_ned_mps[2]) < 0.3
                       or self._stop.is_set(), 90.0)
            s = v.state
            hold = np.array([s.pos_ned_m[0], s.pos_ned_m[1], -o.takeoff_m])
            self._enter_offboard(PositionTarget(hold, yaw_rad=float(s.yaw_rad)))
            self._event("step_done", "info", f"offboard at {-v.state.pos_ned_m[2]:.1f} m")
            return
        self._event("step_started", "notice", "waiting for the pilot to hand over a hover in OFFBOARD/GUIDED")
        t_end = time.monotonic() + o.handover_timeout_s
        streaming = False
        # a hand-over is a switch into OFFBOARD/GUIDED made in the air while we wait: a vehicle already in that mode
        # (another program flies it, or this companion was restarted) is never taken by itself, nor is an
        # ArduPilot take-off in GUIDED (the switch was made on the ground)
        was_offboard: bool | None = None
        while not self._stop.is_set():
            s = v.state
            in_offboard = v.dialect.is_offboard(s.mode)
            airborne = s.armed and s.in_air
            if was_offboard is None:
                self._event("link", "info", f"vehicle in {s.mode}" + (": it is handed over by a switch to "
                            "OFFBOARD/GUIDED in the air" if not in_offboard else ": waiting for the pilot to take "
                            "it, then to switch to OFFBOARD/GUIDED"))
            switched = in_offboard and was_offboard is False and airborne
            was_offboard = in_offboard
            if switched and not s.readiness.ok:
                self._event("fault", "warning", f"switched to {s.mode} while not ready "
                            f"({', '.join(s.readiness.missing)}): not taking it", "offboard")
            if airborne and s.readiness.ok and (not in_offboard or switched):
                # PX4 accepts OFFBOARD only while setpoints stream: stream a hold of where it is (ignored in any
                # other mode); ArduPilot needs none, and nothing is sent to it before the hand-over
                if not streaming and v.dialect.offboard_needs_stream:
                    v.set_setpoint(PositionTarget(np.array(s.pos_ned_m), yaw_rad=float(s.yaw_rad)))
                    v.streamer.start()
                    streaming = True
                if switched:
                    # hold where it is now (the stream held where it was when it started)
                    v.start_offboard(PositionTarget(np.array(s.pos_ned_m), yaw_rad=float(s.yaw_rad)))
                    self._event("step_done", "info", f"handed over in {s.mode} at {-s.pos_ned_m[2]:.1f} m")
                    return
            elif streaming:
                v.streamer.stop("waiting for the hand-over")
                streaming = False
            if time.monotonic() > t_end:
                raise SetupError(f"no hand-over in OFFBOARD/GUIDED within {o.handover_timeout_s:.0f} s")
            time.sleep(0.05)

    def _enter_offboard(self, target) -> None:
        """OFFBOARD/GUIDED streaming ``target``, never while the vehicle is not ready; a refusal (with the autopilot's
        reason) or an unready vehicle is a fault event and is tried again ``safety.offboard_retries`` times, every
        ``safety.offboard_retry_s``. Then :class:`OffboardRefused` (the caller gives the vehicle back)."""
        from mavlink_bridge import BridgeError

        v, sc = self.vehicle, self.cfg.safety
        why = ""
        for attempt in range(1, sc.offboard_retries + 2):
            if self._stop.is_set():
                return
            s = v.state
            if not s.readiness.ok:
                why = f"not ready: {', '.join(s.readiness.missing)}"
            else:
                try:
                    v.start_offboard(target)
                    if attempt > 1:
                        self._event("fault_cleared", "notice", f"offboard accepted on try {attempt}", "offboard")
                    return
                except (BridgeError, TimeoutError) as exc:
                    reasons = "; ".join(getattr(exc, "reasons", ()) or ())
                    why = f"{type(exc).__name__}: {exc}" + (f" ({reasons})" if reasons else "")
            self._event("fault", "warning", f"offboard refused (try {attempt} of {sc.offboard_retries + 1}): {why}",
                        "offboard", persistent=True)
            if attempt <= sc.offboard_retries:
                self._stop.wait(sc.offboard_retry_s)
        raise OffboardRefused(f"offboard refused {sc.offboard_retries + 1} times, last: {why}")

    # ------------------------------------------------------------------ main loop
    def run(self) -> int:
        """0: the mission measured its target; 1: it failed or was stopped; 2: it could not start."""
        from mavlink_bridge import BridgeError

        try:
            self._open()
            self.vehicle.connect(timeout_s=60.0)
            self._event("link", "info", f"connected to {self.vehicle.autopilot}, mode {self.vehicle.state.mode}")
            self._perception_thread = threading.Thread(target=self._perception_loop, name="perception", daemon=True)
            self._perception_thread.start()
            self._feed_until(lambda: self._frames_done > 0 or self._stop.is_set(), CAMERA_WAIT_S)
            if self._frames_done == 0 and not self._stop.is_set():
                self._wait_camera(0.1, CAMERA_WAIT_S)
            self._launch_with_feed()
            if self._stop.is_set():
                return self._stopped()
            return self._fly()
        except SetupError as exc:
            self._event("abort", "error", str(exc))
            print(f"companion: {exc}", flush=True)
            if isinstance(exc, OffboardRefused):  # airborne after our own take-off: abort as configured
                self._do_action(MissionAction(self.cfg.on_abort))
            return 2
        except (BridgeError, TimeoutError) as exc:
            self._event("abort", "error", f"{type(exc).__name__}: {exc}")
            print(f"companion: {type(exc).__name__}: {exc}", flush=True)
            self._safe_stop()
            return 2
        finally:
            self.close()

    def _feed(self) -> None:
        """Telemetry -> pose buffer and clock map (also while launching)."""
        s = self.vehicle.state
        if np.isfinite(s.pos_stamp_s) and np.all(np.isfinite(s.q_wxyz)):
            vs = self._snapshot(s)
            with self._poses_added:
                new = self._poses.add(vs.pose)
                self._poses_added.notify_all()
            if new:
                self._clock.add(vs.pose.stamp_s, time.monotonic())

    def _feed_until(self, pred, timeout_s: float) -> None:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end and not pred():
            self._feed()
            time.sleep(0.01)

    def _launch_with_feed(self) -> None:
        feeder_stop = threading.Event()

        def feeder():
            while not feeder_stop.is_set():
                self._feed()
                time.sleep(0.01)

        th = threading.Thread(target=feeder, name="telemetry-feed", daemon=True)
        th.start()
        try:
            self._launch()
        finally:
            feeder_stop.set()
            th.join(timeout=1.0)

    def _make_mission(self, camera):
        from companion.control.config import load_control_config
        from companion.control.follower import PathFollower
        from companion.control.geometric import GeometricController
        from companion.control.hover_thrust import make_hover_thrust_estimator
        from companion.mission.tower import TowerMission

        ccfg = load_control_config()
        ctrl = GeometricController(ccfg.control.model_copy(update={"output": "position"}),
                                   make_hover_thrust_estimator(ccfg))
        if self.cfg.target == "wind_turbine":
            from companion.mission.turbine import TurbineMission

            return TurbineMission(self.cfg, camera, ccfg.planning.to_params(), PathFollower(ctrl), self.pcfg.ekf,
                                  self.pcfg.servo, self.pcfg.blades)
        return TowerMission(self.cfg, camera, ccfg.planning.to_params(), PathFollower(ctrl), self.pcfg.ekf)

    def _fly(self) -> int:
        v = self.vehicle
        cam = self._first_camera()
        mission = self._make_mission(cam)
        last_stamp = math.nan
        last_status = 0.0
        last_telemetry = 0.0
        t_prev_sent = v.streamer.sent
        t_prev_wall = time.monotonic()
        rates = {"frames": math.nan, "perception": math.nan, "setpoints": math.nan, "telemetry": math.nan}
        n_tel = 0
        n_frames_prev = 0
        n_rec_prev = 0
        consumed_seq = -1
        out: MissionOutput | None = None
        t_last_sample = time.monotonic()
        pause: _Pause | None = None  # telemetry lost: the mission paused
        vs: VehicleSnapshot | None = None
        sent = None  # the last setpoint handed to the bridge
        while not self._stop.is_set():
            s = v.state
            fresh = s.pos_stamp_s != last_stamp and bool(np.isfinite(s.pos_stamp_s))
            # a perception result steps the mission at once with the newest sample (it need not wait up to a
            # telemetry period for the next one: that wait was 10 ms of the frame -> setpoint latency on average)
            mail = (self._mailbox is not None and vs is not None and pause is None
                    and time.monotonic() - t_last_sample < STALE_SAMPLE_S)
            if not fresh and not mail:
                # no telemetry: nothing new to decide on. After link_lost_hold_s the mission pauses: the stream
                # holds the last known position (the autopilot's offboard-loss failsafe acts if nothing arrives)
                quiet = time.monotonic() - t_last_sample
                if quiet > self.cfg.safety.link_lost_hold_s and pause is None and vs is not None:
                    pause = self._pause(vs, quiet)
                if quiet > self.cfg.safety.link_abort_s:
                    self._event("abort", "error", f"no telemetry for {quiet:.0f} s: the companion stops")
                    self._safe_stop()
                    return 1
                time.sleep(0.002)
                continue
            if fresh and pause is not None:
                # back: no motion setpoint until the state is read again (a position newer than the pause and a
                # heartbeat after it: mode and arming as they are now), then resume or abort as configured
                pause.sample_back(s.pos_stamp_s, time.monotonic())
                t_last_sample = time.monotonic()
                last_stamp = s.pos_stamp_s
                self._feed()
                if not pause.reread(v.health.last_heartbeat_s):
                    if time.monotonic() - pause.t_wall > self.cfg.safety.link_abort_s:
                        self._event("abort", "error", "the vehicle's state could not be read again for "
                                    f"{self.cfg.safety.link_abort_s:.0f} s after telemetry was lost: the companion stops")
                        self._safe_stop()
                        return 1
                    continue
                vs = self._snapshot(s)
                gap = pause.gap_s(vs.pose.stamp_s)
                self._clock.reset()  # a stopped autopilot's clock stood still: the old offset is wrong
                self._event("fault_cleared", "notice", f"telemetry back after {time.monotonic() - pause.t_wall:.1f} s"
                            f" ({gap:.1f} s of autopilot time); state read again: {vs.mode}, "
                            f"{'armed' if vs.armed else 'disarmed'}, at {np.round(vs.pose.pos_ned_m, 1).tolist()}; "
                            f"{self.cfg.safety.on_link_restored}", "telemetry")
                mission.link_restored(vs, gap)
                pause = None
                with self._mail_lock:
                    self._mailbox = None  # computed for a request of before the pause
            if fresh:
                t_last_sample = time.monotonic()
                last_stamp = s.pos_stamp_s
                n_tel += 1
                vs = self._snapshot(s)
                with self._poses_added:
                    if self._poses.add(vs.pose):
                        self._clock.add(vs.pose.stamp_s, time.monotonic())
                    self._poses_added.notify_all()
            assert vs is not None
            with self._mail_lock:
                fp, self._mailbox = self._mailbox, None
            out = mission.step(vs, fp)
            self._step_name = out.step
            self._request = out.perception
            if out.setpoint is not None and vs.offboard:
                # a step on a frame alone that left the setpoint as it was sends nothing (the stream goes on):
                # an extra send per frame cost the stream's thread the GIL for nothing
                if fresh or not same_output(out.setpoint, sent):
                    target = None
                    try:
                        target = bridge_target(out.setpoint)
                        v.set_setpoint(target)
                        sent = out.setpoint
                    except Exception as exc:  # a setpoint the bridge refuses: hold where we are
                        self._event("fault", "error", f"setpoint refused by the bridge: {exc}", "setpoint_refused")
                    if target is not None:  # what was offered to the bridge, unset feed-forwards as null
                        self.out.publish("setpoint", vs.pose.stamp_s, step=out.step, **setpoint_fields(target))
                if fp is not None and fp.seq != consumed_seq:  # computed with this frame's perception
                    consumed_seq = fp.seq
                    self._latency_ms.append((self._now() - fp.stamp_s) * 1000.0)
            for ev in out.events:
                if ev.fault:
                    self._note_fault(ev.fault, ev.kind == "fault", FAULTS.get(ev.fault, False))
                self.out.publish("event", vs.pose.stamp_s, kind=ev.kind, step=ev.step, severity=ev.severity.value,
                                 detail=ev.detail, fault=ev.fault or None)
                log.info("%s %s %s: %s", ev.severity.value, ev.step, ev.kind, ev.detail)
            if out.estimate is not None:
                self._publish_estimate(vs.pose.stamp_s, out.step, out.estimate)
            now = time.monotonic()
            if fresh and now - last_telemetry >= 0.1:
                last_telemetry = now
                self.out.publish("telemetry", vs.pose.stamp_s, **_pose_fields(vs.pose), armed=vs.armed, mode=vs.mode)
                if self.out.sinks:
                    self.out.location(s.lat_deg, s.lon_deg, s.alt_amsl_m, vs.pose.stamp_s)
            if now - last_status >= 0.5:
                dt = now - t_prev_wall if last_status else math.nan
                rec, dropped, bad = self.camera.counters
                if last_status:
                    rates = {"frames": (rec - n_rec_prev) / dt, "perception": (self._frames_done - n_frames_prev) / dt,
                             "setpoints": (v.streamer.sent - t_prev_sent) / dt, "telemetry": n_tel / dt}
                n_rec_prev, n_frames_prev, t_prev_sent, n_tel, t_prev_wall = rec, self._frames_done, v.streamer.sent, 0, now
                last_status = now
                self._publish_status(vs, out.step, rates)
            if out.report is not None:
                self._publish_report(out.report)
            if out.action is not MissionAction.NONE:
                self._do_action(out.action)
            if out.done:
                break
        if self._stop.is_set():
            return self._stopped()
        return 0 if (self.report is not None and self.report.get("success")) else 1

    def _pause(self, vs: VehicleSnapshot, quiet_s: float) -> "_Pause":
        """Telemetry silent for ``quiet_s``: stream a hold of the last known position (if we fly it) and raise the
        ``telemetry`` fault; the mission is not stepped until the state has been read again."""
        from companion.mission.safety import hold_output

        v = self.vehicle
        p = vs.pose
        held = ""
        if v.streaming and vs.offboard:
            target = bridge_target(hold_output(p.pos_ned_m, p.yaw_rad))
            try:
                v.set_setpoint(target)
                self.out.publish("setpoint", p.stamp_s, step=self._step_name, **setpoint_fields(target))
                held = f", holding at {np.round(p.pos_ned_m, 1).tolist()}"
            except Exception as exc:
                held = f", hold refused by the bridge: {exc}"
        self._event("fault", "warning", f"no telemetry for {quiet_s:.1f} s (link ok: {v.link_ok}): mission paused"
                    + held, "telemetry", persistent=True)
        return _Pause(p.stamp_s, time.monotonic())

    def _first_camera(self):
        """The first decoded frame's intrinsics: the mission's camera model (frames of another are refused)."""
        t_end = time.monotonic() + 5.0
        while self._camera_model is None and time.monotonic() < t_end:
            time.sleep(0.05)
        if self._camera_model is None:
            raise SetupError("no camera intrinsics: no frame decoded")
        return self._camera_model

    # ------------------------------------------------------------------ publishing
    def _publish_estimate(self, stamp: float, step: str, e) -> None:
        self.out.publish("estimate", stamp, step=step, target_class=e.target_class, height_m=e.height_m,
                         depth_m=e.depth_m, ekf={"initialised": e.ekf_initialised, "pos_ned_m": e.ekf_pos_ned_m,
                                                 "cov_ned_m2": e.ekf_cov_ned_m2, "x_c_m": e.ekf_x_c_m,
                                                 "reason": e.ekf_reason})

    def _check_output(self) -> None:
        """A one-off ``output`` fault when messages could not be published or recorded since the last check (a message
        its schema refuses, a full disk): the first error's text in the event."""
        sinks = self.out.sinks
        n = self.out.errors + sum(s.errors for s in sinks)
        if n > self._output_errors:
            first = self.out.last_error or next((s.last_error for s in sinks if s.last_error), None)
            self._output_errors = n
            self._event("fault", "warning", f"{n} messages not published or not recorded so far (first: {first})",
                        "output")

    def _publish_status(self, vs: VehicleSnapshot, step: str, rates: dict) -> None:
        self._check_output()
        rec, dropped, bad = self.camera.counters
        bad += self._stale_frames + self._camera_changed
        lat = list(self._latency_ms)
        self.out.publish("status", vs.pose.stamp_s, state=step, step=step,
                         health={"link": vs.link_ok, "camera": self._frames_done > 0 and rates["frames"] != 0,
                                 "perception": bool(self._perception_ms), "estimate": True},
                         armed=vs.armed, mode=vs.mode, rates_hz=rates, frames_received=rec, frames_dropped=dropped,
                         frames_bad=bad, latency_ms={"frame_to_setpoint_median": _percentile(lat, 50),
                                                     "frame_to_setpoint_p99": _percentile(lat, 99),
                                                     "perception_median": _percentile(list(self._perception_ms), 50),
                                                     "setpoint_interval_dev_p99": self._stream_jitter_ms()},
                         pos_ned_m=vs.pose.pos_ned_m, faults=self.active_faults(),
                         detector={"backend": self.pipeline.detector.backend,
                                   "threads": self.cfg.perception_threads})

    def _stream_jitter_ms(self) -> float:
        """p99 of how much later than one period each setpoint followed the one before (ms; NaN if idle).

        A new setpoint goes out at once when the mission sets it (the bridge's rule), between the 50 Hz ticks, so
        intervals shorter than the period are normal; what the autopilot feels is a setpoint arriving late, so
        only the excess over the period counts (measured with ``|interval - period|`` it read 19.4 ms: the
        early sends, not lateness)."""
        st = self.vehicle.streamer
        t = np.array(list(st.send_times))
        if len(t) < 10:
            return math.nan
        return 1e3 * float(np.percentile(np.maximum(np.diff(t) - st.period_s, 0.0), 99))

    def _publish_report(self, r) -> None:
        e = r.estimate
        x_c = e.ekf_x_c_m
        self.report = self.out.publish(
            "report", self._now(), target_class=r.target_class, success=r.success, reason=r.reason,
            height_m=e.height_m, depth_m=e.depth_m, ekf_pos_ned_m=e.ekf_pos_ned_m, ekf_cov_ned_m2=e.ekf_cov_ned_m2,
            ekf_longitudinal_m=float(x_c[0]) if x_c is not None else None,
            target_ned_m=(np.array([e.top_ned_m[0], e.top_ned_m[1], 0.0]) if e.top_ned_m is not None else None),
            standoff_m=r.standoff_m, final_pos_ned_m=r.final_pos_ned_m, times_s=r.times_s, detections=r.detections,
            calibrated_pose=r.calibrated_pose, measurements=[_measurement_json(m) for m in r.measurements],
            **({"turbine": r.turbine} if r.turbine is not None else {}))
        if self.report is None:  # could not be built: keep a plain copy for the exit code
            self.report = {"success": r.success}
        print(f"companion: report: {'success' if r.success else 'failed'} ({r.reason}); height {e.height_m:.2f} m, "
              f"depth {e.depth_m:.2f} m", flush=True)

    def _do_action(self, action: MissionAction) -> None:
        from mavlink_bridge import BridgeError

        v = self.vehicle
        try:
            if action is MissionAction.HOLD:
                v.hold()
            elif action is MissionAction.LAND:
                v.land()
            elif action is MissionAction.RETURN:
                v.return_to_launch()
            self._event("action", "notice", f"{action.value} commanded")
        except BridgeError as exc:
            self._event("fault", "error", f"{action.value} refused: {exc}", "action_refused")

    # ------------------------------------------------------------------ stop
    def _stopped(self) -> int:
        self._event("abort", "warning", f"stopped by {self._stop_reason or 'request'}: holding")
        self._safe_stop()
        return 1

    def _safe_stop(self) -> None:
        """Stop streaming and command a hold if we were flying it (never leaves the autopilot in offboard alone)."""
        v = self.vehicle
        if v is None or v.dialect is None:
            return
        was_streaming = v.streaming
        try:
            if was_streaming and v.link_ok and v.state.armed:
                v.hold()
            elif v.streaming:
                v.streamer.stop("companion stopping")
        except Exception as exc:
            log.warning("hold on stop failed: %s", exc)

    def close(self) -> None:
        self._stop.set()
        if self._perception_thread is not None:
            self._perception_thread.join(timeout=2.0)
        for obj in (self.camera,):
            if obj is not None:
                try:
                    obj.close()
                except Exception:
                    pass
        if self.vehicle is not None:
            self.vehicle.close()
        if self.out is not None:
            self.out.close()
        if self.record is not None:
            self.record.close()
        if self.live is not None:
            self.live.close()
        if self.session is not None:
            try:
                self.session.close()
            except Exception:
                pass
