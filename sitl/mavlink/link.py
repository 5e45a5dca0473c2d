"""One MAVLink 2 link over UDP: a bound socket, a fixed remote plus the peers it has heard from, per-peer parsers.

PX4 SITL style: the autopilot sends to a configured remote (14540 API link, 14550 ground station) and answers
whoever talks to it. Malformed datagrams are dropped (robust parsing, CRC, optional signature check), never raised.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

PROFILES = ("onboard", "normal")
#: MAVLink signing epoch: 2015-01-01 00:00:00 UTC, timestamps in 10 us units
SIGNING_EPOCH_S = 1420070400


@dataclass(frozen=True)
class LinkSpec:
    """Where a link sends: ``host:port``, and its stream profile (``onboard`` or ``normal``)."""

    host: str
    port: int
    profile: str = "onboard"

    def __str__(self) -> str:
        return f"udp:{self.host}:{self.port} ({self.profile})"


def parse_link_url(url: str) -> LinkSpec:
    """``udp:HOST:PORT[:PROFILE]`` (also ``udpout:``) -> :class:`LinkSpec`; port 14550 defaults to ``normal``."""
    parts = url.split(":")
    if len(parts) not in (3, 4) or parts[0] not in ("udp", "udpout"):
        raise ValueError(f"--mavlink-out {url!r}: expected udp:HOST:PORT[:onboard|normal]")
    host = parts[1] or "127.0.0.1"
    try:
        port = int(parts[2])
    except ValueError:
        raise ValueError(f"--mavlink-out {url!r}: port {parts[2]!r} is not a number") from None
    if not 1 <= port <= 65535:
        raise ValueError(f"--mavlink-out {url!r}: port must be 1..65535")
    profile = parts[3] if len(parts) == 4 else ("normal" if port == 14550 else "onboard")
    if profile not in PROFILES:
        raise ValueError(f"--mavlink-out {url!r}: profile must be one of {PROFILES}")
    return LinkSpec(host, port, profile)


class _Sink:
    """File-like object pymavlink's encoder writes packed frames into."""

    def __init__(self, link: "UdpLink") -> None:
        self._link = link

    def write(self, buf: bytes) -> None:
        self._link.send_bytes(buf)


class UdpLink:
    """A UDP MAVLink link. ``recv()`` returns decoded messages with the address they came from."""

    def __init__(self, spec: LinkSpec, sysid: int, compid: int, link_id: int = 0,
                 signing_key: bytes | None = None, accept_unsigned: bool = True,
                 bind_host: str | None = None, max_peers: int = 8) -> None:
        self.spec = spec
        self.profile = spec.profile
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if bind_host is None:
            bind_host = "127.0.0.1" if spec.host.startswith("127.") or spec.host == "localhost" else "0.0.0.0"
        self.sock.bind((bind_host, 0))
        self.sock.setblocking(False)
        self.local_port = self.sock.getsockname()[1]
        self.remote = (socket.gethostbyname(spec.host), spec.port)
        self.peers: list[tuple[str, int]] = [self.remote]
        self.max_peers = max_peers
        self._key = signing_key
        self._accept_unsigned = accept_unsigned
        self.mav = mavlink.MAVLink(_Sink(self), srcSystem=sysid, srcComponent=compid)
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id & 0xFF
            self.mav.signing.timestamp = int((time.time() - SIGNING_EPOCH_S) * 1e5)
        self._parsers: dict[tuple[str, int], mavlink.MAVLink] = {}
        self.rx_bad = 0
        self.rx_rejected = 0
        self.tx_errors = 0
        self.on_new_peer: Callable[[tuple[str, int]], None] | None = None

    # --- sending ------------------------------------------------------------------------------------------
    def send(self, msg: mavlink.MAVLink_message) -> None:
        try:
            self.mav.send(msg)
        except Exception:  # an encoding error must not take the autopilot down
            self.tx_errors += 1

    def send_bytes(self, buf: bytes) -> None:
        for addr in self.peers:
            try:
                self.sock.sendto(buf, addr)
            except OSError:  # nobody listening (ICMP unreachable), buffer full: UDP drops it
                self.tx_errors += 1

    # --- receiving ----------------------------------------------------------------------------------------
    def _parser(self, addr: tuple[str, int]) -> mavlink.MAVLink:
        p = self._parsers.get(addr)
        if p is None:
            p = mavlink.MAVLink(None, srcSystem=self.mav.srcSystem, srcComponent=self.mav.srcComponent)
            p.robust_parsing = True
            if self._key is not None:
                p.signing.secret_key = self._key
                state = {"bad": 0}

                def allow_unsigned(mav: mavlink.MAVLink, msg_id: int) -> bool:
                    # called for unsigned frames and for frames whose signature failed: only the former pass
                    bad = mav.signing.badsig_count != state["bad"]
                    state["bad"] = mav.signing.badsig_count
                    return self._accept_unsigned and not bad or msg_id == mavlink.MAVLINK_MSG_ID_RADIO_STATUS

                p.signing.allow_unsigned_callback = allow_unsigned
            if len(self._parsers) > 4 * self.max_peers:  # garbage from many addresses must not grow memory
                self._parsers.pop(next(iter(self._parsers)))
            self._parsers[addr] = p
        return p

    def _learn(self, addr: tuple[str, int]) -> None:
        """A peer that sent a valid frame gets our traffic too (pymavlink ``udpin`` style)."""
        if addr in self.peers:
            return
        if len(self.peers) >= self.max_peers:
            self.peers.pop(1)
        self.peers.append(addr)
        if self.on_new_peer is not None:
            self.on_new_peer(addr)

    def recv(self, max_datagrams: int = 256) -> list[tuple[mavlink.MAVLink_message, tuple[str, int]]]:
        out: list[tuple[mavlink.MAVLink_message, tuple[str, int]]] = []
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ICMP port unreachable reported on a later recv
                continue
            parser = self._parser(addr)
            try:
                msgs = parser.parse_buffer(data) or []
            except Exception:
                self.rx_bad += 1
                parser.buf = bytearray()
                parser.buf_index = 0
                continue
            for m in msgs:
                t = m.get_type()
                if t == "BAD_DATA":
                    self.rx_bad += 1
                    if "signature" in str(getattr(m, "reason", "")).lower():
                        self.rx_rejected += 1
                    continue
                if t == "UNKNOWN" or m.get_srcSystem() == 0:
                    continue
                self._learn(addr)
                out.append((m, addr))
        return out

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
