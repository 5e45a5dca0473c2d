"""Camera frames (wire format: :mod:`configs.wire.camera`) and truth over Zenoh on 127.0.0.1.

Sessions use explicit tcp/127.0.0.1 endpoints with multicast scouting off, so nothing leaves the machine.
"""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

from configs.camera import load_camera
from configs.schemas import validate_message
from configs.wire import camera as wire
from configs.wire.zenoh_session import loopback_pair
from configs.world import load_world
from harness.ports import free_tcp_port, free_udp_port
from sitl.camera import truth as TR
from sitl.camera.publisher import CameraPublisher
from sitl.camera.renderer import Renderer
from sitl.dynamics.rotation import quat_from_euler

pytestmark = pytest.mark.integration


@dataclass
class FakeState:
    pos_ned_m: np.ndarray
    q_wxyz: np.ndarray


class Collector:
    """Subscribes to image and truth of one vehicle; thread-safe lists of what arrived."""

    def __init__(self, session, vid: str) -> None:
        self.images: list[tuple[dict, bytes]] = []
        self.truth: list[dict] = []
        self.lock = threading.Lock()
        self.subs = [session.declare_subscriber(wire.image_key(vid), self._img),
                     session.declare_subscriber(TR.truth_key(vid), self._truth)]

    def _img(self, s) -> None:
        hdr = json.loads(s.attachment.to_bytes()) if s.attachment is not None else None
        with self.lock:
            self.images.append((hdr, s.payload.to_bytes()))

    def _truth(self, s) -> None:
        with self.lock:
            self.truth.append(json.loads(s.payload.to_bytes()))

    def wait(self, n_images: int, n_truth: int, timeout_s: float = 10.0) -> None:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            with self.lock:
                if len(self.images) >= n_images and len(self.truth) >= n_truth:
                    return
            time.sleep(0.01)

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()


@pytest.fixture
def sessions():
    a, b = loopback_pair(free_tcp_port())
    time.sleep(0.3)  # let the two peers connect
    yield a, b
    a.close()
    b.close()


def _pose(t: float) -> FakeState:
    pos = np.array([0.5 * t, 0.2 * t, -15.0 - 2.0 * t])
    return FakeState(pos, quat_from_euler(0.02 * math.sin(t), 0.15, 0.1 * t))


@pytest.mark.parametrize("encoding", ["bgr8", "jpeg"])
def test_frames_at_rate_with_header_and_truth(sessions, encoding):
    a, b = sessions
    world, cam = load_world("paper"), load_camera("default")
    col = Collector(b, "uavt")
    time.sleep(0.2)
    pub = CameraPublisher(world, cam, "uavt", 12.5, session=a, encoding=encoding, blocking=True)
    dt = 1.0 / 400.0
    try:
        for k in range(1, 401):  # 1 s of simulator time at 400 Hz: frames due at 0.08 s multiples
            t = k * dt
            pub.on_step(t, _pose(t))
        assert pub.wait_idle(20.0)
        col.wait(12, 12)
        time.sleep(0.3)  # anything extra would arrive now
    finally:
        pub.close()
        col.close()
    assert pub.frames_dropped == 0 and pub.errors == 0
    assert len(col.images) == 12 and len(col.truth) == 12  # stamps 0.08 .. 0.96 (the first step is t = dt)
    stamps = []
    for i, (hdr, payload) in enumerate(sorted(col.images, key=lambda x: x[0]["seq"])):
        validate_message(hdr)
        assert hdr["seq"] == i and hdr["encoding"] == encoding
        assert (hdr["width"], hdr["height"]) == (640, 480)
        assert (hdr["fx"], hdr["fy"], hdr["cx"], hdr["cy"]) == pytest.approx((320.0, 320.0, 320.0, 240.0))
        img, parsed = wire.decode_frame(payload, hdr)
        assert img.shape == (480, 640, 3) and img.flags.c_contiguous and parsed["seq"] == i
        stamps.append(hdr["stamp"])
    stamps = np.array(stamps)
    assert np.allclose(stamps, 0.08 * np.arange(1, 13), atol=1e-9)  # on the physics grid, 80 ms apart
    truth = sorted(col.truth, key=lambda m: m["seq"])
    for m, s in zip(truth, stamps):
        validate_message(m)
        assert m["stamp"] == s
        want = _pose(s)
        assert np.allclose(m["vehicle"]["pos_ned_m"], want.pos_ned_m, atol=1e-12)
        assert np.allclose(m["vehicle"]["q_wxyz"], want.q_wxyz, atol=1e-12)
        tgt = {t["name"]: t for t in m["targets"]}
        assert tgt["wt1"]["height_m"] == pytest.approx(77.48) and tgt["et1"]["height_m"] == pytest.approx(31.88)
        rotor = tgt["wt1"]["rotor"]
        assert rotor["rotor_angle_rad"] == pytest.approx(world.turbines[0].rotor_angle_rad(s))
    # the image is the render (RGB) of the pose at the stamp: bit-exact for bgr8, close for JPEG
    hdr, payload = sorted(col.images, key=lambda x: x[0]["seq"])[5]
    with Renderer(world, cam) as r:
        ref = r.render(_pose(hdr["stamp"]).pos_ned_m, _pose(hdr["stamp"]).q_wxyz, hdr["stamp"]).rgb
    got = wire.decode_frame(payload, hdr)[0].astype(int)
    if encoding == "bgr8":
        assert np.array_equal(got, ref)
    else:
        assert np.abs(got - ref).mean() < 4.0
    # the truth of that frame says where the targets are in it
    lab = {t["name"]: t for t in truth[5]["targets"]}
    assert lab["wt1"]["visible"] and lab["wt1"]["label"]["pixels"] > 50


