"""A pty pair's master end as a serial port: how a simulated device (the virtual EM's serial link, a simulated
vacuum gauge) sits on the far side of a real serial driver, which opens the slave path like any tty."""

from __future__ import annotations

import fcntl
import os
import select
import termios
import tty


class PtyMaster:
    """The master end of a pty pair as a `Port`; it keeps the slave open so reads never hit EIO."""

    def __init__(self) -> None:
        self._fd, self._slave_fd = os.openpty()
        tty.setraw(self._slave_fd, termios.TCSANOW)  # no echo, no line editing before the far side opens it
        self.slave_path = os.ttyname(self._slave_fd)

    def fileno(self) -> int:
        return self._fd

    def read(self, size: int) -> bytes:
        return os.read(self._fd, size)

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            select.select([], [self._fd], [])
            view = view[os.write(self._fd, view):]
        return len(data)

    @property
    def in_waiting(self) -> int:
        return int.from_bytes(fcntl.ioctl(self._fd, termios.FIONREAD, b"\0\0\0\0"), "little")

    def close(self) -> None:
        for fd in (self._fd, self._slave_fd):
            try:
                os.close(fd)
            except OSError:
                pass
