"""The SITL as a subprocess: ``python -m sitl run`` on loopback, its command line, its stop, a bridge connection.

:func:`sitl_command` builds the command line (pure, unit-tested); :func:`start_sitl` starts it in its own process
group (a Ctrl-C in the caller's terminal does not reach it; :func:`stop_process` always stops it), with MAVLink sent
to ``udp:127.0.0.1:PORT``. Without the camera it passes ``--no-camera``; with it, the Zenoh session of the camera
gets the given endpoints and, unless asked, no multicast scouting, so that a test never reaches other hosts.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mavlink_bridge import Vehicle

REPO = Path(__file__).resolve().parents[1]

Endpoints = str | Sequence[str] | None  # one Zenoh endpoint such as "tcp/127.0.0.1:7447", several, or none


def _endpoints(eps: Endpoints) -> list[str]:
    if eps is None:
        return []
    return [eps] if isinstance(eps, str) else list(eps)


def sitl_command(port: int, world: str | Path, autopilot: str = "px4", speedup: float = 1.0,
                 extra: Sequence[str] | None = None, *, camera: bool = False, vehicle_id: str = "uav1",
                 zenoh_listen: Endpoints = None, zenoh_connect: Endpoints = None,
                 zenoh_scouting: bool = False) -> list[str]:
    """The argv of ``python -m sitl run`` (this interpreter) for :func:`start_sitl`.

    ``port``: UDP port on 127.0.0.1 the SITL sends MAVLink to; ``world``: a name under ``configs/worlds/`` or a
    path; ``speedup``: simulated s per wall s. ``extra`` comes last, so its options win over these (argparse keeps
    the last value of a repeated option, and appends to ``--mavlink-out``). ``vehicle_id`` and the ``zenoh_*``
    arguments only concern the camera's Zenoh session: given with ``camera=False`` they are refused.
    """
    cmd = [sys.executable, "-m", "sitl", "run", "--world", str(world),
           "--mavlink-out", f"udp:127.0.0.1:{int(port)}", "--speedup", str(speedup), "--autopilot", autopilot]
    listen, connect = _endpoints(zenoh_listen), _endpoints(zenoh_connect)
    if camera:
        cmd += ["--vehicle-id", vehicle_id]
        for ep in listen:
            cmd += ["--zenoh-listen", ep]
        for ep in connect:
            cmd += ["--zenoh-connect", ep]
        if not zenoh_scouting:
            cmd.append("--no-zenoh-scouting")
    else:
        if listen or connect or zenoh_scouting:
            raise ValueError("zenoh_listen / zenoh_connect / zenoh_scouting need camera=True (the SITL opens Zenoh "
                             "only for its camera)")
        cmd.append("--no-camera")
    return cmd + list(extra or [])


def start_sitl(port: int, world: str | Path, autopilot: str = "px4", speedup: float = 1.0,
               extra: Sequence[str] | None = None, log_path: str | Path | None = None, *, camera: bool = False,
               vehicle_id: str = "uav1", zenoh_listen: Endpoints = None, zenoh_connect: Endpoints = None,
               zenoh_scouting: bool = False, env: Mapping[str, str] | None = None) -> subprocess.Popen:
    """Start ``python -m sitl run`` (command: :func:`sitl_command`) in the repository, in its own process group.

    stdout and stderr go to ``log_path`` (truncated) or nowhere; ``env`` adds to this process's environment
    (JSBSim's console chatter off, Python unbuffered so a log read while it runs is complete). ``proc.args`` is
    the command line.
    """
    cmd = sitl_command(port, world, autopilot, speedup, extra, camera=camera, vehicle_id=vehicle_id,
                       zenoh_listen=zenoh_listen, zenoh_connect=zenoh_connect, zenoh_scouting=zenoh_scouting)
    full_env = {**os.environ, "JSBSIM_DEBUG": "0", "PYTHONUNBUFFERED": "1", **(env or {})}
    if log_path is None:
        return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, env=full_env,
                                start_new_session=True)
    with open(log_path, "wb") as out:  # the child holds its own copy of the descriptor
        return subprocess.Popen(cmd, cwd=REPO, stdout=out, stderr=subprocess.STDOUT, env=full_env,
                                start_new_session=True)


def stop_process(proc: subprocess.Popen, timeout_s: float = 6.0) -> int:
    """SIGTERM (the SITL exits within 2 s, the companion within 5 s), then SIGKILL after ``timeout_s``; returns the
    exit code. A process group frozen with SIGSTOP is resumed first."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGCONT)  # a process frozen with SIGSTOP (link-loss tests) cannot exit
        except (ProcessLookupError, PermissionError):
            pass  # not a process-group leader, or already gone
        proc.terminate()
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)
    return int(proc.returncode if proc.returncode is not None else -1)


def connect_to_sitl(proc: subprocess.Popen, overrides: dict[str, Any], timeout_s: float) -> Vehicle:
    """Connect a :class:`~mavlink_bridge.Vehicle` (config ``overrides``) to a starting SITL within ``timeout_s``;
    fails at once (LinkError) if the SITL process exits."""
    from mavlink_bridge import LinkError, Vehicle

    deadline = time.monotonic() + timeout_s
    while True:
        v = Vehicle(**overrides)
        try:
            return v.connect(timeout_s=2.0)
        except LinkError:
            v.close()
            if proc.poll() is not None:
                raise LinkError(f"the SITL exited with {proc.returncode} before its first heartbeat") from None
            if time.monotonic() > deadline:
                raise


@dataclass
class SitlProcess:
    """A started SITL as the test fixtures hand it out; ``port`` is where it sends MAVLink (listen there with
    ``udpin``)."""

    proc: subprocess.Popen
    port: int
    log_path: Path
    args: list[str] = field(default_factory=list)

    def log(self) -> str:
        """Its output so far ("" if the log cannot be read)."""
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def stop(self, timeout_s: float = 5.0) -> float:
        """:func:`stop_process`; returns the seconds it took to exit."""
        t0 = time.monotonic()
        stop_process(self.proc, timeout_s)
        return time.monotonic() - t0
