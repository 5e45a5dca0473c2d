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


def test_measurement_errors_against_a_known_truth() -> None:
    """The demo's per-measurement scoring: a sighting 20 m from a 30 m top, taken from 34 m with the top 64 px
    below the centre row, is exact; one whose row is 1.5 px high and whose altitude reads 0.1 m low scores so."""
    import math

    import numpy as np

    from harness.mission_demo import Listener, measurement_errors

    lst = Listener.__new__(Listener)  # no Zenoh session: fill what the scoring reads
    import threading

    lst._lock = threading.Lock()
    pitch = math.radians(0.2)
    q = [math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0]
    lst.truth = [(10.0, np.array([-20.0, 0.0, -34.0]), np.array([1.0, 0, 0, 0])),
                 (20.0, np.array([-20.0, 0.0, -42.0]), np.array([1.0, 0, 0, 0]))]
    lst._truth_stamps = [10.0, 20.0]
    lst.telemetry = [{"stamp": 10.0, "q_wxyz": q}, {"stamp": 20.0, "q_wxyz": [1.0, 0, 0, 0]}]
    rep = {"measurements": [{"step": "refine", "height_m": 30.1, "depth_m": 20.2, "used": True, "sightings": [
        {"stamp": 10.0, "alt_m": 34.0, "row_px": -64.0}, {"stamp": 20.0, "alt_m": 41.9, "row_px": -192.0 + 1.5}]}]}
    (m,) = measurement_errors(rep, np.array([0.0, 0.0, -30.0]), lst, 320.0)
    assert m["height_error_m"] == pytest.approx(0.1) and m["depth_error_m"] == pytest.approx(0.2)
    a, b = m["sightings"]
    assert a["row_error_px"] == pytest.approx(0.0, abs=1e-9) and a["alt_error_m"] == pytest.approx(0.0, abs=1e-9)
    assert a["pitch_error_deg"] == pytest.approx(0.2) and b["pitch_error_deg"] == pytest.approx(0.0, abs=1e-9)
    assert b["row_error_px"] == pytest.approx(1.5) and b["alt_error_m"] == pytest.approx(-0.1)
    assert a["depth_true_m"] == pytest.approx(20.0)


def test_ekf_approach_errors_against_a_known_truth() -> None:
    """The EKF's longitudinal error at each approach's first and last initialised estimate: a level camera 60 m
    and then 20 m short of a top due north, the estimate 1.5 m long and then 0.2 m short."""
    import threading

    import numpy as np

    from harness.mission_demo import Listener, ekf_approach_errors

    lst = Listener.__new__(Listener)
    lst._lock = threading.Lock()
    level = np.array([1.0, 0.0, 0.0, 0.0])
    lst.truth = [(t, np.array([n, 0.0, -30.0]), level) for t, n in ((10.0, 0.0), (30.0, 40.0), (50.0, 50.0))]
    lst._truth_stamps = [10.0, 30.0, 50.0]

    def est(t: float, step: str, x: float | None, init: bool = True) -> dict:
        return {"stamp": t, "step": step, "ekf": {"initialised": init, "x_c_m": None if x is None else [x, 0.0, 0.0]}}

    lst.estimates = [est(9.0, "approach", 99.0, init=False), est(10.0, "approach", 61.5), est(20.0, "approach", None),
                     est(30.0, "approach", 19.8), est(50.0, "climb", 5.0)]
    got = ekf_approach_errors(lst, np.array([60.0, 0.0, -30.0]))
    assert set(got) == {"approach"}  # no final approach in this flight, the climb is not an approach
    a = got["approach"]
    assert a["start"] == pytest.approx(1.5) and a["start_true_m"] == pytest.approx(60.0)
    assert a["end"] == pytest.approx(-0.2) and a["end_true_m"] == pytest.approx(20.0)


def test_companion_command_parses_with_the_companions_own_parser() -> None:
    """The demo's and the fleet's companion command line: every option exists in ``python -m companion run``."""
    from companion.cli import _add_run
    from harness.mission_demo import DemoOptions, companion_command

    cmd = companion_command(14600, DemoOptions(record="/tmp/rec", config="default", signing_key_hex="ab" * 32),
                            ["tcp/127.0.0.1:7447"], "uav2", zenoh_mode="client")
    assert cmd[:4] == [sys.executable, "-m", "companion", "run"]
    p = argparse.ArgumentParser()
    _add_run(p)
    a = p.parse_args(cmd[4:])
    assert (a.mavlink, a.vehicle_id, a.zenoh_mode, a.zenoh_connect) == ("udpin:127.0.0.1:14600", "uav2", "client",
                                                                        ["tcp/127.0.0.1:7447"])
    assert a.no_zenoh_scouting and a.takeoff == 5.0 and a.record == "/tmp/rec" and a.signing_key == "ab" * 32
    assert companion_command(1, DemoOptions(handover=True), []).count("--takeoff") == 0  # a pilot takes off


def test_fleet_vehicle_parse() -> None:
    from harness.fleet import FleetVehicle

    assert FleetVehicle.parse("uav2:2:0,200:ardupilot") == FleetVehicle("uav2", 2, "0,200", "ardupilot")
    assert FleetVehicle.parse("uav3:3:10,-5,90") == FleetVehicle("uav3", 3, "10,-5,90", "px4")
    for bad, why in (("uav1:1", "expected"), ("uav1:x:0,0", "integer"), ("uav1:1:0,0:inav", "px4 or ardupilot")):
        with pytest.raises(ValueError, match=why):
            FleetVehicle.parse(bad)
