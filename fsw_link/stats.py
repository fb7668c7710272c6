"""Link health counters: every frame or byte the link could not use lands in exactly one of them."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(slots=True)
class LinkStats:
    """Counters of one link; `as_dict()` is what the link node publishes as health.

    Byte-level (serial framing only; CAN controllers check their own CRC):
      bytes_discarded: every received byte that did not belong to a good frame (garbage skipped while
        resynchronising on the 0x00 delimiter, undecodable COBS, CRC failures, stray delimiters).
      crc_failures: COBS-decodable frames whose CRC-16/CCITT-FALSE does not match.
    Frame-level (both transports):
      frames_good: frames with a known id and the dictionary's length.
      unknown_ids: frames whose id is not in the dictionary.
      malformed_lengths: frames of a known id with another length, or serial frames whose length byte
        disagrees with their payload although the CRC passed.
      error_frames: CAN error frames reported by the interface.
      bad_log_lines: lines of a replayed CAN log that are no frame (replay only).
    Record-level:
      records_published: complete, consistent records handed to the caller.
      out_of_sequence: frames that did not continue the record being assembled (another seq, a skipped
        or unknown frame index, a new frame 0 before the last frame); each abandons that partial record.
      out_of_range: complete records rejected because a signal lies outside its DBC [min|max].
      records_skipped: seq numbers missing between two published records of one kind (lost records).
    Sending:
      records_sent, send_errors.
    """

    bytes_discarded: int = 0
    crc_failures: int = 0
    frames_good: int = 0
    unknown_ids: int = 0
    malformed_lengths: int = 0
    error_frames: int = 0
    bad_log_lines: int = 0
    records_published: int = 0
    out_of_sequence: int = 0
    out_of_range: int = 0
    records_skipped: int = 0
    records_sent: int = 0
    send_errors: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)
