"""``CaptureCamera`` and ``load_calibration`` (companion/io/camera_source.py) on real files: an OpenCV calibration
YAML written with ``cv2.FileStorage`` and a short MJPG/AVI video of a known, distorted dot pattern.

The video's frames are drawn in the *distorted* image: each dot of a grid chosen in the undistorted image (the
pixels of ``cv2.getOptimalNewCameraMatrix(K, D, (w, h), 0)``) is drawn where the calibration's model
(``cv2.projectPoints`` with K, D) puts its ray. ``CaptureCamera`` undistorts every frame, so the dots must come back
on the grid. Each frame also carries its index as 5 white squares (bits) and one pure red dot (the channel order).

A capture thread reads the file; no sockets, no network.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np
import pytest

from companion.estimation.camera_model import PinholeCamera
from companion.io.camera_source import CameraError, CaptureCamera, load_calibration
from companion.perception.frame import CameraFrame

W, H = 640, 480
K = np.array([[300.0, 0.0, 322.0], [0.0, 310.0, 238.0], [0.0, 0.0, 1.0]])
D = np.array([[-0.2, 0.05, 0.0, 0.0, 0.0]])
NEW_K = cv2.getOptimalNewCameraMatrix(K, D, (W, H), 0.0)[0]
N_FRAMES = 20
# the undistorted image: a 9 x 7 grid of white dots, every one >= 60 px from the border; between its rows 240 and
# 300 the 5 bit squares of the frame index (u = 96 .. 352) and the red dot (u = 480), each midway between columns
GRID = np.array([(64.0 * i, 60.0 * j) for j in range(1, 8) for i in range(1, 10)])
BITS = np.array([(96.0 + 64.0 * k, 270.0) for k in range(5)])
RED = np.array([480.0, 270.0])
DOT_R, RED_R, BIT_HALF = 5.0, 8.0, 6.0
WIN = 14  # half-size of the centroid window: > a dot's radius after undistortion, < half the 60 px grid spacing


def distort(uv_und: np.ndarray) -> np.ndarray:
    """Undistorted pixels (of NEW_K) -> where the camera (K, D) images the same rays."""
    uv = np.asarray(uv_und, dtype=float).reshape(-1, 2)
    rays = (np.linalg.inv(NEW_K) @ np.c_[uv, np.ones(len(uv))].T).T
    out, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, D)
    return out.reshape(-1, 2)


def _fixed(pts: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(pts) * 16.0).astype(np.int32)  # 4 fractional bits: cv2's shift=4


def make_frame(index: int) -> np.ndarray:
    """Frame ``index`` of the video, BGR, as the distorted camera sees it."""
    img = np.zeros((H, W, 3), np.uint8)
    for u, v in distort(GRID):
        cv2.circle(img, tuple(_fixed((u, v))), int(DOT_R * 16), (255, 255, 255), -1, cv2.LINE_AA, 4)
    (ru, rv), = distort(RED)
    cv2.circle(img, tuple(_fixed((ru, rv))), int(RED_R * 16), (0, 0, 255), -1, cv2.LINE_AA, 4)  # BGR: pure red
    for k, (u, v) in enumerate(BITS):
        if index >> k & 1:
            corners = np.array([(u - BIT_HALF, v - BIT_HALF), (u + BIT_HALF, v - BIT_HALF),
                                (u + BIT_HALF, v + BIT_HALF), (u - BIT_HALF, v + BIT_HALF)])
            cv2.fillConvexPoly(img, _fixed(distort(corners)), (255, 255, 255), cv2.LINE_AA, 4)
    return img


def frame_index(rgb: np.ndarray) -> int:
    gray = rgb.mean(axis=2)
    return sum(1 << k for k, (u, v) in enumerate(BITS)
               if gray[int(v) - 2:int(v) + 3, int(u) - 2:int(u) + 3].mean() > 128)


def centroid(gray: np.ndarray, u: float, v: float) -> tuple[float, float]:
    """Intensity-weighted centroid of the blob in the window around (u, v); the dark level (JPEG noise) removed."""
    u0, v0 = int(round(u)) - WIN, int(round(v)) - WIN
    win = np.clip(gray[v0:v0 + 2 * WIN + 1, u0:u0 + 2 * WIN + 1].astype(float) - 40.0, 0.0, None)
    vs, us = np.mgrid[0:win.shape[0], 0:win.shape[1]]
    m = win.sum()
    assert m > 0, f"no dot near ({u:.1f}, {v:.1f})"
    return u0 + float((us * win).sum() / m), v0 + float((vs * win).sum() / m)


def write_calibration(path, K=K, D=D, size=(W, H)) -> None:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    if K is not None:
        fs.write("camera_matrix", np.asarray(K, dtype=float))
    if D is not None:
        fs.write("distortion_coefficients", np.asarray(D, dtype=float))
    if size is not None:
        fs.write("image_width", int(size[0]))
        fs.write("image_height", int(size[1]))
    fs.release()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("capture")
    calib = d / "calib.yaml"
    write_calibration(calib)
    video = d / "dots.avi"
    wr = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (W, H))
    assert wr.isOpened(), "this OpenCV build cannot write MJPG/AVI"
    for i in range(N_FRAMES):
        wr.write(make_frame(i))
    wr.release()
    return calib, video


@pytest.fixture
def paced(monkeypatch):
    """``cv2.VideoCapture`` that delivers a frame every PERIOD s, as a live camera does (a file is read as fast as
    the decoder goes: 20 frames in ~10 ms, all but the last few dropped)."""
    real = cv2.VideoCapture

    class Paced:
        PERIOD = 0.04

        def __init__(self, src):
            self._cap = real(src)

        def isOpened(self):
            return self._cap.isOpened()

        def read(self):
            time.sleep(self.PERIOD)
            return self._cap.read()

        def get(self, prop):
            return 0.0  # no frame rate: the source's own pacing is the wrapper's sleep

        def release(self):
            self._cap.release()

    monkeypatch.setattr(cv2, "VideoCapture", Paced)
    return Paced


# ---------------------------------------------------------------------------------------------- calibration
def test_calibration_round_trips_through_filestorage(tmp_path):
    p = tmp_path / "calib.yaml"
    write_calibration(p)
    k, d, size = load_calibration(p)
    np.testing.assert_array_equal(k, K)
    assert k.dtype == float and k.shape == (3, 3)
    np.testing.assert_array_equal(d, [-0.2, 0.05, 0.0, 0.0, 0.0])
    assert d.shape == (5,)
    assert size == (640, 480)


def test_calibration_without_distortion_or_size(tmp_path):
    p = tmp_path / "k_only.yaml"
    write_calibration(p, D=None, size=None)
    k, d, size = load_calibration(p)
    np.testing.assert_array_equal(k, K)
    np.testing.assert_array_equal(d, np.zeros(5))
    assert size is None


def _garbage(p):
    p.write_bytes(bytes(range(256)) * 8)


def _text(p):
    p.write_text("hello: [1, 2\nthis is not: an OpenCV storage\n")


def _empty(p):
    p.write_bytes(b"")


def _ragged_matrix(p):  # rows x cols = 9 but 2 numbers: cv2.error when read
    p.write_text("%YAML:1.0\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [1., 2.]\n")


@pytest.mark.parametrize("make, words", [
    (None, ["no such calibration file"]),
    (_garbage, ["OpenCV calibration file"]),
    (_text, ["OpenCV calibration file"]),
    (_empty, ["OpenCV calibration file"]),
    (_ragged_matrix, ["OpenCV calibration file"]),
    (lambda p: write_calibration(p, K=None), ["camera_matrix", "3x3"]),
    (lambda p: write_calibration(p, K=np.hstack([K, np.zeros((3, 1))])), ["camera_matrix", "3x3"]),
    (lambda p: write_calibration(p, K=K * [[-1, 1, 1], [1, 1, 1], [1, 1, 1]]), ["camera_matrix", "positive focal"]),
    (lambda p: write_calibration(p, K=K * [[1, 1, 1], [1, 0, 1], [1, 1, 1]]), ["camera_matrix", "positive focal"]),
    (lambda p: write_calibration(p, K=K * [[1, 1, 1], [1, 1, math.inf], [1, 1, 1]]), ["camera_matrix", "finite"]),
    (lambda p: write_calibration(p, D=[[-0.2, math.nan, 0, 0, 0]]), ["distortion_coefficients", "finite"]),
    (lambda p: write_calibration(p, D=[[-0.2, 0.05, 0.0]]), ["distortion_coefficients", "4, 5, 8, 12 or 14"]),
    (lambda p: write_calibration(p, size=(640, 0)), ["image_width and image_height", "positive"]),
], ids=["missing", "garbage", "not-yaml", "empty", "ragged-matrix", "no-camera-matrix", "K-3x4", "negative-fx",
        "zero-fy", "inf-cy", "nan-distortion", "3-distortion", "zero-height"])
def test_bad_calibration_raises_camera_error_naming_the_problem(tmp_path, make, words):
    p = tmp_path / "calib.yaml"
    if make is not None:
        make(p)
    with pytest.raises(CameraError) as info:
        load_calibration(p)
    msg = str(info.value)
    assert str(p) in msg
    for w in words:
        assert w in msg, msg


# ---------------------------------------------------------------------------------------------- capture
def _check_frame(f: CameraFrame, t_lo: float, t_hi: float) -> int:
    """The frame's type, pixels, intrinsics and stamp; returns the frame index its bits carry."""
    assert isinstance(f, CameraFrame)
    assert f.rgb.shape == (H, W, 3) and f.rgb.dtype == np.uint8
    assert isinstance(f.camera, PinholeCamera)
    assert (f.camera.width, f.camera.height) == (W, H)
    np.testing.assert_allclose([f.camera.fx, f.camera.fy, f.camera.cx, f.camera.cy],
                               [NEW_K[0, 0], NEW_K[1, 1], NEW_K[0, 2], NEW_K[1, 2]], rtol=0, atol=1e-9)
    # stamp = to_autopilot_s(capture time) = 100 + a monotonic time between the two readings around it
    assert t_lo + 100.0 <= f.stamp_s <= t_hi + 100.0
    # channel order: the BGR (0, 0, 255) dot is R high, G and B low in the RGB image
    u, v = int(RED[0]), int(RED[1])
    r, g, b = f.rgb[v - 1:v + 2, u - 1:u + 2].reshape(-1, 3).mean(axis=0)
    assert r > 180 and g < 70 and b < 70, (r, g, b)
    # geometry: every dot back where NEW_K projects its undistorted ray (GRID is in NEW_K's pixels)
    gray = f.rgb.mean(axis=2)
    err = np.array([np.hypot(*(np.array(centroid(gray, u, v)) - (u, v))) for u, v in GRID])
    assert err.max() < 1.5, f"worst dot {err.max():.2f} px off at {GRID[err.argmax()]}"
    return frame_index(f.rgb)


