"""Camera sources of the companion: the SITL's frames on Zenoh, or anything OpenCV's ``VideoCapture`` opens.

Both keep only the newest frame (a frame that arrives before the last one was taken is counted in ``dropped``) and
hand out :class:`~companion.perception.frame.CameraFrame` values decoded once, in RGB.

- :class:`ZenohCamera`: ``uav/{id}/camera/image``; the wire format (payload + JSON header attachment) is decoded by
  ``configs.wire.camera.decode_frame``, the module the SITL encodes with; intrinsics come from the header, the stamp
  is the autopilot's clock of the exposure.
- :class:`CaptureCamera`: a device index, ``/dev/videoN``, an RTSP/UDP URL or a file; intrinsics and distortion
  from an OpenCV calibration YAML (``camera_matrix``, ``distortion_coefficients``, as ``cv2.FileStorage`` writes it);
  the image is undistorted once per frame (``cv2.remap`` with maps made at start) so every point downstream is
  undistorted. Such a camera has no autopilot stamp: the receive time is mapped onto the autopilot's clock by the
  offset ``clock(wall) -> autopilot`` the runtime supplies.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from companion.estimation.camera_model import PinholeCamera
from companion.perception.frame import CameraFrame
from configs.wire.camera import decode_frame, image_key


CLOCK_RESTART_S = 5.0  # a frame stamped this much before the last one: the sender's clock restarted


class CameraError(ValueError):
    """A camera source that cannot be used (bad calibration file, device that does not open)."""


class _Newest:
    """The newest raw frame, with counters; one writer (the source) and one reader (perception)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._item = None
        self.received = 0
        self.dropped = 0
        self.bad = 0
        self.last_error = ""

    def put(self, item) -> None:
        with self._cond:
            if self._item is not None:
                self.dropped += 1
            self._item = item
            self.received += 1
            self._cond.notify()

    def take(self, timeout_s: float):
        with self._cond:
            if self._item is None:
                self._cond.wait(timeout_s)
            item, self._item = self._item, None
            return item


class _Source:
    """What every source reports: frames received, dropped (a newer one came first) and bad, the last error."""

    _newest: _Newest

    @property
    def counters(self) -> tuple[int, int, int]:
        n = self._newest
        return n.received, n.dropped, n.bad

    @property
    def last_error(self) -> str:
        return self._newest.last_error


class ZenohCamera(_Source):
    """Frames from the SITL (or any publisher of the same wire format) on ``uav/{vehicle_id}/camera/image``."""

    def __init__(self, session, vehicle_id: str) -> None:
        self._newest = _Newest()
        self._last_stamp_s = -math.inf  # of the last frame handed out
        self.key = image_key(vehicle_id)
        self._sub = session.declare_subscriber(self.key, self._on_sample)

    def _on_sample(self, sample) -> None:
        att = sample.attachment
        self._newest.put((bytes(sample.payload.to_bytes()), att.to_bytes() if att is not None else None))

    def next_frame(self, timeout_s: float) -> CameraFrame | None:
        """The newest frame (waiting up to ``timeout_s``), None without one; a corrupted frame, and one whose stamp
        is not after the last frame's (repeated, or out of order on the network), counts in ``bad`` and gives None
        (its reason in :attr:`last_error`)."""
        item = self._newest.take(timeout_s)
        if item is None:
            return None
        payload, att = item
        try:
            rgb, hdr = decode_frame(payload, att)
            stamp = float(hdr["stamp"])
            # not after the last: repeated or out of order; more than CLOCK_RESTART_S before it: the sender's
            # clock restarted (a rebooted autopilot or SITL), taken as the new start
            if self._last_stamp_s - CLOCK_RESTART_S <= stamp <= self._last_stamp_s:
                raise ValueError(f"frame {hdr['seq']} stamped {stamp:.3f} s, not after the last frame's "
                                 f"{self._last_stamp_s:.3f} s (repeated or out of order)")
        except Exception as exc:  # ValueError names the fault; anything else is a decoder's bug: bad all the same
            self._newest.bad += 1
            self._newest.last_error = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
            return None
        self._last_stamp_s = stamp
        cam = PinholeCamera(float(hdr["fx"]), float(hdr["fy"]), float(hdr["cx"]), float(hdr["cy"]),
                            int(hdr["width"]), int(hdr["height"]))
        return CameraFrame(rgb, stamp, int(hdr["seq"]), cam)

    def close(self) -> None:
        try:
            self._sub.undeclare()
        except Exception:  # the session may already be closed
            pass


