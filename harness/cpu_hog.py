"""A CPU hog for load tests: busy processes of the test's own, one per core, ended by their process ids.

    with CpuHog() as hog:      # every core busy until the block ends
        ...

Each process spins in pure Python (no allocation, no I/O) at the default priority, so it competes with the SITL
and the companion as any other program would; ``close()`` kills exactly the processes it started.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys

SPIN = "while True:\n    pass\n"


class CpuHog:
    def __init__(self, processes: int | None = None) -> None:
        self.n = int(processes if processes is not None else (os.cpu_count() or 1))
        if self.n < 1:
            raise ValueError(f"processes must be >= 1, got {self.n}")
        self.procs: list[subprocess.Popen] = []

    def start(self) -> CpuHog:
        for _ in range(self.n):
            self.procs.append(subprocess.Popen([sys.executable, "-c", SPIN], stdin=subprocess.DEVNULL,
                                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        return self

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self.procs]

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)
        for p in self.procs:
            p.wait(timeout=5.0)
        self.procs = []

    def __enter__(self) -> CpuHog:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
