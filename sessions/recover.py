"""`hil sessions recover`: turn a recording cut short (recorder killed, machine lost power) into a valid, indexed MCAP.

A recorder killed mid-run leaves the header, every chunk closed before the kill (at least one a second) and perhaps
the start of one more chunk, but no summary or footer. Recovery reads records in order until the first one that is
cut off or fails its CRC, and writes everything before it through a fresh writer, which rebuilds the chunk and
message indexes, statistics and summary. What is lost is the chunk that was open at the kill.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import zstandard
from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from sessions.writer import PROFILE


@dataclass
class Recovered:
    messages: int
    channels: int
    metadata: int
    complete: bool        # the input already ended with a footer: nothing was lost
    stopped_at: str       # why reading stopped, if it stopped early


def recover(src: str | Path, dst: str | Path | None = None) -> Recovered:
    """Rewrite `src` into `dst` (default: `src` itself, replaced atomically once the new file is complete)."""
    src = Path(src)
    dst = Path(dst) if dst is not None else src
    tmp = dst.with_name(dst.name + ".recovering")
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    n_msgs = n_meta = 0
    complete, stopped_at = False, ""
    with open(src, "rb") as f, open(tmp, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        started = False
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                if isinstance(rec, Header):
                    w.start(profile=rec.profile or PROFILE, library=rec.library)
                    started = True
                elif not started:
                    raise McapError("no header record")
                elif isinstance(rec, Schema) and rec.id not in schemas:
                    schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel) and rec.id not in channels:
                    channels[rec.id] = w.register_channel(rec.topic, rec.message_encoding,
                                                          schemas.get(rec.schema_id, 0), rec.metadata)
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    w.add_message(channels[rec.channel_id], rec.log_time, rec.data, rec.publish_time, rec.sequence)
                    n_msgs += 1
                elif isinstance(rec, Metadata):
                    w.add_metadata(rec.name, rec.metadata)
                    n_meta += 1
                elif isinstance(rec, Attachment):
                    w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
                elif isinstance(rec, (DataEnd, Footer)):
                    complete = True
                    break
        except (McapError, EOFError, ValueError, OSError, zstandard.ZstdError) as exc:  # a record cut off or corrupted: stop before it
            stopped_at = f"{type(exc).__name__}: {exc}"
        if not started:
            w.start(profile=PROFILE, library="tsat-hil sessions (recovered, no header)")
        w.add_metadata("recovery", {"source": str(src), "messages": str(n_msgs), "stopped_at": stopped_at})
        w.finish()
    os.replace(tmp, dst)
    return Recovered(n_msgs, len(channels), n_meta, complete, stopped_at)
