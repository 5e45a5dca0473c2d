"""The harness's free loopback ports: bindable, and distinct while the earlier ones are held (real sockets on
127.0.0.1, so an integration test)."""

from __future__ import annotations

import socket

import pytest

from harness.ports import free_tcp_port, free_udp_port


@pytest.mark.parametrize(("free", "kind"), [(free_udp_port, socket.SOCK_DGRAM), (free_tcp_port, socket.SOCK_STREAM)])
def test_free_ports_are_bindable_and_distinct(free, kind) -> None:
    held: list[socket.socket] = []
    ports: list[int] = []
    try:
        for _ in range(20):
            p = free()
            assert 1024 <= p <= 65535
            s = socket.socket(socket.AF_INET, kind)
            held.append(s)
            s.bind(("127.0.0.1", p))  # bindable; kept bound, so a later answer must be another port
            ports.append(p)
        assert len(set(ports)) == 20
    finally:
        for s in held:
            s.close()
