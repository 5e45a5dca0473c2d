"""Shared fixtures: torch on one thread for the whole session; start the SITL as a subprocess on free loopback
ports, and always stop it."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# One OpenMP / BLAS thread in this process and in every process a test starts (they inherit the environment;
# torch and OpenBLAS read these at import). On a shared two-core machine two OpenMP threads per process thrash:
# the ActivePerceptionNet calibration took over 300 s instead of ~20 s, the training smoke test 240 s instead of 16.
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"


@pytest.fixture(scope="session", autouse=True)
def torch_one_thread() -> Iterator[None]:
    """Pin torch to one intra-op and one inter-op thread for the whole test session (see above)."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency; a bare environment still collects tests
        yield
        return
    torch.set_num_threads(1)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # already set, or parallel work already ran in this process
        pass
    assert torch.get_num_threads() == 1
    yield


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 nobody holds right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class SitlProcess:
    """A running ``python -m sitl run``; ``port`` is where it sends MAVLink (listen there with udpin)."""

    proc: subprocess.Popen
    port: int
    log_path: Path
    args: list[str] = field(default_factory=list)

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def stop(self, timeout_s: float = 5.0) -> float:
        """SIGTERM, wait; SIGKILL if it does not exit. Returns the seconds it took to exit."""
        t0 = time.monotonic()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return time.monotonic() - t0


def start_sitl(tmp_path: Path, *extra: str, speedup: float = 1.0, port: int | None = None,
               name: str = "sitl") -> SitlProcess:
    port = port or free_udp_port()
    args = [sys.executable, "-m", "sitl", "run", "--world", "empty", "--no-camera", "--speedup", str(speedup),
            "--mavlink-out", f"udp:127.0.0.1:{port}", *extra]
    env = dict(os.environ, JSBSIM_DEBUG="0", PYTHONUNBUFFERED="1")
    log_path = tmp_path / f"{name}.log"
    fh = open(log_path, "w")
    proc = subprocess.Popen(args, cwd=REPO, env=env, stdout=fh, stderr=subprocess.STDOUT)
    fh.close()
    return SitlProcess(proc, port, log_path, args)


def _sitl_factory(tmp: Path) -> Iterator:
    """Yield ``make(*args, speedup=X)`` that starts SITLs logging under ``tmp``; stop them all afterwards."""
    started: list[SitlProcess] = []

    def make(*extra: str, speedup: float = 1.0, name: str = "sitl") -> SitlProcess:
        s = start_sitl(tmp, *extra, speedup=speedup, name=f"{name}{len(started)}")
        started.append(s)
        return s

    yield make
    for s in started:
        s.stop()
        if s.proc.returncode not in (0, -signal.SIGTERM):
            print(f"--- {s.log_path.name} (rc {s.proc.returncode}) ---\n{s.log()[-4000:]}")


@pytest.fixture
def sitl_factory(tmp_path: Path) -> Iterator:
    """``sitl_factory(*args, speedup=X)`` starts a SITL; every one started is stopped at teardown."""
    yield from _sitl_factory(tmp_path)


@pytest.fixture(scope="module")
def module_sitl_factory(tmp_path_factory: pytest.TempPathFactory) -> Iterator:
    """As :func:`sitl_factory`, shared by the tests of one module."""
    yield from _sitl_factory(tmp_path_factory.mktemp("sitl"))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark tests by folder, so ``-m "not flight and not integration"`` is exactly ``tests/unit``: a test that
    opens sockets, starts processes or reads the wall clock lives in ``integration/`` (or ``flight/``) and gets
    that marker whether or not its module says so."""
    for item in items:
        parts = Path(str(item.fspath)).relative_to(REPO).parts
        if len(parts) > 1 and parts[0] == "tests" and parts[1] in ("integration", "flight"):
            item.add_marker(getattr(pytest.mark, parts[1]))
