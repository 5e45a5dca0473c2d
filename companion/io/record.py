"""The flight record: every companion message, the camera frames and the calibration in one MCAP file.

Topics are the Zenoh keys (``uav/{id}/companion/<name>``, ``uav/{id}/camera/image``,
``uav/{id}/camera/calibration``) and the Foxglove views of :mod:`companion.io.foxglove_messages`
(``uav/{id}/foxglove/...``). Companion messages are JSON on channels that carry a ``jsonschema`` schema named by
the schema id (``uav.companion_status/1``); frames, the calibration and the views are Foxglove's own messages
(``foxglove.CompressedImage``, ``foxglove.CameraCalibration``, ``foxglove.ImageAnnotations``,
``foxglove.FrameTransforms``, ``foxglove.LocationFix``, ``foxglove.SceneUpdate``, ``foxglove.Log``) in protobuf with
the schemas of the ``foxglove-sdk`` package, so Foxglove (Open local file) shows images, boxes, the vehicle and the
target in 3D, the map and the log without set-up, and every field.

Timestamps: ``log_time`` is the wall clock when the record wrote the message (ns since the Unix epoch);
``publish_time`` is the message's ``stamp`` (autopilot clock, s since its boot) in ns.
"""

from __future__ import annotations

import copy
import json
import math
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime, timezone
from functools import lru_cache
from pathlib import Path
from typing import IO, Any

import jsonschema

from companion.io import foxglove_messages as fxm
from configs.schemas import load_schema, validator
from configs.wire.companion import encode, key, name_of

MCAP_MAGIC = b"\x89MCAP0\r\n"

# What Foxglove's JSON Schema reader can turn into fields: one string "type" per property; array items of these.
_FOXGLOVE_ITEM_TYPES = ("boolean", "string", "number", "integer", "object")


def foxglove_view(schema: dict[str, Any]) -> dict[str, Any]:
    """The JSON Schema a companion channel carries in the record: ``schema`` rewritten for Foxglove's reader.

    Foxglove derives the message fields from a ``jsonschema`` channel schema, and rejects the whole channel
    for a property without exactly one ``type`` string (a ``$ref``, ``["number", "null"]``, ``anyOf``) or an
    array of arrays. So: local ``$ref`` are inlined, ``X | null`` becomes ``X`` (null is the value "not
    known"; Foxglove shows it as is), a ``const`` / ``enum`` gets its type, and fields it cannot describe
    (the 3x3 covariances) are left out of the view; they are still in every message and in Foxglove's raw view.
    The full schema is the file ``configs/schemas/<name>.v<version>.json`` of the channel's schema name.
    """
    root = copy.deepcopy(schema)
    defs = root.get("$defs", {})
    view = _view_node(root, defs)
    if view is None or view.get("type") != "object":
        raise ValueError("a channel schema must be an object schema")
    for k in ("$schema", "title", "description"):
        if k in schema:
            view[k] = schema[k]
    return view


@lru_cache(maxsize=None)
def companion_channel_schema(schema_id: str) -> bytes:
    """The ``jsonschema`` schema data of a companion channel (the record's and the live view's):
    :func:`foxglove_view` of the schema file, as JSON bytes."""
    return json.dumps(foxglove_view(load_schema(schema_id))).encode()


def _view_node(node: dict[str, Any], defs: dict[str, Any]) -> dict[str, Any] | None:
    node = _deref(node, defs)
    for alt_key in ("anyOf", "oneOf"):
        alts = node.get(alt_key)
        if isinstance(alts, list):
            if alt_key == "oneOf" and all(isinstance(_deref(a, defs).get("const"), (int, float)) for a in alts):
                return node  # Foxglove's own enum form
            rest = [a for a in (_deref(a, defs) for a in alts) if a.get("type") != "null"]
            if len(rest) != 1:
                return None
            merged = {k: v for k, v in node.items() if k != alt_key}
            return _view_node({**rest[0], **merged}, defs)
    node = dict(node)
    t = node.get("type")
    if isinstance(t, list):
        types = sorted({x for x in t if x != "null"})
        if types == ["integer", "number"]:
            types = ["number"]
        if len(types) != 1:
            return None
        node["type"] = t = types[0]
    if t is None:
        values = [node["const"]] if "const" in node else list(node.get("enum", []))
        kinds = {_json_type(v) for v in values}
        if len(kinds) != 1 or None in kinds:
            return None
        node["type"] = t = kinds.pop()
    if t == "object":
        props = {}
        for name, sub in (node.get("properties") or {}).items():
            v = _view_node(sub, defs)
            if v is not None:
                props[name] = v
        node["properties"] = props  # Foxglove needs the key even when empty
        if isinstance(node.get("required"), list):
            node["required"] = [r for r in node["required"] if r in props]
        node.pop("$defs", None)
    elif t == "array":
        items = node.get("items")
        if not isinstance(items, dict):
            return None
        iv = _view_node(items, defs)
        if iv is None or iv.get("type") not in _FOXGLOVE_ITEM_TYPES:
            return None
        node["items"] = iv
    elif t == "null":
        return None
    return node


