"""Start the testbed's nodes as separate processes, restart one that dies, report it.

Separate processes because a node that crashes, hangs on a device or is killed must not take the others down, and
because the GIL would otherwise make the truth simulator's deadline hostage to the camera encoder. Each child is a
`hil` subcommand with this testbed's bus options (and its instance id) appended; its output goes to
`<log_dir>/<name>.log`. Each child runs in its own session (a Ctrl-C in the terminal reaches the supervisor, which
stops the nodes in order) and dies with the supervisor however the supervisor dies (PR_SET_PDEATHSIG). A child that
exits while the testbed runs is restarted after a back-off that doubles per crash (0.5 s up to 10 s) and resets
once it has stayed up for 30 s, unless its spec says `restart=False` (a node the run cannot outlive); each death
(also told to `on_death`, as it is found) and restart is a SessionEvent, so it is in the recording. A child writes
its output into a pipe, copied into its log by the supervisor (`_LogSink`): a log on a full disk never fails the
node, and its lines then go to the supervisor's stderr, which a `log_fault` event says.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from bridge.deployment import Deployment
from bridge.lifecycle import die_with_parent
from bridge.node import Node


@dataclass
class NodeSpec:
    """One supervised node: its name and the `hil` arguments that run it."""

    name: str
    argv: list[str]
    restart: bool = True
    stop_timeout_s: float = 10.0
    env: dict[str, str] = field(default_factory=dict)


class _LogSink:
    """A child's output copied line by line from its pipe into `<log_dir>/<name>.log`; while the file cannot be
    written (the recordings disk full), the lines go to the supervisor's stderr, said by `on_fault` once per fault."""

    RETRY_S = 10.0

    def __init__(self, path: Path, name: str, pipe, on_fault) -> None:
        self.path, self.name, self._pipe, self._on_fault = path, name, pipe, on_fault
        self._file = None
        self._failed_at = 0.0
        self._said = False
        self._open()
        self._thread = threading.Thread(target=self._copy, name=f"log-{name}", daemon=True)
        self._thread.start()

    def _open(self) -> None:
        try:
            self._file = open(self.path, "ab", buffering=0)
        except OSError as exc:
            self._fault(exc)

    def _fault(self, exc: OSError) -> None:
        if not self._said:
            self._said = True
            self._on_fault(self.name, self.path, exc)
        self._failed_at = time.monotonic()
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                pass
            self._file = None

    def _copy(self) -> None:
        for line in iter(self._pipe.readline, b""):
            if self._file is None and time.monotonic() - self._failed_at > self.RETRY_S:
                self._open()
            if self._file is not None:
                try:
                    self._file.write(line)
                    self._said = False
                    continue
                except OSError as exc:
                    self._fault(exc)
            try:
                sys.stderr.buffer.write(f"[{self.name}] ".encode() + line)
                sys.stderr.buffer.flush()
            except (OSError, ValueError):
                pass
        self._pipe.close()
        if self._file is not None:
            self._file.close()

    def close(self) -> None:
        """Wait (briefly: a grandchild may hold the pipe) for the copy to reach the end of the child's output."""
        self._thread.join(2)


@dataclass
class _Child:
    spec: NodeSpec
    proc: subprocess.Popen | None = None
    started: float = 0.0
    backoff_s: float = 0.5
    restarts: int = 0
    next_start: float = 0.0
    log: object = None


