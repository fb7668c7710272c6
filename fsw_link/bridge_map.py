"""Where the link dictionary meets the bridge's message types, as written in bridge_map.toml.

Telemetry records become EmStatus/EmSensors/EmAttitude/EmControl and PpuTelemetry; GroundCommand, SensorInjection
and PpuCommand become command records. Everything is checked at load against both the DBC and the message types, so
a mistake in either shows at start with the file and key, not as a silent zero in a recording.
"""

from __future__ import annotations

import math
import random
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec

from bridge import messages as m
from bridge.hazards import Hazard, parse
from bridge.keys import EM_RECORDS, Keys, message_type_for
from bridge.tables import ConfigError
from fsw_link.dictionary import Dictionary, DictionaryError, Record

DEFAULT_MAP = Path(__file__).with_name("bridge_map.toml")
DOUBLE_ARGS = 4  # a fswcmd row's double arguments (A.7)
FILLED_BY_LINK = ("t", "source", "t_capture")  # message fields the link fills, not the map


class MapError(ValueError):
    """bridge_map.toml disagrees with the dictionary or the message types, or a bus message cannot be sent."""


@dataclass(frozen=True, slots=True)
class SignalRef:
    """One telemetry field's source: `RECORD.signal`, `RECORD.prefix_*`, `RECORD.signal&MASK` or `RECORD.seq`."""

    record: str
    signal: str
    kind: str  # value | array | mask | seq
    mask: int = 0

    def read(self, records: Mapping[str, Record]) -> Any:
        record = records[self.record]
        if self.kind == "seq":
            return record.seq
        if self.kind == "array":
            return record.array(self.signal)
        value = record.values[self.signal]
        return bool(int(value) & self.mask) if self.kind == "mask" else value


@dataclass(frozen=True, slots=True)
class TelemetryMessage:
    """One bridge message built from the records of one cycle."""

    name: str  # the table's name: em/telemetry/<name> unless `key` says otherwise
    key: str  # relative to tsat/<rig>/
    msg_type: type[m.Msg]
    fields: dict[str, SignalRef]
    records: frozenset[str]
    bool_fields: frozenset[str]

    def build(self, records: Mapping[str, Record], t: float, source: str, t_capture: float | None = None) -> m.Msg:
        data: dict[str, Any] = {"t": t, "source": source, "t_capture": t_capture}
        for name, ref in self.fields.items():
            value = ref.read(records)
            data[name] = bool(value) if name in self.bool_fields else value
        return msgspec.convert(data, self.msg_type, strict=False)


@dataclass(frozen=True, slots=True)
class CommandRecord:
    """How one bus command fills one record: bus field -> signal (`value` may name an array `prefix_*`)."""

    record: str
    signals: dict[str, str | list[str]]


