"""One session segment's MCAP file: bus payloads in, indexed zstd-chunked MCAP out, never overwriting a file.

A channel is opened the first time a (key, message type) pair is seen, with the JSON Schema of that bridge message
type, so any MCAP reader can decode every message without this code. Beside each payload the writer adds the
Foxglove view where one exists (bridge/foxglove_views.py). Payloads are kept byte for byte as they came off the bus;
a payload that is not a testbed message at all, or one the file cannot hold as one (a testbed time outside MCAP's
unsigned 64-bit nanoseconds, such as t = 2e10 s), is kept too, wrapped (base64, with the reason) on a
`tsat.Undecodable` channel, and counted: no single message stops the writer. Chunks are closed and the file flushed
(and fsynced) at least every `flush_every_s`, so a recorder killed at any moment leaves all but the last chunk
readable (sessions/scan.py reads it). The file is created exclusively (`x`): an existing file is never truncated. On
a disk fault (full, file-size limit) `abandon` cuts the file back to its last flushed chunk, so what stays on disk is
a valid MCAP up to there, and says how many messages since are lost; `seal` then appends the summary it lacks (and
a record of the fault) once the disk has room.
"""

from __future__ import annotations

import base64
import json
import math
import os
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import msgspec
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, DataEnd, Footer, MetadataIndex, Schema, Statistics, SummaryOffset
from mcap.records import Metadata as MetadataRecord
from mcap.writer import CompressionType, Writer

from bridge import messages as m
from bridge import foxglove_views as foxglove
from sessions.scan import MAGIC, scan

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


_NS_MAX = 2**64  # MCAP times are unsigned 64-bit nanoseconds


@dataclass
class WriteStats:
    written: int = 0
    undecodable: int = 0
    refused: int = 0                     # testbed messages the file could not hold as such (kept wrapped)
    by_topic: Counter = field(default_factory=Counter)
    flushes: int = 0
    last_refusal: str = ""


class _SegmentFile:
    """An exclusively created file written with unbuffered `os.write`, so after a failed write nothing is left in a
    buffer to land later, and the offset of everything acknowledged is known exactly."""

    def __init__(self, path: Path) -> None:
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o644)
        self.pos = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            self.pos += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def fileno(self) -> int:
        return self.fd

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class SessionWriter:
    """Writes one session segment. Not thread-safe: one writer thread owns it (sessions/recorder.py).
    Raises FileExistsError if `path` exists, OSError if it cannot be created."""

    def __init__(self, path: str | Path, chunk_size: int = 4 << 20, flush_every_s: float = 0.5,
                 fsync: bool = True) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = _SegmentFile(self.path)
        try:
            self._mcap = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD,
                                enable_data_crcs=True)
            self._mcap.start(profile=PROFILE, library="tsat-hil sessions")
        except OSError:
            self._file.close()
            self.path.unlink()  # this writer's own file, holding not even a header
            raise
        self._durable = (0, 0, Counter())  # (offset, messages, per topic) at the last completed flush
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
        """Record one payload that arrived on `key` at testbed time `log_ns` (ns; the recorder's clock). Raises only OSError
        (the disk); anything the file cannot hold as a testbed message is kept wrapped and counted."""
        try:
            self._write(key, payload, log_ns)
        except OSError:
            raise
        except Exception as exc:  # a case the checks below do not foresee: this message only, counted
            self.stats.refused += 1
            self.stats.last_refusal = f"{key}: {type(exc).__name__}: {exc}"

    def _write(self, key: str, payload: bytes, log_ns: int) -> None:
        head = self._tag(payload)
        if head is None:
            self.stats.undecodable += 1
            self._keep_wrapped(key, payload, log_ns, "")
            return
        msg_type, t = head
        if not (math.isfinite(t) and abs(t) * 1e9 < _NS_MAX):
            self.stats.refused += 1
            self.stats.last_refusal = f"{key}: t = {t!r} s is outside MCAP's 64-bit nanosecond times"
            self._keep_wrapped(key, payload, log_ns, self.stats.last_refusal)
            return
        self._add(self._channel(key, m.type_name(msg_type), lambda: m.json_schema(msg_type)), key, log_ns, t, payload)
        if msg_type in _DECODED:
            try:
                self._observe(key, payload, msg_type, log_ns)
            except OSError:
                raise
            except Exception as exc:  # the payload is recorded; only its derived view or metadata is refused
                self.stats.refused += 1
                self.stats.last_refusal = f"{key}: no view of this {m.type_name(msg_type)} ({type(exc).__name__})"

    def _keep_wrapped(self, key: str, payload: bytes, log_ns: int, reason: str) -> None:
        obj = {"key": key, "data_b64": base64.b64encode(payload).decode("ascii")}
        if reason:
            obj["reason"] = reason
        self._add(self._channel(key, UNDECODABLE, _undecodable_schema), key, log_ns, log_ns * 1e-9,
                  json.dumps(obj).encode())

    @staticmethod
    def _tag(payload: bytes) -> tuple[type[m.Msg], float] | None:
        """The message type (from the payload's own tag) and testbed time, or None if it is no testbed message."""
        try:
            head = _head.decode(payload)
            return _BY_TAG[head.type], head.t
        except (msgspec.DecodeError, msgspec.ValidationError, KeyError, RecursionError, ValueError):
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
        self._durable = (self._file.tell(), self.stats.written, Counter(self.stats.by_topic))

    def abandon(self) -> Counter:
        """After a disk fault: cut the file back to its last completed flush (every record before it whole: a valid
        MCAP without a summary, read by sessions/scan.py, given one by `seal` once there is room), close it, and
        return the messages lost since, per topic."""
        self._closed = True
        offset, written, by_topic = self._durable
        try:
            os.ftruncate(self._file.fileno(), offset)
        except OSError:
            pass  # the records after `offset` fail to parse and are skipped when read
        self._file.close()
        lost = self.stats.by_topic - by_topic
        self.stats.written, self.stats.by_topic = written, by_topic
        return lost

    @property
    def bytes_written(self) -> int:
        return self._file.tell()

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
        if self._fsync:
            os.fsync(self._file.fileno())
        self._file.close()
        return self.stats


