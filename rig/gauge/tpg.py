"""Pfeiffer Vacuum's TPG 26x / 36x ASCII protocol (TPG 261, 262, 361, 362 gauge controllers), host side.

From Pfeiffer's operating instructions "TPG 261 SingleGauge, BG 5195 BEN / A (2011-05)", section "Computer interface"
(mnemonics PRx, UNI, ERR and the measurement status codes, pp. 71-72), and "TPG 361, TPG 362 Communication Protocol,
BG 5510 BEN / A (2015-02)", which keeps the same mnemonics. Every exchange is two-step:

    host: PR1<CR><LF>    gauge: <ACK><CR><LF>   (or <NAK><CR><LF>: not understood)
    host: <ENQ>          gauge: 0,1.2300E-03<CR><LF>   (status, measurement in the controller's current unit)

Status: 0 ok, 1 underrange, 2 overrange, 3 sensor error, 4 sensor off, 5 no sensor, 6 identification error.
`UNI` then <ENQ> gives the unit: 0 mbar, 1 Torr, 2 Pa (36x also 3 Micron, 4 hPa, 5 Volt). `ERR` then <ENQ> gives the
error word (0000 none, 1000 controller error, 0100 no hardware, 0010 inadmissible parameter, 0001 syntax error),
cleared by reading it. <ETX> resets the controller's interface. Serial: 9600 baud, 8 data bits, no parity, 1 stop
bit, no handshake (the factory setting).

Where the manuals leave it open, the choices (also in rig/gauge/README.md):
- Reply timeout: none is given; 0.5 s per reply (a reply is ~15 bytes, 16 ms at 9600 baud; the controller updates
  its reading every 100 ms).
- Mantissa sign: the manual writes `sx.xxxxEsxx` with s a sign; whether a positive mantissa carries `+` is not
  said, so both are read. Values beyond the message's declared range (2e5 Pa) or not finite are garbage.
- Line ends: the controller ends replies with <CR><LF>; a bare <LF> is accepted too.
- Resynchronising: after a NAK, garbage, a partial line or a timeout the driver discards what is pending, sends
  <ETX> and starts the next poll with a fresh PRx (it never reuses a half-finished exchange).
- The unit: read with UNI before every PRx, so a unit changed at the front panel is never misread (a change from Pa
  to mbar read as Pa would report 100 times too good a vacuum); it costs ~30 ms per poll at 9600 baud. The driver
  never changes the unit (the front panel shows the operator the same one). Volt gives no reading.
- Status: only `ok` is a reading; under- and overrange keep the value the controller sends, but the interlock counts
  neither as a vacuum (a cold-cathode gauge that has not ignited also reads underrange).
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field
from typing import Protocol

ACK, NAK, ENQ, ETX = b"\x06", b"\x15", b"\x05", b"\x03"
EOL = b"\r\n"
BAUD = 9600
REPLY_TIMEOUT_S = 0.5
LINE_MAX = 80  # the longest reply (TPG 362's PRX: two readings) is 25 bytes
STATUS = ("ok", "underrange", "overrange", "sensor_error", "sensor_off", "no_sensor", "identification_error")
UNIT_TO_PA = {0: 100.0, 1: 101325.0 / 760.0, 2: 1.0, 3: 101325.0 / 760.0e3, 4: 100.0}  # mbar, Torr, Pa, Micron, hPa
UNIT_NAMES = {0: "mbar", 1: "Torr", 2: "Pa", 3: "Micron", 4: "hPa", 5: "Volt"}
PRESSURE_MAX_PA = 2.0e5  # bridge.messages.PressurePa
_MEASUREMENT = re.compile(rb"([0-9]),\s*([+-]?[0-9]\.[0-9]+E[+-][0-9]{1,3})$")
_NUMBER = re.compile(rb"([0-9]{1,4})$")
_ACK = re.compile(re.escape(ACK) + b"$")


class Port(Protocol):
    """The part of a pyserial port the driver uses (a `serial.Serial` on the controller's line)."""

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes) -> int | None: ...

    def reset_input_buffer(self) -> None: ...


class GaugeError(Exception):
    """One failed exchange; `kind` is timeout, partial, garbage, nak or unit (each counted in GaugeStats)."""

    def __init__(self, kind: str, text: str) -> None:
        super().__init__(text)
        self.kind = kind


@dataclass
class GaugeStats:
    """What the line has done, as node counters (rig/gauge/node.py copies them to the heartbeat)."""

    readings: int = 0
    timeouts: int = 0
    partial_lines: int = 0
    garbage_bytes: int = 0
    garbage_lines: int = 0
    naks: int = 0
    unit_errors: int = 0
    resyncs: int = 0
    last_error_word: str = field(default="", repr=False)

    def counters(self) -> dict[str, float]:
        return {f"gauge_{k}": float(v) for k, v in vars(self).items() if isinstance(v, int)}


@dataclass(frozen=True)
class Reading:
    status: str                 # one of STATUS (bridge.messages.GaugeStatus)
    pressure_pa: float | None   # None unless the controller sent a value (ok, under-, overrange)
    raw: str                    # the reply as received, for the record


