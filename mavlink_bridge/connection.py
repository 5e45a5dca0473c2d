"""One MAVLink 2 link: pymavlink URL forms, a reader thread, serialised sends, signing and .tlog recording.

URL forms (pymavlink's): ``udpin:HOST:PORT`` (listen), ``udpout:HOST:PORT`` (send to), ``tcp:HOST:PORT`` (client),
``tcpin:HOST:PORT`` (listen), a serial device ``/dev/ttyACM0`` (baud from the argument, or ``/dev/ttyACM0,57600``,
or ``serial:/dev/ttyACM0:57600``). MAVSDK spellings (``udpin://0.0.0.0:14540``) are accepted too.
"""

from __future__ import annotations

import logging
import os
import re
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ["MAVLINK20"] = "1"  # must precede the import of mavutil: selects dialects.v20
from pymavlink import mavutil  # noqa: E402

if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # mavutil was imported earlier without MAVLINK20
    mavutil.set_dialect(mavutil.current_dialect)

from mavlink_bridge.errors import LinkError  # noqa: E402

mavlink = mavutil.mavlink
log = logging.getLogger("mavlink_bridge.link")

_NET_SCHEMES = ("udpin", "udpout", "tcp", "tcpin")
UDP_RCVBUF_BYTES = 1 << 22


@dataclass(frozen=True)
class ParsedUrl:
    """A URL split into pymavlink's device string and baud rate; ``kind`` is udpin/udpout/tcp/tcpin/serial."""

    kind: str
    device: str
    baud: int


def parse_url(url: str, baud: int = 57600) -> ParsedUrl:
    """Check and normalise a link URL. Raises :class:`LinkError` for anything pymavlink would misread."""
    u = url.strip()
    m = re.fullmatch(r"([a-z]+)://(.*)", u)
    if m:  # MAVSDK / mavsdk_server spelling
        scheme, rest = m.groups()
        if scheme == "serial":
            u = f"serial:{rest}"
        else:
            u = f"{scheme}:{rest}"
    head, _, rest = u.partition(":")
    if head in _NET_SCHEMES:
        hm = re.fullmatch(r"([A-Za-z0-9_.\-]*):(\d{1,5})", rest)
        if not hm or not 0 < int(hm.group(2)) < 65536:
            raise LinkError(f"bad URL {url!r}: expected {head}:HOST:PORT with a port 1..65535")
        host = hm.group(1) or ("0.0.0.0" if head in ("udpin", "tcpin") else "127.0.0.1")
        return ParsedUrl(head, f"{head}:{host}:{int(hm.group(2))}", baud)
    if head == "serial":
        sm = re.fullmatch(r"(/[^:,]+)(?:[:,](\d+))?", rest)
        if not sm:
            raise LinkError(f"bad URL {url!r}: expected serial:/dev/DEVICE[:BAUD]")
        return ParsedUrl("serial", sm.group(1), int(sm.group(2) or baud))
    sm = re.fullmatch(r"(/[^,]+)(?:,(\d+))?", u)
    if sm:
        return ParsedUrl("serial", sm.group(1), int(sm.group(2) or baud))
    raise LinkError(
        f"bad URL {url!r}: use udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a serial "
        "device path (/dev/ttyACM0[,BAUD])"
    )