class Supervisor:
    """Runs a set of NodeSpecs on one deployment and rig until `stop()`."""

    BACKOFF_MAX_S = 10.0
    STABLE_S = 30.0

    def __init__(self, node: Node, log_dir: Path, on_death: Callable[[str, str], None] | None = None) -> None:
        """`on_death(name, how)` ("signal SIGKILL", "exit code 1"): called from the watch thread (so quick) as a
        node is found dead, before any restart: what a node held may have to be made good at once (the session
        manager's procedure, its abort), or the run ended (a node it cannot outlive)."""
        self.node = node
        self.log_dir = log_dir
        self._on_death = on_death
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self._children: dict[str, _Child] = {}
        self._stop = threading.Event()
        self._children_down = threading.Event()
        self._lock = threading.Lock()
        self._watch = threading.Thread(target=self._watch_loop, name="supervisor", daemon=True)

    def argv(self, spec: NodeSpec) -> list[str]:
        dep: Deployment = self.node.deployment
        return [sys.executable, "-m", "bridge.cli", *spec.argv, "--rig", self.node.keys.rig, *dep.to_args()]

    def add(self, spec: NodeSpec) -> None:
        with self._lock:
            child = self._children[spec.name] = _Child(spec)
            self._spawn(child)

    def start(self) -> None:
        self._watch.start()

    def _spawn(self, child: _Child) -> None:
        env = {**os.environ, "PYTHONUNBUFFERED": "1", **child.spec.env}
        child.proc = subprocess.Popen(self.argv(child.spec), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, env=env, start_new_session=True,
                                      preexec_fn=die_with_parent())
        child.log = _LogSink(self.log_dir / f"{child.spec.name}.log", child.spec.name, child.proc.stdout,
                             self._log_fault)
        child.started = time.monotonic()
        self.node.count("nodes_started")

    def _log_fault(self, name: str, path: Path, exc: OSError) -> None:
        self.node.event("error", "log_fault", f"node log {path} cannot be written ({exc.strerror or exc}): "
                        f"{name}'s log lines go to the supervisor's stderr until it can", node_name=name,
                        path=str(path))

    def pid(self, name: str) -> int | None:
        child = self._children.get(name)
        return child.proc.pid if child and child.proc and child.proc.poll() is None else None

    def restarts(self, name: str) -> int:
        return self._children[name].restarts

    def _watch_loop(self) -> None:
        while not self._stop.wait(0.1):
            with self._lock:
                for child in self._children.values():
                    self._check(child)
        # A child restarted from this thread gets its death signal when this thread ends: outlive the orderly stop.
        self._children_down.wait()

    def _check(self, child: _Child) -> None:
        now = time.monotonic()
        if child.proc is not None:
            code = child.proc.poll()
            if code is None:
                if now - child.started > self.STABLE_S:
                    child.backoff_s = 0.5
                return
            child.proc = None
            how = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit code {code}"
            if self._on_death is not None and not self._stop.is_set():
                self._on_death(child.spec.name, how)
            if not child.spec.restart:
                self.node.event("info" if code == 0 else "error", "node_exited",
                                f"node {child.spec.name} ended ({how})", node_name=child.spec.name, code=code)
                return
            self.node.count("node_deaths")
            child.next_start = now + child.backoff_s
            self.node.event("error", "node_died", f"node {child.spec.name} died ({how}); restarting in "
                            f"{child.backoff_s:.1f} s", node_name=child.spec.name, code=code)
            child.backoff_s = min(child.backoff_s * 2, self.BACKOFF_MAX_S)
            return
        if child.spec.restart and now >= child.next_start and child.next_start > 0:
            child.next_start = 0.0
            child.restarts += 1
            self._spawn(child)
            self.node.event("warning", "node_restarted", f"node {child.spec.name} restarted "
                            f"(restart {child.restarts})", node_name=child.spec.name, restarts=child.restarts)

    def stop(self, stages: list[list[str]] | None = None) -> None:
        """Stop every node with SIGTERM (SIGKILL after its timeout): stage by stage, the nodes of one stage all at
        once (each stage waits for the one before to be down), then the rest."""
        self._stop.set()
        with self._lock:  # no restart in progress from here on
            pass
        named = {n for stage in stages or [] for n in stage}
        for stage in [*(stages or []), [n for n in self._children if n not in named]]:
            children = [c for n in stage if (c := self._children.get(n)) is not None and c.proc is not None]
            for child in children:
                if child.proc.poll() is None:
                    child.proc.send_signal(signal.SIGTERM)
            for child in children:
                try:
                    child.proc.wait(child.spec.stop_timeout_s)
                except subprocess.TimeoutExpired:
                    child.proc.kill()
                    child.proc.wait()
                    self.node.count("nodes_killed_at_stop")
                    self.node.event("error", "node_killed", f"node {child.spec.name} did not stop within "
                                    f"{child.spec.stop_timeout_s:g} s of SIGTERM: killed (SIGKILL), so it did not "
                                    "close cleanly", node_name=child.spec.name)
                child.log.close()
        self._children_down.set()
        if self._watch.is_alive():
            self._watch.join(2)
