"""The recordings folder checked before a testbed starts: a run whose recording cannot be written is not started.

Writable is tested by doing it (a 64 kB file created, written, fsynced and removed): permissions, a read-only mount
and a full disk all show up that way, and nothing else does reliably. The free space is compared with the planned
session at the rate measured from the newest complete recording in the folder (bytes per second of recording), or
DEFAULT_RATE_BYTES_S (the embedded simulated testbed's rate) when there is none; short space is a warning, since
the recorder survives a full disk (it stops at what it has and resumes in a new segment when there is room).
"""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
from pathlib import Path

from mcap.reader import make_reader

DEFAULT_RATE_BYTES_S = 2_000_000.0  # `hil demo` with its camera: 1.7 and 2.4 MB/s measured
PLANNED_S = 3600.0  # a session with no duration given is planned as an hour
PROBE_BYTES = 64 << 10


class PreflightError(Exception):
    """The recordings folder cannot take a recording; the message names the folder and the fix."""


def measured_rate(folder: Path) -> float:
    """Bytes per second of the newest complete recording in `folder` (DEFAULT_RATE_BYTES_S if none)."""
    for path in sorted(folder.glob("*.mcap"), key=lambda p: p.stat().st_mtime, reverse=True)[:5]:
        try:
            with open(path, "rb") as f:
                stats = make_reader(f).get_summary().statistics
            span = (stats.message_end_time - stats.message_start_time) * 1e-9
            if span > 10:
                return path.stat().st_size / span
        except Exception:  # noqa: BLE001 - any file that is no complete recording just does not count
            continue
    return DEFAULT_RATE_BYTES_S


def check_recordings(folder: Path, planned_s: float | None = None) -> list[str]:
    """Raise PreflightError if `folder` cannot take a recording; return warnings (short space)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PreflightError(_unwritable(folder, exc)) from None
    if not folder.is_dir():
        raise PreflightError(f"recordings folder {folder} is a file: give --recordings a folder")
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".hil-preflight-") as probe:
            probe.write(b"\0" * PROBE_BYTES)
            probe.flush()
            os.fsync(probe.fileno())
    except OSError as exc:
        raise PreflightError(_unwritable(folder, exc)) from None
    planned = planned_s if planned_s and planned_s > 0 else PLANNED_S
    rate = measured_rate(folder)
    free = shutil.disk_usage(folder).free
    if free < rate * planned:
        return [f"recordings folder {folder}: {free / 1e6:.0f} MB free, a {planned / 60:.0f} min session at "
                f"{rate / 1e3:.0f} kB/s needs {rate * planned / 1e6:.0f} MB; the recording will stop when the disk is "
                f"full (free space, or give --recordings another disk)"]
    return []


def _unwritable(folder: Path, exc: OSError) -> str:
    if exc.errno == errno.EROFS:
        why, fix = "is on a read-only file system", "remount it read-write or give --recordings a writable folder"
    elif exc.errno in (errno.ENOSPC, errno.EDQUOT):
        why, fix = "has no free space", "free space there or give --recordings another disk"
    elif exc.errno in (errno.EACCES, errno.EPERM):
        why, fix = "is not writable by this user", "fix its permissions or give --recordings a writable folder"
    else:
        why, fix = f"cannot be written ({exc.strerror})", "give --recordings a writable folder"
    return f"recordings folder {folder} {why}: {fix}"
