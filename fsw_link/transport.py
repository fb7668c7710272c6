"""Transports behind one interface: a python-can bus.

CAN goes through python-can itself (socketcan, slcan, pcan, virtual, ...); serial is one more python-can
bus, `SerialBus`, speaking the link's COBS+CRC framing over pyserial; a CAN log played back is one more,
`ReplayBus`. Everything above this module sees only `can.BusABC`, so the link code is the same whichever
wire the EM sits on, or whether it sat there yesterday.
"""

from __future__ import annotations

import collections
import select
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Protocol
from urllib.parse import parse_qsl

import can
import serial

from bridge.pty import PtyMaster
from fsw_link.can_log import read_log
from fsw_link.framing import Deframer, encode_frame
from fsw_link.stats import LinkStats

DEFAULT_BAUD = 115200


class TransportError(ValueError):
    """A transport spec that cannot be opened, with the reason."""


class Port(Protocol):
    """The part of a pyserial port the serial bus uses (a pty master is no pyserial port, see PtyMaster)."""

    def fileno(self) -> int: ...
    def read(self, size: int) -> bytes: ...
    def write(self, data: bytes) -> int | None: ...
    @property
    def in_waiting(self) -> int: ...
    def close(self) -> None: ...


class SerialBus(can.BusABC):
    """CAN frames over a serial line, framed as COBS([id][len][data][CRC]) + 0x00."""

    def __init__(self, channel: str | Port, baudrate: int = DEFAULT_BAUD, stats: LinkStats | None = None, **kwargs):
        if isinstance(channel, str):
            try:
                self.port: Port = serial.Serial(channel, baudrate=baudrate, timeout=0)
            except (serial.SerialException, ValueError) as exc:
                raise TransportError(f"serial port {channel}: {exc}") from exc
            name = channel
        else:
            self.port, name = channel, f"fd{channel.fileno()}"
        self.stats = stats if stats is not None else LinkStats()
        self._deframer = Deframer(self.stats)
        self._pending: collections.deque[tuple[int, bool, bytes]] = collections.deque()
        self.channel_info = f"serial {name}"
        super().__init__(channel=name, **kwargs)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._pending:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                ready, _, _ = select.select([self.port], [], [], remaining)
                if not ready:
                    return None, False
                data = self.port.read(max(1, self.port.in_waiting))
            except (OSError, serial.SerialException) as exc:
                raise can.CanOperationError(f"{self.channel_info}: {exc}") from exc
            self._pending.extend(self._deframer.feed(data))
        can_id, extended, data = self._pending.popleft()
        message = can.Message(timestamp=time.time(), arbitration_id=can_id, is_extended_id=extended,
                              data=data, is_fd=len(data) > 8, channel=self.channel_info)
        return message, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        try:
            self.port.write(encode_frame(msg.arbitration_id, msg.data, msg.is_extended_id))
        except (OSError, serial.SerialException) as exc:
            raise can.CanOperationError(f"{self.channel_info}: {exc}") from exc

    def fileno(self) -> int:
        return self.port.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self.port.close()


