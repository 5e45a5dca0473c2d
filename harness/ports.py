"""Free loopback ports: bind 127.0.0.1:0, let the kernel choose, release the socket and return the number.

The port is free when returned, not reserved: another process may take it before the caller binds it, which on
one machine running tests is rare enough (and the caller then fails loudly at bind).
"""

from __future__ import annotations

import socket


def _free_port(kind: socket.SocketKind) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 nobody holds right now (MAVLink links)."""
    return _free_port(socket.SOCK_DGRAM)


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 nobody holds right now (Zenoh ``tcp/127.0.0.1:PORT`` endpoints)."""
    return _free_port(socket.SOCK_STREAM)
