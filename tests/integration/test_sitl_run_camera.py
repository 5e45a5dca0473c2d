"""``python -m sitl run`` with its camera: a camera that cannot start stops the command before flight (exit 2,
a clear reason), and the --zenoh-* options put the frames where a subscriber on 127.0.0.1 receives them.

Every session uses explicit tcp/127.0.0.1 endpoints with multicast scouting off, so nothing leaves the machine.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sitl.camera import truth as TR
from sitl.zenoh_link import open_session

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sitl_run(tmp_path: Path, *extra: str, env: dict[str, str] | None = None) -> tuple[subprocess.Popen, Path]:
    log = tmp_path / "sitl.log"
    args = [sys.executable, "-m", "sitl", "run", "--world", "empty", "--speedup", "1",
            "--mavlink-out", f"udp:127.0.0.1:{free_port(socket.SOCK_DGRAM)}", "--no-zenoh-scouting", *extra]
    with open(log, "w") as fh:
        proc = subprocess.Popen(args, cwd=REPO, env=dict(os.environ, JSBSIM_DEBUG="0", **(env or {})),
                                stdout=fh, stderr=subprocess.STDOUT)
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
    proc, log = sitl_run(tmp_path, "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}",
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
    proc, log = sitl_run(tmp_path, "--zenoh-listen", "nonsense/127.0.0.1:1")
    rc = finish(proc, 60.0)
    text = log.read_text(errors="replace")
    assert rc == 2, f"exit code {rc}\n{text}"
    assert "camera cannot start" in text and "zenoh" in text.lower()


def test_frames_reach_a_subscriber_through_zenoh_listen(tmp_path):
    port = free_port()
    proc, log = sitl_run(tmp_path, "--zenoh-listen", f"tcp/127.0.0.1:{port}", "--vehicle-id", "uavz")
    headers: list[dict] = []
    lock = threading.Lock()

    def on_image(sample) -> None:
        with lock:
            headers.append(json.loads(sample.attachment.to_bytes()))

    session = sub = None
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60.0 and proc.poll() is None:
            if session is None and "camera publishing" in log.read_text(errors="replace"):
                session = open_session(connect=[f"tcp/127.0.0.1:{port}"], multicast_scouting=False)
                sub = session.declare_subscriber(TR.image_key("uavz"), on_image)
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
    assert len(headers) >= 3, text
    stamps = [h["stamp"] for h in headers[:3]]
    assert all(b - a == pytest.approx(0.08, abs=1e-6) for a, b in zip(stamps, stamps[1:]))  # 12.5 Hz, no gaps
    assert (headers[0]["width"], headers[0]["height"]) == (640, 480)