class ReplayBus(can.BusABC):
    """A CAN log (python-can's formats, candump `.log` above all) played back as a bus.

    Frames come at the pace of their time stamps divided by `speed` (0: as fast as they are read) and keep
    those stamps, which the link carries as the EM-side stamp (`t_capture`). `now()` is the replay clock:
    testbed time at the start plus the log time elapsed, whatever the speed, so a session replayed flat out
    is stamped as it was lived. Frames the testbed sent (`T` in the link's own logs) are skipped and counted
    in `frames_sent_skipped`: a replay plays the EM's side (a bench candump marks every frame received, so
    commands in it are decoded and counted, never published). Lines that are no frame are counted in
    `stats.bad_log_lines`, the first few kept in `bad_lines`; `finished` is set once the log is exhausted.
    It takes no commands: `send` fails.
    """

    MAX_BAD_LINES_KEPT = 10

    def __init__(self, channel: str | Path, speed: float = 1.0, stats: LinkStats | None = None,
                 finished: threading.Event | None = None, clock: Callable[[], float] = time.time, **kwargs):
        self.path = Path(channel)
        if not self.path.is_file():
            raise TransportError(f"CAN log {self.path}: no such file")
        if not (speed >= 0 and speed != float("inf")):
            raise TransportError(f"CAN log {self.path}: speed must be a number >= 0 (0: as fast as possible), got {speed}")
        self.speed = speed
        self.stats = stats if stats is not None else LinkStats()
        self.finished = finished if finished is not None else threading.Event()
        self.bad_lines: list[str] = []
        self.frames_replayed = 0
        self.frames_sent_skipped = 0
        self._frames = read_log(self.path, self.stats, self._bad_line)
        self._next: can.Message | None = None
        self._clock = clock
        self._start = self._wall0 = 0.0
        self._log0: float | None = None
        self._log_now: float | None = None
        self.channel_info = f"replay {self.path}"
        super().__init__(channel=str(self.path), **kwargs)

    def _bad_line(self, number: int, reason: str) -> None:
        if len(self.bad_lines) < self.MAX_BAD_LINES_KEPT:
            self.bad_lines.append(f"{self.path}:{number}: {reason}" if number else f"{self.path}: {reason}")

    def now(self) -> float:
        """The replay clock: testbed time at the first frame plus the log time replayed so far (live before it)."""
        if self._log0 is None or self._log_now is None:
            return self._clock()
        return self._start + (self._log_now - self._log0)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        while self._next is None:
            self._next = next(self._frames, None)
            if self._next is None:
                self.finished.set()
                time.sleep(timeout if timeout is not None else 0.1)
                return None, False
            if not self._next.is_rx:
                self.frames_sent_skipped += 1
                self._next = None
            elif self._log0 is None:  # the replay starts with its first frame
                self._log0, self._start, self._wall0 = self._next.timestamp, self._clock(), time.monotonic()
        frame = self._next
        if self.speed > 0:
            due = self._wall0 + (frame.timestamp - self._log0) / self.speed - time.monotonic()
            if due > 0:
                if timeout is not None and due > timeout:
                    time.sleep(timeout)
                    return None, False
                time.sleep(due)
        self._next = None
        self._log_now = max(self._log_now if self._log_now is not None else frame.timestamp, frame.timestamp)
        self.frames_replayed += 1
        return frame, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        raise can.CanOperationError(f"{self.channel_info}: a replayed log takes no commands")

    def shutdown(self) -> None:
        super().shutdown()
        self._frames.close()  # closes the log file


def open_pty(stats: LinkStats | None = None) -> tuple[SerialBus, str]:
    """A serial bus on a fresh pty master, and the slave path the far side opens (`serial:<path>`)."""
    master = PtyMaster()
    return SerialBus(master, stats=stats), master.slave_path


def open_transport(spec: str, stats: LinkStats | None = None) -> can.BusABC:
    """Open a transport from a spec string.

    `can:INTERFACE[:CHANNEL][?key=value&...]`, e.g. `can:virtual:tsat`, `can:socketcan:vcan0`,
    `can:slcan:/dev/ttyACM0@115200`, `can:pcan:PCAN_USBBUS1?bitrate=500000`; keys are passed to
    `can.Bus` (numbers converted). `serial:PORT[?baudrate=N]`, e.g. `serial:/dev/pts/5`.
    `replay:FILE[?speed=N]`, a CAN log played back, e.g. `replay:candump-2026-01-05_101500.log?speed=0`.
    `stats` is used by the serial and replay buses for their byte- and line-level counters.
    """
    kind, _, rest = spec.partition(":")
    target, _, query = rest.partition("?")
    try:
        options = {k: _number(v) for k, v in parse_qsl(query, strict_parsing=bool(query))}
    except ValueError as exc:
        raise TransportError(f"{spec!r}: options must be key=value&...: {exc}") from exc
    if kind == "serial" and target:
        return SerialBus(target, baudrate=int(options.pop("baudrate", DEFAULT_BAUD)), stats=stats, **options)
    if kind == "replay" and target:
        return ReplayBus(target, speed=float(options.pop("speed", 1.0)), stats=stats, **options)
    if kind == "can" and target:
        interface, _, channel = target.partition(":")
        if interface == "virtual":
            options.setdefault("receive_own_messages", False)
        try:
            return can.Bus(interface=interface, channel=channel or None, **options)
        except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
            raise TransportError(f"{spec}: {exc}") from exc
    raise TransportError(f"{spec!r}: expected can:INTERFACE[:CHANNEL], serial:PORT or replay:FILE")


def _number(text: str) -> int | float | str:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text
