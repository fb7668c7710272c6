"""Results are never overwritten: the first free name of a series (`name(0)`, `name(1)`, ...) in a folder."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path


def unused_path(folder: Path, name: Callable[[int], str]) -> Path:
    """`folder / name(0)`, or the first `folder / name(n)` (n = 1, 2, ...) that does not exist yet."""
    n = 0
    while (path := folder / name(n)).exists():
        n += 1
    return path
