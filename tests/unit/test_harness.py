"""The test harness: the SITL command line :func:`harness.sitl_process.start_sitl` runs
(built and checked against the real ``python -m sitl run`` parser without starting a process)."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from harness import sitl_process as sp


def _parse(cmd: list[str]) -> argparse.Namespace:
    """``cmd`` through the option parser of ``python -m sitl run`` itself: every option must exist there."""
    from sitl.run import add_arguments

    assert cmd[:4] == [sys.executable, "-m", "sitl", "run"]
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(cmd[4:])


def test_command_without_camera() -> None:
    cmd = sp.sitl_command(14600, "empty")
    assert cmd == [sys.executable, "-m", "sitl", "run", "--world", "empty", "--mavlink-out",
                   "udp:127.0.0.1:14600", "--speedup", "1.0", "--autopilot", "px4", "--no-camera"]
    a = _parse(cmd)
    assert a.no_camera and a.world == "empty" and a.mavlink_out == ["udp:127.0.0.1:14600"] and a.speedup == 1.0
    assert a.autopilot == "px4" and a.zenoh_listen == [] and a.zenoh_connect == [] and not a.no_zenoh_scouting


def test_command_with_camera_and_zenoh_endpoints() -> None:
    cmd = sp.sitl_command(14601, "configs/worlds/paper.yaml", "ardupilot", 4.0, ["--seed", "3"], camera=True,
                          vehicle_id="uavz", zenoh_listen="tcp/127.0.0.1:7447",
                          zenoh_connect=["tcp/127.0.0.1:7448", "tcp/127.0.0.1:7449"])
    assert "--no-camera" not in cmd
    assert cmd[-2:] == ["--seed", "3"]  # extra last: its options win
    a = _parse(cmd)
    assert not a.no_camera and a.vehicle_id == "uavz" and a.autopilot == "ardupilot" and a.speedup == 4.0
    assert a.world == "configs/worlds/paper.yaml" and a.seed == 3
    assert a.zenoh_listen == ["tcp/127.0.0.1:7447"]
    assert a.zenoh_connect == ["tcp/127.0.0.1:7448", "tcp/127.0.0.1:7449"]
    assert a.no_zenoh_scouting  # tests never scout other hosts unless asked
    assert not _parse(sp.sitl_command(1, "empty", camera=True, zenoh_scouting=True)).no_zenoh_scouting


def test_extra_overrides_and_zenoh_without_camera_is_refused() -> None:
    a = _parse(sp.sitl_command(14602, "empty", extra=["--autopilot", "ardupilot", "--mavlink-out",
                                                      "udp:127.0.0.1:14603:normal"]))
    assert a.autopilot == "ardupilot" and a.mavlink_out == ["udp:127.0.0.1:14602", "udp:127.0.0.1:14603:normal"]
    with pytest.raises(ValueError, match="camera=True"):
        sp.sitl_command(14602, "empty", zenoh_listen="tcp/127.0.0.1:7447")


def test_start_sitl_runs_that_command(monkeypatch, tmp_path) -> None:
    seen: dict = {}

    class FakePopen:
        def __init__(self, args, **kw) -> None:
            seen.update(kw, args=args)
            self.args = args

    monkeypatch.setattr(subprocess, "Popen", FakePopen)
    log = tmp_path / "sitl.log"
    proc = sp.start_sitl(14604, "empty", speedup=2.0, log_path=log, camera=True, vehicle_id="uavq",
                         zenoh_listen="tcp/127.0.0.1:7450", env={"GLCONTEXT_LINUX_LIBEGL": "/x"})
    assert proc.args == seen["args"] == sp.sitl_command(14604, "empty", speedup=2.0, camera=True,
                                                         vehicle_id="uavq", zenoh_listen="tcp/127.0.0.1:7450")
    assert seen["cwd"] == sp.REPO and (sp.REPO / "sitl" / "__main__.py").is_file()
    assert seen["start_new_session"] and seen["stderr"] == subprocess.STDOUT
    assert seen["env"]["JSBSIM_DEBUG"] == "0" and seen["env"]["GLCONTEXT_LINUX_LIBEGL"] == "/x"
    assert log.is_file()
    sp.start_sitl(14605, "empty")
    assert seen["stdout"] == subprocess.DEVNULL and "--no-camera" in seen["args"]
