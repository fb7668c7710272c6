"""Serial framing of CAN frames: COBS([id u32 LE][len u8][data][CRC-16/CCITT-FALSE u16 LE]) + 0x00.

COBS makes 0x00 appear only as the delimiter, so after any garbage the decoder is back in step at the
next 0x00: a burst of noise costs at most the one frame it runs into.
"""

from __future__ import annotations

import binascii
import struct

from cobs import cobs

from fsw_link.stats import LinkStats

EXTENDED_FLAG = 0x8000_0000  # SocketCAN's CAN_EFF_FLAG: the id field carries bit 31 for 29-bit ids
MAX_DATA = 64  # CAN FD
_HEADER = struct.Struct("<IB")
_CRC_SIZE = 2
_MIN_RAW = _HEADER.size + _CRC_SIZE
MAX_ENCODED = _MIN_RAW + MAX_DATA + (_MIN_RAW + MAX_DATA) // 254 + 1  # longest COBS body, delimiter excluded
CRC_INIT = 0xFFFF


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor).

    binascii.crc_hqx is that CRC when started at 0xFFFF and runs in C, about 170 times faster than the
    `crc` package's table in pure Python, which made the CRC 60 % of the serial receive time; the tests
    check it against the `crc` package's CRC-16/CCITT-FALSE (IBM-3740) configuration.
    """
    return binascii.crc_hqx(data, CRC_INIT)


def encode_frame(can_id: int, data: bytes, extended: bool = False) -> bytes:
    """One CAN frame as it goes on the serial line, delimiter included."""
    if len(data) > MAX_DATA:
        raise ValueError(f"CAN data is at most {MAX_DATA} bytes, got {len(data)}")
    body = _HEADER.pack(can_id | (EXTENDED_FLAG if extended else 0), len(data)) + bytes(data)
    return cobs.encode(body + crc16(body).to_bytes(2, "little")) + b"\x00"


class Deframer:
    """Splits a received byte stream into checked frames, counting every byte it has to drop."""

    def __init__(self, stats: LinkStats):
        self.stats = stats
        self._buffer = bytearray()

    def feed(self, data: bytes) -> list[tuple[int, bool, bytes]]:
        """Frames (id, extended, data) completed by `data`, in arrival order."""
        buffer = self._buffer
        buffer += data
        frames: list[tuple[int, bool, bytes]] = []
        start = 0
        while (end := buffer.find(0, start)) >= 0:
            frame = self._frame(bytes(buffer[start:end]))
            if frame is not None:
                frames.append(frame)
            start = end + 1
        del buffer[:start]
        if len(buffer) > MAX_ENCODED:  # no frame can be this long: keep only a tail that might start one
            self.stats.bytes_discarded += len(buffer) - MAX_ENCODED
            del buffer[:-MAX_ENCODED]
        return frames

    def _frame(self, chunk: bytes) -> tuple[int, bool, bytes] | None:
        stats = self.stats
        if not _MIN_RAW < len(chunk) <= MAX_ENCODED:
            stats.bytes_discarded += len(chunk) + 1
            return None
        try:
            raw = cobs.decode(chunk)
        except cobs.DecodeError:
            stats.bytes_discarded += len(chunk) + 1
            return None
        if len(raw) < _MIN_RAW:
            stats.bytes_discarded += len(chunk) + 1
            return None
        if crc16(raw[:-_CRC_SIZE]) != int.from_bytes(raw[-_CRC_SIZE:], "little"):
            stats.crc_failures += 1
            stats.bytes_discarded += len(chunk) + 1
            return None
        can_id, length = _HEADER.unpack_from(raw)
        if length != len(raw) - _MIN_RAW:
            stats.malformed_lengths += 1
            stats.bytes_discarded += len(chunk) + 1
            return None
        return can_id & ~EXTENDED_FLAG, bool(can_id & EXTENDED_FLAG), raw[_HEADER.size:-_CRC_SIZE]