def test_the_pattern_is_distorted_in_the_file(files):
    """The check of the undistortion is not vacuous: in the raw frames the outer dots are far from the grid."""
    raw = distort(GRID)
    assert np.all((raw > 5) & (raw < [W - 5, H - 5]))  # every dot drawn inside the distorted image
    assert np.hypot(*(raw - GRID).T).max() > 15.0
    cap = cv2.VideoCapture(str(files[1]))
    try:
        ok, bgr = cap.read()
    finally:
        cap.release()
    assert ok and frame_index(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)) == 0
    gray = bgr.mean(axis=2)
    err = np.array([np.hypot(*(np.array(centroid(gray, u, v)) - (u, v))) for u, v in raw])
    assert err.max() < 1.0  # the file holds the drawn (distorted) pattern, JPEG and all


def test_capture_of_a_file_frames_stamps_geometry_end_and_close(files):
    calib, video = files
    t0 = time.monotonic()
    cam = CaptureCamera(str(video), calib, to_autopilot_s=lambda t: 100.0 + t)
    try:
        frames, indices = [], []
        # the file holds N_FRAMES frames and each frame handed out takes at least one of them: N_FRAMES + 1 tries
        # is enough to reach the end; 5 s is >100x what reading 20 frames takes, even on a loaded machine
        t_end = time.monotonic() + 5.0
        while len(frames) <= N_FRAMES and time.monotonic() < t_end:
            f = cam.next_frame(0.5)
            t_got = time.monotonic()
            if f is None:
                break
            indices.append(_check_frame(f, t0, t_got))
            frames.append(f)
        assert frames, "no frame from the file"
        # the thread reads a file as fast as it decodes, so most frames are replaced before they are taken; the
        # last one is never replaced: it always comes out
        assert indices[-1] == N_FRAMES - 1
        assert all(a < b for a, b in zip(indices, indices[1:]))
        assert [f.seq for f in frames] == list(range(1, len(frames) + 1))
        stamps = [f.stamp_s for f in frames]
        assert all(a < b for a, b in zip(stamps, stamps[1:]))
        # the end of the file: no more frames, after the wait asked for and not much longer
        t = time.monotonic()
        assert cam.next_frame(0.2) is None
        assert 0.15 <= time.monotonic() - t < 1.5
        # every failed read after the end counts as bad, one per 0.05 s retry: 2 within 2 s, 40x the retry period
        t_end = time.monotonic() + 2.0
        while cam.counters[2] < 2 and time.monotonic() < t_end:
            time.sleep(0.02)
        received, dropped, bad = cam.counters
        assert received == N_FRAMES
        assert dropped == N_FRAMES - len(frames)
        assert bad >= 2
        assert cam.last_error == "capture returned no frame"
    finally:
        t = time.monotonic()
        cam.close()
        closed_s = time.monotonic() - t
    assert not cam._thread.is_alive()
    assert closed_s < 1.0  # the thread waits 0.05 s between failed reads; close joins it with a 2 s bound


