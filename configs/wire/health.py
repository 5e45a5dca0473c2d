"""A health probe for the containers' HEALTHCHECKs: exit 0 when a message arrives on a Zenoh key within a timeout
(and, with ``--expect FIELD=VALUE``, a JSON payload's field has that value); exit 1 saying why otherwise.

    python -m configs.wire.health KEY [--connect ENDPOINT ...] [--no-scouting] [--timeout 5] [--expect health.link=true]

The SITL is healthy when its camera frames come (``uav/{id}/camera/image``); the companion when its status comes
and says the autopilot link is up (``uav/{id}/companion/status``, ``health.link=true``).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
from typing import Any

from configs.wire.zenoh_session import ZenohUnavailable, open_session


def field(msg: Any, path: str) -> Any:
    """``msg["a"]["b"]`` for ``path`` ``"a.b"``; KeyError if it is not there."""
    for k in path.split("."):
        if not isinstance(msg, dict) or k not in msg:
            raise KeyError(path)
        msg = msg[k]
    return msg


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m configs.wire.health", description=__doc__.splitlines()[0])
    ap.add_argument("key")
    ap.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    ap.add_argument("--no-scouting", action="store_true")
    ap.add_argument("--mode", choices=["peer", "client"], default="peer")
    ap.add_argument("--timeout", type=float, default=5.0)
    ap.add_argument("--expect", default=None, metavar="FIELD=VALUE", help="a JSON field's value, e.g. health.link=true")
    a = ap.parse_args(argv)
    want = None
    if a.expect:
        name, sep, raw = a.expect.partition("=")
        if not sep:
            print(f"health: --expect {a.expect!r}: expected FIELD=VALUE", file=sys.stderr)
            return 2
        want = (name, json.loads(raw) if raw in ("true", "false", "null") or raw[:1].isdigit() else raw)
    got = threading.Event()
    last: list[str] = []

    def on_sample(sample) -> None:
        if want is None:
            got.set()
            return
        try:
            v = field(json.loads(sample.payload.to_bytes()), want[0])
        except (ValueError, KeyError):
            last[:] = [f"{a.key}: no field {want[0]}"]
            return
        if v == want[1]:
            got.set()
        else:
            last[:] = [f"{a.key}: {want[0]} is {v!r}, not {want[1]!r}"]

    try:
        session = open_session(a.mode, connect=a.connect or None, multicast_scouting=not a.no_scouting)
    except ZenohUnavailable as exc:
        print(f"health: {exc}", file=sys.stderr)
        return 1
    try:
        sub = session.declare_subscriber(a.key, on_sample)
        ok = got.wait(a.timeout)
        sub.undeclare()
    finally:
        session.close()
    if ok:
        print(f"health: {a.key} ok")
        return 0
    print(f"health: {last[0] if last else f'nothing on {a.key} within {a.timeout:g} s'}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
