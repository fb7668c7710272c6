"""Limits as data (the COSMOS/Yamcs idea): yellow and red, low and high, on any numeric telemetry field, read from
one file beside the link dictionary (fsw_link/limits.toml), and the monitor that judges every arriving message.

A limit names a message type and a field (`current_a` every entry of a list, `current_a[1]` one), its levels
(`yellow_low`, `yellow_high`, `red_low`, `red_high`, any of them), `persistence` (a new state holds only after that
many samples in a row, entering and leaving alike) and `act` ("abort": a red state aborts the running procedure,
commands every thruster to 0 and the HV off). It watches the selected stream of its type, the plain keys of the
bridge's scheme (actuator/ppu, not hw/ or sim/), unless it names a `key`. `[override.<procedure>.<limit>]` changes a
limit's levels, persistence or act while that procedure runs. Everything is checked at load against the message
types and the procedures: an unknown type, field, key or procedure is a LimitsError naming the file and the key.

Each change of state (normal, yellow, red) of each watched entry is a SessionEvent kind "limit": severity warning
for yellow, error for red, info back to normal; its data: `name` (the limit's), `key`, `field`, `value`, `limit`
(the bound's value; None back to normal), `level`, `bound` (low or high), `previous`. The dashboard shows the states
from these events; the recorder keeps them."""

from __future__ import annotations

import math
import re
import threading
import tomllib
import types
import typing
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Literal

import msgspec

from bridge import messages as m
from bridge.em_model import N_FACES
from bridge.keys import EM_RECORDS, Keys, message_type_for
from bridge.node import Node
from sessions.procedures import PROCEDURES

DEFAULT_LIMITS = Path(__file__).resolve().parent.parent / "fsw_link" / "limits.toml"
Level = Literal["normal", "yellow", "red"]
SEVERITY: dict[str, m.Severity] = {"normal": "info", "yellow": "warning", "red": "error"}
_FIELD = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\*|[0-9]+)\])?$")
_BOUNDS = ("yellow_low", "yellow_high", "red_low", "red_high")
_TYPES = {t.__name__: t for t in m.MESSAGE_TYPES}


class LimitsError(ValueError):
    """A limits file that cannot be used; the message names the file and the key."""


def plain_keys(keys: Keys) -> list[str]:
    """The selected (routed or only) stream of every telemetry message type in the key scheme (bridge/keys.py)."""
    out = [keys.truth(), keys.mag(), keys.vision_angle, keys.thrusters, keys.ppu(), keys.pressure(), keys.interlock,
           keys.lamp, *(keys.em_telemetry(r) for r in EM_RECORDS)]
    out += [keys.sun(f) for f in range(N_FACES)] + [keys.gyro(f) for f in range(N_FACES)]
    return out


@dataclass(frozen=True)
class Limit:
    name: str
    message: str
    field: str
    index: int | None = None  # None: every entry of a list field (or the scalar)
    key: str | None = None  # relative to tsat/<rig>/; None: the type's plain keys
    yellow_low: float = -math.inf
    yellow_high: float = math.inf
    red_low: float = -math.inf
    red_high: float = math.inf
    persistence: int = 1
    act: Literal["none", "abort"] = "none"

    def level(self, value: float) -> tuple[Level, str, float]:
        """(level, "low" | "high" | "", the bound crossed) of one value."""
        if value < self.red_low:
            return "red", "low", self.red_low
        if value > self.red_high:
            return "red", "high", self.red_high
        if value < self.yellow_low:
            return "yellow", "low", self.yellow_low
        if value > self.yellow_high:
            return "yellow", "high", self.yellow_high
        return "normal", "", math.nan