class TlogWriter:
    """Records frames as pymavlink's .tlog: 8-byte big-endian µs wall-clock stamp, then the raw frame."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "wb")
        self._lock = threading.Lock()
        self.frames = 0

    def write(self, buf: bytes, stamp_s: float | None = None) -> None:
        usec = int((time.time() if stamp_s is None else stamp_s) * 1.0e6) & ~3
        with self._lock:
            if self._f.closed:
                return
            self._f.write(struct.pack(">Q", usec) + bytes(buf))
            self.frames += 1

    def flush(self) -> None:
        with self._lock:
            if not self._f.closed:
                self._f.flush()

    def close(self) -> None:
        with self._lock:
            if not self._f.closed:
                self._f.close()


@dataclass
class LinkStats:
    rx_frames: int = 0
    tx_frames: int = 0
    rx_bad: int = 0  # corrupted frames and frames refused by the signing policy
    rx_bad_signature: int = 0
    rx_errors: int = 0  # exceptions from the transport or from a message handler (by kind: Connection.errors)


class ErrorLog:
    """Exceptions the link survives, never swallowed silently: counted by kind (``where: ExceptionType``), the
    first of each kind logged with its traceback, later ones only counted."""

    def __init__(self, stats: LinkStats, logger: logging.Logger) -> None:
        self._stats = stats
        self._log = logger
        self.by_kind: dict[str, int] = {}
        self._lock = threading.Lock()

    def note(self, where: str, exc: BaseException) -> None:
        kind = f"{where}: {type(exc).__name__}"
        with self._lock:
            n = self.by_kind.get(kind, 0) + 1
            self.by_kind[kind] = n
            self._stats.rx_errors += 1
        if n == 1:
            self._log.warning("%s (first of its kind; later ones are counted in Connection.errors): %s", kind, exc,
                              exc_info=(type(exc), exc, exc.__traceback__))


class Connection:
    """A MAVLink 2 link with one reader thread. Messages go to subscribers (called in the reader thread).

    ``send(msg)`` is thread-safe (one lock serialises packing: sequence numbers and signing state).
    """

    def __init__(
        self,
        url: str,
        *,
        baud: int = 57600,
        source_system: int = 1,
        source_component: int = 191,
        signing_key: bytes | None = None,
        signing_incoming: str = "require",
        signing_link_id: int = 0,
        tlog_path: str | Path | None = None,
    ) -> None:
        self.url = url
        self.parsed = parse_url(url, baud)
        self.source_system = source_system
        self.source_component = source_component
        if signing_key is not None and len(signing_key) != 32:
            raise LinkError(f"signing key must be 32 bytes, got {len(signing_key)}")
        if signing_incoming not in ("require", "allow_unsigned"):
            raise LinkError(f"signing incoming policy {signing_incoming!r}: use 'require' or 'allow_unsigned'")
        self._signing = (signing_key, signing_incoming, signing_link_id)
        self._tlog_path = tlog_path
        self.tlog: TlogWriter | None = None
        self.stats = LinkStats()
        self.errors = ErrorLog(self.stats, log)
        self._lock = threading.RLock()
        self._subs: list[Callable[[Any], None]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._m: Any = None

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> "Connection":
        """Open the transport and start the reader thread. Raises :class:`LinkError` when it cannot be opened."""
        self._m = self._open_transport()
        if self._tlog_path:
            self.tlog = TlogWriter(self._tlog_path)
        self._stop.clear()
        self._thread = threading.Thread(target=self._reader, name=f"mavlink-rx {self.url}", daemon=True)
        self._thread.start()
        return self

    def reopen(self) -> bool:
        """Re-open the transport (a TCP peer or serial port that went away); False if it cannot be opened yet.

        ``udpin`` links are left alone: they keep listening and the autopilot's frames come back by themselves.
        """
        if self.parsed.kind == "udpin" or self._stop.is_set():
            return True
        try:
            new = self._open_transport()
        except LinkError:
            return False
        with self._lock:
            old, self._m = self._m, new
        try:
            if old is not None:
                old.close()
        except Exception:
            pass
        return True

    def _open_transport(self) -> Any:
        p = self.parsed
        try:
            if p.kind == "tcp":
                # pymavlink's tcp client retries forever with autoreconnect; probe once so a dead port fails clearly
                m = mavutil.mavlink_connection(
                    p.device, source_system=self.source_system, source_component=self.source_component,
                    autoreconnect=True, retries=1,
                )
            elif p.kind == "serial":
                m = mavutil.mavlink_connection(
                    p.device, baud=p.baud, source_system=self.source_system,
                    source_component=self.source_component, autoreconnect=True,
                )
            else:
                m = mavutil.mavlink_connection(
                    p.device, source_system=self.source_system, source_component=self.source_component,
                )
        except Exception as exc:  # socket.error, serial.SerialException, ValueError ...
            raise LinkError(f"cannot open {self.url!r} ({p.kind} {p.device}): {exc}") from None
        if p.kind in ("udpin", "udpout"):
            # room for a few seconds of telemetry: the kernel's default (~208 KiB, ~1 KiB per datagram) holds well
            # under a second of it, and a reader stalled that long (GC, a loaded machine) lost frames; the kernel
            # caps the request at net.core.rmem_max
            try:
                m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF_BYTES)
            except (AttributeError, OSError):
                pass
        key, incoming, link_id = self._signing
        if key is not None:
            allow = (lambda _mav, _msgid: True) if incoming == "allow_unsigned" else None
            m.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=allow, link_id=link_id)
        return m

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        with self._lock:
            if self._m is not None:
                try:
                    self._m.close()
                except Exception:
                    pass
                self._m = None
        if self.tlog is not None:
            self.tlog.close()

    @property
    def is_open(self) -> bool:
        return self._m is not None and not self._stop.is_set()

    def __enter__(self) -> "Connection":
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ io
    def subscribe(self, fn: Callable[[Any], None]) -> None:
        """Call ``fn(msg)`` for every good frame received (in the reader thread; keep it short)."""
        self._subs.append(fn)

    @property
    def mav(self) -> Any:
        """The pymavlink encoder (``mav.<message>_encode``) of this link."""
        if self._m is None:
            raise LinkError(f"link {self.url!r} is not open")
        return self._m.mav

    def send(self, msg: Any) -> None:
        """Pack (sign) and send one message; record it in the .tlog. Raises :class:`LinkError` if closed."""
        with self._lock:
            if self._m is None:
                raise LinkError(f"link {self.url!r} is closed")
            self._m.mav.send(msg)
            buf = msg.get_msgbuf()
        self.stats.tx_frames += 1
        if self.tlog is not None:
            self.tlog.write(buf)

    def _reader(self) -> None:
        last_flush = time.monotonic()
        while not self._stop.is_set():
            m = self._m
            if m is None:
                return
            try:
                m.select(0.05)
                while not self._stop.is_set():
                    with self._lock:
                        msg = m.recv_msg()
                    if msg is None:
                        break
                    self._handle(msg)
            except Exception as exc:
                if self._stop.is_set() or m is not self._m:
                    continue  # closed or replaced by reopen() under this read: not a fault of the link
                # a dead TCP peer or unplugged serial port: pymavlink reconnects (autoreconnect); back off a little
                self.errors.note("transport", exc)
                self._stop.wait(0.2)
            if self.tlog is not None and time.monotonic() - last_flush > 1.0:
                self.tlog.flush()
                last_flush = time.monotonic()

    def _handle(self, msg: Any) -> None:
        if msg.get_type() == "BAD_DATA":
            self.stats.rx_bad += 1
            if "signature" in str(getattr(msg, "reason", "")).lower():
                self.stats.rx_bad_signature += 1
            return
        self.stats.rx_frames += 1
        if self.tlog is not None:
            self.tlog.write(msg.get_msgbuf())
        for fn in list(self._subs):
            try:
                fn(msg)
            except Exception as exc:  # a subscriber's bug must not kill the link: counted, first one logged
                self.errors.note(f"handler of {msg.get_type()}", exc)
