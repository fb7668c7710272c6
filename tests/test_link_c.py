"""The EM's side of the link in C, generated from the DBC and compiled here, against the Python link over a pty.

fsw_link/c/link_check.c (written against tsat_link.h only) sends every telemetry record at its DBC minimum,
maximum and random values, then garbage, and decodes every command; the Python link on the pty master checks
every field of every record both ways and that both ends count the garbage exactly.
"""

from __future__ import annotations

import json
import random
import shutil
import struct
import subprocess
import time

import pytest
from cobs import cobs

from fsw_link import Deframer, Dictionary, Link, LinkStats, encode_frame, open_pty
from fsw_link.c_source import C_DIR, build
from fsw_link.framing import crc16

DICTIONARY = Dictionary.load()
ROUNDS = 6  # telemetry rounds from the C end: minimum, maximum, then random
BURSTS = 20  # garbage bursts from the Python end, each followed by every command
GARBAGE = 2000  # bytes per burst, each way
UNKNOWN_ID = 0x7F0

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc on this host (bash .ci/setup installs it)")


@pytest.fixture(scope="module")
def link_check(tmp_path_factory):
    return build(tmp_path_factory.mktemp("em-c"), C_DIR / "link_check.c", DICTIONARY)


def _bad_crc_frame(can_id: int) -> bytes:
    body = struct.pack("<IB", can_id, 8) + bytes(8)
    return cobs.encode(body + (crc16(body) ^ 0x0100).to_bytes(2, "little")) + b"\x00"


def drain(port, until: bytes, timeout_s: float = 10.0) -> bytes:
    """What the far end wrote, up to its last frame `until`: a pty hands the slave's bytes to the master through
    the kernel's deferred work, so those of a writer that has just exited may still be on their way (a loaded
    machine has read none of them yet)."""
    wire = bytearray()
    end = time.monotonic() + timeout_s
    while not wire.endswith(until) and time.monotonic() < end:
        wire += port.read(port.in_waiting) if port.in_waiting else b""
        time.sleep(0.01)
    return bytes(wire)


def _lines(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.mark.timeout(90)
def test_c_end_and_python_link_round_trip_every_field_and_count_garbage_both_ways(link_check, tmp_path):
    commands_per_burst = len(DICTIONARY.commands)
    bus, slave = open_pty()
    ground = Link(bus, DICTIONARY)
    out = tmp_path / "link_check.jsonl"
    with out.open("w") as stdout:
        proc = subprocess.Popen([str(link_check), slave, str(ROUNDS), str(BURSTS * commands_per_burst), "15",
                                 str(GARBAGE)], stdout=stdout, stderr=subprocess.PIPE, text=True)
    try:
        # EM -> testbed: every telemetry record of every round, through the C end's garbage
        expected_up = ROUNDS * len(DICTIONARY.telemetry)
        received = []
        while len(received) < expected_up and (record := ground.recv(timeout=20.0)) is not None:
            received.append(record)
        # testbed -> EM: garbage, a bad CRC, an unknown id, then every command, twenty times
        rng = random.Random(15)
        sent_down, garbage_down = [], 0
        for _ in range(BURSTS):
            noise = rng.randbytes(GARBAGE) + b"\x00"
            bad = _bad_crc_frame(DICTIONARY.spec("CMD_GROUND").message.frame_id)
            bus.port.write(noise + bad + encode_frame(UNKNOWN_ID, bytes(8)))
            garbage_down += len(noise) + len(bad)
            for name in DICTIONARY.commands:
                values = DICTIONARY.sample(name, rng)
                sent_down.append((name, ground.send(name, values), values))
        proc.wait(timeout=60)
        assert proc.returncode == 0, proc.stderr.read()
        received += list(ground.records(timeout=0.5))  # the last burst's unknown id may still be in flight
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
        ground.close()
    lines = _lines(out)

    sent_up = [(line["sent"], line["seq"], line["values"]) for line in lines if "sent" in line]
    assert [name for name, _, _ in sent_up[:len(DICTIONARY.telemetry)]] == DICTIONARY.telemetry
    for name, _, values in sent_up:  # the C end fills exactly the dictionary's signals
        assert sorted(values) == sorted(DICTIONARY.signals(name))
    assert [(r.name, r.seq, r.values) for r in received] == sent_up  # every field, bit for bit
    assert [(line["received"], line["seq"], line["values"]) for line in lines if "received" in line] == sent_down

    summary = lines[-1]
    c_end = summary["counters"]
    assert c_end["bytes_discarded"] == garbage_down
    assert (c_end["crc_failures"], c_end["unknown_ids"]) == (BURSTS, BURSTS)
    assert c_end["out_of_sequence"] == c_end["out_of_range"] == c_end["records_skipped"] == 0
    assert c_end["records_received"] == len(sent_down) and c_end["records_sent"] == expected_up
    python_end = ground.stats
    assert python_end.bytes_discarded == summary["garbage_sent"]
    assert (python_end.crc_failures, python_end.unknown_ids) == (ROUNDS, ROUNDS)
    assert python_end.out_of_sequence == python_end.out_of_range == python_end.records_skipped == 0


def test_c_framing_is_byte_for_byte_the_python_framing(link_check, tmp_path):
    """What the C module puts on the wire is what fsw_link.framing writes for the same CAN frames: good frames,
    the bad-CRC frame and the delimiter ending a (here empty) garbage burst. (The payloads' unused bits differ:
    cantools' C code pads with 0, the Python encoder with 1; no receiver reads them.)"""
    bus, slave = open_pty()
    out = tmp_path / "link_check.jsonl"
    try:
        with out.open("w") as stdout:
            done = subprocess.run([str(link_check), slave, "1", "0", "1", "0"], stdout=stdout, timeout=30)
        wire = drain(bus.port, until=encode_frame(UNKNOWN_ID, bytes(8)))  # the last frame the C end writes
    finally:
        bus.shutdown()
    assert done.returncode == 0
    frames = Deframer(LinkStats()).feed(wire)
    assert len(frames) == 1 + sum(DICTIONARY.spec(name).frames for name in DICTIONARY.telemetry)
    telemetry = b"".join(encode_frame(can_id, data, extended) for can_id, extended, data in frames[:-1])
    first_id = next(iter(DICTIONARY.specs.values())).message.frame_id  # the C end's bad CRC goes on the first record
    assert wire == telemetry + b"\x00" + _bad_crc_frame(first_id) + encode_frame(UNKNOWN_ID, bytes(8))
