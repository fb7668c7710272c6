"""Reading a session back: its segment files as one, the messages of chosen topics decoded in recording order, and
an account of everything that is missing.

A session is its first file (`s1.mcap`) and the segments a restarted recorder continued it in (`s1.seg2.mcap`,
`s1.seg3.mcap`, ... with the same `session_id` in their `segment` metadata record). The analysis of a one-hour
session must not decode an hour of everything: topics are picked by channel, and each chunk is decompressed once and
walked record by record with struct (a Message record is opcode, length, channel id, sequence, log time, publish
time, data), so records of other channels cost a few hundred nanoseconds and are never decoded. Every chunk read
has its CRC checked, and `integrity()` checks the others: a damaged chunk is skipped and reported (byte range,
seconds). A segment without a summary (recorder killed, disk full) is read by scanning it (sessions/scan.py) and
marked cut short.
"""

from __future__ import annotations

import json
import re
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from mcap.exceptions import McapError
from mcap.reader import make_reader

from bridge import messages as m
from sessions.scan import OP_CHUNK, OP_MESSAGE, Lost, NotMcap, chunk_records, records, scan

_SEGMENT = re.compile(r"^(?P<stem>.+)\.seg(?P<n>[0-9]+)\.mcap$")
_MSG = struct.Struct("<HIQQ")


class SessionFileError(ValueError):
    """A file that is not a readable session; the message says what to do."""


def session_base(path: str | Path) -> Path:
    """The first file of the session `path` belongs to (itself, unless it is a later segment)."""
    path = Path(path)
    hit = _SEGMENT.match(path.name)
    return path.with_name(hit["stem"] + ".mcap") if hit else path


def segment_path(base: Path, index: int) -> Path:
    return base if index == 1 else base.with_name(f"{base.stem}.seg{index}.mcap")


def segment_indexes(path: str | Path) -> list[int]:
    """The segment numbers of the session that exist on disk, in order (1 is the first file)."""
    base = session_base(path)
    found = {1} if base.is_file() else set()
    for p in base.parent.glob(f"{base.stem}.seg*.mcap"):
        hit = _SEGMENT.match(p.name)
        if hit and hit["stem"] == base.stem and p.is_file():
            found.add(int(hit["n"]))
    return sorted(found)


@dataclass
class _Chunk:
    offset: int
    start_ns: int
    end_ns: int
    channels: set[int]


