"""Open a Zenoh session for the SITL and the companion (keys and payloads: README "Zenoh keys").

Default: peer mode with multicast scouting, as Zenoh's own default, so a companion on the same network finds
the simulator without configuration. ``connect`` / ``listen`` take endpoints such as ``tcp/127.0.0.1:7447``
(a router, or a peer); tests pass explicit 127.0.0.1 endpoints with ``multicast_scouting=False`` so they never
touch other hosts.
"""

from __future__ import annotations

import json
from collections.abc import Sequence


class ZenohUnavailable(RuntimeError):
    """The Zenoh session could not be opened (bad endpoint, port in use, ...)."""


def make_config(mode: str = "peer", connect: Sequence[str] | None = None, listen: Sequence[str] | None = None,
                multicast_scouting: bool = True):
    """A ``zenoh.Config`` for the given mode, endpoints and scouting."""
    import zenoh

    if mode not in ("peer", "client", "router"):
        raise ValueError(f"zenoh mode must be 'peer', 'client' or 'router', got {mode!r}")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast_scouting)))
    if not multicast_scouting and mode != "router":
        # peers that know each other only by endpoint stay that way; a router keeps gossip (its peers need it)
        conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


def open_session(mode: str = "peer", connect: Sequence[str] | None = None, listen: Sequence[str] | None = None,
                 multicast_scouting: bool = True):
    """Open and return a ``zenoh.Session``; :class:`ZenohUnavailable` with the reason if it cannot."""
    import zenoh

    conf = make_config(mode, connect, listen, multicast_scouting)
    try:
        return zenoh.open(conf)
    except Exception as exc:
        raise ZenohUnavailable(f"cannot open a zenoh session (mode={mode}, connect={list(connect or [])}, "
                               f"listen={list(listen or [])}): {exc}") from exc


def loopback_pair(port: int):
    """Two sessions joined over ``tcp/127.0.0.1:port`` without scouting (for tests): ``(listener, connector)``."""
    ep = f"tcp/127.0.0.1:{port}"
    a = open_session(listen=[ep], multicast_scouting=False)
    try:
        b = open_session(connect=[ep], multicast_scouting=False)
    except Exception:
        a.close()
        raise
    return a, b
