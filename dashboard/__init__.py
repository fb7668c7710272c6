"""The web dashboard: a viser app that shows a chamber test live (3D scene, plots, camera, status) and sends the
operator's commands, guarded by an operator token whenever it listens beyond loopback."""

from dashboard.access import Access, Commander, is_loopback
from dashboard.app import Dashboard, decode_frame
from dashboard.config import ConfigError, DashboardConfig, load_config

__all__ = ["Access", "Commander", "ConfigError", "Dashboard", "DashboardConfig", "decode_frame", "is_loopback",
           "load_config"]
