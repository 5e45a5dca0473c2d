"""A Zenoh router for a fleet that outgrows one machine: every process connects to it by endpoint (scouting off),
and it routes between them, across machines.

    python -m configs.wire.zenoh_router [--listen tcp/0.0.0.0:7447] [--connect tcp/OTHER:7447]

It is ``eclipse-zenoh`` opening a session in router mode (``zenohd`` where installed does the same); ``--connect``
joins another router (one per site, routers meshed). Runs until SIGINT/SIGTERM; exit 2 when it cannot listen.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from configs.wire.zenoh_session import ZenohUnavailable, open_session


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m configs.wire.zenoh_router", description=__doc__.splitlines()[0])
    ap.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                    help="endpoint to listen on (repeatable; default tcp/0.0.0.0:7447)")
    ap.add_argument("--connect", action="append", default=[], metavar="ENDPOINT", help="another router (repeatable)")
    a = ap.parse_args(argv)
    listen = a.listen or ["tcp/0.0.0.0:7447"]
    try:
        session = open_session("router", connect=a.connect, listen=listen, multicast_scouting=False)
    except ZenohUnavailable as exc:
        print(f"zenoh_router: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"zenoh_router: routing on {', '.join(listen)}" + (f", joined {', '.join(a.connect)}" if a.connect else ""),
          flush=True)
    while not stop.wait(1.0):
        pass
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
