"""Property-based fuzzing (Hypothesis) of every message type's decoder and of every command handler.

Decoders: any bytes, and any JSON shaped like a message with adversarial values (huge, negative, wrong types, deep
nesting), either decode to a message that encodes again and round-trips, or raise the decoder's own error: never
anything else, never a value outside the declared range. Handlers (the rig's lamp and fault commands, the session
manager's start/stop/abort/replay, the router's source switches, the dashboard's operator commands) take any
message that decodes and never raise; what they publish always passes every receiver's check.
"""

from __future__ import annotations

import json
import math
from typing import Any

import msgspec.inspect as mi
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bridge import messages as m
from bridge.clock import WallClock
from bridge.deployment import Deployment, free_loopback_port
from bridge.em_model import EMConfig
from bridge.node import Node
from bridge.routing import CHANNELS, Router, RoutingConfig
from dashboard.access import Access, Commander
from rig.config import RigConfig
from rig.node import RigNode
from sessions.manager import SessionManager

# Few examples each (the suite runs on two shared cores), no deadline (a loaded machine is slow, not wrong).
FAST = settings(max_examples=30, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
HANDLERS = settings(FAST, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

junk = st.one_of(st.none(), st.booleans(), st.integers(min_value=-(2 ** 70), max_value=2 ** 70),
                 st.floats(allow_nan=False, allow_infinity=False), st.sampled_from([1e308, -1e308, 2e10, 0.0, -1.0]),
                 st.text(max_size=20), st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=5),
                                                                                            st.integers(), max_size=3))


def _bare(t: mi.Type) -> mi.Type:
    return t.type if isinstance(t, mi.Metadata) else t


def plausible(t: mi.Type) -> st.SearchStrategy[Any]:
    """Values of the declared type, often at or just beyond its declared range."""
    t = _bare(t)
    if isinstance(t, mi.FloatType):
        edges = [x for x in (t.ge, t.le) if x is not None]
        near = [x * f for x in edges for f in (1.0, 1.0000001, 0.9999999)] + [e + d for e in edges for d in (1, -1)]
        return st.one_of(st.floats(min_value=t.ge, max_value=t.le, allow_nan=False), st.sampled_from(near or [0.0]))
    if isinstance(t, mi.IntType):
        return st.integers(min_value=(t.ge or 0) - 2, max_value=(t.le if t.le is not None else 2 ** 40) + 2)
    if isinstance(t, mi.BoolType):
        return st.booleans()
    if isinstance(t, mi.StrType):
        return st.text(max_size=40)
    if isinstance(t, mi.BytesType):
        return st.binary(max_size=64).map(lambda b: __import__("base64").b64encode(b).decode())
    if isinstance(t, mi.LiteralType):
        return st.sampled_from(t.values)
    if isinstance(t, mi.UnionType):
        return st.one_of(*(plausible(x) if not isinstance(x, mi.NoneType) else st.none() for x in t.types))
    if isinstance(t, mi.TupleType):
        return st.tuples(*(plausible(x) for x in t.item_types)).map(list)
    if isinstance(t, mi.ListType):
        return st.lists(plausible(t.item_type), max_size=4)
    if isinstance(t, mi.DictType):
        return st.dictionaries(st.text(max_size=8), plausible(t.value_type), max_size=4)
    if isinstance(t, mi.AnyType):
        return st.recursive(junk, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4),
                                                                                              inner, max_size=3),
                            max_leaves=8)
    raise TypeError(t)


def documents(msg_type: type[m.Msg], hostile: bool = True) -> st.SearchStrategy[dict[str, Any]]:
    """JSON objects tagged as `msg_type`: each field plausible, or (hostile) also junk or missing."""
    info = mi.type_info(msg_type).fields
    if not hostile:
        fields = {f.name: plausible(f.type) for f in info}
        return st.fixed_dictionaries(fields).map(lambda d: {"type": m.tag_of(msg_type), **d})
    fields = {f.name: st.one_of(plausible(f.type), plausible(f.type), junk) for f in info}
    return st.fixed_dictionaries({}, optional=fields).map(lambda d: {"type": m.tag_of(msg_type), **d})


