"""One filled-in example of every bridge message type, built from the type definitions themselves, so a new
message type is covered by the round-trip tests without anyone remembering to add it."""

from __future__ import annotations

import itertools
from typing import Any

import msgspec.inspect as mi

from bridge import messages as m

_n = itertools.count(1)


def _value(t: mi.Type) -> Any:
    if isinstance(t, mi.FloatType):
        return next(_n) * 0.25
    if isinstance(t, mi.BoolType):
        return True
    if isinstance(t, mi.IntType):
        return next(_n)
    if isinstance(t, mi.StrType):
        return f"s{next(_n)}"
    if isinstance(t, mi.BytesType):
        return bytes(range(7))
    if isinstance(t, mi.LiteralType):
        return t.values[-1]
    if isinstance(t, mi.UnionType):
        return _value(next(x for x in t.types if not isinstance(x, mi.NoneType)))
    if isinstance(t, mi.TupleType):
        return tuple(_value(x) for x in t.item_types)
    if isinstance(t, mi.ListType):
        return [_value(t.item_type) for _ in range(3)]
    if isinstance(t, mi.DictType):
        return {"a": _value(t.value_type), "b": _value(t.value_type)}
    if isinstance(t, mi.AnyType):
        return {"k": [1, 2]}
    raise TypeError(f"no example for {t}")


def example(msg_type: type[m.Msg]) -> m.Msg:
    info = mi.type_info(msg_type)
    return msg_type(**{f.name: _value(f.type) for f in info.fields if f.name != "source"}, source="sim")


def all_examples() -> list[m.Msg]:
    return [example(t) for t in m.MESSAGE_TYPES]