@dataclass(frozen=True)
class Limits:
    limits: tuple[Limit, ...] = ()
    overrides: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)  # procedure -> limit -> changes
    source: str = "<none>"

    @classmethod
    def load(cls, path: str | Path | None = None) -> Limits:
        path = Path(path) if path is not None else DEFAULT_LIMITS
        try:
            doc = tomllib.loads(path.read_text())
        except OSError as exc:
            raise LimitsError(f"{path}: cannot read: {exc.strerror}") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise LimitsError(f"{path}: not valid TOML: {exc}") from None
        return cls.from_dict(doc, str(path))

    @classmethod
    def from_dict(cls, doc: dict[str, Any], source: str = "<dict>") -> Limits:
        unknown = sorted(set(doc) - {"limit", "override"})
        if unknown:
            raise LimitsError(f"{source}: [{unknown[0]}] unknown table (known: limit, override)")
        rows = doc.get("limit", [])
        if not isinstance(rows, list):
            raise LimitsError(f"{source}: [limit] must be an array of tables ([[limit]])")
        limits = tuple(_limit(row, f"limit[{i}]", source) for i, row in enumerate(rows))
        names = [lim.name for lim in limits]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise LimitsError(f"{source}: [limit] name {dup[0]!r} appears twice")
        overrides = doc.get("override", {})
        if not isinstance(overrides, dict):
            raise LimitsError(f"{source}: [override] must be a table of procedures")
        for proc, table in overrides.items():
            if proc not in PROCEDURES:
                raise LimitsError(f"{source}: [override.{proc}] no such procedure (known: {', '.join(PROCEDURES)})")
            if not isinstance(table, dict):
                raise LimitsError(f"{source}: [override.{proc}] must be a table of limits")
            for name, changes in table.items():
                where = f"override.{proc}.{name}"
                base = next((lim for lim in limits if lim.name == name), None)
                if base is None:
                    raise LimitsError(f"{source}: [{where}] no limit named {name!r}")
                if not isinstance(changes, dict):
                    raise LimitsError(f"{source}: [{where}] must be a table")
                _changed(base, changes, where, source)
        return cls(limits, overrides, source)

    def for_procedure(self, procedure: str | None) -> tuple[Limit, ...]:
        """The limits in force while `procedure` runs (None: none running)."""
        table = self.overrides.get(procedure or "", {})
        return tuple(_changed(lim, table[lim.name], "", self.source) if lim.name in table else lim
                     for lim in self.limits)