class TpgGauge:
    """One measurement channel (1, 2 for a 262/362; PRx with x the channel) of a TPG controller on `port`."""

    def __init__(self, port: Port, channel: int = 1, timeout_s: float = REPLY_TIMEOUT_S,
                 clock=time.monotonic) -> None:
        if not 1 <= channel <= 6:
            raise ValueError(f"gauge channel must be 1..6 (PR1..PR6), got {channel}")
        self.port, self.channel, self.timeout_s, self._clock = port, channel, timeout_s, clock
        self.stats = GaugeStats()

    # --- one line, one exchange ------------------------------------------------------------------------------

    def _readline(self) -> bytes:
        """One reply line without its end, within the reply timeout; GaugeError timeout/partial/garbage."""
        deadline = self._clock() + self.timeout_s
        line = bytearray()
        while True:
            b = self.port.read(1)
            if b == b"\n":
                return bytes(line.rstrip(b"\r"))
            if b:
                line += b
                if len(line) > LINE_MAX:
                    self.stats.garbage_bytes += len(line)
                    self.stats.garbage_lines += 1
                    raise GaugeError("garbage", f"{len(line)} bytes without a line end")
            elif self._clock() >= deadline:
                if line:
                    self.stats.partial_lines += 1
                    self.stats.garbage_bytes += len(line)
                    raise GaugeError("partial", f"reply cut off after {bytes(line)!r:.60}")
                self.stats.timeouts += 1
                raise GaugeError("timeout", f"no reply within {self.timeout_s:g} s")

    def _tail(self, line: bytes, pattern: re.Pattern[bytes], what: str) -> re.Match[bytes]:
        """The expected reply at the end of `line`; bytes before it are counted as garbage, a line without it too."""
        match = pattern.search(line)
        if match is None:
            self.stats.garbage_bytes += len(line)
            self.stats.garbage_lines += 1
            raise GaugeError("garbage", f"expected {what}, got {line!r:.60}")
        self.stats.garbage_bytes += match.start()
        return match

    def _command(self, mnemonic: bytes) -> None:
        """Send a mnemonic and take its <ACK>; a <NAK> reads the error word (ERR) and raises."""
        self.port.write(mnemonic + EOL)
        line = self._readline()
        if line.endswith(NAK):
            self.stats.naks += 1
            self.stats.garbage_bytes += len(line) - 1
            word = self._error_word()
            raise GaugeError("nak", f"{mnemonic.decode()} refused (NAK; error word {word})")
        self._tail(line, _ACK, "<ACK>")

    def _enquire(self) -> bytes:
        self.port.write(ENQ)
        return self._readline()

    def _error_word(self) -> str:
        """The controller's error word after a NAK ('?' if it cannot be read: the NAK is what counts)."""
        try:
            self.port.write(b"ERR" + EOL)
            if not self._readline().endswith(ACK):
                return "?"
            word = self._enquire().strip()
        except GaugeError:
            return "?"
        self.stats.last_error_word = word.decode("ascii", "replace")[-4:]
        return self.stats.last_error_word

    def resync(self) -> None:
        """Drop whatever is pending and reset the controller's interface (<ETX>)."""
        self.stats.resyncs += 1
        self.port.reset_input_buffer()
        self.port.write(ETX)

    # --- what the node asks -------------------------------------------------------------------------------------

    def read_unit(self) -> float:
        """The controller's pressure unit (UNI) as Pa per unit."""
        self._command(b"UNI")
        code = int(self._tail(self._enquire(), _NUMBER, "a unit code").group(1))
        if code not in UNIT_TO_PA:
            self.stats.unit_errors += 1
            raise GaugeError("unit", f"unit {UNIT_NAMES.get(code, code)} is no pressure unit: set mbar, Torr or Pa")
        return UNIT_TO_PA[code]

    def read(self) -> Reading:
        """One measurement (PRx, <ENQ>); GaugeError on any failure, after which the line is resynchronised."""
        try:
            to_pa = self.read_unit()
            self._command(b"PR%d" % self.channel)
            line = self._enquire()
            match = self._tail(line, _MEASUREMENT, "status,value")
        except GaugeError:
            self.resync()
            raise
        code, value = int(match.group(1)), float(match.group(2))
        pa = value * to_pa
        if code >= len(STATUS) or not (math.isfinite(pa) and 0.0 <= pa <= PRESSURE_MAX_PA):
            self.stats.garbage_lines += 1
            self.stats.garbage_bytes += len(line)
            self.resync()
            raise GaugeError("garbage", f"status {code} / {value:g} is no TPG measurement")
        status = STATUS[code]
        self.stats.readings += 1
        raw = match.group(0).decode()
        return Reading(status, pa if status in ("ok", "underrange", "overrange") else None, raw)


def open_serial(path: str, baud: int = BAUD):
    """The controller's line: 8N1, no handshake, short reads (the driver keeps its own reply deadline)."""
    import serial

    return serial.Serial(path, baudrate=baud, bytesize=serial.EIGHTBITS, parity=serial.PARITY_NONE,
                         stopbits=serial.STOPBITS_ONE, timeout=0.02, xonxoff=False, rtscts=False)
