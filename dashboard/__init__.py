"""The web dashboard: a viser app that shows a chamber test live (3D scene, plots, camera, status) and sends the
operator's commands, guarded by an operator token whenever it listens beyond loopback."""

from bridge.lazy import lazy_exports

# `Dashboard` and `decode_frame` bring viser and OpenCV: only a command that serves the page pays for them.
__getattr__, __dir__ = lazy_exports(__name__, {
    "dashboard.access": ("Access", "Commander", "is_loopback"),
    "dashboard.app": ("Dashboard", "decode_frame"),
    "dashboard.config": ("ConfigError", "DashboardConfig", "load_config"),
})

__all__ = ["Access", "Commander", "ConfigError", "Dashboard", "DashboardConfig", "decode_frame", "is_loopback",
           "load_config"]
