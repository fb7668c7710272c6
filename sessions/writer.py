"""One session's MCAP file: bus payloads in, indexed zstd-chunked MCAP out.

A channel is opened the first time a (key, message type) pair is seen, with the JSON Schema of that bridge message
type, so any MCAP reader can decode every message without this code. Beside each payload the writer adds the
Foxglove view where one exists (bridge/foxglove_views.py). Payloads are kept byte for byte as they came off the bus; a
payload that is not a testbed message at all is kept too, wrapped (base64) on a `tsat.Undecodable` channel, and
counted. Chunks are closed and the file flushed (and fsynced) at least every `flush_every_s`, so a recorder killed
at any moment leaves all but the last chunk readable (see sessions/recover.py).
"""

from __future__ import annotations

import base64
import json
import os
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import msgspec
from mcap.writer import CompressionType, Writer

from bridge import messages as m
from bridge import foxglove_views as foxglove

PROFILE = "tsat-hil"
UNDECODABLE = "tsat.Undecodable"
# Message types the writer decodes in full: for a Foxglove view, or for the metadata written at close.
_DECODED = (m.TruthAttitude, m.EmAttitude, m.CameraFrame, m.SessionEvent, m.ProcedureStatus, m.SourceSelection)
_BY_TAG = {m.tag_of(t): t for t in m.MESSAGE_TYPES}


class _Head(msgspec.Struct):
    """Just the tag and the testbed time of a payload: all the writer needs from most messages."""

    type: str = ""
    t: float = 0.0


_head = msgspec.json.Decoder(_Head)


@dataclass
class WriteStats:
    written: int = 0
    undecodable: int = 0
    by_topic: Counter = field(default_factory=Counter)
    flushes: int = 0


class SessionWriter:
    """Writes one session. Not thread-safe: one writer thread owns it (sessions/recorder.py)."""

    def __init__(self, path: str | Path, chunk_size: int = 4 << 20, flush_every_s: float = 0.5,
                 fsync: bool = True) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._mcap = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_data_crcs=True)
        self._mcap.start(profile=PROFILE, library="tsat-hil sessions")
        self._schemas: dict[str, int] = {}  # schema name -> id
        self._channels: dict[tuple[str, str], int] = {}
        self._seq: Counter = Counter()
        self.flush_every_s = flush_every_s
        self._fsync = fsync
        self._last_flush = time.monotonic()
        self.stats = WriteStats()
        self.procedure: m.ProcedureStatus | None = None
        self.sources: dict[str, m.SourceSelection] = {}
        self._closed = False

    # --- channels -----------------------------------------------------------------------------------------------

    def _schema(self, name: str, schema: dict[str, Any]) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._schemas[name] = self._mcap.register_schema(
                name=name, encoding="jsonschema", data=json.dumps(schema).encode())
        return sid

    def _channel(self, topic: str, schema_name: str, schema: Callable[[], dict[str, Any]]) -> int:
        """The channel of `topic` carrying `schema_name`, registered (with its schema) on first use."""
        cid = self._channels.get((topic, schema_name))
        if cid is None:
            cid = self._channels[(topic, schema_name)] = self._mcap.register_channel(
                topic=topic, message_encoding="json", schema_id=self._schema(schema_name, schema()))
        return cid

    def _add(self, cid: int, topic: str, log_ns: int, t: float, data: bytes) -> None:
        self._seq[cid] += 1
        self._mcap.add_message(channel_id=cid, log_time=log_ns, publish_time=max(0, int(t * 1e9)),
                               data=data, sequence=self._seq[cid] & 0xFFFFFFFF)
        self.stats.written += 1
        self.stats.by_topic[topic] += 1

    # --- writing ------------------------------------------------------------------------------------------------

    def write(self, key: str, payload: bytes, log_ns: int) -> None:
        """Record one payload that arrived on `key` at wall time `log_ns` (ns since the epoch)."""
        head = self._tag(payload)
        if head is None:
            self.stats.undecodable += 1
            data = json.dumps({"key": key, "data_b64": base64.b64encode(payload).decode("ascii")}).encode()
            self._add(self._channel(key, UNDECODABLE, _undecodable_schema), key, log_ns, log_ns * 1e-9, data)
            return
        msg_type, t = head
        self._add(self._channel(key, m.type_name(msg_type), lambda: m.json_schema(msg_type)), key, log_ns, t, payload)
        if msg_type in _DECODED:
            self._observe(key, payload, msg_type, log_ns)

    @staticmethod
    def _tag(payload: bytes) -> tuple[type[m.Msg], float] | None:
        """The message type (from the payload's own tag) and testbed time, or None if it is no testbed message."""
        try:
            head = _head.decode(payload)
            return _BY_TAG[head.type], head.t
        except (msgspec.DecodeError, msgspec.ValidationError, KeyError):
            return None

    def _observe(self, key: str, payload: bytes, msg_type: type[m.Msg], log_ns: int) -> None:
        try:
            msg = m.decode(payload, msg_type)
        except m.DecodeError:
            self.stats.undecodable += 1
            return
        if isinstance(msg, m.ProcedureStatus):
            self.procedure = msg
        elif isinstance(msg, m.SourceSelection):
            self.sources[msg.channel] = msg
        view = foxglove.view_on(key, msg)
        if view is not None:
            topic, schema_name, obj = view
            cid = self._channel(topic, schema_name, lambda: foxglove.SCHEMAS[schema_name])
            self._add(cid, topic, log_ns, msg.t, msgspec.json.encode(obj))

    def metadata(self, name: str, values: dict[str, Any]) -> None:
        """A metadata record; non-string values are stored as JSON text."""
        self._mcap.add_metadata(name, {k: v if isinstance(v, str) else json.dumps(v) for k, v in values.items()})

    def maybe_flush(self) -> None:
        if time.monotonic() - self._last_flush >= self.flush_every_s:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk and push everything to the disk: the crash-safety point."""
        self._mcap.flush()
        if self._fsync:
            os.fsync(self._file.fileno())
        self._last_flush = time.monotonic()
        self.stats.flushes += 1

    def close(self, final_metadata: dict[str, dict[str, Any]] | None = None) -> WriteStats:
        """Write the metadata known only at the end (procedure, sensor-source map, counts), the index and summary."""
        if self._closed:
            return self.stats
        self._closed = True
        if self.procedure is not None:
            p = self.procedure
            self.metadata("procedure", {"name": p.procedure, "params": p.params, "state": p.state,
                                        "verdict": p.verdict or "", "detail": p.detail})
        if self.sources:
            self.metadata("sources", {ch: f"{s.mode}:{s.selected}" for ch, s in sorted(self.sources.items())})
        for name, values in (final_metadata or {}).items():
            self.metadata(name, values)
        self._mcap.finish()
        self._file.close()
        return self.stats


def _undecodable_schema() -> dict[str, Any]:
    return {"title": UNDECODABLE, "type": "object", "required": ["key", "data_b64"],
            "properties": {"key": {"type": "string"}, "data_b64": {"type": "string", "contentEncoding": "base64"}}}
