"""The one telemetry/command dictionary: records <-> CAN frames, driven only by the DBC file.

A record is one DBC message. It starts with the signal `seq` (8 bit, +1 per record sent); a record
that does not fit one frame has the multiplexer signal `frame` and is sent as frames 0..N-1 in order,
each carrying the same seq. A user with a different FSW edits the DBC, never this code.
"""

from __future__ import annotations

import math
import numbers
import random
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import can
import cantools
from cantools.database.can.message import Message as DbcMessage

from fsw_link.stats import LinkStats

DEFAULT_DBC = Path(__file__).with_name("tsat.dbc")
SEQ = "seq"
FRAME = "frame"
SEQ_MODULO = 256
EM_NODE = "EM"  # DBC sender of telemetry; everything else is sent by the testbed


class DictionaryError(ValueError):
    """The DBC breaks a link convention, or a record does not fit its DBC message."""


@dataclass(slots=True)
class Record:
    """One complete record: the DBC message name and its signal values (physical units, no seq/frame).

    `seq` is the link sequence number it was sent with; `t` the testbed time its last frame arrived;
    `t_capture` that frame's own time stamp (the CAN interface's, or the CAN log's on replay).
    """

    name: str
    values: dict[str, float]
    seq: int | None = None
    t: float | None = None
    t_capture: float | None = None

    def array(self, prefix: str) -> list[float]:
        """The thesis's arrays (att_quat[4], thr_cmd[8], ...) are signals prefix_0..prefix_n-1."""
        out: list[float] = []
        while (key := f"{prefix}_{len(out)}") in self.values:
            out.append(self.values[key])
        return out


@dataclass(slots=True)
class RecordSpec:
    """What the link needs to know of one DBC message, worked out once at load."""

    message: DbcMessage
    frames: int
    frame_signals: list[tuple[str, ...]]  # signal names carried by each frame index, without seq/frame
    limits: list[tuple[str, float, float]] = field(default_factory=list)  # signals whose raw range exceeds [min|max]
    bounds: dict[str, tuple[float, float, frozenset[int]]] = field(default_factory=dict)  # what encode accepts
    name: str = field(init=False)
    length: int = field(init=False)
    is_telemetry: bool = field(init=False)

    def __post_init__(self) -> None:
        self.name, self.length = self.message.name, self.message.length
        self.is_telemetry = EM_NODE in self.message.senders

    def frame_data(self, index: int, values: Mapping[str, float], seq: int) -> dict[str, float]:
        """The signals cantools encodes into frame `index` of this record: its share of `values`, the sequence
        number and, for a record of several frames, the frame's multiplexer."""
        data = {s: values[s] for s in self.frame_signals[index]}
        data[SEQ] = seq % SEQ_MODULO
        if self.frames > 1:
            data[FRAME] = index
        return data


