"""Shared fixtures: torch on one thread for the whole session; start the SITL as a subprocess on free loopback
ports (launcher: :mod:`harness.sitl_process`), and always stop it."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

from harness.ports import free_udp_port
from harness.sitl_process import REPO, SitlProcess, start_sitl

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


def _sitl_factory(tmp: Path) -> Iterator:
    """Yield ``make(*args, speedup=X)`` that starts SITLs (world ``empty``, no camera, MAVLink to a free UDP port,
    ``args`` appended) logging under ``tmp``; stop them all afterwards."""
    started: list[SitlProcess] = []

    def make(*extra: str, speedup: float = 1.0, name: str = "sitl") -> SitlProcess:
        port = free_udp_port()
        log_path = tmp / f"{name}{len(started)}.log"
        proc = start_sitl(port, "empty", speedup=speedup, extra=list(extra), log_path=log_path)
        s = SitlProcess(proc, port, log_path, list(proc.args))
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
