"""The session manager node: the operator's (dashboard's) way to start and abort procedures and recordings.

It listens for OperatorCommand on `session/operator`: `start_procedure {name, params}`, `abort` (handled by the
running procedure itself, see sessions/runner.py; with none running, the manager still commands the thrusters off),
`start_session {out, meta}` and `stop_session` (a `hil record` child process), `replay {session, speed}` (a
`hil replay` child process: the recorded session republished with `source=replay`). Procedures run one at a time on the
manager's own thread, so in fast mode the manager is the single sim-clock participant of the sessions package:
idle, it asks for the clock in TICK_S steps; running, the procedure's waits do.

It also runs the limit monitor (sessions/limits.py, the limits of fsw_link/limits.toml with the running
procedure's overrides): an acting red limit aborts the running procedure, or with none running commands the EM
safe (thrusters 0, HV off) all the same.

The thrust interlock (bridge/interlock.py): a procedure that fires thrusters is refused at once, with the reason,
while the interlock is known closed (and waits for its permit at its opening otherwise); an interlock that closes
while no procedure runs still commands the EM safe. The override actions are the interlock authority's (the router).
"""

from __future__ import annotations

import logging
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

from bridge import messages as m
from bridge.clock import Clock
from bridge.em_model import EMConfig
from bridge.interlock import OVERRIDE, OVERRIDE_CLEAR, InterlockConfig, PermitGate
from bridge.lifecycle import die_with_parent
from bridge.node import Node
from sessions.limits import LimitMonitor, Limits
from sessions.procedures import PROCEDURES, ParamError, Procedure
from sessions.runner import TICK_S, ProcedureContext
from bridge.safing import Safing

log = logging.getLogger(__name__)
_META_KEY = re.compile(r"[A-Za-z0-9_.-]{1,64}")
REPLAY_SPEED_MAX = 1000.0


