"""Reading an MCAP file that may be cut short or damaged: record by record, every chunk's CRC checked, resynchronising
past what does not parse.

The summary of a healthy file says where everything is; a file the recorder never finished (killed, disk full) has
none, and a file with a flipped block has a chunk whose CRC fails. Both are read here from the bytes: every
top-level record is checked for a known opcode and a length inside the file, every chunk is decompressed (bounded by
its declared size) and its records' CRC compared. What does not pass becomes a `Lost` byte range, and reading goes on
at the next offset where a chunk, metadata or data-end record parses (and, for a chunk, passes its CRC). So a block
of garbage costs exactly the chunks it touches, and what is lost is counted with its byte range.
"""

from __future__ import annotations

import mmap
import struct
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import zstandard

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_ATTACHMENT, OP_METADATA, OP_DATA_END = 0x07, 0x09, 0x0C, 0x0F
_KNOWN = set(range(0x01, 0x11))
_RESYNC = (OP_CHUNK, OP_METADATA, OP_DATA_END)
MAX_CHUNK_BYTES = 1 << 30  # a chunk declaring more uncompressed bytes than this is damage, not data
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")


class NotMcap(ValueError):
    """The input is no MCAP recording at all (no magic, or nothing readable after it)."""


@dataclass
class Lost:
    start: int          # byte range [start, end) of the file that could not be read
    end: int
    reason: str
    start_ns: int = 0   # log-time span of a damaged chunk whose header was still legible (0 when unknown)
    end_ns: int = 0
    cut_off: bool = False  # the file ends inside this record: cut short, rather than damaged


@dataclass
class ScannedChunk:
    offset: int
    length: int         # of the whole record
    start_ns: int
    end_ns: int
    counts: Counter     # channel id -> messages
    compression: str = ""
    compressed_size: int = 0
    uncompressed_size: int = 0
    message_index: dict[int, int] = field(default_factory=dict)  # channel id -> offset of its MessageIndex record
    message_index_length: int = 0


@dataclass
class Scan:
    path: Path
    size: int
    profile: str = ""
    library: str = ""
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)      # id -> name, encoding, data
    channels: dict[int, tuple[str, str, int, dict]] = field(default_factory=dict)  # id -> topic, enc, schema, meta
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    metadata_at: list[tuple[int, int]] = field(default_factory=list)  # (offset, record length) of each metadata
    chunks: list[ScannedChunk] = field(default_factory=list)
    lost: list[Lost] = field(default_factory=list)
    data_end: int | None = None     # offset of the DataEnd record: the data section was finished
    footer: bool = False

    @property
    def complete(self) -> bool:
        return self.data_end is not None and not self.lost

    @property
    def message_count(self) -> int:
        return sum(sum(c.counts.values()) for c in self.chunks)


