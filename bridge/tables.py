"""Typed TOML tables: a frozen dataclass whose fields carry their defaults and bounds (`param`) is the schema of a
table, and `build` turns a table into one, refusing what does not fit with an error that names the file and the
dotted key. The rig's configuration and the EM model (bridge/em_model.py) are both read this way.
"""
from __future__ import annotations

import math
import tomllib
import types
import typing
from dataclasses import field, fields, is_dataclass
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A config value that cannot be used; the message names the file and the key."""

    def __init__(self, source: str, key: str, problem: str):
        super().__init__(f"{source}: [{key}] {problem}")
        self.source, self.key, self.problem = source, key, problem


def param(default: Any, *, gt: float | None = None, ge: float | None = None, le: float | None = None,
          choices: tuple[str, ...] | None = None, length: int | None = None) -> Any:
    """A field with a default and the bounds the loader checks (`length`: of an array, unless it is empty where
    the default is empty, meaning "not given")."""
    meta = {k: v for k, v in (("gt", gt), ("ge", ge), ("le", le), ("choices", choices), ("length", length))
            if v is not None}
    if isinstance(default, list):
        return field(default_factory=lambda: tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file; ConfigError if it cannot be read or parsed."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text())
    except OSError as e:
        raise ConfigError(str(p), "", f"cannot read: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(str(p), "", f"not valid TOML: {e}") from None
    except UnicodeDecodeError:
        raise ConfigError(str(p), "", "not a text file (TOML is UTF-8 text)") from None


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """`over` laid on `base`, key by key: a table in both is merged the same way, anything else replaced (a user's
    file over the defaults, a campaign's overrides over a procedure's set-up)."""
    out = dict(base)
    for key, val in over.items():
        out[key] = merge(out[key], val) if isinstance(val, dict) and isinstance(out.get(key), dict) else val
    return out


def build(cls: type, table: Any, prefix: str, source: str) -> Any:
    """An instance of the frozen dataclass `cls` from a TOML table: unknown keys, wrong types and values out of
    the fields' bounds raise ConfigError naming `source` and the dotted key under `prefix`; then its `problems()`."""
    if not isinstance(table, dict):
        raise ConfigError(source, prefix, f"must be a table, got {type(table).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in fields(cls)} - {"source"}
    for key in table:
        if key not in names:
            raise ConfigError(source, _join(prefix, key), f"unknown key (known: {', '.join(sorted(names))})")
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        if f.name in table:
            key = _join(prefix, f.name)
            kwargs[f.name] = _convert(hints[f.name], table[f.name], key, source, f.metadata)
    obj = cls(**kwargs)
    for key, problem in getattr(obj, "problems", lambda: [])():
        raise ConfigError(source, _join(prefix, key), problem)
    return obj


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _convert(tp: Any, value: Any, key: str, source: str, meta: Any) -> Any:
    if is_dataclass(tp):
        return build(tp, value, key, source)
    origin = typing.get_origin(tp)
    if origin is types.UnionType:          # "X | None": TOML has no null, so a given value is an X
        return _convert(typing.get_args(tp)[0], value, key, source, meta)
    if origin is tuple:
        item = typing.get_args(tp)[0]
        if not isinstance(value, list):
            raise ConfigError(source, key, f"must be an array, got {type(value).__name__}")
        want = meta.get("length")
        if want is not None and value and len(value) != want:
            raise ConfigError(source, key, f"must have {want} elements, got {len(value)}")
        return tuple(_convert(item, v, f"{key}[{i}]", source, {}) for i, v in enumerate(value))
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(source, key, f"must be a table, got {type(value).__name__}")
        return dict(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, key, f"must be an integer, got {value!r}")
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            raise ConfigError(source, key, f"must be a number, got {value!r}")
        value = float(value)
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(source, key, f"must be a string, got {value!r}")
    else:
        raise ConfigError(source, key, f"unsupported type {tp}")
    _check_bounds(value, key, source, meta)
    return value


def _check_bounds(value: Any, key: str, source: str, meta: Any) -> None:
    if "choices" in meta and value not in meta["choices"]:
        raise ConfigError(source, key, f"must be one of {', '.join(meta['choices'])}, got {value!r}")
    if "gt" in meta and not value > meta["gt"]:
        raise ConfigError(source, key, f"must be > {meta['gt']}, got {value!r}")
    if "ge" in meta and not value >= meta["ge"]:
        raise ConfigError(source, key, f"must be >= {meta['ge']}, got {value!r}")
    if "le" in meta and not value <= meta["le"]:
        raise ConfigError(source, key, f"must be <= {meta['le']}, got {value!r}")
