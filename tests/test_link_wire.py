"""The link over real transports: python-can virtual bus, a pty pair through pyserial, and vcan0 if allowed.

Round trip of every dictionary message, and survival of garbage: random bytes on the serial line, random
frames on the bus, each counted where it belongs, with the link back in step within one frame.
"""

import itertools
import random
import struct
import subprocess
import threading
import time
from pathlib import Path

import can
import pytest
from cobs import cobs

from fsw_link import Dictionary, Link, TransportError, encode_frame, open_pty, open_transport
from fsw_link.framing import crc16

DICTIONARY = Dictionary.load()
_channels = itertools.count()


def _vcan_reason() -> str | None:
    """Why vcan0 cannot be used here, or None; creates it (as the issue says) when the host lets us."""
    create = ("ip link add dev vcan0 type vcan", "ip link set up vcan0")
    if not Path("/sys/class/net/vcan0").exists():
        for command in create:
            try:
                done = subprocess.run(command.split(), capture_output=True, text=True, timeout=10)
            except (OSError, subprocess.TimeoutExpired) as exc:
                return f"cannot run `{command}`: {exc}"
            if done.returncode != 0:
                return f"socketcan not available on this host: `{command}` said {done.stderr.strip()!r}"
    try:
        open_transport("can:socketcan:vcan0").shutdown()
    except TransportError as exc:
        return f"socketcan vcan0 not usable on this host: {exc}"
    return None


VCAN_SKIP = _vcan_reason()
TRANSPORTS = ["virtual", "pty", pytest.param("vcan0", marks=pytest.mark.skipif(VCAN_SKIP is not None,
                                                                             reason=VCAN_SKIP or ""))]
CAN_TRANSPORTS = [p for p in TRANSPORTS if p != "pty"]


@pytest.fixture
def ends(request):
    """(em, ground): the two ends of one link over the transport named by the test parameter."""
    if request.param == "pty":
        bus, slave = open_pty()
        em, ground = Link(bus, DICTIONARY), Link(open_transport(f"serial:{slave}"), DICTIONARY)
    else:
        spec = f"can:virtual:link-test-{next(_channels)}" if request.param == "virtual" else "can:socketcan:vcan0"
        em, ground = Link(open_transport(spec), DICTIONARY), Link(open_transport(spec), DICTIONARY)
    yield em, ground
    em.close()
    ground.close()


def drain(link, quiet=0.5):
    return list(link.records(timeout=quiet))


def key(record):
    return record.name, record.seq, record.values


@pytest.mark.parametrize("ends", TRANSPORTS, indirect=True)
def test_every_dictionary_message_round_trips(ends):
    em, ground = ends
    rng = random.Random(11)
    sent_up = [(name, em.send(name, values), values)
               for _ in range(3) for name in DICTIONARY.telemetry if (values := DICTIONARY.sample(name, rng))]
    sent_down = [(name, ground.send(name, values), values)
                 for _ in range(3) for name in DICTIONARY.commands if (values := DICTIONARY.sample(name, rng))]
    assert [key(r) for r in drain(ground)] == sent_up
    assert [key(r) for r in drain(em)] == sent_down
    for link in ends:
        health = link.health()
        assert health["out_of_sequence"] == health["records_skipped"] == health["bytes_discarded"] == 0


def _corrupt_crc(frame: can.Message) -> bytes:
    """The frame on the wire with a wrong CRC but valid COBS: must count as a CRC failure, not noise."""
    body = struct.pack("<IB", frame.arbitration_id, len(frame.data)) + bytes(frame.data)
    return cobs.encode(body + (crc16(body) ^ 0x0100).to_bytes(2, "little")) + b"\x00"


def _wire(frames) -> bytes:
    return b"".join(encode_frame(f.arbitration_id, f.data) for f in frames)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("ends", ["pty"], indirect=True)