def seal(path: Path, metadata: dict[str, dict[str, str]] | None = None) -> bool:
    """Append `metadata` records, then the data end, summary and footer a cut-back segment lacks (built from the file
    itself, which must end on a whole record). Appending only: nothing already in the file changes, and if the disk
    cannot take it all, the file is cut back to where it was. True if sealed."""
    size = path.stat().st_size
    fd = os.open(path, os.O_WRONLY | os.O_APPEND)
    try:
        if metadata:
            head = RecordBuilder()
            for name, values in metadata.items():
                MetadataRecord(name=name, metadata=values).write(head)
            _write_all(fd, head.end())
        s = scan(path)
        if s.data_end is not None or s.lost:
            raise ValueError("not a whole, unfinished segment")
        _write_all(fd, _summary(s))
        os.fsync(fd)
        return True
    except (OSError, ValueError):
        try:
            os.ftruncate(fd, size)
        except OSError:
            pass
        return False
    finally:
        os.close(fd)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _summary(s) -> bytes:
    """Data end, summary (schemas, channels, statistics, chunk and metadata indexes, offsets), footer, magic."""
    end = RecordBuilder()
    DataEnd(data_section_crc=0).write(end)  # 0: no data-section CRC (every chunk carries its own)
    data_end = end.end()
    summary_start = s.size + len(data_end)
    b = RecordBuilder()
    groups: list[SummaryOffset] = []

    def group(opcode: Opcode, records: list) -> None:
        start = b.count
        for rec in records:
            rec.write(b)
        if records:
            groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                        group_length=b.count - start))

    counts: Counter = Counter()
    for c in s.chunks:
        counts.update(c.counts)
    group(Opcode.SCHEMA, [Schema(id=sid, data=data, encoding=enc, name=name)
                          for sid, (name, enc, data) in sorted(s.schemas.items())])
    group(Opcode.CHANNEL, [Channel(id=cid, topic=topic, message_encoding=enc, metadata=meta, schema_id=sid)
                           for cid, (topic, enc, sid, meta) in sorted(s.channels.items())])
    group(Opcode.STATISTICS, [Statistics(
        attachment_count=0, channel_count=len(s.channels), channel_message_counts=dict(counts),
        chunk_count=len(s.chunks), message_count=sum(counts.values()),
        message_end_time=max((c.end_ns for c in s.chunks), default=0),
        message_start_time=min((c.start_ns for c in s.chunks), default=0),
        metadata_count=len(s.metadata), schema_count=len(s.schemas))])
    group(Opcode.CHUNK_INDEX, [ChunkIndex(
        chunk_length=c.length, chunk_start_offset=c.offset, compression=c.compression,
        compressed_size=c.compressed_size, message_end_time=c.end_ns, message_index_length=c.message_index_length,
        message_index_offsets=dict(c.message_index), message_start_time=c.start_ns,
        uncompressed_size=c.uncompressed_size) for c in s.chunks])
    group(Opcode.METADATA_INDEX, [MetadataIndex(offset=offset, length=length, name=name)
                                  for (offset, length), (name, _v) in zip(s.metadata_at, s.metadata)])
    offsets_start = summary_start + b.count
    for g in groups:
        g.write(b)
    Footer(summary_start=summary_start, summary_offset_start=offsets_start, summary_crc=0).write(b)
    return data_end + b.end() + MAGIC


def _undecodable_schema() -> dict[str, Any]:
    return {"title": UNDECODABLE, "type": "object", "required": ["key", "data_b64"],
            "properties": {"key": {"type": "string"}, "data_b64": {"type": "string", "contentEncoding": "base64"},
                           "reason": {"type": "string"}}}