def check_decoded(data: bytes, msg_type: type[m.Msg] | None) -> m.Msg | None:
    """The decoder's contract: a valid message (which encodes again, unchanged) or its own error."""
    try:
        msg = m.decode(data, msg_type)
    except m.DecodeError:
        return None
    again = m.encode(msg)  # never InvalidMessage: what decodes is within range
    assert m.decode(again, type(msg)) == msg
    return msg


@settings(FAST, max_examples=10 * len(m.MESSAGE_TYPES))
@given(data=st.data())
def test_every_decoder_takes_any_document_of_its_shape(data):
    msg_type = data.draw(st.sampled_from(m.MESSAGE_TYPES))
    doc = data.draw(documents(msg_type))
    check_decoded(json.dumps(doc).encode(), msg_type)
    check_decoded(json.dumps(doc).encode(), None)


@FAST
@given(payload=st.one_of(st.binary(max_size=300),
                         st.integers(1, 5000).map(lambda n: b'{"type":"session.event","data":' + b"[" * n),
                         st.text(max_size=200).map(str.encode)))
def test_any_bytes_decode_or_raise_the_decoders_error(payload):
    check_decoded(payload, None)
    check_decoded(payload, m.SessionEvent)


# --- command handlers -----------------------------------------------------------------------------------------------


class FakeChild:
    """A `hil record`/`hil replay` child that never runs: the fuzz exercises the checks, not the processes."""

    def __init__(self, *argv: str) -> None:
        self.argv = argv

    def poll(self):
        return None

    def send_signal(self, _sig) -> None: ...

    def wait(self, timeout=None) -> int:
        return 0

    def terminate(self) -> None: ...

    def kill(self) -> None: ...


@pytest.fixture(scope="module")
def bus(tmp_path_factory):
    dep = Deployment(rendezvous=f"tcp/127.0.0.1:{free_loopback_port()}")
    nodes = {n: Node(n, dep) for n in ("rig", "session", "route", "dashboard")}
    recordings = tmp_path_factory.mktemp("recordings")
    (recordings / "one.mcap").write_bytes(b"")
    manager = SessionManager(nodes["session"], WallClock(), [], recordings)
    manager._hil = FakeChild
    parts = {"rig": RigNode(nodes["rig"], RigConfig(), seed=1, camera=False), "manager": manager,
             "router": Router(nodes["route"], RoutingConfig.for_em(EMConfig())),
             "commander": Commander(nodes["dashboard"], Access("127.0.0.1", None), now=lambda: 1.0e9)}
    yield nodes, parts
    manager.safing.close()
    for n in nodes.values():
        n.close()


def decoded(msg_type: type[m.Msg]) -> st.SearchStrategy[m.Msg]:
    """Messages as a handler receives them: documents that pass the decoder."""
    def build(doc):
        try:
            return m.decode(json.dumps(doc).encode(), msg_type)
        except m.DecodeError:
            return None
    return documents(msg_type, hostile=False).map(build).filter(lambda x: x is not None)


def no_new_errors(nodes: dict[str, Node], before: dict[str, float]) -> None:
    for name, node in nodes.items():
        assert node.counters["callback_errors"] == before[name], name  # (an invalid message is refused, counted)


@HANDLERS
@given(cmd=st.one_of(decoded(m.LampCommand), decoded(m.FaultInjection), decoded(m.ThrusterCommand)))
def test_rig_commands(bus, cmd):
    nodes, parts = bus
    rig: RigNode = parts["rig"]
    before = {n: node.counters["callback_errors"] for n, node in nodes.items()}
    handler = {m.LampCommand: rig._on_lamp, m.FaultInjection: rig._on_fault, m.ThrusterCommand: rig._on_thrusters}
    handler[type(cmd)](cmd, "")
    rig._apply_pending(math.inf)  # what the loop does between steps
    rig.publish(rig.sim.observe())
    rig.sim.advance()
    no_new_errors(nodes, before)


