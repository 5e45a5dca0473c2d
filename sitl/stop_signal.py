"""SIGINT / SIGTERM for ``python -m sitl run``: a lock-free stop flag, installed before anything heavy is imported.

Two ways a stop could hang or be lost:

- ``threading.Event.set()`` in the handler: it takes the condition lock that ``Event.wait()`` holds for a few
  bytecodes as it returns; a signal handled in that window (Python runs handlers in the main thread, between
  bytecodes) blocks for ever on a lock its own thread holds.
- A signal during the imports, before the run command had installed its handler, had the disposition the process
  inherited: in the foreground SIGINT raised KeyboardInterrupt inside an import (exit 1, a traceback); in a
  shell's background job SIGINT is inherited as ignored, so the stop was lost and the SITL ran on.

So ``sitl/__main__.py`` installs :func:`install` first. While nothing has been opened yet (imports, configs:
:attr:`SignalStop.starting`) the handler ends the process at once with exit code 0, as there is nothing to close
and the imports alone take a second of CPU; from then on it only sets :data:`STOP` (lock-free) and the run loop
stops within one 50 ms slice.
"""

from __future__ import annotations

import logging
import os
import signal
import time


class SignalStop:
    """A stop flag that a signal handler may set: plain attributes, no lock. ``wait`` sleeps in slices of at most
    50 ms, so a stop takes effect within one slice. ``signum``: the first signal received (0 = none)."""

    def __init__(self) -> None:
        self._flag = False
        self.signum = 0
        self.starting = True  # nothing opened yet: a signal may end the process at once

    def set(self) -> None:
        self._flag = True

    def is_set(self) -> bool:
        return self._flag

    def wait(self, timeout_s: float) -> bool:
        end = time.monotonic() + max(0.0, timeout_s)
        while not self._flag:
            left = end - time.monotonic()
            if left <= 0.0:
                break
            time.sleep(min(left, 0.05))
        return self._flag


STOP = SignalStop()
_log = logging.getLogger("sitl")


def _handler(signum: int, _frame: object) -> None:
    STOP.set()  # first, and lock-free
    if not STOP.signum:
        STOP.signum = signum
    if STOP.starting:  # no socket, camera or session open yet: nothing to close
        os.write(2, f"sitl: signal {signum} during start-up: stopping\n".encode())
        os._exit(0)
    _log.info("signal %d: stopping", signum)


def install() -> SignalStop:
    """Route SIGINT and SIGTERM to :data:`STOP` (idempotent); returns it."""
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    return STOP