def _number(value: Any, key: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise LimitsError(f"{source}: [{key}] must be a number, got {value!r}")
    return float(value)


def _changed(base: Limit, changes: dict[str, Any], where: str, source: str) -> Limit:
    """`base` with the levels, persistence or act of `changes`, checked."""
    kw: dict[str, Any] = {}
    for k, v in changes.items():
        key = f"{where}.{k}" if where else k
        if k in _BOUNDS:
            kw[k] = _number(v, key, source)
        elif k == "persistence":
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 1000:
                raise LimitsError(f"{source}: [{key}] must be an integer in 1..1000, got {v!r}")
            kw[k] = v
        elif k == "act":
            if v not in ("none", "abort"):
                raise LimitsError(f"{source}: [{key}] must be \"none\" or \"abort\", got {v!r}")
            kw[k] = v
        else:
            raise LimitsError(f"{source}: [{key}] unknown key (known: {', '.join((*_BOUNDS, 'persistence', 'act'))})")
    lim = replace(base, **kw)
    if not (lim.red_low <= lim.yellow_low <= lim.yellow_high <= lim.red_high):
        raise LimitsError(f"{source}: [{where or lim.name}] levels must read red_low <= yellow_low <= yellow_high "
                          f"<= red_high, got {lim.red_low}, {lim.yellow_low}, {lim.yellow_high}, {lim.red_high}")
    if lim.act == "abort" and math.isinf(lim.red_low) and math.isinf(lim.red_high):
        raise LimitsError(f"{source}: [{where or lim.name}] act = \"abort\" needs a red level")
    return lim


def _limit(row: Any, where: str, source: str) -> Limit:
    if not isinstance(row, dict):
        raise LimitsError(f"{source}: [{where}] must be a table")
    for k in ("name", "message", "field"):
        if not isinstance(row.get(k), str) or not row[k]:
            raise LimitsError(f"{source}: [{where}.{k}] needed, a string")
    name = row["name"]
    where = f"limit.{name}"
    msg_type = _TYPES.get(row["message"])
    if msg_type is None:
        raise LimitsError(f"{source}: [{where}.message] no message type {row['message']!r} (bridge/messages.py)")
    match = _FIELD.match(row["field"])
    info = {f.name: f for f in msgspec.structs.fields(msg_type)}
    if match is None or match.group(1) not in info:
        numeric = [n for n, f in info.items() if _numeric(f.type) is not None]
        raise LimitsError(f"{source}: [{where}.field] {msg_type.__name__} has no field {row['field']!r} "
                          f"(numeric fields: {', '.join(numeric)})")
    kind = _numeric(info[match.group(1)].type)
    index = match.group(2)
    if kind is None or (kind == "scalar" and index is not None):
        raise LimitsError(f"{source}: [{where}.field] {msg_type.__name__}.{row['field']} is not a number"
                          f"{'' if kind is None else ' list'} (a list takes [i] or [*])")
    key = row.get("key")
    if key is not None and (not isinstance(key, str) or message_type_for(Keys().at(key)) is not msg_type):
        raise LimitsError(f"{source}: [{where}.key] {key!r} does not carry {msg_type.__name__} (bridge/keys.py)")
    if key is None and not any(message_type_for(k) is msg_type for k in plain_keys(Keys())):
        raise LimitsError(f"{source}: [{where}.message] {msg_type.__name__} has no telemetry key; name one (key)")
    base = Limit(name, msg_type.__name__, match.group(1), None if index in (None, "*") else int(index), key)
    rest = {k: v for k, v in row.items() if k not in ("name", "message", "field", "key")}
    return _changed(base, rest, where, source)


def _numeric(tp: Any) -> str | None:
    """"scalar", "list" or None (not a number) for a message field's type."""
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    if typing.get_origin(tp) in (typing.Union, types.UnionType) and len(args) == 1:
        return _numeric(args[0])
    if typing.get_origin(tp) in (list, tuple):
        inner = typing.get_args(tp)[0]
        return "list" if _numeric(inner) == "scalar" else None
    return "scalar" if tp in (int, float) else None


@dataclass
class _State:
    level: Level = "normal"
    candidate: Level = "normal"
    count: int = 0


class LimitMonitor:
    """Judges every message on the limits' keys; records each change of state; calls `on_red` for an acting red.

    Runs in the node that acts on a red limit (the session manager): the abort is taken in the callback that saw
    the sample, so within the control cycle that brought it."""

    def __init__(self, node: Node, limits: Limits, on_red: Callable[[str], None]) -> None:
        self.node, self.limits, self.on_red = node, limits, on_red
        self._lock = threading.Lock()
        self._active = limits.for_procedure(None)
        self.states: dict[tuple[str, str, str], _State] = {}  # (limit, key, field[i]) -> state
        by_key: dict[str, set[str]] = {}
        plain = plain_keys(node.keys)
        for lim in limits.limits:
            msg_type = _TYPES[lim.message]
            keys = [node.keys.at(lim.key)] if lim.key else [k for k in plain if message_type_for(k) is msg_type]
            for k in keys:
                by_key.setdefault(k, set()).add(lim.name)
        self._subs = [node.subscribe(k, self._on_message) for k in sorted(by_key)]
        self._watch = by_key

    def use_procedure(self, procedure: str | None) -> None:
        """The limits of `procedure` (its overrides) from now on; None when none runs."""
        with self._lock:
            self._active = self.limits.for_procedure(procedure)

    def _on_message(self, msg: m.Msg, key: str) -> None:
        acts: list[str] = []
        with self._lock:
            names = self._watch.get(key, set())
            for lim in self._active:
                if lim.name in names and type(msg).__name__ == lim.message:
                    acts += self._judge(lim, key, msg)
        for reason in acts:
            self.on_red(reason)

    def _judge(self, lim: Limit, key: str, msg: m.Msg) -> list[str]:
        value = getattr(msg, lim.field)
        if value is None:
            return []
        entries = list(enumerate(value)) if isinstance(value, (list, tuple)) else [(None, value)]
        if lim.index is not None:
            entries = [(i, v) for i, v in entries if i == lim.index]
        acts = []
        for i, v in entries:
            where = lim.field if i is None else f"{lim.field}[{i}]"
            state = self.states.setdefault((lim.name, key, where), _State())
            level, bound, threshold = lim.level(float(v))
            state.count = state.count + 1 if level == state.candidate else 1
            state.candidate = level
            if level == state.level or state.count < lim.persistence:
                continue
            before, state.level = state.level, level
            rel = self.node.keys.relative(key)
            text = (f"limit {lim.name}: {rel} {where} = {v:.6g} beyond {level} {bound} {threshold:.6g}"
                    if level != "normal" else f"limit {lim.name}: {rel} {where} = {v:.6g} back within limits")
            if level == "red" and lim.act == "abort":
                text += "; aborting"
                acts.append(text)
            self.node.event(SEVERITY[level], "limit", text, name=lim.name, key=rel, field=where, value=float(v),
                            level=level, previous=before, bound=bound,
                            limit=None if math.isnan(threshold) else threshold, act=lim.act,
                            persistence=lim.persistence)
        return acts

    def close(self) -> None:
        for sub in self._subs:
            self.node.unsubscribe(sub)


__all__ = ["DEFAULT_LIMITS", "Limit", "LimitMonitor", "Limits", "LimitsError", "plain_keys"]
