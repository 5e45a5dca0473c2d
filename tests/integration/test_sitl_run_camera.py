"""``python -m sitl run`` with its camera: a camera that cannot start stops the command before flight (exit 2,
a clear reason), and the --zenoh-* options put the frames where a subscriber on 127.0.0.1 receives them.

Every session uses explicit tcp/127.0.0.1 endpoints with multicast scouting off, so nothing leaves the machine.
"""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from configs.wire import camera as wire
from configs.wire.zenoh_session import open_session
from harness.ports import free_tcp_port, free_udp_port
from harness.sitl_process import start_sitl

pytestmark = pytest.mark.integration


def sitl_run(tmp_path: Path, *extra: str, listen: str | None = None, vehicle_id: str = "uav1",
             env: dict[str, str] | None = None) -> tuple[subprocess.Popen, Path]:
    """The SITL with its camera (world ``empty``, real time, no Zenoh scouting), output in ``tmp_path/sitl.log``."""
    log = tmp_path / "sitl.log"
    proc = start_sitl(free_udp_port(), "empty", extra=list(extra), log_path=log, camera=True, vehicle_id=vehicle_id,
                      zenoh_listen=listen, env=env)
    return proc, log


def finish(proc: subprocess.Popen, timeout_s: float) -> int | None:
    """The exit code if the process ends within ``timeout_s``; otherwise kill it and return None."""
    try:
        return proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)
        return None


def test_no_egl_exits_2_before_flight(tmp_path):
    proc, log = sitl_run(tmp_path, listen=f"tcp/127.0.0.1:{free_tcp_port()}",
                         env={"GLCONTEXT_LINUX_LIBEGL": "/nonexistent/libEGL.so.1"})
    rc = finish(proc, 60.0)
    text = log.read_text(errors="replace")
    assert rc == 2, f"exit code {rc}\n{text}"
    assert "camera cannot start" in text and "libegl1 libgl1" in text and "--no-camera" in text
    assert "world empty" not in text  # never reached the flight loop (its start-up line)


def test_bad_camera_config_exits_2_naming_the_key(tmp_path):
    bad = tmp_path / "cam.yaml"
    bad.write_text("width: 640\nheight: 480\nhfov_deg: 200.0\n")
    proc, log = sitl_run(tmp_path, "--camera", str(bad))
    rc = finish(proc, 60.0)
    text = log.read_text(errors="replace")
    assert rc == 2, f"exit code {rc}\n{text}"
    assert "camera cannot start" in text and "hfov_deg" in text and "cam.yaml" in text


def test_bad_zenoh_endpoint_exits_2(tmp_path):
    proc, log = sitl_run(tmp_path, listen="nonsense/127.0.0.1:1")
    rc = finish(proc, 60.0)
    text = log.read_text(errors="replace")
    assert rc == 2, f"exit code {rc}\n{text}"
    assert "camera cannot start" in text and "zenoh" in text.lower()


def test_frames_reach_a_subscriber_through_zenoh_listen(tmp_path):
    port = free_tcp_port()
    proc, log = sitl_run(tmp_path, listen=f"tcp/127.0.0.1:{port}", vehicle_id="uavz")
    headers: list[dict] = []
    faults: list[str] = []
    lock = threading.Lock()

    def on_image(sample) -> None:
        try:  # the companion's path: validate the header, decode the frame
            _, header = wire.decode_frame(sample.payload, sample.attachment)
        except ValueError as exc:  # raised in a Zenoh callback it would only be logged: report it to the test
            with lock:
                faults.append(str(exc))
            return
        with lock:
            headers.append(header)

    session = sub = None
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60.0 and proc.poll() is None:
            if session is None and "camera publishing" in log.read_text(errors="replace"):
                session = open_session(connect=[f"tcp/127.0.0.1:{port}"], multicast_scouting=False)
                sub = session.declare_subscriber(wire.image_key("uavz"), on_image)
            with lock:
                if len(headers) >= 3:
                    break
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        rc = finish(proc, 10.0)
    finally:
        if sub is not None:
            sub.undeclare()
        if session is not None:
            session.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    text = log.read_text(errors="replace")
    assert rc == 0, f"exit code {rc}\n{text}"
    assert not faults, faults
    assert len(headers) >= 3, text
    stamps = [h["stamp"] for h in headers[:3]]
    assert all(b - a == pytest.approx(0.08, abs=1e-6) for a, b in zip(stamps, stamps[1:]))  # 12.5 Hz, no gaps
    assert (headers[0]["width"], headers[0]["height"]) == (640, 480)
