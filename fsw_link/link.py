"""The link: a transport plus the dictionary, with sequence numbers, counters and the EM clock estimate.

Both ends use it: the testbed sends commands and receives telemetry, the (virtual) EM the reverse.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping

import can

from fsw_link.clock_sync import ClockSync
from fsw_link.dictionary import SEQ_MODULO, Dictionary, Record
from fsw_link.stats import LinkStats

FSW_TIME = "fsw_time"


class Link:
    """Records over one transport.

    `clock` gives testbed time for arrival stamps and the clock estimate (time.monotonic by default;
    the link node passes the bridge clock).
    """

    def __init__(self, transport: can.BusABC, dictionary: Dictionary | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.transport = transport
        self.dictionary = dictionary if dictionary is not None else Dictionary.load()
        self.clock = clock
        own = getattr(transport, "stats", None)  # the serial and replay buses count bytes and lines themselves
        self.stats = own if isinstance(own, LinkStats) else LinkStats()
        self.tap: Callable[[can.Message, bool], None] | None = None  # sees every frame: (frame, received)
        self.clock_sync = ClockSync()
        self._assembler = self.dictionary.assembler(self.stats)
        self._next_seq: dict[str, int] = {}

    def send(self, record: Record | str, values: Mapping[str, float] | None = None) -> int:
        """Send one record with the next sequence number of its kind; returns that seq.

        Raises DictionaryError for a record the dictionary cannot carry (nothing is sent) and
        can.CanError when the transport fails (counted in send_errors).
        """
        name = record.name if isinstance(record, Record) else record
        values = record.values if isinstance(record, Record) else values
        seq = self._next_seq.get(name, 0)
        frames = self.dictionary.encode(name, values, seq)
        try:
            for frame in frames:
                self.transport.send(frame)
                if self.tap is not None:
                    self.tap(frame, False)
        except can.CanError:
            self.stats.send_errors += 1
            raise
        self._next_seq[name] = (seq + 1) % SEQ_MODULO
        self.stats.records_sent += 1
        return seq

    def recv(self, timeout: float | None = 0.0) -> Record | None:
        """The next complete record, or None once `timeout` passes without one."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            frame = self.transport.recv(remaining)
            if frame is None:
                return None
            if self.tap is not None:
                self.tap(frame, True)
            if frame.is_error_frame:
                self.stats.error_frames += 1
                continue
            now = self.clock()
            record = self._assembler.push(frame, now)
            if record is not None:
                if FSW_TIME in record.values:
                    self.clock_sync.update(record.values[FSW_TIME], now)
                return record

    def records(self, timeout: float | None = 0.0) -> Iterator[Record]:
        """Records until one `timeout` passes without any."""
        while (record := self.recv(timeout)) is not None:
            yield record

    def health(self) -> dict[str, float]:
        """Counters plus the clock estimate, as published by the link node."""
        return {**self.stats.as_dict(), "clock_offset_s": self.clock_sync.offset,
                "clock_drift": self.clock_sync.drift, "clock_resets": self.clock_sync.resets}

    def replace_transport(self, transport: can.BusABC) -> None:
        """Carry on over a new transport (reopened after a failure); counters and sequence numbers go on."""
        self.transport.shutdown()
        self.transport = transport

    def close(self) -> None:
        self.transport.shutdown()