def _string(buf, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    if pos + 4 + n > len(buf):
        raise struct.error("string beyond its record")
    return bytes(buf[pos + 4:pos + 4 + n]).decode("utf-8"), pos + 4 + n


def _map(buf, pos: int) -> tuple[dict[str, str], int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    end, pos, out = pos + 4 + n, pos + 4, {}
    if end > len(buf):
        raise struct.error("map beyond its record")
    while pos < end:
        k, pos = _string(buf, pos)
        v, pos = _string(buf, pos)
        out[k] = v
    return out, end


def chunk_records(body, start: int = 0) -> bytes:
    """The decompressed records of a chunk record body, CRC checked; raises ValueError if they are damaged."""
    _s, _e, usize, crc = struct.unpack_from("<QQQI", body, start)
    compression, pos = _string(body, start + 28)
    (rlen,) = struct.unpack_from("<Q", body, pos)
    data = bytes(body[pos + 8:pos + 8 + rlen])
    if len(data) != rlen or usize > MAX_CHUNK_BYTES:
        raise ValueError("chunk length inconsistent")
    if compression == "zstd":
        try:
            data = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        except zstandard.ZstdError as exc:
            raise ValueError(f"chunk does not decompress ({exc})") from None
    elif compression:
        raise ValueError(f"chunk compression {compression!r} not supported")
    if len(data) != usize:
        raise ValueError("chunk size differs from its header")
    if crc and zlib.crc32(data) != crc:
        raise ValueError("chunk CRC mismatch")
    return data


def records(buf, pos: int = 0, end: int | None = None) -> Iterator[tuple[int, int, int]]:
    """(opcode, body start, body end) of each record in buf[pos:end]; raises struct.error on a record cut off."""
    end = len(buf) if end is None else end
    while pos < end:
        op, length = _REC.unpack_from(buf, pos)
        if pos + 9 + length > end:
            raise struct.error(f"record 0x{op:02x} at {pos} runs past the end")
        yield op, pos + 9, pos + 9 + length
        pos += 9 + length


class _Reader:
    def __init__(self, path: Path, buf) -> None:
        self.scan = Scan(path, len(buf))
        self.buf = buf

    def definition(self, op: int, buf, a: int) -> None:
        """A schema or channel record, wherever it appears (in a chunk or at the top level)."""
        s = self.scan
        if op == OP_SCHEMA:
            (sid,) = struct.unpack_from("<H", buf, a)
            name, p = _string(buf, a + 2)
            enc, p = _string(buf, p)
            (n,) = struct.unpack_from("<I", buf, p)
            s.schemas.setdefault(sid, (name, enc, bytes(buf[p + 4:p + 4 + n])))
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", buf, a)
            topic, p = _string(buf, a + 4)
            enc, p = _string(buf, p)
            meta, _ = _map(buf, p)
            s.channels.setdefault(cid, (topic, enc, sid, meta))

    def chunk(self, pos: int, a: int, b: int) -> None:
        start_ns, end_ns, usize = struct.unpack_from("<QQQ", self.buf, a)
        compression, p = _string(self.buf, a + 28)
        (csize,) = struct.unpack_from("<Q", self.buf, p)
        data = chunk_records(self.buf[a:b])
        counts: Counter = Counter()
        for op, x, y in records(data):
            if op == OP_MESSAGE:
                counts[struct.unpack_from("<H", data, x)[0]] += 1
            else:
                self.definition(op, data, x)
        self.scan.chunks.append(ScannedChunk(pos, b - pos, start_ns, end_ns, counts, compression, csize, usize))

    def top(self, op: int, pos: int, a: int, b: int) -> None:
        buf, s = self.buf, self.scan
        if op == OP_CHUNK:
            self.chunk(pos, a, b)
        elif op in (OP_SCHEMA, OP_CHANNEL):
            self.definition(op, buf, a)
        elif op == OP_METADATA:
            name, p = _string(buf, a)
            meta, _ = _map(buf, p)
            s.metadata.append((name, meta))
            s.metadata_at.append((pos, b - pos))
        elif op == OP_MESSAGE_INDEX and s.chunks and pos == s.chunks[-1].offset + s.chunks[-1].length + \
                s.chunks[-1].message_index_length:  # the indexes that directly follow their chunk
            last = s.chunks[-1]
            last.message_index.setdefault(struct.unpack_from("<H", buf, a)[0], pos)
            last.message_index_length += b - pos
        elif op == OP_HEADER:
            s.profile, p = _string(buf, a)
            s.library, _ = _string(buf, p)
        elif op == OP_DATA_END:
            s.data_end = pos

    def plausible(self, pos: int) -> bool:
        """Whether a record that resynchronisation may restart at begins at `pos` and reads whole."""
        op, length = _REC.unpack_from(self.buf, pos)
        if op not in _RESYNC or pos + 9 + length > len(self.buf):
            return False
        a, b = pos + 9, pos + 9 + length
        try:
            if op == OP_CHUNK:
                chunk_records(self.buf[a:b])
            elif op == OP_METADATA:
                _map(self.buf, _string(self.buf, a)[1])
            elif length != 4:
                return False
        except (ValueError, struct.error, UnicodeDecodeError):
            return False
        return True

    def resync(self, pos: int) -> int:
        """The next offset after `pos` where a chunk, metadata or data-end record reads whole (len(buf): none)."""
        buf, n = self.buf, len(self.buf)
        candidates = [buf.find(bytes([op]), pos + 1) for op in _RESYNC]
        while True:
            live = [c for c in candidates if 0 <= c <= n - 9]
            if not live:
                return n
            c = min(live)
            if self.plausible(c):
                return c
            i = candidates.index(c)
            candidates[i] = buf.find(bytes([buf[c]]), c + 1)

    def run(self) -> Scan:
        buf, s = self.buf, self.scan
        pos, n = len(MAGIC), len(buf)
        while pos < n:
            if s.data_end is not None:  # the summary: its repeated schemas and channels, then the footer
                try:
                    for op, a, _b in records(buf, pos, n - len(MAGIC)):
                        self.definition(op, buf, a)
                        s.footer = op == OP_FOOTER
                except (struct.error, UnicodeDecodeError):
                    pass  # a damaged summary: the data section, already read, is what counts
                return s
            reason, cut = "", False
            if pos + 9 > n:
                reason, cut = "file ends inside a record header", True
            else:
                op, length = _REC.unpack_from(buf, pos)
                if op not in _KNOWN:
                    reason = f"no record at {pos} (opcode 0x{op:02x})"
                elif pos + 9 + length > n:
                    reason, cut = f"record 0x{op:02x} cut off by the end of the file", True
                else:
                    try:
                        self.top(op, pos, pos + 9, pos + 9 + length)
                        pos += 9 + length
                        continue
                    except (ValueError, struct.error, UnicodeDecodeError) as exc:
                        reason = f"record 0x{op:02x}: {exc}"
            nxt = self.resync(pos)
            lost = Lost(pos, nxt, reason, cut_off=cut and nxt == n)
            if pos + 25 <= n and buf[pos] == OP_CHUNK:  # a damaged chunk whose times are legible: say which seconds
                lost.start_ns, lost.end_ns = struct.unpack_from("<QQ", buf, pos + 9)
                if not 0 <= lost.end_ns - lost.start_ns < 3600 * 10**9:
                    lost.start_ns = lost.end_ns = 0
            s.lost.append(lost)
            pos = nxt
        return s


def scan(path: str | Path) -> Scan:
    """Everything readable in `path`; raises NotMcap if it does not start like an MCAP file or holds no record."""
    path = Path(path)
    with open(path, "rb") as f:
        size = f.seek(0, 2)
        if size < len(MAGIC) + 9:
            raise NotMcap(f"{size} bytes: too short for an MCAP recording")
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            if buf[:len(MAGIC)] != MAGIC:
                raise NotMcap("no MCAP magic at the start")
            s = _Reader(path, buf).run()
    if not s.chunks and not s.metadata:
        raise NotMcap("no message or metadata record in it")
    return s


def head_metadata(path: str | Path, name: str) -> dict[str, str] | None:
    """The first metadata record `name` before the first chunk (the recorder writes its session records there)."""
    with open(path, "rb") as f:
        buf = f.read(1 << 20)
    if buf[:len(MAGIC)] != MAGIC:
        return None
    try:
        for op, a, _b in records(buf, len(MAGIC)):
            if op == OP_CHUNK:
                return None
            if op == OP_METADATA:
                rec, p = _string(buf, a)
                if rec == name:
                    return _map(buf, p)[0]
    except (struct.error, UnicodeDecodeError):
        return None
    return None
