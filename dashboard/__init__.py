"""The web dashboard: a viser app that shows a chamber test live (3D scene, plots, camera, status) and sends the
operator's commands, guarded by an operator token whenever it listens beyond loopback."""

from typing import Any

from dashboard.access import Access, Commander, is_loopback
from dashboard.config import ConfigError, DashboardConfig, load_config

__all__ = ["Access", "Commander", "ConfigError", "Dashboard", "DashboardConfig", "decode_frame", "is_loopback",
           "load_config"]


def __getattr__(name: str) -> Any:
    """`Dashboard` and `decode_frame` load viser and OpenCV only when used: every `hil` command (and so every node
    the launcher starts) imports this package's CLI, and should not pay ~0.3 s for a web server it does not run."""
    if name in ("Dashboard", "decode_frame"):
        from dashboard import app

        return getattr(app, name)
    raise AttributeError(f"module 'dashboard' has no attribute {name!r}")