@dataclass
class Segment:
    """One file of a session."""

    path: Path
    index: int
    topics: dict[int, str] = field(default_factory=dict)            # channel id -> topic
    schemas: dict[int, str] = field(default_factory=dict)           # channel id -> schema name
    counts: Counter = field(default_factory=Counter)                # topic -> messages
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    message_count: int = 0
    chunks: list[_Chunk] = field(default_factory=list, repr=False)
    damaged: list[Lost] = field(default_factory=list)
    cut_short: bool = False                                         # no summary: the recorder never finished it
    _checked: set[int] = field(default_factory=set, repr=False)     # chunk offsets whose CRC was checked

    @classmethod
    def open(cls, path: Path, index: int) -> "Segment":
        try:
            with open(path, "rb") as f:
                summary = make_reader(f).get_summary()
                if summary is not None and summary.statistics is not None:
                    f.seek(0)
                    return cls._from_summary(path, index, summary, make_reader(f))
        except FileNotFoundError:
            raise SessionFileError(f"{path}: no such file") from None
        except IsADirectoryError:
            raise SessionFileError(f"{path}: a folder, not a session file") from None
        except (McapError, struct.error, EOFError, ValueError, KeyError):
            pass  # no usable summary: read the file itself
        return cls._from_scan(path, index)

    @classmethod
    def _from_summary(cls, path: Path, index: int, summary, reader) -> "Segment":
        seg = cls(path, index, message_count=summary.statistics.message_count)
        for cid, ch in summary.channels.items():
            seg.topics[cid] = ch.topic
            sch = summary.schemas.get(ch.schema_id)
            seg.schemas[cid] = sch.name if sch else ""
            seg.counts[ch.topic] += summary.statistics.channel_message_counts.get(cid, 0)
        seg.metadata = {md.name: dict(md.metadata) for md in reader.iter_metadata()}
        seg.chunks = [_Chunk(c.chunk_start_offset, c.message_start_time, c.message_end_time,
                             set(c.message_index_offsets)) for c in summary.chunk_indexes]
        return seg

    @classmethod
    def _from_scan(cls, path: Path, index: int) -> "Segment":
        try:
            s = scan(path)
        except NotMcap as exc:
            raise SessionFileError(f"{path}: not an MCAP recording ({exc})") from None
        seg = cls(path, index, message_count=s.message_count, damaged=[x for x in s.lost if not x.cut_off],
                  cut_short=s.data_end is None)
        for cid, (topic, _enc, sid, _meta) in s.channels.items():
            seg.topics[cid] = topic
            seg.schemas[cid] = s.schemas.get(sid, ("",))[0]
        for c in s.chunks:
            seg.chunks.append(_Chunk(c.offset, c.start_ns, c.end_ns, set(c.counts)))
            seg._checked.add(c.offset)
            for cid, n in c.counts.items():
                seg.counts[seg.topics.get(cid, "")] += n
        for name, values in s.metadata:
            seg.metadata[name] = values
        return seg

    @property
    def session_id(self) -> str:
        return self.metadata.get("segment", {}).get("session_id", "")

    @property
    def span_ns(self) -> tuple[int, int] | None:
        good = [c for c in self.chunks if c.offset not in {d.start for d in self.damaged}]
        return (min(c.start_ns for c in good), max(c.end_ns for c in good)) if good else None

    def _records(self, f, chunk: _Chunk) -> bytes | None:
        """The decompressed records of `chunk`, or None (and the chunk reported damaged) if they fail their CRC."""
        f.seek(chunk.offset)
        head, length = f.read(9), 0
        try:
            op, length = struct.unpack("<BQ", head)
            if op != OP_CHUNK:
                raise ValueError(f"no chunk record at {chunk.offset}")
            data = chunk_records(f.read(min(length, 1 << 31)))
        except (ValueError, struct.error) as exc:
            if chunk.offset not in {d.start for d in self.damaged}:
                self.damaged.append(Lost(chunk.offset, chunk.offset + 9 + length,
                                         str(exc), chunk.start_ns, chunk.end_ns))
            self._checked.add(chunk.offset)
            return None
        self._checked.add(chunk.offset)
        return data

    def raw(self, wanted: set[str]) -> Iterator[tuple[str, int, bytes]]:
        cids = {cid: t for cid, t in self.topics.items() if t in wanted}
        if not cids:
            return
        with open(self.path, "rb") as f:
            for chunk in sorted(self.chunks, key=lambda c: c.offset):
                if not cids.keys() & chunk.channels:
                    continue
                data = self._records(f, chunk)
                if data is None:
                    continue
                view = memoryview(data)
                for op, a, b in records(data):
                    if op == OP_MESSAGE:
                        cid, _seq, log_ns, _pub = _MSG.unpack_from(data, a)
                        topic = cids.get(cid)
                        if topic is not None:
                            yield topic, log_ns, view[a + 22:b]

    def verify(self) -> None:
        """Check the CRC of every chunk not read yet."""
        with open(self.path, "rb") as f:
            for chunk in self.chunks:
                if chunk.offset not in self._checked:
                    self._records(f, chunk)


def _dropped_per_run(segments: list[Segment]) -> dict[str, int]:
    """Messages each recorder run dropped: its last `recorder` record holds the run's totals (one run per
    `session.started_unix`; a restarted recorder is a new run)."""
    last: dict[str, int] = {}
    for seg in segments:
        rec = seg.metadata.get("recorder")
        if rec is not None:
            last[seg.metadata.get("session", {}).get("started_unix", "")] = int(rec.get("dropped") or 0)
    return {run: n for run, n in last.items() if n}


