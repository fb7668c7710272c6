"""The testbed as a whole: its configuration (TESTBED.toml) and the set of nodes that make it up.

One config describes a testbed on one machine or across several: the rig id, the Zenoh deployment, the EM link,
the camera, the chamber (its gauge and the thrust interlock), the sensor-source map, where recordings go and the
dashboard. `hil demo` builds the embedded,
all-simulated default in code; `hil up --config` reads a file (see `testbed.example.toml`); `hil node NAME` runs one
node of it on this machine (multi-machine set-ups run `hil router` on one machine and nodes on the others).
"""

from __future__ import annotations

import shlex
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bridge.deployment import Deployment
from bridge.em_model import EMConfig
from bridge.interlock import InterlockConfig
from bridge.routing import CHANNELS, RoutingConfig
from bridge.supervisor import NodeSpec
from bridge.tables import ConfigError

NODE_NAMES = ("rig", "em", "link", "vision", "route", "record", "session", "dashboard", "gauge")  # gauge: if configured
ALL_NODES = (*NODE_NAMES, "foxglove")  # the Foxglove live server only when asked (`hil demo --foxglove`, nodes.run)
DASHBOARD_TOKEN_ENV = "HIL_DASHBOARD_TOKEN"  # read by dashboard.access (bridge imports nothing above it)


class TestbedConfigError(ValueError):
    """A malformed testbed config; the message names the file and the key."""