def test_serial_survives_a_million_random_bytes(ends):
    em, ground = ends
    rng = random.Random(12)
    garbage = rng.randbytes(1_000_000)
    bursts, sizes = 100, {}
    pieces, expected = [], []
    for burst in range(bursts + 1):
        if burst < bursts:
            pieces.append(garbage[burst * 10_000:(burst + 1) * 10_000])
        wires = {}
        for name in ("INJ_SUN", "TLM_ESTIMATE", "TLM_SENSORS"):
            values = DICTIONARY.sample(name, rng)
            wires[name] = _wire(DICTIONARY.encode(name, values, burst))
            sizes[(name, burst)] = len(wires[name])
            expected.append((name, burst, values))
        status = DICTIONARY.encode("TLM_STATUS", DICTIONARY.sample("TLM_STATUS", rng), burst)[0]
        pieces += [wires["INJ_SUN"],  # one frame right after the noise: the one frame resync may cost
                   wires["TLM_ESTIMATE"],
                   _corrupt_crc(status),
                   encode_frame(0x7F0, bytes(8)),  # not in the dictionary
                   encode_frame(status.arbitration_id, bytes(5)),  # TLM_STATUS is 8 bytes long
                   wires["TLM_SENSORS"]]
    bad = bursts + 1  # of each kind
    stream = b"".join(pieces)
    writer = threading.Thread(target=em.transport.port.write, args=(stream,))
    writer.start()
    received = drain(ground, quiet=1.0)
    writer.join()

    got = {(r.name, r.seq): r.values for r in received}
    # every frame after the first one following each burst is decoded, with its values
    for name, seq, values in expected:
        if name != "INJ_SUN" or seq == bursts:
            assert got.get((name, seq)) == values, (name, seq)
    assert all(got[(n, s)] == v for n, s, v in expected if (n, s) in got)
    stats = ground.stats
    assert (stats.unknown_ids, stats.malformed_lengths) == (bad, bad)
    assert stats.crc_failures >= bad  # plus noise that happened to decode as COBS
    good_bytes = sum(sizes[(r.name, r.seq)] for r in received) + \
        (len(encode_frame(0x7F0, bytes(8))) + len(encode_frame(0x100, bytes(5)))) * bad
    assert stats.bytes_discarded == len(stream) - good_bytes  # every other byte is accounted as discarded
    assert stats.out_of_sequence == 0


def _random_frame(rng: random.Random, known: list[int]) -> can.Message:
    if rng.random() < 0.5:
        extended = rng.random() < 0.3
        can_id = rng.randrange(1 << 29) if extended else rng.randrange(1 << 11)
    else:
        extended, can_id = False, rng.choice(known)
    return can.Message(arbitration_id=can_id, is_extended_id=extended, data=rng.randbytes(rng.randint(0, 8)))


def _send_all(bus: can.BusABC, frames) -> None:
    for frame in frames:
        while True:
            try:
                bus.send(frame)
                break
            except can.CanOperationError:  # socketcan's queue is full: let the reader catch up
                time.sleep(0.001)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("ends", CAN_TRANSPORTS, indirect=True)
def test_can_survives_a_hundred_thousand_random_frames(ends):
    em, ground = ends
    rng = random.Random(13)
    known = sorted({spec.message.frame_id for spec in DICTIONARY.specs.values()})
    frames, sent = [], []
    expected = {"unknown": 0, "length": 0, "good": 0}
    for burst in range(100):
        for frame in (_random_frame(rng, known) for _ in range(1000)):
            is_known = not frame.is_extended_id and frame.arbitration_id in known
            expected["unknown" if not is_known else "length" if len(frame.data) != 8 else "good"] += 1
            frames.append(frame)
        for name in DICTIONARY.telemetry:
            values = DICTIONARY.sample(name, rng)
            record_frames = DICTIONARY.encode(name, values, burst)
            frames += record_frames
            expected["good"] += len(record_frames)
            sent.append((name, burst, values))
    writer = threading.Thread(target=_send_all, args=(em.transport, frames))
    writer.start()
    received = drain(ground, quiet=1.0)
    writer.join()

    wanted = {(n, s): v for n, s, v in sent}
    genuine = [key(r) for r in received if wanted.get((r.name, r.seq)) == r.values]
    assert genuine == sent  # every record after every burst, in order: resynchronised at once
    stats = ground.stats
    assert (stats.unknown_ids, stats.malformed_lengths, stats.frames_good) == \
        (expected["unknown"], expected["length"], expected["good"])
    assert stats.out_of_sequence > 0 and stats.out_of_range > 0  # random payloads on known ids, caught


@pytest.mark.parametrize("spec", ["bogus", "can:", "serial:", "can:virtual:x?bitrate", "can:nosuch:0",
                                  "serial:/dev/no-such-port"])
def test_bad_transport_specs_say_why(spec):
    with pytest.raises(TransportError, match=r"\S"):
        open_transport(spec)


def test_em_clock_offset_and_drift_show_in_link_health():
    """An EM clock running 200 ppm slow and 5 s behind testbed time, seen through its status records."""
    spec = f"can:virtual:link-test-{next(_channels)}"
    testbed_time = [0.0]
    em = Link(open_transport(spec), DICTIONARY)
    ground = Link(open_transport(spec), DICTIONARY, clock=lambda: testbed_time[0])
    rng = random.Random(14)
    try:
        for k in range(400):
            fsw_time = 0.5 * k
            em.send("TLM_STATUS", {**DICTIONARY.sample("TLM_STATUS", rng), "fsw_time": fsw_time})
            testbed_time[0] = 5.0 + fsw_time * (1 + 200e-6) + rng.uniform(0.001, 0.003)  # latency jitter
            assert ground.recv(timeout=1.0) is not None
        health = ground.health()
        assert health["clock_drift"] == pytest.approx(200e-6, abs=20e-6)
        assert health["clock_offset_s"] == pytest.approx(5.0 + 199.5 * 200e-6 + 0.002, abs=1e-3)
    finally:
        em.close()
        ground.close()
