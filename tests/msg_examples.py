"""One filled-in example of every bridge message type, built from the type definitions themselves, so a new
message type is covered by the round-trip tests without anyone remembering to add it."""

from __future__ import annotations

import itertools
from typing import Any

import msgspec.inspect as mi

from bridge import messages as m

_n = itertools.count(1)


def _in_range(x: float, t: mi.FloatType | mi.IntType) -> float:
    """`x` folded into the type's declared range (the messages declare one for every number)."""
    lo = t.ge if t.ge is not None else -1e6
    hi = t.le if t.le is not None else 1e6
    return lo + (x - lo) % (hi - lo) if not lo <= x <= hi else x


def _value(t: mi.Type) -> Any:
    if isinstance(t, mi.Metadata):
        return _value(t.type)
    if isinstance(t, mi.FloatType):
        return _in_range(next(_n) * 0.25, t) if (t.ge is None or t.le is None or t.le - t.ge > 1) \
            else t.ge + (t.le - t.ge) * (next(_n) % 7) / 8
    if isinstance(t, mi.BoolType):
        return True
    if isinstance(t, mi.IntType):
        return int(_in_range(next(_n), t))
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
