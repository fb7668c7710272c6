"""Reading a session back: the messages of chosen topics, decoded into bridge messages, in file order.

The analysis of a one-hour session must not decode an hour of everything. Topics are picked by channel from the
summary, and each chunk is decompressed once and walked record by record with struct (a Message record is
opcode, length, channel id, sequence, log time, publish time, data), so records of other channels cost a few
hundred nanoseconds and are never decoded. A file without a summary (a recorder killed) is refused with the fix.
"""

from __future__ import annotations

import json
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Iterator

import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader

from bridge import messages as m

_OP_MESSAGE = 0x05
_REC = struct.Struct("<BQ")          # opcode, record length
_MSG = struct.Struct("<HIQQ")        # channel id, sequence, log time, publish time


class SessionFileError(ValueError):
    """A file that is not a readable, indexed session; the message says what to do."""


@dataclass
class SessionFile:
    path: Path
    topics: dict[int, str] = field(default_factory=dict)            # channel id -> topic
    schemas: dict[int, str] = field(default_factory=dict)           # channel id -> schema name
    counts: Counter = field(default_factory=Counter)                # topic -> messages
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    message_count: int = 0
    rig: str = "rig1"
    chunks: list = field(default_factory=list, repr=False)          # the summary's chunk indexes

    @classmethod
    def open(cls, path: str | Path) -> "SessionFile":
        path = Path(path)
        try:
            with open(path, "rb") as f:
                reader = make_reader(f)
                summary = reader.get_summary()
                if summary is None or summary.statistics is None:
                    raise SessionFileError(f"{path}: no summary (a recording cut short?): run "
                                           f"`hil sessions recover {path}` first")
                out = cls(path, message_count=summary.statistics.message_count)
                for cid, ch in summary.channels.items():
                    out.topics[cid] = ch.topic
                    sch = summary.schemas.get(ch.schema_id)
                    out.schemas[cid] = sch.name if sch else ""
                    out.counts[ch.topic] += summary.statistics.channel_message_counts.get(cid, 0)
                out.metadata = {md.name: dict(md.metadata) for md in reader.iter_metadata()}
                out.chunks = list(summary.chunk_indexes)
        except FileNotFoundError:
            raise SessionFileError(f"{path}: no such file") from None
        except (McapError, struct.error, EOFError) as exc:
            raise SessionFileError(f"{path}: not a readable MCAP file ({exc}); if the recorder was killed, run "
                                   f"`hil sessions recover {path}`") from None
        out.rig = out.metadata.get("session", {}).get("rig", out.rig)
        return out

    def key(self, relative: str) -> str:
        return f"tsat/{self.rig}/{relative}"

    def procedure_params(self) -> dict:
        raw = self.metadata.get("procedure", {}).get("params")
        return json.loads(raw) if raw else {}

    def raw(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, payload) of every message on `topics`, chunk by chunk in file order."""
        wanted = {cid: t for cid, t in self.topics.items() if t in topics}
        if not wanted:
            return
        dctx = zstandard.ZstdDecompressor()
        with open(self.path, "rb") as f:
            for chunk in sorted(self.chunks, key=lambda c: c.chunk_start_offset):
                if not wanted.keys() & chunk.message_index_offsets.keys():
                    continue
                yield from _chunk_messages(f, chunk, wanted, dctx)

    def messages(self, topics: set[str]) -> Iterator[tuple[str, m.Msg]]:
        """Decoded testbed messages on `topics` (payloads that do not decode are skipped)."""
        for topic, _ns, data in self.raw(topics):
            try:
                yield topic, m.decode(data)
            except m.DecodeError:
                continue


def _chunk_messages(f: IO[bytes], chunk, wanted: dict[int, str], dctx: zstandard.ZstdDecompressor
                    ) -> Iterator[tuple[str, int, bytes]]:
    # Chunk record body: start u64, end u64, uncompressed size u64, crc u32, compression str, records len u64, records
    f.seek(chunk.chunk_start_offset + 9 + 8 + 8 + 8 + 4)
    (clen,) = struct.unpack("<I", f.read(4))
    f.seek(clen, 1)
    (rlen,) = struct.unpack("<Q", f.read(8))
    body = f.read(rlen)
    if chunk.compression == "zstd":
        body = dctx.decompress(body, max_output_size=chunk.uncompressed_size)
    elif chunk.compression:
        raise SessionFileError(f"chunk compression {chunk.compression!r} not supported (the recorder writes zstd)")
    view = memoryview(body)
    pos, end = 0, len(body)
    rec, msg = _REC.unpack_from, _MSG.unpack_from
    while pos < end:
        op, length = rec(body, pos)
        if op == _OP_MESSAGE:
            cid, _seq, log_ns, _pub = msg(body, pos + 9)
            topic = wanted.get(cid)
            if topic is not None:
                yield topic, log_ns, view[pos + 31:pos + 9 + length]
        pos += 9 + length