operator_commands = st.builds(
    lambda action, args: m.OperatorCommand(t=1.0, action=action, args=args, operator="fuzz"),
    st.sampled_from(["start_procedure", "abort", "start_session", "stop_session", "replay", "nonsense"]),
    st.fixed_dictionaries({}, optional={
        "name": st.one_of(st.sampled_from(["ad-static", "rate-nulling", "sun-tracking"]), junk),
        "params": st.one_of(st.dictionaries(st.sampled_from(["duration_s", "gyro_range_deg_s", "thrusters", "hold_s",
                                                             "initial_rate_deg_s", "x"]),
                                            st.one_of(junk, st.sampled_from(["nan", "inf", "-1", "1e308"])),
                                            max_size=3), junk),
        "out": st.one_of(st.sampled_from(["a.mcap", "one.mcap", "../x.mcap", "/etc/x.mcap", "sub/../b.mcap"]), junk),
        "meta": junk, "session": st.one_of(st.sampled_from(["one.mcap", "missing.mcap", "/etc/hostname"]), junk),
        "speed": junk, "reason": junk}))


@HANDLERS
@given(cmd=operator_commands)
def test_session_manager_commands(bus, cmd):
    nodes, parts = bus
    manager: SessionManager = parts["manager"]
    before = {n: node.counters["callback_errors"] for n, node in nodes.items()}
    manager._on_operator(cmd, "")
    while not manager._starts.empty():  # accepted starts are not run here (that is the procedures' tests' job)
        manager._starts.get_nowait()
    manager.recorder = manager.replayer = None
    no_new_errors(nodes, before)


@HANDLERS
@given(sel=decoded(m.SourceSelection), channel=st.sampled_from(CHANNELS + ("nope",)))
def test_routing_commands(bus, sel, channel):
    nodes, parts = bus
    before = {n: node.counters["callback_errors"] for n, node in nodes.items()}
    parts["router"]._on_set(m.SourceSelection(t=sel.t, channel=channel, mode=sel.mode, selected=sel.selected), "")
    parts["router"]._on_set(sel, "")
    no_new_errors(nodes, before)


@HANDLERS
@given(action=st.sampled_from(["interlock_override", "interlock_override_clear"]), operator=st.one_of(st.just(""),
       st.text(max_size=8)), args=st.fixed_dictionaries({}, optional={"reason": junk, "duration_s": junk}),
       pressure=decoded(m.ChamberPressure), origin=st.sampled_from(["hw", "sim"]))
def test_interlock_commands(bus, action, operator, args, pressure, origin):
    """The router's interlock authority: any override request and any chamber sample, judged or refused."""
    nodes, parts = bus
    router = parts["router"]
    before = {n: node.counters["callback_errors"] for n, node in nodes.items()}
    router.interlock._on_operator(m.OperatorCommand(t=1.0, action=action, args=args, operator=operator), "")
    router._chamber_handler(origin)(pressure, "")
    assert isinstance(router.interlock.evaluate(router.node.now()).permit, bool)
    no_new_errors(nodes, before)


numbers = st.one_of(st.floats(), st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e-300]))


@HANDLERS
@given(kind=st.sampled_from(["lamp", "fault", "source", "operator"]), a=numbers, b=numbers, c=numbers,
       text=st.text(max_size=12), action=st.sampled_from(["abort", "start_procedure", "x"]), args=junk)
def test_dashboard_operator_commands(bus, kind, a, b, c, text, action, args):
    nodes, parts = bus
    commander: Commander = parts["commander"]
    before = {n: node.counters["callback_errors"] for n, node in nodes.items()}
    if kind == "lamp":
        out = commander.lamp(1, "fuzz", m.LampCommand(t=0.0, mode="circle", azimuth_deg=a, rate_deg_s=b,
                                                      distance_m=c, intensity=a))
    elif kind == "fault":
        out = commander.fault(1, "fuzz", text, text, a, b)
    elif kind == "source":
        out = commander.source(1, "fuzz", text if args is None else str(args), text)
    else:
        out = commander.operator_command(1, "fuzz", action, {"args": args} if args is not None else {})
    assert out or out.reason  # sent, or refused with a reason for the page
    no_new_errors(nodes, before)
