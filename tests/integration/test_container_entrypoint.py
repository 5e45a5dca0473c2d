"""docker/entrypoint.sh without a container: a missing or malformed environment variable stops it with a message
naming the variable (exit 2) before anything starts; good ones become the command line it would run."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ENTRY = Path(__file__).resolve().parents[2] / "docker" / "entrypoint.sh"


def run(role: str, **env: str) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if not k.startswith("UAV_")}
    return subprocess.run(["bash", str(ENTRY), role], env={**base, **env}, capture_output=True, text=True, timeout=30)


@pytest.mark.parametrize("role,env,names", [
    ("sitl", {}, "UAV_MAVLINK_OUT is not set"),
    ("sitl", {"UAV_MAVLINK_OUT": "tcp:companion:14540"}, "UAV_MAVLINK_OUT=tcp:companion:14540: expected udp:HOST:PORT"),
    ("sitl", {"UAV_MAVLINK_OUT": "udp:localhost:14540", "UAV_AUTOPILOT": "inav"}, "UAV_AUTOPILOT=inav: expected px4 or ardupilot"),
    ("sitl", {"UAV_MAVLINK_OUT": "udp:localhost:14540", "UAV_SPEEDUP": "fast"}, "UAV_SPEEDUP=fast"),
    ("sitl", {"UAV_MAVLINK_OUT": "udp:no-such-host.invalid:14540", "UAV_RESOLVE_TIMEOUT_S": "1"},
     "cannot resolve no-such-host.invalid after 1 s"),
    ("sitl", {"UAV_MAVLINK_OUT": "udp:localhost:14540", "UAV_ZENOH_MODE": "router"}, "UAV_ZENOH_MODE=router"),
    ("companion", {"UAV_TAKEOFF": "high"}, "UAV_TAKEOFF=high: expected metres"),
    ("companion", {"UAV_FOXGLOVE_PORT": "web"}, "UAV_FOXGLOVE_PORT=web"),
    ("companion", {"UAV_SIGNING_KEY_FILE": "/nonexistent/key"}, "UAV_SIGNING_KEY_FILE=/nonexistent/key: not a readable file"),
    ("companion", {"UAV_ZENOH_SCOUTING": "maybe"}, "UAV_ZENOH_SCOUTING=maybe"),
    ("companion", {"UAV_VEHICLE_ID": "uav/1"}, "UAV_VEHICLE_ID=uav/1"),
    ("", {}, "no role"),
])
def test_bad_environment_is_named(role: str, env: dict, names: str) -> None:
    r = run(role, **env)
    assert r.returncode == 2 and names in r.stderr, (r.returncode, r.stderr)


def test_health_follows_the_role_of_the_main_process(tmp_path) -> None:
    role = tmp_path / "role"
    r = run("health", UAV_ROLE_FILE=str(role))
    assert r.returncode == 1 and "has not started" in r.stderr
    from harness.ports import free_tcp_port

    role.write_text("router\n")
    r = run("health", UAV_ROLE_FILE=str(role), UAV_ZENOH_LISTEN=f"tcp/0.0.0.0:{free_tcp_port()}")
    assert r.returncode == 1 and "ConnectionRefusedError" in r.stderr  # nothing listens on that port
