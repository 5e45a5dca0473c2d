"""``listen`` over a real Zenoh loopback pair on 127.0.0.1 (scouting off, nothing leaves the machine)."""

from __future__ import annotations

import io
import socket
import threading
import time

import pytest

from companion.io.listen import format_line, listen
from configs.wire import companion as C
from configs.wire.zenoh_session import loopback_pair
from tests.unit.test_wire_companion import example

pytestmark = pytest.mark.integration


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_listen_prints_the_good_messages_and_skips_garbage() -> None:
    a, b = loopback_pair(free_tcp_port())
    try:
        msgs = [example(name, vehicle_id="uav5", stamp=1.0 + i)
                for i, name in enumerate(("status", "detection", "estimate", "event"))]
        payloads = [C.encode(msgs[0]), C.encode(msgs[1]), b"\xffnot json at all", C.encode(msgs[2]),
                    C.encode(msgs[3])]
        keys = [C.key("uav5", "status"), C.key("uav5", "detection"), C.key("uav5", "estimate"),
                C.key("uav5", "estimate"), C.key("uav5", "event")]

        def publish() -> None:
            time.sleep(0.5)  # the subscriber is declared at once; give discovery this long before publishing
            for k, p in zip(keys, payloads):
                b.put(k, p)

        out, err = io.StringIO(), io.StringIO()
        pub = threading.Thread(target=publish, daemon=True)
        pub.start()
        # Bounded: 4 good lines end it; the 5 s cap only matters if messages are lost (then the test fails).
        n = listen(a, "uav5", json_out=False, out=out, err=err, duration_s=5.0, max_messages=4)
        pub.join(timeout=5.0)
        assert n == 4
        assert out.getvalue().splitlines() == [format_line(m) for m in msgs]
        assert "warning:" in err.getvalue() and "not UTF-8 JSON" in err.getvalue()
    finally:
        b.close()
        a.close()