def test_non_blocking_publisher_drops_instead_of_stalling(sessions):
    """Frames due faster than the renderer can go are dropped and counted; on_step stays cheap."""
    a, _ = sessions
    pub = CameraPublisher(load_world("paper"), load_camera("default"), "uavd", 60.0, session=a, blocking=False)
    try:
        worst = 0.0
        for k in range(1, 241):  # 60 Hz due in simulator time, stepped with no wall pacing: far faster than renders
            t0 = time.perf_counter()
            pub.on_step(k / 400.0, _pose(k / 400.0))
            worst = max(worst, time.perf_counter() - t0)
        assert pub.wait_idle(10.0)
    finally:
        pub.close()
    assert pub.frames_dropped > 0 and pub.frames_published >= 1
    assert pub.frames_published + pub.frames_dropped == 36  # every due frame is accounted for
    assert worst < 0.05


def test_bad_publisher_settings_are_refused(sessions):
    a, _ = sessions
    world, cam = load_world("empty"), load_camera("default")
    with pytest.raises(ValueError, match="encoding"):
        CameraPublisher(world, cam, "uavx", 12.5, session=a, encoding="png")
    with pytest.raises(ValueError, match="rate_hz"):
        CameraPublisher(world, cam, "uavx", 0.0, session=a)


