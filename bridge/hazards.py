"""Hazardous commands, marked as data: which messages may fire a thruster, put HV on, open the interlock or break a
hardware channel, so that whoever sends one asks first and logs who sent it.

The marking is one table per dictionary, in one form: `bridge/hazards.toml` for the testbed's own commands
(operator commands, the PPU, fault injection) and `[[hazard]]` in `fsw_link/bridge_map.toml` for the EM's ground
commands, beside the link dictionary (checked there against the DBC's command names). Both are checked at load:
the message type, the fields, each test and its value; a mistake stops the load with the file and the key.

Senders (the dashboard, the `hil` commands) call `Hazards.hazard(msg)`: the dashboard then opens a dialog naming the
command and its arguments, a command line needs `--yes` (`confirm`); whatever is sent is logged with `log_sent`
as a `hazardous_command` SessionEvent naming the operator, which the recorder keeps. Whether a receiver lets it
through (the interlock) is the receiver's business; this module only marks, asks and logs.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec

from bridge import messages as m
from bridge.em_model import EMConfig
from bridge.errors import InputError
from bridge.tables import ConfigError, read_toml

HAZARDS_FILE = Path(__file__).with_name("hazards.toml")
EVENT_KIND = "hazardous_command"
_NUMERIC = {"gt": lambda a, b: a > b, "ge": lambda a, b: a >= b, "lt": lambda a, b: a < b, "le": lambda a, b: a <= b}
TESTS = ("eq", "ne", "in", "hardware", *_NUMERIC)
_MISSING = object()


def hardware_channels(em: EMConfig) -> frozenset[str]:
    """The fault targets (rig/faults.py names) that have a real part on the EM model: the sun sensors and gyros of
    its fitted faces, every thruster and the camera. The fed field (`mag`) and the unfitted faces are simulation
    only (a fault there hits the `sim/` value, rig/node.py)."""
    return frozenset([f"{kind}/{face}" for face in em.fitted_faces for kind in ("sun", "gyro")]
                     + [f"thruster/{i}" for i in range(em.n_thrusters)] + ["camera"])


@dataclass(frozen=True)
class Condition:
    """One test on one part of a message: `path` is a field, then keys or list indices into it."""

    path: tuple[str, ...]
    test: str
    value: Any

    def holds(self, data: dict[str, Any], hardware: frozenset[str]) -> bool:
        got: Any = data
        for part in self.path:
            if isinstance(got, dict):
                got = got.get(part, _MISSING)
            elif isinstance(got, (list, tuple)) and part.isdigit() and int(part) < len(got):
                got = got[int(part)]
            else:
                got = _MISSING
            if got is _MISSING:
                return False
        if self.test == "eq":
            return got == self.value and (type(got) is type(self.value) or _both_numbers(got, self.value))
        if self.test == "ne":
            return got != self.value
        if self.test == "in":
            return any(got == v for v in self.value)
        if self.test == "hardware":
            return (isinstance(got, str) and got in hardware) == self.value
        return _both_numbers(got, self.value) and _NUMERIC[self.test](got, self.value)


def _both_numbers(a: Any, b: Any) -> bool:
    return all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (a, b))


@dataclass(frozen=True)
class Hazard:
    """A hazardous command: `name` is what the operator is asked about, `why` what it can do."""

    name: str
    why: str
    message: type[m.Msg]
    when: tuple[Condition, ...]

    def matches(self, msg: m.Msg, hardware: frozenset[str]) -> bool:
        if not isinstance(msg, self.message):
            return False
        data = m.to_builtins(msg)
        return all(c.holds(data, hardware) for c in self.when)


def parse(entries: Any, source: str, key: str = "hazard") -> list[Hazard]:
    """The `[[hazard]]` array of a table, checked; ConfigError naming `source` and the key otherwise."""
    if not isinstance(entries, list):
        raise ConfigError(source, key, "must be an array of tables ([[hazard]])")
    types = {t.__name__: t for t in m.MESSAGE_TYPES}
    out = []
    for i, entry in enumerate(entries):
        where = f"{key}[{i}]"
        if not isinstance(entry, dict):
            raise ConfigError(source, where, "must be a table")
        unknown = sorted(set(entry) - {"name", "why", "message", "when"})
        if unknown:
            raise ConfigError(source, f"{where}.{unknown[0]}", "unknown key (known: message, name, when, why)")
        for text in ("name", "why"):
            if not isinstance(entry.get(text), str) or not entry[text].strip():
                raise ConfigError(source, f"{where}.{text}", "must be a non-empty string")
        msg_type = types.get(entry.get("message"))  # type: ignore[arg-type]
        if msg_type is None:
            raise ConfigError(source, f"{where}.message", f"{entry.get('message')!r} is not a message type of "
                                                          "bridge/messages.py")
        when = entry.get("when")
        if not isinstance(when, dict) or not when:
            raise ConfigError(source, f"{where}.when", "must be a table of at least one condition")
        fields = {f.name for f in msgspec.structs.fields(msg_type)}
        conditions = [_condition(path, spec, fields, msg_type, source, f"{where}.when.{path}")
                      for path, spec in when.items()]
        out.append(Hazard(entry["name"].strip(), entry["why"].strip(), msg_type, tuple(conditions)))
    return out


def _condition(path: str, spec: Any, fields: set[str], msg_type: type, source: str, where: str) -> Condition:
    parts = tuple(path.split("."))
    if parts[0] not in fields or not all(parts):
        raise ConfigError(source, where, f"{msg_type.__name__} has no field {parts[0]!r} "
                                         f"(fields: {', '.join(sorted(fields))})")
    if not isinstance(spec, dict):
        test, value = "eq", spec
    elif len(spec) != 1 or next(iter(spec)) not in TESTS:
        raise ConfigError(source, where, f"a test is one of {', '.join(TESTS)}, as {{test = value}}; got {spec!r}")
    else:
        test, value = next(iter(spec.items()))
    if test in _NUMERIC and not _both_numbers(value, 0):
        raise ConfigError(source, where, f"{test} compares with a number, got {value!r}")
    if test == "in" and not (isinstance(value, list) and value):
        raise ConfigError(source, where, f"in takes a non-empty array, got {value!r}")
    if test == "hardware" and not isinstance(value, bool):
        raise ConfigError(source, where, f"hardware takes true or false, got {value!r}")
    if isinstance(value, (dict, list)) and test != "in":
        raise ConfigError(source, where, f"{test} takes a plain value, got {value!r}")
    return Condition(parts, test, value)


class Hazards:
    """The rules of one or more tables, and the EM model's hardware channels their `hardware` tests mean."""

    def __init__(self, rules: Iterable[Hazard], em: EMConfig | None = None) -> None:
        self.rules = tuple(rules)
        self.hardware = hardware_channels(em or EMConfig())

    @classmethod
    def load(cls, path: str | Path | None = None, em: EMConfig | None = None,
             extra: Iterable[Hazard] = ()) -> Hazards:
        """The testbed's table (bridge/hazards.toml unless `path`), plus `extra` rules (the link's)."""
        source = str(path or HAZARDS_FILE)
        return cls([*parse(read_toml(source).get("hazard", []), source), *extra], em)

    def hazard(self, msg: m.Msg) -> Hazard | None:
        """The first rule `msg` matches, or None if it is not hazardous."""
        return next((h for h in self.rules if h.matches(msg, self.hardware)), None)


def describe(msg: m.Msg) -> str:
    """The command and its arguments, as the operator is asked about them and the log names them: the message's
    type and every field but its stamp, source and operator."""
    data = {k: v for k, v in m.to_builtins(msg).items() if k not in ("type", "t", "source", "operator")}
    return f"{type(msg).__name__} " + ", ".join(f"{k}={msgspec.json.encode(v).decode()}" for k, v in data.items())


def confirm(hazard: Hazard | None, msg: m.Msg, yes: bool) -> None:
    """A command line's confirmation: a hazardous `msg` without `--yes` is refused (InputError: `hil` says it in
    one line naming the command, exit 2)."""
    if hazard is not None and not yes:
        raise InputError(hazard.name, f"hazardous ({hazard.why}): {describe(msg)}", "add --yes to send it")


def log_sent(node: Any, hazard: Hazard, msg: m.Msg, operator: str, key: str) -> None:
    """The record of a hazardous command sent: who, what, where, the whole message (the recorder keeps it)."""
    node.event("warning", EVENT_KIND, f"{operator}: {hazard.name}: {describe(msg)}", operator=operator,
               hazard=hazard.name, key=node.keys.relative(key), message=m.to_builtins(msg))