class Dictionary:
    """The link dictionary read from a DBC file with cantools."""

    def __init__(self, db: cantools.database.can.Database, path: Path):
        self.path = path
        self.db = db
        self.specs: dict[str, RecordSpec] = {}
        self.by_id: dict[tuple[int, bool], RecordSpec] = {}
        for message in db.messages:
            spec = _spec(message, path)
            self.specs[message.name] = spec
            self.by_id[(message.frame_id, message.is_extended_frame)] = spec

    @classmethod
    def load(cls, path: str | Path | None = None) -> Dictionary:
        path = Path(path) if path is not None else DEFAULT_DBC
        try:
            db = cantools.database.load_file(str(path), database_format="dbc", strict=True)
        except (OSError, cantools.database.UnsupportedDatabaseFormatError) as exc:
            raise DictionaryError(f"{path}: cannot read the link dictionary: {exc}") from exc
        return cls(db, path)

    @property
    def telemetry(self) -> list[str]:
        return [name for name, spec in self.specs.items() if spec.is_telemetry]

    @property
    def commands(self) -> list[str]:
        """Everything the testbed sends: ground commands and sensor injections."""
        return [name for name, spec in self.specs.items() if not spec.is_telemetry]

    def spec(self, name: str) -> RecordSpec:
        try:
            return self.specs[name]
        except KeyError:
            raise DictionaryError(f"{self.path}: no record {name!r} (known: {', '.join(self.specs)})") from None

    def signals(self, name: str) -> list[str]:
        return [s for names in self.spec(name).frame_signals for s in names]

    def encode(self, record: Record | str, values: Mapping[str, float] | None = None,
               seq: int = 0) -> list[can.Message]:
        """A record (or a name and its values) as the frames that carry it, in sending order."""
        if isinstance(record, Record):
            name, values = record.name, record.values
            seq = record.seq if record.seq is not None else seq
        else:
            name = record
        spec = self.spec(name)
        values = values or {}
        missing = [s for s in self.signals(name) if s not in values]
        if missing:
            raise DictionaryError(f"record {name} lacks signals: {', '.join(missing)}")
        message = spec.message
        checked = {s: self._checked(spec, s, values[s]) for s in self.signals(name)}
        frames = []
        for index in range(spec.frames):
            data = spec.frame_data(index, checked, seq)
            try:  # the range is checked by _checked; cantools' strict check would repeat it
                payload = message.encode(data, strict=False, padding=True)
            except (cantools.database.EncodeError, ValueError) as exc:
                raise DictionaryError(f"record {name} frame {index}: {exc}") from exc
            frames.append(can.Message(arbitration_id=message.frame_id, is_extended_id=message.is_extended_frame,
                                      data=payload, is_fd=len(payload) > 8))
        return frames

    @staticmethod
    def _checked(spec: RecordSpec, signal: str, value: object) -> float:
        """`value` as cantools encodes it, if the DBC can carry it (its range, or a raw value its table names)."""
        if type(value) is not float:  # the common case first: an isinstance against the ABC costs more than it
            if not isinstance(value, numbers.Real):  # numpy scalars are Real too
                raise DictionaryError(f"record {spec.name}: signal {signal} must be a finite number, got {value!r}")
            value = float(value)  # cantools takes anything but int and float for a named choice
        lo, hi, named = spec.bounds[signal]
        if not lo <= value <= hi:
            if not math.isfinite(value):
                raise DictionaryError(f"record {spec.name}: signal {signal} must be a finite number, got {value!r}")
            if spec.message.get_signal_by_name(signal).conversion.numeric_scaled_to_raw(value) not in named:
                side = f"greater than or equal to {lo}" if value < lo else f"smaller than or equal to {hi}"
                raise DictionaryError(f"record {spec.name}: signal {signal} must be {side} (the DBC range), "
                                      f"got {value!r}")
        return value

    def sample(self, name: str, rng: random.Random) -> dict[str, float]:
        """Random values that every signal of `name` carries exactly, to exercise a link end to end."""
        values: dict[str, float] = {}
        for s in self.spec(name).message.signals:
            if s.name in (SEQ, FRAME):
                continue
            if s.is_float:
                wide = rng.uniform(max(s.minimum, -1e3), min(s.maximum, 1e3))
                values[s.name] = struct.unpack("<f", struct.pack("<f", wide))[0]
            else:
                lowest, highest = ((limit - s.offset) / s.scale for limit in (s.minimum, s.maximum))
                raw = rng.randint(math.ceil(lowest), math.floor(highest))
                values[s.name] = s.conversion.raw_to_scaled(raw, False)
        return values

    def assembler(self, stats: LinkStats | None = None) -> RecordAssembler:
        return RecordAssembler(self, stats if stats is not None else LinkStats())


def _spec(message: DbcMessage, path: Path) -> RecordSpec:
    """Check one DBC message against the link conventions, with an error naming message and file."""
    where = f"{path}: message {message.name}"
    names = {s.name: s for s in message.signals}
    seq = names.get(SEQ)
    if seq is None or seq.length != 8 or seq.is_multiplexer or seq.multiplexer_ids:
        raise DictionaryError(f"{where}: needs a plain 8-bit signal {SEQ!r}")
    muxes = [s for s in message.signals if s.is_multiplexer]
    if muxes and (len(muxes) > 1 or muxes[0].name != FRAME):
        raise DictionaryError(f"{where}: the only multiplexer allowed is {FRAME!r}")
    if not muxes:
        frame_signals = [tuple(s.name for s in message.signals if s.name != SEQ)]
    else:
        by_index: dict[int, list[str]] = {}
        for s in message.signals:
            if s.name in (SEQ, FRAME):
                continue
            if not s.multiplexer_ids or s.multiplexer_signal != FRAME or len(s.multiplexer_ids) != 1:
                raise DictionaryError(f"{where}: signal {s.name} must belong to exactly one {FRAME} index")
            by_index.setdefault(s.multiplexer_ids[0], []).append(s.name)
        if sorted(by_index) != list(range(len(by_index))):
            raise DictionaryError(f"{where}: {FRAME} indices must be 0..N-1, got {sorted(by_index)}")
        frame_signals = [tuple(by_index[i]) for i in range(len(by_index))]
    flat = [n for group in frame_signals for n in group]
    if len(flat) != len(set(flat)):
        raise DictionaryError(f"{where}: a signal name appears in two frames")
    return RecordSpec(message, len(frame_signals), frame_signals, _limits(message), _bounds(message))


