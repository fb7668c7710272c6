"""`hil dashboard` prints where to point a browser (and the token when it listens beyond loopback), stops cleanly on
SIGINT, and refuses a bad config with a message naming the key and the file."""

from __future__ import annotations

import signal
from pathlib import Path

from bridge import free_loopback_port
from tests.conftest import run_hil, spawn_hil


def read_until(proc, marker: str, limit: int = 40) -> list[str]:
    lines = []
    for _ in range(limit):
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if marker in line:
            return lines
    raise AssertionError(f"{marker!r} not printed: {lines} {proc.stderr.read() if proc.poll() is not None else ''}")


def test_prints_url_and_made_up_token_beyond_loopback_and_stops_on_sigint(endpoint):
    port = free_loopback_port()
    proc = spawn_hil("dashboard", "--host", "0.0.0.0", "--port", str(port), "--rendezvous", endpoint)
    try:
        lines = read_until(proc, "operator token")
        assert f"dashboard: http://127.0.0.1:{port}" in "".join(lines)
        # Not printed (the output may go to a shared log): written to a file only its owner can read.
        path = Path(lines[-1].split(" in ", 1)[1].split(" (", 1)[0])
        token = path.read_text().strip()
        assert len(token) >= 12 and token not in "".join(lines) and path.stat().st_mode & 0o777 == 0o600
        path.unlink()
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0


def test_bad_config_is_refused_with_key_and_file(tmp_path, endpoint):
    bad = tmp_path / "dash.toml"
    bad.write_text('[server]\nwindows_s = [10, "long"]\n')
    done = run_hil("dashboard", "--config", str(bad), "--rendezvous", endpoint, timeout=60)
    assert done.returncode == 2
    assert f"{bad}: server.windows_s[1]: expected a number" in done.stderr