@dataclass
class TestbedConfig:
    __test__ = False  # not a pytest test class
    rig: str = "rig1"
    deployment: Deployment = field(default_factory=Deployment)
    em_link: str = "virtual"  # "virtual": the virtual EM with its link on a python-can virtual bus
    em_args: list[str] = field(default_factory=list)
    camera: str = "synthetic"  # "synthetic": the rig renders; else a vision source spec (device, file, ...)
    calibration: str | None = None
    routing: RoutingConfig = field(default_factory=lambda: RoutingConfig.for_em(EMConfig()))
    recordings: Path = Path("recordings")
    record: bool = True
    dashboard_host: str = "127.0.0.1"
    dashboard_port: int = 8080
    dashboard_token: str | None = None
    foxglove_port: int = 8765
    gauge: str | None = None  # the chamber's gauge controller: a serial port (rig/gauge/README.md); None: simulated
    gauge_args: list[str] = field(default_factory=list)  # more `hil chamber gauge` options (--baud, --channel, ...)
    nodes: tuple[str, ...] = NODE_NAMES
    fast: bool = False
    seed: int = 1
    rig_config: str | None = None
    limits: str | None = None  # the session manager's telemetry limits (None: fsw_link/limits.toml)
    source: Path | None = None

    @classmethod
    def load(cls, path: str | Path) -> "TestbedConfig":
        path = Path(path)
        try:
            doc = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise TestbedConfigError(f"{path}: no such testbed config") from None
        except tomllib.TOMLDecodeError as exc:
            raise TestbedConfigError(f"{path}: not valid TOML: {exc}") from None
        except UnicodeDecodeError:  # as bridge.tables.read_toml says it: the line names the file
            raise TestbedConfigError(f"{path}: not a text file (TOML is UTF-8 text)") from None
        return cls.from_dict(doc, path)

    @classmethod
    def from_dict(cls, doc: dict[str, Any], path: Path) -> "TestbedConfig":
        def get(table: str, key: str, kind: type | tuple[type, ...], default: Any) -> Any:
            sect = doc.get(table, {}) if table else doc
            if not isinstance(sect, dict):
                raise TestbedConfigError(f"{path}: [{table}] must be a table")
            value = sect.get(key, default)
            if value is not None and not isinstance(value, kind):
                name = f"{table}.{key}" if table else key
                raise TestbedConfigError(f"{path}: {name} must be {getattr(kind, '__name__', kind)}, got {value!r}")
            return value

        known = {"rig", "seed", "fast", "zenoh", "em", "camera", "chamber", "sources", "routing", "recorder",
                 "dashboard", "foxglove", "nodes", "limits"}
        for key in doc:
            if key not in known:
                raise TestbedConfigError(f"{path}: unknown key {key!r} (expected one of {', '.join(sorted(known))})")
        zcfg = get("zenoh", "config", str, None)
        tls = get("zenoh", "tls", str, None)
        dep = Deployment(mode=get("zenoh", "mode", str, "peer"), connect=list(get("zenoh", "connect", list, [])),
                         listen=list(get("zenoh", "listen", list, [])),
                         config_file=(path.parent / zcfg) if zcfg else None, tls=(path.parent / tls) if tls else None)
        if dep.mode not in ("peer", "client", "router"):
            raise TestbedConfigError(f"{path}: zenoh.mode must be peer, client or router, not {dep.mode!r}")
        modes = get("", "sources", dict, {})
        if "fitted_faces" in doc.get("em", {}):
            raise TestbedConfigError(f"{path}: em.fitted_faces: the EM model lives in the rig config's [em] table "
                                     "(em.rig_config = \"rig.toml\"; see rig/README.md)")
        rig_config = get("em", "rig_config", str, None)
        try:
            em = EMConfig.load(rig_config)
        except ConfigError as exc:
            raise TestbedConfigError(str(exc)) from None
        base = RoutingConfig.for_em(em)
        gauge = get("chamber", "gauge", str, None)
        # A real gauge: the interlock trusts it alone (bridge/interlock.py), unless [sources] says otherwise.
        merged = {**base.modes, **({"chamber": "hw"} if gauge else {}), **modes}
        try:
            d = InterlockConfig()
            interlock = InterlockConfig(limit_pa=float(get("chamber", "limit_pa", (int, float), d.limit_pa)),
                                        fresh_s=float(get("chamber", "fresh_s", (int, float), d.fresh_s)))
        except ValueError as exc:
            raise TestbedConfigError(f"{path}: [chamber] {exc}") from None
        try:
            d = RoutingConfig
            routing = RoutingConfig(modes=merged, stale_s=float(get("routing", "stale_s", (int, float), d.stale_s)),
                                    recover_s=float(get("routing", "recover_s", (int, float), d.recover_s)), em=em,
                                    interlock=interlock)
        except ValueError as exc:
            raise TestbedConfigError(f"{path}: {exc}") from None
        nodes = tuple(get("nodes", "run", list, list(NODE_NAMES)))
        for n in nodes:
            if n not in ALL_NODES:
                raise TestbedConfigError(f"{path}: nodes.run: unknown node {n!r} (known: {', '.join(ALL_NODES)})")
        cal = get("camera", "calibration", str, None)
        limits = get("limits", "file", str, None)
        return cls(rig=get("", "rig", str, "rig1"), deployment=dep, em_link=get("em", "link", str, "virtual"),
                   em_args=list(get("em", "args", list, [])), camera=str(get("camera", "source", (str, int), "synthetic")),
                   calibration=str(path.parent / cal) if cal else None, routing=routing,
                   recordings=path.parent / get("recorder", "dir", str, "recordings"),
                   record=get("recorder", "enabled", bool, True),
                   dashboard_host=get("dashboard", "host", str, "127.0.0.1"),
                   dashboard_port=get("dashboard", "port", int, 8080),
                   dashboard_token=get("dashboard", "token", str, None),
                   foxglove_port=get("foxglove", "port", int, 8765), nodes=nodes, gauge=gauge,
                   gauge_args=[str(a) for a in get("chamber", "gauge_args", list, [])],
                   fast=get("", "fast", bool, False), seed=get("", "seed", int, 1),
                   rig_config=rig_config, limits=str(path.parent / limits) if limits else None, source=path)

    def session_file(self) -> Path:
        return self.recordings / time.strftime("session-%Y%m%d-%H%M%S.mcap")

    def routing_args(self) -> list[str]:
        args = ["--stale-s", str(self.routing.stale_s), "--recover-s", str(self.routing.recover_s),
                *self.routing.interlock.to_args()]
        if self.rig_config:
            args += ["--rig-config", self.rig_config]
        for ch in CHANNELS:
            args += ["--source", f"{ch}={self.routing.modes.get(ch, 'sim')}"]
        return args

    def specs(self, session_file: Path | None = None, participants: tuple[str, ...] = ()) -> list[NodeSpec]:
        """The supervised nodes of this testbed (those named in `nodes`)."""
        fast = ["--fast"] if self.fast else []
        rig_cfg = ["--config", self.rig_config] if self.rig_config else []
        gate = ["--fresh-s", repr(self.routing.interlock.fresh_s)]  # every gate of the thrust interlock
        out: dict[str, NodeSpec] = {}
        # Fast mode: the EM and the session manager ask the clock for time; the router, the link, the vision
        # encoder and the recorder only forward or record, and the clock checks their delivery ledgers.
        clocked = [n for n in ("em", "session") if n in self.nodes and (n != "em" or self.em_link == "virtual")]
        clocked += list(participants)
        members = [n for n, on in (("route", "route" in self.nodes), ("link", "em" in self.nodes),
                                   ("vision", "vision" in self.nodes and self.camera == "synthetic"),
                                   ("record", self.record and session_file is not None)) if on]
        # The synthetic camera renders at 10 fps in fast mode: a frame costs ~8 ms of CPU on its way (render,
        # JPEG, tracker: bench/camera.py), and the rig settles before each one (bridge/README.md), so 30 fps would
        # cost a rehearsal three times the frames and the settles.
        camera = ["--camera", "--camera-fps", "10" if self.fast else "30"] if self.camera == "synthetic" else ["--no-camera"]
        out["rig"] = NodeSpec("rig", ["rig", "run", "--seed", str(self.seed), *fast, *rig_cfg, *camera, *gate,
                                      *(["--emulate-em"] if self.em_link == "virtual" else []),
                                      *(["--participants", ",".join(clocked), "--members", ",".join(members),
                                         "--frame-chain", ",".join(n for n in ("vision", "route") if n in members)]
                                        if self.fast else [])])
        beside = ["--session", str(session_file)] if self.record and session_file is not None else []
        if self.em_link == "virtual":  # the link runs in the EM's process: the raw link beside the session from there
            out["em"] = NodeSpec("em", ["em", "--can", "virtual:tsat", "--with-link", *fast, *gate, *self.em_args,
                                        *(["--rig-config", self.rig_config] if self.rig_config else []), *beside])
        else:
            kind, _, rest = self.em_link.partition(":")
            out["link"] = NodeSpec("link", ["link", f"--{kind}", rest, *gate, *beside])  # raw link beside the session
        vision_src = "bus" if self.camera == "synthetic" else self.camera
        out["vision"] = NodeSpec("vision", ["vision", "run", "--source", vision_src,
                                            *fast,
                                            *(["--calibration", self.calibration] if self.calibration else [])])
        out["route"] = NodeSpec("route", ["route", *self.routing_args(), *fast])
        if self.record and session_file is not None:
            meta = {"mode": "fast" if self.fast else "realtime", "seed": self.seed, "rig": self.rig,
                    "config": str(self.source or "embedded defaults"), "em_link": self.em_link,
                    "camera": self.camera, "rig_config": self.rig_config or "defaults"}
            meta.update({f"sources.{ch}": mode for ch, mode in self.routing.modes.items()})
            if self.em_link == "virtual":  # the recorder names the flight code and its departures from them
                meta["fsw.em_args"] = shlex.join(self.em_args)
            meta_args = [a for k, v in meta.items() for a in ("--meta", f"{k}={v}")]
            out["record"] = NodeSpec("record", ["record", "--name", "record", "--out", str(session_file), *fast,
                                                *meta_args],
                                     stop_timeout_s=20)
        em_model = ["--rig-config", self.rig_config] if self.rig_config else []  # the EM every node must agree on
        limits = ["--limits", self.limits] if self.limits else []
        out["session"] = NodeSpec("session", ["session-manager", *fast, *em_model, *limits, *gate])
        if self.gauge:
            out["gauge"] = NodeSpec("gauge", ["chamber", "gauge", "--port", self.gauge, *self.gauge_args])
        dash = ["dashboard", "--host", self.dashboard_host, "--port", str(self.dashboard_port), *fast, *em_model]
        # The token goes through the child's environment, never its command line (which every local user can read).
        out["dashboard"] = NodeSpec("dashboard", dash, env={DASHBOARD_TOKEN_ENV: self.dashboard_token}
                                    if self.dashboard_token else {})
        out["foxglove"] = NodeSpec("foxglove", ["foxglove", "--port", str(self.foxglove_port), *fast])
        wanted = set(self.nodes) | ({"link"} if "em" in self.nodes and self.em_link != "virtual" else set())
        return [spec for name, spec in out.items() if name in wanted]
