"""Publish rendered camera frames and simulator truth on Zenoh at the camera rate.

The simulation calls :meth:`CameraPublisher.on_step` after every physics step. When a frame is due (every
``1/rate_hz`` s of simulator time: at the first step at or after each multiple of the period), the pose of that step is captured and the frame's
stamp is that step's time, so the image shows exactly the pose MAVLink reports for the same ``time_boot_ms``.
Rendering, encoding and publishing run in a worker thread that owns the GL context; if the worker is still
busy with the previous frame the new one is dropped (``frames_dropped``), as a real camera pipeline that falls
behind does, unless ``blocking=True`` (then ``on_step`` waits: deterministic runs faster than real time).
Messages: the image wire format is :mod:`configs.wire.camera`, the truth :mod:`sitl.camera.truth`.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import deque

import numpy as np

from configs.camera import CameraConfig
from configs.wire import camera as wire
from configs.world import World
from sitl.camera import truth as TR
from sitl.camera.renderer import Renderer, RendererUnavailable
from sitl.spawn import WorldFrame

log = logging.getLogger(__name__)


class CameraPublisher:
    """Frames on ``uav/{id}/camera/image`` (payload = image bytes, attachment = JSON header) and truth on
    ``uav/{id}/sim/truth``. ``session``: an open ``zenoh.Session`` (kept open on close) or None to open one
    with :func:`configs.wire.zenoh_session.open_session` defaults (closed on close)."""

    def __init__(self, world: World, camera_cfg: CameraConfig, vehicle_id: str = "uav1", rate_hz: float | None = None,
                 session=None, encoding: str = "bgr8", jpeg_quality: int = 90, publish_truth: bool = True,
                 blocking: bool = False, renderer_threads: int | None = None, start_timeout_s: float = 20.0,
                 world_frame: WorldFrame | None = None) -> None:
        if encoding not in wire.ENCODINGS:
            raise ValueError(f"encoding must be one of {wire.ENCODINGS}, got {encoding!r}")
        rate = camera_cfg.rate_hz if rate_hz is None else float(rate_hz)
        if not (0.0 < rate <= 60.0):
            raise ValueError(f"camera rate_hz must lie in (0, 60], got {rate}")
        if not (1 <= int(jpeg_quality) <= 100):
            raise ValueError(f"jpeg_quality must lie in [1, 100], got {jpeg_quality}")
        self.world, self.camera, self.vehicle_id = world, camera_cfg, vehicle_id
        self.rate_hz, self.period_s = rate, 1.0 / rate
        self.encoding, self.jpeg_quality = encoding, int(jpeg_quality)
        self.publish_truth, self.blocking = publish_truth, blocking
        self.world_frame = world_frame  # the vehicle's NED -> the world's (a vehicle spawned off the world's home)
        self.frames_published = 0
        self.frames_dropped = 0
        self.errors = 0
        self.last_error: str | None = None
        self.render_ms: deque[float] = deque(maxlen=500)
        self._next_k = -1  # index of the next due frame (due at k * period); -1: not yet started
        self._seq = 0
        self._jobs: queue.Queue = queue.Queue(maxsize=1)
        self._idle = threading.Event()
        self._idle.set()
        self._closed = False
        self._own_session = session is None
        if session is None:
            from configs.wire.zenoh_session import open_session

            session = open_session()
        self.session = session
        self._pub_img = session.declare_publisher(wire.image_key(vehicle_id))
        self._pub_truth = session.declare_publisher(TR.truth_key(vehicle_id)) if publish_truth else None
        self._ready = threading.Event()
        self._start_error: BaseException | None = None
        self._thread = threading.Thread(target=self._worker, args=(renderer_threads,), name=f"camera-{vehicle_id}",
                                        daemon=True)
        self._thread.start()
        if not self._ready.wait(start_timeout_s):
            self._start_error = RendererUnavailable(f"the renderer did not start within {start_timeout_s} s")
        if self._start_error is not None:
            self._closed = True
            self._release_zenoh()
            raise self._start_error

    # --- called by the simulation at 400 Hz ---
    def on_step(self, t_s: float, state) -> None:
        """Cheap unless a frame is due at ``t_s``; then capture ``state.pos_ned_m``/``state.q_wxyz`` and hand
        the frame (stamp ``t_s``) to the worker."""
        if self._next_k < 0:  # first call: the first slot at or after the current time
            self._next_k = max(0, math.ceil(t_s * self.rate_hz - 1e-9))
        if t_s + 1e-9 < self._next_k * self.period_s or self._closed:
            return
        self._next_k = int((t_s + 1e-9) * self.rate_hz) + 1  # no bursts after a pause: skip missed slots
        pos = np.array(state.pos_ned_m, float)
        if self.world_frame is not None:
            pos = self.world_frame.position(pos)
        job = (float(t_s), self._seq, pos, np.array(state.q_wxyz, float))
        self._seq += 1
        if self.blocking:
            self._jobs.put(job)
            return
        try:
            self._jobs.put_nowait(job)
        except queue.Full:
            self.frames_dropped += 1

    def wait_idle(self, timeout_s: float = 5.0) -> bool:
        """Wait until every handed-over frame is published (tests, benchmarks)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._jobs.empty() and self._idle.is_set():
                return True
            time.sleep(0.002)
        return False

    # --- worker ---
    def _worker(self, threads: int | None) -> None:
        try:
            renderer = Renderer(self.world, self.camera, threads=threads)
        except BaseException as exc:  # reported to the constructor
            self._start_error = exc
            self._ready.set()
            return
        self._ready.set()
        try:
            while True:
                job = self._jobs.get()
                if job is None:
                    break
                self._idle.clear()
                try:
                    self._publish(renderer, *job)
                except Exception as exc:  # never kill the simulation: count and report
                    self.errors += 1
                    self.last_error = f"{type(exc).__name__}: {exc}"
                    if self.errors == 1 or self.errors % 100 == 0:  # persistent faults: no log flood
                        log.error("camera frame %d failed (%d so far): %s", job[1], self.errors, self.last_error)
                finally:
                    self._idle.set()
        finally:
            renderer.close()

    def _publish(self, renderer: Renderer, stamp: float, seq: int, pos: np.ndarray, q: np.ndarray) -> None:
        t0 = time.perf_counter()
        frame = renderer.render(pos, q, stamp, with_labels=self.publish_truth, with_depth=False)
        self.render_ms.append((time.perf_counter() - t0) * 1e3)
        payload = wire.encode_image(frame.rgb, self.encoding, self.jpeg_quality)
        header = TR.dumps(wire.image_header(stamp, seq, self.camera, self.encoding))
        self._pub_img.put(payload, attachment=header)
        if self._pub_truth is not None:
            msg = TR.truth_message(self.world, self.camera, self.vehicle_id, stamp, seq, pos, q, frame.labels,
                                   None if self.world_frame is None else self.world_frame.home_ned_m)
            self._pub_truth.put(TR.dumps(msg))
        self.frames_published += 1

    def _release_zenoh(self) -> None:
        for p in (self._pub_img, self._pub_truth):
            if p is not None:
                try:
                    p.undeclare()
                except Exception:
                    pass
        if self._own_session:
            try:
                self.session.close()
            except Exception:
                pass

    def close(self, timeout_s: float = 5.0) -> None:
        """Finish the frame in hand, stop the worker, release the renderer and the publishers."""
        if self._closed and not self._thread.is_alive():
            return
        self._closed = True
        try:
            self._jobs.put(None, timeout=timeout_s)
        except queue.Full:
            pass
        self._thread.join(timeout_s)
        self._release_zenoh()

    def __enter__(self) -> "CameraPublisher":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