def test_capture_at_camera_rate_hands_out_frames_in_order(files, paced):
    calib, video = files
    t0 = time.monotonic()
    cam = CaptureCamera(str(video), calib, to_autopilot_s=lambda t: 100.0 + t)
    try:
        frames, indices = [], []
        # 20 frames at 0.04 s each take 0.8 s; the loop stops at the first 0.5 s without a frame (the end), after
        # N_FRAMES + 1 frames at most, or after 5 s (6x the video's length)
        t_end = time.monotonic() + 5.0
        while len(frames) <= N_FRAMES and time.monotonic() < t_end:
            f = cam.next_frame(0.5)
            if f is None:
                break
            frames.append(f)
        t_hi = time.monotonic()
        indices = [_check_frame(f, t0, t_hi) for f in frames]
        received, dropped, _ = cam.counters
    finally:
        cam.close()
    assert not cam._thread.is_alive()
    assert received == N_FRAMES and dropped == N_FRAMES - len(frames)
    # a consumer that keeps up with a 25 Hz camera gets nearly every frame (a loaded machine may miss a few)
    assert len(frames) >= N_FRAMES // 2, (len(frames), indices)
    assert indices[-1] == N_FRAMES - 1
    assert all(a < b for a, b in zip(indices, indices[1:]))
    assert [f.seq for f in frames] == list(range(1, len(frames) + 1))
    # the stamps are the capture times mapped by to_autopilot_s: consecutive reads are >= one period apart
    for (fa, ia), (fb, ib) in zip(zip(frames, indices), zip(frames[1:], indices[1:])):
        assert fb.stamp_s - fa.stamp_s >= paced.PERIOD * (ib - ia) - 1e-3


