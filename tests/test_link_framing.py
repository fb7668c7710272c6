"""Serial framing: the byte layout the far side must produce, and recovery from noise."""

import random
import struct

import crc
from cobs import cobs

from fsw_link import Deframer, LinkStats, encode_frame
from fsw_link.framing import MAX_ENCODED, crc16


def test_crc_is_ccitt_false():
    assert crc16(b"123456789") == 0x29B1  # the catalogue check value of CRC-16/CCITT-FALSE
    reference = crc.Calculator(crc.Crc16.IBM_3740)  # the crc package's name for CRC-16/CCITT-FALSE
    rng = random.Random(1)
    for size in range(80):
        data = rng.randbytes(size)
        assert crc16(data) == reference.checksum(data)


def test_frame_layout_is_cobs_of_id_len_data_crc_then_zero():
    wire = encode_frame(0x103, b"\x00\x01\x02\x00")
    assert wire.endswith(b"\x00") and b"\x00" not in wire[:-1]
    raw = cobs.decode(wire[:-1])
    can_id, length = struct.unpack_from("<IB", raw)
    assert (can_id, length, raw[5:9]) == (0x103, 4, b"\x00\x01\x02\x00")
    assert struct.unpack("<H", raw[-2:])[0] == crc16(raw[:-2])
    assert struct.unpack_from("<I", cobs.decode(encode_frame(0x1ABCDEF, b"", extended=True)[:-1]))[0] == 0x81ABCDEF


def test_frames_split_anywhere_in_the_stream_still_decode():
    wire = b"".join(encode_frame(i, bytes(range(i % 9))) for i in range(50))
    deframer = Deframer(LinkStats())
    frames = [f for b in wire for f in deframer.feed(bytes([b]))]
    assert frames == [(i, False, bytes(range(i % 9))) for i in range(50)]


def test_each_kind_of_damage_lands_in_its_counter():
    stats = LinkStats()
    deframer = Deframer(stats)
    good = encode_frame(0x100, b"\x11" * 8)
    flipped = bytearray(good)
    flipped[good.index(b"\x11" * 8) + 3] ^= 0x04  # a bit error in the data: COBS still decodes, CRC fails
    body = struct.pack("<IB", 0x100, 7) + bytes(8)  # length byte says 7, carries 8
    lying = cobs.encode(body + crc16(body).to_bytes(2, "little")) + b"\x00"
    noise = bytes(random.Random(0).randrange(1, 256) for _ in range(1000))  # no delimiter at all
    stream = bytes(flipped) + lying + noise + b"\x00" + good
    assert deframer.feed(stream) == [(0x100, False, b"\x11" * 8)]
    assert (stats.crc_failures, stats.malformed_lengths) == (1, 1)
    assert stats.bytes_discarded == len(stream) - len(good)


def test_garbage_without_delimiter_keeps_memory_bounded_and_spares_the_next_frame():
    deframer = Deframer(LinkStats())
    for _ in range(100):
        deframer.feed(b"\x55" * 10_000)
    assert len(deframer._buffer) <= MAX_ENCODED
    # the frame is glued to the garbage; the frame after it is whole
    assert deframer.feed(encode_frame(1, b"a") + encode_frame(2, b"b")) == [(2, False, b"b")]
