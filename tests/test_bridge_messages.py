"""Message types: one definition gives the codec and a JSON Schema that the encoded messages satisfy."""

import json

import jsonschema
import pytest

from bridge import Keys, message_type_for
from bridge import messages as m
from msg_examples import all_examples, example


@pytest.mark.parametrize("msg", all_examples(), ids=lambda x: type(x).__name__)
def test_codec_round_trip_and_schema(msg: m.Msg) -> None:
    data = m.encode(msg)
    assert m.decode(data, type(msg)) == msg
    assert m.decode(data) == msg  # the tag alone identifies the type
    schema = m.json_schema(type(msg))
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(json.loads(data), schema)
    assert {"t", "source", "type"} <= set(schema["properties"])


def test_wrong_type_and_garbage_rejected() -> None:
    data = m.encode(example(m.SunSensor))
    with pytest.raises(m.DecodeError):
        m.decode(data, m.Gyro)
    for bad in (b"", b"\xff\x00garbage", b'{"type":"sensor.sun","t":"soon"}', b"[1,2]"):
        with pytest.raises(m.DecodeError):
            m.decode(bad)


@pytest.mark.parametrize("msg_type", [m.ClockReport, None])
def test_a_field_nested_past_the_decoders_recursion_is_refused(msg_type) -> None:
    """An unknown field the schema would skip, nested deeper than the decoder can recurse (in a payload within
    the type's size), is a decode error like any malformed payload, never a RecursionError out of the node."""
    depth = 20_000
    data = (b'{"type":"clock.report","t":1.0,"source":"sim","node":"x","junk":' + b"[" * depth + b"]" * depth + b"}")
    assert len(data) < m.ClockReport.max_bytes
    with pytest.raises(m.DecodeError):
        m.decode(data, msg_type)


def test_schema_rejects_missing_field() -> None:
    schema = m.json_schema(m.TruthAttitude)
    doc = json.loads(m.encode(example(m.TruthAttitude)))
    del doc["q"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, schema)


def test_keys_scheme_and_types() -> None:
    k = Keys("chamberA")
    assert k.sun(3) == "tsat/chamberA/sensor/sun/3"
    assert k.sun(3, "sim") == "tsat/chamberA/sim/sensor/sun/3"
    assert k.channel("gyro/2", "hw") == "tsat/chamberA/hw/sensor/gyro/2"
    assert k.relative(k.truth("sim")) == "sim/truth/attitude"
    assert message_type_for(k.sun(0, "sim")) is m.SunSensor
    assert message_type_for(k.em_telemetry("attitude")) is m.EmAttitude
    assert message_type_for(k.health("rig")) is m.NodeHealth
    assert message_type_for("tsat/chamberA/nothing/here") is None
    with pytest.raises(ValueError):
        Keys("a/b")
    with pytest.raises(ValueError):
        k.channel("sun/x")