class SessionManager:
    def __init__(self, node: Node, clock: Clock, recorder_args: list[str], recordings: Path = Path("recordings"),
                 echo: Callable[[str], None] = print, em: EMConfig | None = None,
                 limits: Limits | None = None, fresh_s: float = InterlockConfig.fresh_s) -> None:
        self.node, self.clock, self.echo = node, clock, echo
        self.em = em or EMConfig()  # the EM model whose thrusters an abort stops
        self.recorder_args = recorder_args  # bus options for a `hil record` child
        self.recordings = recordings
        self._starts: queue.Queue[tuple[Procedure, dict[str, Any], str]] = queue.Queue()
        self.running: ProcedureContext | None = None
        # A start taken (queued, or being set up) against an abort heard before it runs: `_abort_first`
        self._lock = threading.Lock()
        self._starting = False
        self._abort_first: str | None = None
        self.recorder: subprocess.Popen | None = None
        self.replayer: subprocess.Popen | None = None
        self.verdicts: list[tuple[str, str]] = []
        self.safing = Safing(node, clock, self.em)  # outlives each run: an abort is confirmed even after its run has ended
        self.gate = PermitGate(fresh_s).listen(node, on_change=self._on_interlock_change)
        node.subscribe(node.keys.session("operator"), self._on_operator, m.OperatorCommand)
        self.limits = LimitMonitor(node, limits if limits is not None else Limits.load(), self._on_red_limit)

    def _on_red_limit(self, reason: str) -> None:
        """An acting red limit: the running procedure aborts (thrusters 0, HV off); with none, the EM is made safe."""
        running = self.running
        if running is not None:
            running.abort(reason)
            return
        self._abort_before_start(reason)
        self.safing.command_off(reason)
        self.node.event("critical", "limit_abort", f"{reason}: no procedure running; control law off, all "
                        f"{self.safing.thrusters} thrusters and the HV commanded off until telemetry confirms")

    def _on_operator(self, cmd: m.OperatorCommand, _key: str) -> None:
        who = cmd.operator or "?"
        self.node.event("info", "operator_command", f"{who}: {cmd.action} {cmd.args or ''}".strip(),
                        action=cmd.action, operator=who)
        if cmd.action == "start_procedure":
            self._request(cmd)
        elif cmd.action == "abort":
            if self.running is None:  # the running procedure hears the abort itself; none running: safe anyway
                self._abort_before_start(f"operator abort by {who}")
                self.safing.command_off(f"operator abort by {who}")
                self.node.event("critical", "operator_abort",
                                f"operator abort by {who} with no procedure running: control law off, all "
                                f"{self.safing.thrusters} thrusters commanded off until the EM reads them at 0")
        elif cmd.action == "start_session":
            self._start_recording(cmd.args)
        elif cmd.action == "stop_session":
            self._stop_recording()
        elif cmd.action == "replay":
            self._replay(cmd.args)
        elif cmd.action in (OVERRIDE, OVERRIDE_CLEAR):
            pass  # the interlock authority's (bridge/interlock.py), in the router
        else:
            self.node.event("warning", "operator_command_unknown", f"unknown operator action {cmd.action!r}")

    # --- procedures ---------------------------------------------------------------------------------------------

    def _request(self, cmd: m.OperatorCommand) -> None:
        """Check a start request at once (unknown name, bad parameters, busy: refused with the reason), queue it."""
        name = str(cmd.args.get("name", ""))
        proc = PROCEDURES.get(name)
        if proc is None:
            self.node.event("error", "procedure_unknown", f"no procedure {name!r} (known: {', '.join(PROCEDURES)})")
            return
        try:
            given = cmd.args.get("params") or {}
            if not isinstance(given, dict):
                raise ParamError(f"{name}: params must be an object of name: value, got {given!r:.80}")
            params = proc.resolve(given)
        except ParamError as exc:
            self.node.event("error", "procedure_params", str(exc))
            self.node.publish(self.node.keys.session("procedure"), m.ProcedureStatus(
                t=self.clock.now(), source="sim", procedure=name, step="start", state="aborted", verdict="aborted",
                detail=str(exc)))
            return
        why = self.gate.closed_because(self.clock.now()) if proc.needs_thrusters and self.gate.last else ""
        if why:  # known closed (before any verdict is heard, the run's opening waits for one)
            self.node.count("procedures_refused")
            self.node.event("error", "procedure_refused", f"{cmd.operator or '?'}: {name} not started: {why}",
                            procedure=name, reason=why)
            self.node.publish(self.node.keys.session("procedure"), m.ProcedureStatus(
                t=self.clock.now(), source="sim", procedure=name, step="interlock", state="aborted",
                verdict="aborted", detail=f"refused to start: {why}"))
            return
        if self.running is not None or not self._starts.empty():
            self.node.event("warning", "procedure_busy", f"{cmd.operator or '?'}: {name} not started: "
                            f"{self.running.procedure.name if self.running else 'another'} procedure comes first")
            return
        self._starts.put((proc, params, cmd.operator))

    def _abort_before_start(self, reason: str) -> None:
        """An abort heard while no procedure runs also aborts one already asked for (queued, or being set up): it
        starts aborted, so an operator's abort right after a start is never lost between the two."""
        with self._lock:
            if self.running is None and (self._starting or not self._starts.empty()):
                self._abort_first = reason

    def _run(self, proc: Procedure, params: dict[str, Any], operator: str) -> None:
        ctx = ProcedureContext(self.node, self.clock, proc, params, operator=operator, echo=self.echo, em=self.em,
                               safing=self.safing, gate=self.gate)
        with self._lock:
            self.running, self._starting = ctx, False
            first, self._abort_first = self._abort_first, None
        if first is not None:
            ctx.abort(first)
        self.limits.use_procedure(proc.name)
        try:
            self.verdicts.append((proc.name, ctx.execute()))
        finally:
            self.running = None
            self.limits.use_procedure(None)
            ctx.close()

    def _on_interlock_change(self, msg: m.Interlock) -> None:
        """A closing interlock with no procedure running (a running one aborts itself): the EM made safe anyway."""
        if not msg.permit and self.running is None:
            self.safing.command_off(f"interlock closed: {msg.reason}")

    def loop(self, stop: threading.Event, hold: bool = False) -> None:
        """Run procedures as they are asked for until `stop`. `hold` (fast mode, `hil run`): take no part in the
        clock until the first procedure is asked for, so the clock master cannot pass t = 0 before the procedure
        starts there, however late the request comes (the rig starts beside the other nodes)."""
        while hold and self._starts.empty():
            if stop.wait(0.02):
                return
        # Fast mode: first wait for the master's initial clock (t = 0); a time-advance request sent before the
        # master is up would be lost and hold the clock forever.
        if not self.clock.wait_until(0.0):
            return
        while not stop.is_set():
            try:
                with self._lock:
                    request = self._starts.get_nowait()
                    self._starting = True
            except queue.Empty:
                if not self.clock.wait_until(self.clock.now() + TICK_S):
                    return
                self.safing.tick()
                continue
            self._run(*request)

    # --- recordings ---------------------------------------------------------------------------------------------

    def _refuse(self, kind: str, text: str) -> None:
        self.node.count("operator_commands_refused")
        self.node.event("error", kind, text)

    def _in_recordings(self, given: Any, what: str) -> Path | None:
        """`given` as a path inside the recordings folder (relative to it, or absolute within it), or None (refused
        with the reason): an operator command never reaches a file elsewhere on this machine."""
        if not isinstance(given, str) or not given or "\0" in given:
            self._refuse(f"{what}_refused", f"{what}: {given!r:.80} is not a file name")
            return None
        root = self.recordings.resolve()
        path = (root / given).resolve()
        if root not in path.parents:
            self._refuse(f"{what}_refused", f"{what}: {given!r:.200} is outside the recordings folder {root}")
            return None
        return path

    def _start_recording(self, args: dict[str, Any]) -> None:
        if self.recorder is not None and self.recorder.poll() is None:
            self.node.event("warning", "session_busy", "a session is already being recorded")
            return
        out = self._in_recordings(args.get("out") or time.strftime("session-%Y%m%d-%H%M%S.mcap"), "session")
        if out is None:
            return
        if out.suffix != ".mcap" or out.exists():
            why = "exists (a recording is never overwritten); give a new file name" if out.exists() \
                else "must end in .mcap"
            self._refuse("session_refused", f"session: {out} {why}")
            return
        meta = args.get("meta") or {}
        if not (isinstance(meta, dict) and len(meta) <= 64 and all(
                isinstance(k, str) and _META_KEY.fullmatch(k) and isinstance(v, (str, int, float, bool))
                and len(str(v)) <= 1024 for k, v in meta.items())):
            self._refuse("session_refused", "session: meta must be at most 64 name: value pairs (names of letters, "
                         f"digits, _ . -; values plain, up to 1024 characters), got {meta!r:.120}")
            return
        self.recorder = self._hil("record", "--out", str(out), "--name", "session-recorder",
                                  *(f"--meta={k}={v}" for k, v in meta.items()))
        self.node.event("info", "session_started", f"recording to {out}", path=str(out))

    def _hil(self, *args: str) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "bridge.cli", *args, "--rig", self.node.keys.rig,
                                 *self.recorder_args], preexec_fn=die_with_parent())

    def _replay(self, args: dict[str, Any]) -> None:
        session = self._in_recordings(args.get("session", ""), "replay")
        if session is None:
            return
        if not session.is_file():
            self._refuse("replay_refused", f"no recorded session {str(session)!r} to replay")
            return
        if self.replayer is not None and self.replayer.poll() is None:
            self.node.event("warning", "replay_busy", "a replay is already running")
            return
        speed = args.get("speed", 1.0)
        if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not 0.0 <= speed <= REPLAY_SPEED_MAX:
            self._refuse("replay_refused", f"replay speed {speed!r:.40} is not a number in 0..{REPLAY_SPEED_MAX:g} "
                         "(0: as fast as possible)")
            return
        self.replayer = self._hil("replay", str(session), "--speed", str(speed))
        self.node.event("info", "replay_started", f"replaying {session} at {speed:g}x", path=str(session))

    def _stop_recording(self) -> None:
        if self.recorder is None or self.recorder.poll() is not None:
            self.node.event("warning", "session_idle", "no session is being recorded")
            return
        self.recorder.send_signal(signal.SIGINT)
        try:
            self.recorder.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.recorder.kill()
        self.node.event("info", "session_stopped", "recording stopped")
        self.recorder = None

    def close(self) -> None:
        self.limits.close()
        if self.recorder is not None:
            self._stop_recording()
        if self.replayer is not None and self.replayer.poll() is None:
            self.replayer.terminate()
            self.replayer.wait(timeout=10)