class BridgeMap:
    """bridge_map.toml, checked against a dictionary."""

    def __init__(self, config: Mapping[str, Any], dictionary: Dictionary, path: Path):
        self.path, self.dictionary = path, dictionary
        self.cycle_start = _record(dictionary, _get(config, "cycle_start", str, path), f"{path}: cycle_start")
        self.telemetry = [self._telemetry(name, fields)
                          for name, fields in _get(config, "telemetry", dict, path).items()]
        self.command = self._command_record(_get(config, "command", dict, path), "command",
                                            {"t_exec", "num", "int_arg", "args"})
        self.inject = {channel: self._command_record(spec, f"inject.{channel}", {"value", "active"}, {"face"})
                       for channel, spec in _get(config, "inject", dict, path).items()}
        self.ppu_command = self._command_record(_get(config, "ppu_command", dict, path), "ppu_command", {"hv_on"})
        choices = dictionary.spec(self.command.record).message.get_signal_by_name(self.command.signals["num"]).choices
        self.command_numbers = {str(name): int(number) for number, name in (choices or {}).items()}
        self.hazards = self._hazards(config.get("hazard", []))
        self._check_by_example()

    @classmethod
    def load(cls, path: str | Path | None = None, dictionary: Dictionary | None = None) -> BridgeMap:
        path = Path(path) if path is not None else DEFAULT_MAP
        try:
            config = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise MapError(f"{path}: {exc}") from exc
        return cls(config, dictionary if dictionary is not None else Dictionary.load(), path)

    # --- load-time checks ---------------------------------------------------------------------------------------

    def _telemetry(self, name: str, fields: Any) -> TelemetryMessage:
        where = f"{self.path}: [telemetry.{name}]"
        if not isinstance(fields, dict):
            raise MapError(f"{where}: expected a table of field = \"RECORD.signal\"")
        fields = dict(fields)
        key = fields.pop("key", None)
        if key is None:
            msg_type = message_type_for(Keys().em_telemetry(name)) if name in EM_RECORDS else None
            if msg_type is None:
                raise MapError(f"{where}: expected a table named after an EM record key ({', '.join(EM_RECORDS)}) "
                               "or one that names its key")
            key = Keys().relative(Keys().em_telemetry(name))
        elif not isinstance(key, str) or (msg_type := message_type_for(Keys().at(key))) is None:
            raise MapError(f"{where} key: {key!r} is no key of the bridge's scheme with a message type")
        info = {f.name: f for f in msgspec.structs.fields(msg_type) if f.name not in FILLED_BY_LINK}
        unknown = sorted(set(fields) - set(info))
        if unknown:
            raise MapError(f"{where}: {msg_type.__name__} has no field {', '.join(unknown)}")
        missing = sorted(n for n, f in info.items() if n not in fields and f.required)
        if missing:
            raise MapError(f"{where}: {msg_type.__name__} needs {', '.join(missing)}")
        refs = {field: self._ref(text, f"{where} {field}") for field, text in fields.items()}
        return TelemetryMessage(name, key, msg_type, refs, frozenset(r.record for r in refs.values()),
                                frozenset(n for n, f in info.items() if f.type is bool))

    def _ref(self, text: Any, where: str) -> SignalRef:
        if not isinstance(text, str) or "." not in text:
            raise MapError(f"{where}: expected \"RECORD.signal\", got {text!r}")
        record, _, signal = text.partition(".")
        _record(self.dictionary, record, where)
        if signal == "seq":
            return SignalRef(record, signal, "seq")
        signal, _, mask = signal.partition("&")
        kind = "mask" if mask else "array" if signal.endswith("_*") else "value"
        signal = signal.removesuffix("*")
        _signal(self.dictionary, record, signal + "0" if kind == "array" else signal, where)
        try:
            return SignalRef(record, signal.removesuffix("_"), kind, int(mask, 0) if mask else 0)
        except ValueError:
            raise MapError(f"{where}: mask {mask!r} is not an integer") from None

    def _command_record(self, spec: Any, section: str, required: set[str],
                        optional: frozenset[str] | set[str] = frozenset()) -> CommandRecord:
        where = f"{self.path}: [{section}]"
        if not isinstance(spec, dict) or "record" not in spec:
            raise MapError(f"{where}: needs record = \"NAME\"")
        record = _record(self.dictionary, spec["record"], f"{where} record")
        signals = {k: v for k, v in spec.items() if k != "record"}
        if not required <= set(signals) <= required | set(optional):
            may = f" and may have {', '.join(sorted(optional))}" if optional else ""
            raise MapError(f"{where}: needs {', '.join(sorted(required))}{may}, got {', '.join(sorted(signals))}")
        for key, names in signals.items():
            for name in names if isinstance(names, list) else [names]:
                if not isinstance(name, str) or not _expand(self.dictionary, record, name):
                    raise MapError(f"{where} {key}: record {record} has no signal {name!r}")
        return CommandRecord(record, signals)

    def _hazards(self, entries: Any) -> list[Hazard]:
        """The hazardous ground commands: the bridge's rule form, each naming a command the dictionary knows."""
        try:
            rules = parse(entries, str(self.path))
        except ConfigError as exc:
            raise MapError(str(exc)) from None
        for i, rule in enumerate(rules):
            named = [c.value for c in rule.when if c.path == ("command",)]
            if rule.message is not m.GroundCommand or not named or any(
                    v not in self.command_numbers for v in (named[0] if isinstance(named[0], list) else named)):
                raise MapError(f"{self.path}: [hazard[{i}]] must be a GroundCommand rule whose `command` names the "
                               f"dictionary's commands ({', '.join(self.command_numbers)})")
        return rules

    def _check_by_example(self) -> None:
        """Build every message from sample records, so a shape mismatch (tuple of 4 from 3 signals) fails now."""
        rng = random.Random(0)
        records = {name: Record(name, self.dictionary.sample(name, rng), 0, 0.0) for name in self.dictionary.specs}
        for tm in self.telemetry:
            try:
                tm.build(records, 0.0, "hw")
            except msgspec.ValidationError as exc:
                where = f"{self.path}: [telemetry.{tm.name}]"
                raise MapError(f"{where} does not fit {tm.msg_type.__name__}: {exc}") from None
        if not isinstance(self.command.signals["args"], list) or len(self.command.signals["args"]) != DOUBLE_ARGS:
            raise MapError(f"{self.path}: [command] args must list {DOUBLE_ARGS} signals (the fswcmd double args)")

    # --- bus -> records -------------------------------------------------------------------------------------------

    def ground_command(self, msg: m.GroundCommand) -> tuple[str, dict[str, float]]:
        """The record of a ground command; MapError for a command name the dictionary does not know."""
        number = self.command_numbers.get(msg.command)
        if number is None:
            raise MapError(f"unknown ground command {msg.command!r} (known: {', '.join(self.command_numbers)})")
        s = self.command.signals
        values = {s["t_exec"]: max(0.0, msg.t_exec), s["num"]: number, s["int_arg"]: msg.int_arg}
        values.update(zip(s["args"], msg.args))
        return self.command.record, values

    def injection(self, msg: m.SensorInjection) -> tuple[str, dict[str, float]]:
        """The record of a sensor injection; MapError for an unknown channel or the wrong number of values.

        An injection with active=False hands the channel back to the EM's own sensor; its values are ignored."""
        spec = self.inject.get(msg.channel)
        if spec is None:
            raise MapError(f"unknown injection channel {msg.channel!r} (known: {', '.join(self.inject)})")
        names = _expand(self.dictionary, spec.record, spec.signals["value"])
        if msg.active and (len(msg.values) != len(names) or not all(math.isfinite(v) for v in msg.values)):
            raise MapError(f"injection {msg.channel}: expected {len(names)} finite value(s), got {msg.values}")
        values: dict[str, float] = dict(zip(names, msg.values if msg.active else [0.0] * len(names)))
        values[spec.signals["active"]] = 1 if msg.active else 0
        if "face" in spec.signals:
            values[spec.signals["face"]] = msg.face
        return spec.record, values

    def hv_command(self, msg: m.PpuCommand) -> tuple[str, dict[str, float]]:
        """The record switching the PPU's high voltage."""
        return self.ppu_command.record, {self.ppu_command.signals["hv_on"]: 1 if msg.hv_on else 0}

    def cycle(self, source: str = "hw") -> CycleAssembler:
        return CycleAssembler(self, source)


