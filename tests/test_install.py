"""The installed `hil` console script, as the README's first commands run it: from any directory, every package
found through the install (not through the working directory)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


def test_hil_runs_from_another_directory(tmp_path: Path) -> None:
    hil = Path(sys.executable).with_name("hil")
    if not hil.exists():
        pytest.skip(f"no console script next to {sys.executable} (not installed with pip install -e .)")
    out = subprocess.run([str(hil), "procedures"], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    names = [line.split()[0] for line in out.stdout.splitlines() if line[:1].isalpha()]
    assert names == ["ad-static", "ad-rotating", "rate-nulling", "angle-slew", "rate-slew", "sun-tracking"]
