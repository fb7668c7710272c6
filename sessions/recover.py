"""`hil sessions recover`: a recording cut short or damaged, rewritten into a new, valid, indexed MCAP beside it.

The original is never touched: a file that lost its end (recorder killed, disk full) or a block in the middle is
evidence, and a recovery that goes wrong must not take it with it. Everything readable is found by the scanner
(sessions/scan.py: every chunk's CRC checked, reading resumed at the next record that parses after damage) and
written through a fresh writer, which rebuilds chunk and message indexes, statistics and summary. A `recovery`
metadata record in the new file says what was lost (byte ranges, reasons).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from mcap.writer import CompressionType, Writer

from sessions.scan import OP_MESSAGE, Lost, Scan, chunk_records, records, scan
from sessions.writer import PROFILE

_MSG_HEAD = 22  # channel id u16, sequence u32, log time u64, publish time u64


@dataclass
class Recovered:
    out: Path
    messages: int
    channels: int
    metadata: int
    complete: bool                  # the input was whole (nothing lost, data section finished)
    lost: list[Lost] = field(default_factory=list)


def default_out(src: Path) -> Path:
    return src.with_name(f"{src.stem}.recovered.mcap")


def recover(src: str | Path, dst: str | Path | None = None) -> Recovered:
    """Rewrite what is readable in `src` into `dst` (default `<stem>.recovered.mcap` beside it), which must not exist.
    Raises sessions.scan.NotMcap for input that is no recording, FileExistsError if `dst` exists."""
    src = Path(src)
    dst = Path(dst) if dst is not None else default_out(src)
    s = scan(src)
    with open(dst, "xb") as out:
        n = _rewrite(s, src, out)
    return Recovered(dst, n, len(s.channels), len(s.metadata), s.complete, list(s.lost))


def _rewrite(s: Scan, src: Path, out) -> int:
    w = Writer(out, compression=CompressionType.ZSTD)
    w.start(profile=s.profile or PROFILE, library=s.library or "tsat-hil sessions (recovered)")
    schemas = {sid: w.register_schema(name, enc, data) for sid, (name, enc, data) in sorted(s.schemas.items())}
    channels = {cid: w.register_channel(topic, enc, schemas.get(sid, 0), meta)
                for cid, (topic, enc, sid, meta) in sorted(s.channels.items())}
    for name, values in s.metadata:
        w.add_metadata(name, values)
    n = 0
    with open(src, "rb") as f:
        for c in s.chunks:
            f.seek(c.offset + 9)
            data = chunk_records(f.read(c.length - 9))
            for op, a, b in records(data):
                if op == OP_MESSAGE:
                    cid = int.from_bytes(data[a:a + 2], "little")
                    seq = int.from_bytes(data[a + 2:a + 6], "little")
                    log_ns = int.from_bytes(data[a + 6:a + 14], "little")
                    pub_ns = int.from_bytes(data[a + 14:a + 22], "little")
                    if cid in channels:
                        w.add_message(channels[cid], log_ns, data[a + _MSG_HEAD:b], pub_ns, seq)
                        n += 1
    w.add_metadata("recovery", {
        "source": str(src), "messages": str(n), "complete": json.dumps(s.complete),
        "data_section_finished": json.dumps(s.data_end is not None),
        "lost": json.dumps([{"bytes": [x.start, x.end], "reason": x.reason} for x in s.lost])})
    w.finish()
    return n
