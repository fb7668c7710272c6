"""The dashboard's configuration: server, plots, scene geometry, the first glance's tolerances and the procedures
it offers, from TOML.

Defaults live in `dashboard.toml` beside this file; a user file overrides any of its keys. Every value is checked
on load, and a bad one raises ConfigError naming the key and the file. What the EM is (its thrusters, its faces) is
not the dashboard's to say: it draws the one EM model (bridge/em_model.py) it is given.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bridge.em_model import EMConfig
from bridge.tables import merge

DEFAULT_FILE = Path(__file__).with_name("dashboard.toml")


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message names the key and the file."""


@dataclass(frozen=True)
class DashboardConfig:
    host: str
    port: int
    update_hz: float
    max_points: int
    windows_s: tuple[float, ...]
    default_window_s: float
    history_s: float
    event_lines: int
    cube_m: float
    scene_hz: float
    min_turn_deg: float
    camera_below_m: float
    sun_arrow_m: float
    plume_m: float
    procedures: dict[str, dict[str, Any]]
    att_tol_deg: float
    rate_tol_deg_s: float
    em: EMConfig = field(default_factory=EMConfig)  # the EM drawn: its thrusters
    source: str = str(DEFAULT_FILE)


class _Reader:
    """Typed access to the merged tables, raising ConfigError with `file: key: problem`."""

    def __init__(self, data: dict[str, Any], source: str) -> None:
        self.data, self.source = data, source

    def fail(self, key: str, problem: str) -> ConfigError:
        return ConfigError(f"{self.source}: {key}: {problem}")

    def get(self, key: str) -> Any:
        node: Any = self.data
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise self.fail(key, "missing")
            node = node[part]
        return node

    def number(self, key: str, lo: float = -math.inf, positive: bool = False, value: Any = None) -> float:
        v = self.get(key) if value is None else value
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(key, f"expected a number, got {v!r}")
        if v < lo or (positive and v <= 0):
            raise self.fail(key, f"must be {'> 0' if positive else f'>= {lo:g}'}, got {v!r}")
        return float(v)

    def integer(self, key: str, lo: int) -> int:
        v = self.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise self.fail(key, f"expected an integer >= {lo}, got {v!r}")
        return v


def load_config(path: str | Path | None = None, em: EMConfig | None = None) -> DashboardConfig:
    """The defaults, overridden by `path` (a TOML file of the same shape) if given, drawing the EM model `em`."""
    data = tomllib.loads(DEFAULT_FILE.read_text())
    source = str(DEFAULT_FILE)
    if path is not None:
        source = str(path)
        try:
            user = tomllib.loads(Path(path).read_text())
        except OSError as exc:
            raise ConfigError(f"{source}: cannot read: {exc.strerror}") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{source}: not valid TOML: {exc}") from exc
        data = merge(data, user)
    r = _Reader(data, source)

    host = r.get("server.host")
    if not isinstance(host, str) or not host:
        raise r.fail("server.host", f"expected an address, got {host!r}")
    windows = r.get("server.windows_s")
    if not isinstance(windows, list) or not windows:
        raise r.fail("server.windows_s", "expected a non-empty list of seconds")
    windows_s = tuple(r.number(f"server.windows_s[{i}]", positive=True, value=w) for i, w in enumerate(windows))
    default_window = r.number("server.default_window_s", positive=True)
    if default_window not in windows_s:
        raise r.fail("server.default_window_s", f"{default_window:g} is not one of server.windows_s")

    procedures = r.get("procedures")
    if not isinstance(procedures, dict) or not all(isinstance(p, dict) for p in procedures.values()):
        raise r.fail("procedures", "expected tables [procedures.<name>] of default parameters")

    return DashboardConfig(
        host=host,
        port=r.integer("server.port", 0),
        update_hz=r.number("server.update_hz", positive=True),
        max_points=r.integer("server.max_points", 2),
        windows_s=windows_s,
        default_window_s=default_window,
        history_s=r.number("server.history_s", positive=True),
        event_lines=r.integer("server.event_lines", 1),
        cube_m=r.number("scene.cube_m", positive=True),
        scene_hz=r.number("scene.update_hz", positive=True),
        min_turn_deg=r.number("scene.min_turn_deg", lo=0.0),
        camera_below_m=r.number("scene.camera_below_m", positive=True),
        sun_arrow_m=r.number("scene.sun_arrow_m", positive=True),
        plume_m=r.number("scene.plume_m", positive=True),
        procedures={k: dict(v) for k, v in procedures.items()},
        att_tol_deg=r.number("glance.att_tol_deg", positive=True),
        rate_tol_deg_s=r.number("glance.rate_tol_deg_s", positive=True),
        em=em or EMConfig(),
        source=source,
    )