@dataclass
class SessionFile:
    """A session: one or more segment files read as one."""

    path: Path
    segments: list[Segment]
    counts: Counter = field(default_factory=Counter)                # topic -> messages
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    message_count: int = 0
    rig: str = "rig1"
    missing_segments: list[int] = field(default_factory=list)
    foreign: list[Path] = field(default_factory=list)               # named like a segment, another session's id

    @classmethod
    def open(cls, path: str | Path) -> "SessionFile":
        path = Path(path)
        if path.is_dir():
            raise SessionFileError(f"{path}: a folder, not a session file")
        if not path.is_file():
            raise SessionFileError(f"{path}: no such file")
        base = session_base(path)
        indexes = segment_indexes(base)
        segments = [Segment.open(segment_path(base, i), i) for i in indexes]
        ids = {s.session_id for s in segments if s.session_id}
        first_id = next((s.session_id for s in segments if s.session_id), "")
        out = cls(path, [s for s in segments if s.session_id in ("", first_id)])
        out.foreign = [s.path for s in segments if s.session_id not in ("", first_id)] if len(ids) > 1 else []
        out.missing_segments = [i for i in range(1, max(indexes) + 1) if i not in indexes]
        for seg in out.segments:
            out.message_count += seg.message_count
            out.counts.update(seg.counts)
            for name, values in seg.metadata.items():
                if name in ("session", "software"):  # the session's start: the first segment's
                    out.metadata.setdefault(name, values)
                else:  # what is known at the end (procedure, sources): the latest segment's
                    out.metadata[name] = values
        out.rig = out.metadata.get("session", {}).get("rig", out.rig)
        return out

    @property
    def channels(self) -> dict[str, set[str]]:
        """topic -> the schema names it was recorded with, over every segment."""
        out: dict[str, set[str]] = {}
        for seg in self.segments:
            for cid, topic in seg.topics.items():
                out.setdefault(topic, set()).add(seg.schemas.get(cid, ""))
        return out

    def key(self, relative: str) -> str:
        return f"tsat/{self.rig}/{relative}"

    def procedure_params(self) -> dict:
        raw = self.metadata.get("procedure", {}).get("params")
        return json.loads(raw) if raw else {}

    def raw(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, payload) of every message on `topics`, segment by segment, chunk by chunk."""
        for seg in self.segments:
            yield from seg.raw(topics)

    def messages(self, topics: set[str]) -> Iterator[tuple[str, m.Msg]]:
        """Decoded testbed messages on `topics` (payloads that do not decode are skipped)."""
        for topic, _ns, data in self.raw(topics):
            try:
                yield topic, m.decode(data)
            except m.DecodeError:
                continue

    def integrity(self) -> dict[str, Any]:
        """What is missing from the session: damaged chunks (byte ranges, seconds), segments cut short or absent,
        the time between segments (the recorder was down), messages the recorder said it dropped."""
        problems: list[str] = []
        damaged, missing_s = [], 0.0
        for seg in self.segments:
            seg.verify()
            for d in seg.damaged:
                secs = (d.end_ns - d.start_ns) * 1e-9
                missing_s += secs
                damaged.append({"file": seg.path.name, "bytes": [d.start, d.end], "reason": d.reason,
                                "seconds": round(secs, 3)})
            if seg.cut_short:
                problems.append(f"{seg.path.name} ended without its summary (recorder killed or disk fault): "
                                f"its last open chunk is lost; `hil sessions recover {seg.path}` indexes the rest")
            fault = seg.metadata.get("recorder", {}).get("disk_fault")
            if fault:
                problems.append(f"{seg.path.name} was stopped by a disk fault: {fault}")
        for run, dropped in _dropped_per_run(self.segments).items():
            problems.append(f"the recorder (run started {run}) dropped {dropped} message(s), counted by topic in "
                            f"its `recorder` record")
        if damaged:
            problems.append(f"{len(damaged)} damaged chunk(s), {sum(d['bytes'][1] - d['bytes'][0] for d in damaged)}"
                            f" bytes, {missing_s:.1f} s of messages unreadable")
        if self.missing_segments:
            problems.append(f"segment(s) {', '.join(map(str, self.missing_segments))} missing")
        gaps = []
        spans = [(seg, seg.span_ns) for seg in self.segments]
        spans = [(seg, sp) for seg, sp in spans if sp is not None]
        for (a, sa), (b, sb) in zip(spans, spans[1:]):
            gap = max(0.0, (sb[0] - sa[1]) * 1e-9)
            gaps.append({"after": a.path.name, "before": b.path.name, "seconds": round(gap, 3)})
            missing_s += gap
        if gaps:
            problems.append(f"recording interrupted {len(gaps)} time(s) (recorder restart or disk fault): "
                            f"{sum(g['seconds'] for g in gaps):.1f} s between segments not recorded")
        for p in self.foreign:
            problems.append(f"{p.name} belongs to another session (its session id differs): left out")
        status = "damaged" if damaged else ("incomplete" if problems else "complete")
        return {"status": status, "segments": [s.path.name for s in self.segments], "damaged_chunks": damaged,
                "gaps": gaps, "missing_s": round(missing_s, 3), "problems": problems}