def test_frame_stamp_matches_mavlink_time_of_the_same_pose():
    """The SITL with its camera: a frame's stamp and the MAVLink ``time_boot_ms`` at which LOCAL_POSITION_NED
    reports the same pose agree to within half the 1 ms resolution of ``time_boot_ms`` (telemetry carries the
    estimate's own time; measured ~0.03 ms once the estimator has settled). The vehicle climbs after a MAVLink
    takeoff so that the pose changes with time; perfect sensors (zero_noise)."""
    from pymavlink import mavutil

    from configs.sensors import load_sensors
    from sitl.mavlink.link import LinkSpec
    from sitl.sim import Simulation

    mport = free_udp_port()
    mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{mport}", source_system=255, source_component=190)
    world = load_world("paper")
    sim = Simulation(world, sensors=load_sensors("zero_noise"), outs=[LinkSpec("127.0.0.1", mport)], seed=0,
                     mavlink_hz=400.0)
    a, b = loopback_pair(free_tcp_port())
    col = Collector(b, "uavs")
    pub = CameraPublisher(world, load_camera("default"), "uavs", None, session=a, blocking=True)
    sim.add_step_hook(pub.on_step)
    lpos: dict[int, tuple[float, float]] = {}
    armed = took_off = False
    t_wall = time.monotonic()
    try:
        while time.monotonic() - t_wall < 150.0 and sim.t_s < 16.0:
            sim.run_for(0.02)
            while (m := mav.recv_match(blocking=False)) is not None:
                ty = m.get_type()
                if ty == "LOCAL_POSITION_NED":
                    lpos[int(m.time_boot_ms)] = (m.z, m.vz)
                elif ty == "HEARTBEAT" and m.get_srcSystem() == 1:
                    armed = bool(m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if sim.t_s > 3.0 and not armed and int(round(sim.t_s * 50)) % 25 == 0:
                mav.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 32, 2500, 0, 0, 0,
                                          0, 0)  # LOCAL_POSITION_NED every physics step
                mav.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            if armed and not took_off:
                mav.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, math.nan, math.nan,
                                          math.nan, world.home.alt_amsl_m + 20.0)
                took_off = True
        assert pub.wait_idle(10.0)
        time.sleep(0.3)
    finally:
        pub.close()
        col.close()
        a.close()
        b.close()
        sim.close()
        mav.close()
    assert took_off, "the SITL did not arm"
    dt = sim.dt_s
    deltas = []
    with col.lock:
        truth = list(col.truth)
    for m in truth:
        stamp, z = m["stamp"], m["vehicle"]["pos_ned_m"][2]
        assert abs(stamp / dt - round(stamp / dt)) < 1e-6  # stamps lie on the physics grid
        ms = int(round(stamp * 1e3))
        near = [(k, lpos[k]) for k in range(ms - 20, ms + 21) if k in lpos]
        vz = np.array([v[1] for _, v in near])
        if len(near) < 10 or np.min(np.abs(vz)) < 1.0 or np.ptp(vz) > 0.04 * 1.0:
            continue  # hovering or accelerating (> 1 m/s^2 over the 40 ms window): time not observable from z
        ts = np.array([k for k, _ in near], float) * 1e-3
        zs = np.array([v[0] for _, v in near])
        # the MAVLink time at which the reported height equals the frame's height (monotonic climb: invert)
        order = np.argsort(zs)
        t_star = float(np.interp(z, zs[order], ts[order]))
        deltas.append(t_star - stamp)
    deltas = np.abs(np.array(deltas))
    assert len(deltas) >= 20, f"only {len(deltas)} frames during the climb"
    tol = 0.5e-3  # half the 1 ms resolution of time_boot_ms (a stamp a physics step late would be 2.5 ms off)
    assert np.median(deltas) <= tol, f"median |stamp - MAVLink time| = {np.median(deltas) * 1e3:.2f} ms"
    # the first frames of the climb carry the autopilot estimator's transient (mm of height error at 2 m/s
    # look like ms); once it has settled every frame agrees
    steady = deltas[len(deltas) // 2:]
    assert np.all(steady <= tol), f"steady-state offsets up to {steady.max() * 1e3:.2f} ms"


def test_publisher_without_egl_fails_before_flight(sessions, monkeypatch):
    from sitl.camera.renderer import RendererUnavailable

    a, _ = sessions
    monkeypatch.setenv("GLCONTEXT_LINUX_LIBEGL", "/nonexistent/libEGL.so.1")
    with pytest.raises(RendererUnavailable, match="libegl1 libgl1"):
        CameraPublisher(load_world("paper"), load_camera("default"), "uave", 12.5, session=a)


def test_bad_pose_counts_an_error_and_keeps_going(sessions):
    a, b = sessions
    col = Collector(b, "uavn")
    time.sleep(0.2)
    pub = CameraPublisher(load_world("paper"), load_camera("default"), "uavn", 12.5, session=a, blocking=True)
    try:
        pub.on_step(0.08, FakeState(np.array([0.0, math.nan, -10.0]), np.array([1.0, 0, 0, 0])))
        pub.on_step(0.16, _pose(0.16))
        assert pub.wait_idle(10.0)
        col.wait(1, 1)
    finally:
        pub.close()
        col.close()
    assert pub.errors == 1 and "finite" in pub.last_error
    assert pub.frames_published == 1 and [h["stamp"] for h, _ in col.images] == [0.16]
