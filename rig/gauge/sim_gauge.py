"""A simulated TPG 26x controller on a pty: the device side of rig/gauge/tpg.py's protocol, for tests and for running
the hardware path (`hil chamber gauge`) with no controller at hand.

It answers PRx (x = 1..6, every channel reads the same pressure), UNI and UNI,x, ERR and <ENQ> as the controller
does, NAKs anything else (error word 0001, syntax) and resets on <ETX>. Its faults are what a real line does:
`garbage` bytes sent before the next reply, `partial` (the next reply cut off halfway, the rest never sent), `nak`
(the next mnemonic refused), `silent` (a dead or unplugged controller: nothing answers).
"""

from __future__ import annotations

import os
import select
import threading
from typing import Callable

from bridge.pty import PtyMaster
from rig.gauge.tpg import ACK, ENQ, EOL, ETX, NAK, UNIT_TO_PA


class SimulatedGauge:
    """`pressure_pa()` is read at each <ENQ> after PRx; `status` is the status code it reports (0..6)."""

    def __init__(self, pressure_pa: Callable[[], float] | float = 1.0e-3, unit: int = 0) -> None:
        self.pressure_pa = pressure_pa if callable(pressure_pa) else (lambda: float(pressure_pa))
        self.unit = unit            # the controller's factory default is mbar
        self.status = 0
        self.silent = False
        self.garbage = b""
        self.partial = False
        self.nak = False
        self.error_word = "0000"
        self.exchanges = 0
        self._pending: bytes | None = None
        self._line = bytearray()
        self._pty = PtyMaster()
        self.path = self._pty.slave_path
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="sim-gauge", daemon=True)
        self._thread.start()

    def _send(self, reply: bytes) -> None:
        data, self.garbage = self.garbage + reply, b""
        if self.partial:
            self.partial = False
            data = data[: max(1, len(data) // 2)]
        self._pty.write(data)

    def _mnemonic(self, text: str) -> None:
        if self.nak:
            self.nak, self.error_word = False, "0001"
            self._send(NAK + EOL)
            return
        name, _, arg = text.partition(",")
        if len(name) == 3 and name[:2] == "PR" and name[2] in "123456" and not arg:
            self._pending = b"PR"
        elif name == "UNI" and (not arg or (arg.isdigit() and int(arg) in UNIT_TO_PA)):
            if arg:
                self.unit = int(arg)
            self._pending = b"UNI"
        elif name == "ERR" and not arg:
            self._pending = b"ERR"
        else:
            self.error_word = "0001"
            self._send(NAK + EOL)
            return
        self._send(ACK + EOL)

    def _enquiry(self) -> None:
        what, self._pending = self._pending, None
        if what == b"PR":
            value = self.pressure_pa() / UNIT_TO_PA[self.unit]
            self._send(f"{self.status},{value:.4E}".encode() + EOL)
        elif what == b"UNI":
            self._send(f"{self.unit}".encode() + EOL)
        elif what == b"ERR":
            word, self.error_word = self.error_word, "0000"
            self._send(word.encode() + EOL)
        # an <ENQ> with nothing asked: the controller stays silent, and so does this

    def _serve(self) -> None:
        fd = self._pty.fileno()
        while not self._stop.is_set():
            ready, _, _ = select.select([fd], [], [], 0.05)
            if not ready:
                continue
            try:
                data = os.read(fd, 256)
            except OSError:
                return
            for byte in data:
                b = bytes([byte])
                if self.silent:
                    continue
                self.exchanges += 1
                if b == ETX:
                    self._line.clear()
                    self._pending = None
                elif b == ENQ:
                    self._enquiry()
                elif b == b"\n":
                    self._mnemonic(self._line.rstrip(b"\r").decode("ascii", "replace"))
                    self._line.clear()
                elif len(self._line) < 64:
                    self._line += b

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self._pty.close()

    def __enter__(self) -> "SimulatedGauge":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