def test_calibration_at_twice_the_resolution_is_scaled(files, tmp_path):
    """Calibrated at 1280 x 960 (K doubled), the 640 x 480 video is undistorted with K scaled back: the same
    intrinsics and the same dots as the calibration made at 640 x 480."""
    calib2 = tmp_path / "calib_1280.yaml"
    write_calibration(calib2, K=K * [[2, 1, 2], [1, 2, 2], [1, 1, 1]], size=(2 * W, 2 * H))
    t0 = time.monotonic()
    cam = CaptureCamera(str(files[1]), calib2, to_autopilot_s=lambda t: 100.0 + t)
    try:
        f = cam.next_frame(2.0)  # the first frame arrives within ms; 2 s bounds a loaded machine
        assert f is not None
        _check_frame(f, t0, time.monotonic())
    finally:
        cam.close()


def test_no_clock_yet_gives_no_frames_but_consumes_them(files):
    calib, video = files
    cam = CaptureCamera(str(video), calib, to_autopilot_s=lambda t: math.nan)
    try:
        results = []
        # at most N_FRAMES + 1 takes (each consumes a frame) or 5 s, as in the test above
        t_end = time.monotonic() + 5.0
        while len(results) <= N_FRAMES and time.monotonic() < t_end:
            t = time.monotonic()
            f = cam.next_frame(0.3)
            results.append(f)
            if time.monotonic() - t >= 0.25:  # waited the whole timeout: the file has ended
                break
        assert all(f is None for f in results)
        assert cam.counters[0] == N_FRAMES
    finally:
        cam.close()


def test_source_that_does_not_open_raises_camera_error(files, tmp_path):
    calib, _ = files
    with pytest.raises(CameraError, match="does not open"):
        CaptureCamera(str(tmp_path / "no_such_video.avi"), calib, to_autopilot_s=lambda t: 100.0 + t)
    with pytest.raises(CameraError, match="no such calibration file"):  # the calibration is checked first
        CaptureCamera(str(files[1]), tmp_path / "no_such_calib.yaml", to_autopilot_s=lambda t: 100.0 + t)