class CycleAssembler:
    """Records of one control cycle in, bridge messages out as soon as each has all its records."""

    def __init__(self, bridge_map: BridgeMap, source: str):
        self.map, self.source = bridge_map, source
        self._records: dict[str, Record] = {}
        self._start: Record | None = None

    def push(self, record: Record) -> list[tuple[str, m.Msg]]:
        """(em record key, message) pairs completed by `record`; stamped with the cycle start's `t` and `t_capture`."""
        if record.name == self.map.cycle_start:
            self._records, self._start = {}, record
        self._records[record.name] = record
        present = self._records.keys()
        start = self._start if self._start is not None else record
        return [(tm.name, tm.build(self._records, start.t or 0.0, self.source, start.t_capture))
                for tm in self.map.telemetry if record.name in tm.records and tm.records <= present]


def _get(config: Mapping[str, Any], key: str, kind: type, path: Path) -> Any:
    value = config.get(key)
    if not isinstance(value, kind):
        raise MapError(f"{path}: {key} must be a {'table' if kind is dict else kind.__name__}, got {value!r}")
    return value


def _record(dictionary: Dictionary, name: Any, where: str) -> str:
    if not isinstance(name, str) or name not in dictionary.specs:
        raise MapError(f"{where}: {name!r} is not a record of {dictionary.path}")
    return name


def _expand(dictionary: Dictionary, record: str, name: str) -> list[str]:
    """`prefix_*` as the signals prefix_0..prefix_n-1 the record has, a plain name as itself if it has it."""
    known = dictionary.signals(record)
    if not name.endswith("_*"):
        return [name] if name in known else []
    out: list[str] = []
    while (signal := f"{name[:-1]}{len(out)}") in known:
        out.append(signal)
    return out


def _signal(dictionary: Dictionary, record: str, signal: str, where: str) -> None:
    try:
        known = dictionary.signals(record)
    except DictionaryError as exc:
        raise MapError(f"{where}: {exc}") from None
    if signal not in known:
        raise MapError(f"{where}: record {record} has no signal {signal!r}")