def _bounds(message: DbcMessage) -> dict[str, tuple[float, float, frozenset[int]]]:
    """Per signal, the range `Dictionary.encode` accepts and the raw values named in its value table (accepted
    whatever the range): cantools' strict check, worked out once at load instead of on every frame (3x the cost
    of the encode itself)."""
    out = {}
    for s in message.signals:
        if s.name in (SEQ, FRAME):
            continue
        tol = abs(s.conversion.scale) * 1e-6  # cantools' own tolerance
        out[s.name] = (-math.inf if s.minimum is None else s.minimum - tol,
                       math.inf if s.maximum is None else s.maximum + tol,
                       frozenset(s.conversion.choices or ()))
    return out


def _limits(message: DbcMessage) -> list[tuple[str, float, float]]:
    """Signals whose raw bits can express values outside the DBC range: only these need checking."""
    limits = []
    for s in message.signals:
        if s.name in (SEQ, FRAME) or s.minimum is None or s.maximum is None:
            continue
        if s.is_float:
            limits.append((s.name, s.minimum, s.maximum))
            continue
        raw_lo = -(1 << (s.length - 1)) if s.is_signed else 0
        raw_hi = (1 << (s.length - 1)) - 1 if s.is_signed else (1 << s.length) - 1
        lo, hi = sorted((s.conversion.raw_to_scaled(raw_lo, False), s.conversion.raw_to_scaled(raw_hi, False)))
        half_lsb = abs(s.scale) / 2  # a DBC range written to the last raw step must not reject that step
        if lo < s.minimum - half_lsb or hi > s.maximum + half_lsb:
            limits.append((s.name, s.minimum - half_lsb, s.maximum + half_lsb))
    return limits


@dataclass(slots=True)
class _Partial:
    seq: int
    next_index: int
    values: dict[str, float]


class RecordAssembler:
    """Frames in, complete and consistent records out; everything unusable is counted in `stats`."""

    def __init__(self, dictionary: Dictionary, stats: LinkStats):
        self.dictionary = dictionary
        self.stats = stats
        self._partial: dict[str, _Partial] = {}
        self._last_seq: dict[str, int] = {}

    def push(self, frame: can.Message, t: float | None = None) -> Record | None:
        stats = self.stats
        spec = self.dictionary.by_id.get((frame.arbitration_id, frame.is_extended_id))
        if spec is None:
            stats.unknown_ids += 1
            return None
        if len(frame.data) != spec.length:
            stats.malformed_lengths += 1
            return None
        stats.frames_good += 1
        name = spec.name
        try:
            decoded = spec.message.decode_simple(bytes(frame.data), decode_choices=False)
        except cantools.database.DecodeError:  # a frame index the record does not have
            self._abandon(name)
            return None
        seq = decoded.pop(SEQ)
        index = decoded.pop(FRAME, 0)
        partials = self._partial
        partial = partials.get(name)
        if index == 0:
            if partial is not None:  # the previous record never got its last frame
                stats.out_of_sequence += 1
            partial = partials[name] = _Partial(seq, 0, decoded)
        elif partial is None or partial.seq != seq or partial.next_index != index:
            self._abandon(name)
            return None
        else:
            partial.values.update(decoded)
        partial.next_index += 1
        if partial.next_index < spec.frames:
            return None
        del partials[name]
        return self._publish(spec, partial, t, frame.timestamp)

    def _abandon(self, name: str) -> None:
        self.stats.out_of_sequence += 1
        self._partial.pop(name, None)

    def _publish(self, spec: RecordSpec, partial: _Partial, t: float | None, t_capture: float) -> Record | None:
        values = partial.values
        for name, lo, hi in spec.limits:
            if not lo <= values[name] <= hi:  # NaN fails too
                self.stats.out_of_range += 1
                return None
        last = self._last_seq.get(spec.name)
        if last is not None:
            self.stats.records_skipped += (partial.seq - last - 1) % SEQ_MODULO
        self._last_seq[spec.name] = partial.seq
        self.stats.records_published += 1
        return Record(spec.name, values, partial.seq, t, t_capture)