def _deref(node: dict[str, Any], defs: dict[str, Any]) -> dict[str, Any]:
    ref = node.get("$ref")
    if not isinstance(ref, str):
        return node
    prefix = "#/$defs/"
    if not ref.startswith(prefix) or ref[len(prefix):] not in defs:
        raise ValueError(f"only local '#/$defs/...' references are supported, got {ref!r}")
    target = _deref(defs[ref[len(prefix):]], defs)
    return {**target, **{k: v for k, v in node.items() if k != "$ref"}}


def _json_type(v: Any) -> str | None:
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, int):
        return "integer"
    if isinstance(v, float):
        return "number"
    if isinstance(v, str):
        return "string"
    return None


def _stamp_ns(stamp: float) -> int:
    ns = int(round(float(stamp) * 1e9))
    if ns < 0:
        raise ValueError(f"stamp must be >= 0 s, got {stamp!r}")
    return ns


class FlightRecord:
    """An MCAP file ``<directory>/flight-<UTC yyyymmddThhmmss>.mcap`` (attribute ``path``) being written.

    Thread-safe: the runtime writes from several threads. Writing never raises into the caller: a message that
    does not satisfy its schema, or any write failure, is counted in ``errors`` (first text in ``last_error``)
    and left out of the record, so the record only holds messages that satisfy their channel's schema.
    """

    def __init__(self, directory: str | Path, vehicle_id: str = "uav1") -> None:
        from mcap.writer import CompressionType, Writer

        self.vehicle_id = vehicle_id
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.errors = 0
        self.last_error: str | None = None
        self.messages = 0
        self._lock = threading.Lock()
        self._closed = False
        self._file: IO[bytes]
        self.path, self._file = self._create_file()
        # 64 KiB chunks: a companion killed mid-flight loses at most the chunk being filled; with the camera's
        # frames (a JPEG is most of a chunk) that is a frame period or two (measured with 256 KiB: 1.0-1.1 s)
        self._writer = Writer(self._file, chunk_size=64 * 1024, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="uav-active-perception companion")
        self._schemas: dict[str, int] = {}     # schema name -> MCAP schema id
        self._channels: dict[str, int] = {}    # topic -> MCAP channel id
        self._sequence: dict[int, int] = {}    # channel id -> next sequence number
        self._calibration_written = False

    def _create_file(self) -> tuple[Path, IO[bytes]]:
        stem = "flight-" + datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S")
        for i in range(1, 1000):
            p = self.directory / (f"{stem}.mcap" if i == 1 else f"{stem}-{i}.mcap")
            try:
                return p, open(p, "xb")  # "x": two records started in the same second never share a file
            except FileExistsError:
                continue
        raise FileExistsError(f"no free record name {stem}*.mcap in {self.directory}")

    # -- writing -------------------------------------------------------------------------------------------

    def write(self, msg: dict[str, Any], topic: str | None = None) -> None:
        """Record one companion message (a :func:`configs.wire.companion.message` dict) on ``topic``
        (default ``uav/{vehicle_id}/companion/<name>`` from its schema id). Never raises."""
        try:
            sid = msg.get("schema") if isinstance(msg, dict) else None
            if not isinstance(sid, str):
                raise ValueError("message has no 'schema' string field")
            validator(sid).validate(msg)
            data = encode(msg)
            publish_ns = _stamp_ns(msg["stamp"])
            if topic is None:
                topic = key(self.vehicle_id, name_of(sid))
            self._add(topic, sid, lambda: companion_channel_schema(sid), data, publish_ns)
        except Exception as exc:  # the caller is flying: count, keep the first text, go on
            self._fail(exc, msg.get("schema", "message") if isinstance(msg, dict) else type(msg).__name__)

    def write_frame(self, jpeg: bytes, stamp: float, seq: int, width: int, height: int) -> None:
        """Record one JPEG camera frame (``stamp``: s since autopilot boot) as ``foxglove.CompressedImage`` on
        ``uav/{vehicle_id}/camera/image``; ``seq`` is the MCAP message sequence. Never raises."""
        try:
            buf = bytes(jpeg)
            if not buf.startswith(b"\xff\xd8"):  # JPEG start-of-image marker: refuse raw pixels early
                raise ValueError("frame is not JPEG data")
            if int(width) <= 0 or int(height) <= 0:
                raise ValueError(f"frame size must be positive, got {width}x{height}")
            self._add_foxglove(f"uav/{self.vehicle_id}/camera/image", fxm.image(buf, stamp), stamp, sequence=int(seq),
                               metadata={"width": str(int(width)), "height": str(int(height))})
        except Exception as exc:
            self._fail(exc, f"frame {seq}")

    def write_calibration(self, width: int, height: int, fx: float, fy: float, cx: float, cy: float,
                          stamp: float) -> None:
        """Record the pinhole calibration (px) as ``foxglove.CameraCalibration`` on
        ``uav/{vehicle_id}/camera/calibration``; only the first call writes (the camera does not change)."""
        try:
            with self._lock:
                if self._calibration_written:
                    return
            for v in (fx, fy, cx, cy):
                if not math.isfinite(float(v)):
                    raise ValueError(f"calibration values must be finite, got {fx}, {fy}, {cx}, {cy}")
            self._add_foxglove(f"uav/{self.vehicle_id}/camera/calibration",
                               fxm.calibration(width, height, fx, fy, cx, cy, stamp), stamp, once=True)
        except Exception as exc:
            self._fail(exc, "calibration")

    def write_foxglove(self, m: fxm.FoxgloveMessage) -> None:
        """Record one Foxglove message (:func:`companion.io.foxglove_messages.from_message`). Never raises."""
        try:
            self._add_foxglove(m.topic, m.message, m.stamp_s)
        except Exception as exc:
            self._fail(exc, m.topic)

    def _add_foxglove(self, topic: str, message: Any, stamp: float, **kw: Any) -> None:
        schema = message.get_schema()
        self._add(topic, schema.name, lambda: bytes(schema.data), message.encode(), _stamp_ns(stamp),
                  encoding="protobuf", **kw)

    def _add(self, topic: str, schema_name: str, schema_data, data: bytes, publish_ns: int, sequence: int | None = None,
             metadata: dict[str, str] | None = None, once: bool = False, encoding: str = "json") -> None:
        """Register schema and channel on first use, then add the message; under the lock. ``encoding``:
        ``json`` (schema ``jsonschema``) or ``protobuf`` (schema a FileDescriptorSet)."""
        with self._lock:
            if self._closed:
                raise RuntimeError("the flight record is closed")
            if once:
                if self._calibration_written:
                    return
                self._calibration_written = True
            ch = self._channels.get(topic)
            if ch is None:
                sch = self._schemas.get(schema_name)
                if sch is None:
                    sch = self._writer.register_schema(name=schema_name, encoding="jsonschema" if encoding == "json"
                                                       else encoding, data=schema_data())
                    self._schemas[schema_name] = sch
                ch = self._writer.register_channel(topic=topic, message_encoding=encoding, schema_id=sch,
                                                   metadata=metadata or {})
                self._channels[topic] = ch
                self._sequence[ch] = 0
            seq = self._sequence[ch] if sequence is None else sequence
            self._sequence[ch] = seq + 1
            self._writer.add_message(channel_id=ch, log_time=time.time_ns(), data=data, publish_time=publish_ns,
                                     sequence=seq & 0xFFFFFFFF)
            self.messages += 1

    def _fail(self, exc: Exception, label: Any) -> None:
        if isinstance(exc, jsonschema.ValidationError):
            where = "/".join(str(p) for p in exc.absolute_path) or "<root>"
            text = f"{where}: {exc.message}"
        else:
            text = f"{type(exc).__name__}: {exc}"
        with self._lock:
            self.errors += 1
            if self.last_error is None:
                self.last_error = f"{label}: {text}"

    # -- closing -------------------------------------------------------------------------------------------

    def close(self) -> None:
        """Write the index and summary and close the file; idempotent. Never raises: a write that fails here (a
        full disk) is counted, and the file stays readable up to its last complete chunk."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        try:
            self._writer.finish()
        except Exception as exc:
            self._fail(exc, "close")
        finally:
            try:
                self._file.close()
            except OSError as exc:  # the buffered tail could not be written either
                self._fail(exc, "close")

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> FlightRecord:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- reading -------------------------------------------------------------------------------------------------

def resolve_record(path: str | Path) -> Path:
    """An ``.mcap`` file, or the newest ``.mcap`` in a directory; ValueError if there is none or it is not MCAP."""
    p = Path(path)
    if p.is_dir():
        files = [f for f in p.glob("*.mcap") if f.is_file()]
        if not files:
            raise ValueError(f"no .mcap flight record in {p}")
        p = max(files, key=lambda f: (f.stat().st_mtime_ns, f.name))
    elif not p.exists():
        raise ValueError(f"flight record {p} does not exist")
    try:
        with open(p, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise ValueError(f"cannot read flight record {p}: {exc}") from None
    if head != MCAP_MAGIC:
        raise ValueError(f"{p} is not an MCAP file")
    return p


def read_record(path: str | Path) -> Iterator[tuple[str, dict[str, Any], int]]:
    """Yield ``(topic, message, log_time_ns)`` for every message of a record, in log-time order: JSON messages as
    they were written, Foxglove's protobuf messages as dicts of their fields (field names as in the schema, bytes
    base64, timestamps RFC 3339 strings: ``google.protobuf.json_format``).

    ``path``: an ``.mcap`` file or a directory (its newest ``.mcap``). The path is checked at once (ValueError);
    a file cut short (the companion was killed before ``close``) is read up to its last complete chunk.
    """
    p = resolve_record(path)
    decoder = _Decoder()
    return ((channel.topic, msg, message.log_time) for schema, channel, message in _iter_raw(p)
            if (msg := decoder(schema, channel, message.data)) is not None)


@dataclass(frozen=True)
class ChannelSummary:
    """One channel of a record: its schema (name and encoding), its message encoding and how many messages."""

    topic: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    messages: int


def record_channels(path: str | Path) -> dict[str, ChannelSummary]:
    """Every channel of a record (an ``.mcap`` file or a directory's newest) with its message count, read from
    the messages themselves, so a record cut short counts what it holds."""
    counts: dict[str, list] = {}
    for schema, channel, _message in _iter_raw(resolve_record(path)):
        row = counts.get(channel.topic)
        if row is None:
            row = counts[channel.topic] = [schema.name if schema else "", schema.encoding if schema else "",
                                           channel.message_encoding, 0]
        row[3] += 1
    return {t: ChannelSummary(t, *row) for t, row in counts.items()}


def _iter_raw(p: Path) -> Iterator[tuple[Any, Any, Any]]:
    """(schema, channel, message) records of ``p`` in log-time order (write order for a file cut short)."""
    from mcap.reader import NonSeekingReader, make_reader

    with open(p, "rb") as f:
        reader = make_reader(f)
        try:
            reader.get_summary()
            indexed = True
        except Exception:  # no footer: not closed; read the data section linearly
            indexed = False
        if indexed:
            yield from reader.iter_messages(log_time_order=True)
            return
        f.seek(0)
        # In write order, which is log-time order (messages are added under one lock); sorting would read
        # the whole file first and lose everything to the cut-off tail.
        it = NonSeekingReader(f, validate_crcs=False).iter_messages(log_time_order=False)
        while True:
            try:
                row = next(it)
            except StopIteration:
                return
            except Exception:  # the cut-off tail
                return
            yield row


class _Decoder:
    """Message bytes -> dict: JSON as is, protobuf through the message class built from the schema's
    FileDescriptorSet (one class per schema id)."""

    def __init__(self) -> None:
        self._classes: dict[int, Any] = {}

    def __call__(self, schema: Any, channel: Any, data: bytes) -> dict[str, Any] | None:
        if channel.message_encoding == "json":
            try:
                msg = json.loads(data)
            except ValueError:
                return None
            return msg if isinstance(msg, dict) else None
        if channel.message_encoding != "protobuf" or schema is None or schema.encoding != "protobuf":
            return None
        try:
            from google.protobuf.json_format import MessageToDict

            cls = self._classes.get(schema.id)
            if cls is None:
                cls = self._classes[schema.id] = protobuf_class(schema.name, schema.data)
            m = cls()
            m.ParseFromString(data)
            return MessageToDict(m, preserving_proto_field_name=True)
        except Exception:  # a message that does not parse is not one of the record's
            return None


def protobuf_class(name: str, descriptor_set: bytes) -> Any:
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(descriptor_set)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