def load_calibration(path: str | Path) -> tuple[np.ndarray, np.ndarray, tuple[int, int] | None]:
    """``(K 3x3, distortion (N,), (width, height) or None)`` from an OpenCV calibration YAML; CameraError else."""
    p = Path(path)
    if not p.is_file():
        raise CameraError(f"{p}: no such calibration file")
    # open() rather than the constructor: OpenCV 5's binding turns a constructor's parse error into a SystemError
    fs = cv2.FileStorage()
    try:
        if not fs.open(str(p), cv2.FILE_STORAGE_READ) or not fs.isOpened():
            raise CameraError(f"{p}: cannot be read as an OpenCV calibration file")
        K = fs.getNode("camera_matrix").mat()
        D = fs.getNode("distortion_coefficients").mat()
        w, h = fs.getNode("image_width"), fs.getNode("image_height")
        if w.empty() or h.empty():
            size = None
        elif not all(n.isInt() or n.isReal() for n in (w, h)) or not (0 < w.real() <= 1e5 and 0 < h.real() <= 1e5):
            raise CameraError(f"{p}: image_width and image_height must be positive numbers of pixels")
        else:
            size = (int(w.real()), int(h.real()))
    except cv2.error as exc:  # not YAML/XML/JSON, or a matrix whose data does not match its rows x cols
        raise CameraError(f"{p}: not a readable OpenCV calibration file ({' '.join(str(exc).split())})") from None
    finally:
        fs.release()
    if K is None or K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise CameraError(f"{p}: camera_matrix must be a finite 3x3 matrix with positive focal lengths")
    if D is None:
        D = np.zeros(5)
    D = np.asarray(D, dtype=float).reshape(-1)
    if D.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(D)):
        raise CameraError(f"{p}: distortion_coefficients must hold 4, 5, 8, 12 or 14 finite numbers")
    return np.asarray(K, dtype=float), D, size


class CaptureCamera(_Source):
    """Frames from ``cv2.VideoCapture(source)`` read in a thread; undistorted with the calibration."""

    def __init__(self, source: str | int, calibration: str | Path, to_autopilot_s: Callable[[float], float]) -> None:
        self.K, self.D, self.size = load_calibration(calibration)
        src: str | int = int(source) if isinstance(source, str) and source.isdigit() else source
        self.cap = cv2.VideoCapture(src)
        if not self.cap.isOpened():
            raise CameraError(f"camera {source!r} does not open")
        self._to_ap = to_autopilot_s
        # a file plays at its own frame rate, as the camera that recorded it did (read as fast as it decodes, all
        # but the newest frames would be dropped); devices and streams deliver at their own pace
        fps = float(self.cap.get(cv2.CAP_PROP_FPS) or 0.0) if isinstance(src, str) and Path(src).is_file() else 0.0
        self._period_s = 1.0 / fps if 0.0 < fps <= 240.0 else 0.0
        self._newest = _Newest()
        self._maps: tuple[np.ndarray, np.ndarray] | None = None
        self.camera: PinholeCamera | None = None
        self._seq = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="camera-capture", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        t_next = time.monotonic()
        while not self._stop.is_set():
            if self._period_s > 0.0:
                t_next += self._period_s
                if self._stop.wait(max(0.0, t_next - time.monotonic())):
                    break
            ok, bgr = self.cap.read()
            t = time.monotonic()
            if not ok or bgr is None:
                self._newest.bad += 1
                self._newest.last_error = "capture returned no frame"
                if self._stop.wait(0.05):
                    break
                continue
            self._newest.put((bgr, t))

    def _setup(self, w: int, h: int) -> None:
        K = self.K
        if self.size is not None and self.size != (w, h):  # calibrated at another resolution: scale K
            sx, sy = w / self.size[0], h / self.size[1]
            K = K * np.array([[sx, 1, sx], [1, sy, sy], [1, 1, 1]])
        newK, _ = cv2.getOptimalNewCameraMatrix(K, self.D, (w, h), 0.0)
        self._maps = cv2.initUndistortRectifyMap(K, self.D, None, newK, (w, h), cv2.CV_16SC2)
        self.camera = PinholeCamera(float(newK[0, 0]), float(newK[1, 1]), float(newK[0, 2]), float(newK[1, 2]), w, h)

    def next_frame(self, timeout_s: float) -> CameraFrame | None:
        item = self._newest.take(timeout_s)
        if item is None:
            return None
        bgr, t_wall = item
        if bgr.ndim != 3 or bgr.shape[2] != 3 or bgr.dtype != np.uint8:
            self._newest.bad += 1
            self._newest.last_error = f"unexpected frame of shape {bgr.shape} {bgr.dtype}"
            return None
        h, w = bgr.shape[:2]
        if self.camera is None or (self.camera.width, self.camera.height) != (w, h):
            self._setup(w, h)
        und = cv2.remap(bgr, self._maps[0], self._maps[1], cv2.INTER_LINEAR)
        stamp = self._to_ap(t_wall)
        self._seq += 1
        if not math.isfinite(stamp):
            return None  # no telemetry yet: no clock to stamp it with
        return CameraFrame(cv2.cvtColor(und, cv2.COLOR_BGR2RGB), stamp, self._seq, self.camera)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.cap.release()
