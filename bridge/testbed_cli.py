"""`hil demo`, `hil up`, `hil node`, `hil route`: the testbed as a user meets it."""

from __future__ import annotations

import argparse
import getpass
import os
import socket
import sys
import threading
import time
import uuid
from dataclasses import replace

from msgspec.structs import replace as replace_struct
from pathlib import Path

from bridge import messages as m
from bridge.clock import clock_factory
from bridge.commands import PluginError, bus_options, camera_option, node_options, testbed_hook
from bridge.deployment import Deployment
from bridge.em_model import EMConfig
from bridge.interlock import InterlockConfig
from bridge.interlock import add_arguments as interlock_options
from bridge.hazards import Hazards, confirm, log_sent
from bridge.lifecycle import stop_on_signals
from bridge.node import Node
from bridge.peers import wait_for_peer, wait_for_subscribers
from bridge.routing import CHANNELS, Router, RoutingConfig
from bridge.safing import Safing
from bridge.supervisor import Supervisor
from bridge.testbed import ALL_NODES, NODE_NAMES, TestbedConfig

# The procedures and the operator's tools first, then every node on the simulation's path at once (the fast clock's
# master among them, so the rig never runs on alone), the recorder last: it takes in everything they said.
STOP_STAGES = [["session", "dashboard", "foxglove"], ["route", "vision", "em", "link", "gauge", "rig"], ["record"]]
START_ORDER = ["record", "route", "dashboard", "foxglove", "session", "vision", "gauge", "em", "link", "rig"]
FINAL_STATES = ("passed", "failed", "aborted", "error")
# Testbed seconds the testbed runs on after a procedure's verdict before it stops: the recording then shows what the
# verdict caused (after an abort, the EM's next two 2 Hz cycles commanding every thruster off), the same in every
# run, however fast the machine stops the nodes.
VERDICT_TAIL_S = 1.0
# Seconds (of testbed and of wall time) the supervisor keeps making the EM safe, when the session manager ended
# mid-procedure, before it goes on unconfirmed: five sends (bridge.safing.RESEND_S), ten of the EM's 2 Hz cycles.
SAFE_WAIT_S = 5.0


def cmd_route(args: argparse.Namespace) -> int:
    """The sensor-source router as a node."""
    modes = {}
    for item in args.source or []:
        ch, _, mode = item.partition("=")
        modes[ch] = mode
    # a bad config (ConfigError, any ValueError) is said by `hil`'s main, one line, exit 2 (bridge.errors.explain)
    config = RoutingConfig(modes=modes, stale_s=args.stale_s, recover_s=args.recover_s,
                           em=EMConfig.load(args.rig_config), interlock=InterlockConfig.from_args(args))
    stop = stop_on_signals()
    with Node(args.name, Deployment.from_args(args), rig=args.rig,
              clock=clock_factory(args.fast, participant=False)) as node:
        router = Router(node, config)
        node.start()
        judge_every, announced = min(1.0, config.interlock.fresh_s / 2), 0.0
        while not stop.wait(judge_every):
            if time.monotonic() - announced >= 1.0:
                router.announce_all()
                announced = time.monotonic()
            # Real time: with no chamber sample at all (gauge and rig both silent) the verdict is still renewed, so
            # the dashboard reads "silent" rather than an old permit (the gates close on their own anyway). Fast
            # mode judges only on samples, so every run is the same.
            if not args.fast and node.now() - router.interlock.judged_at >= judge_every:
                router.interlock.evaluate(node.now())
    return 0


def _run_on(node: Node, until: float, stop: threading.Event, wall_limit_s: float = 10.0) -> None:
    """Let the testbed run to testbed time `until` (for at most `wall_limit_s` of wall time: a clock that no longer
    moves, its rig gone, does not hold the stop up)."""
    deadline = time.monotonic() + wall_limit_s
    while node.now() < until and not stop.is_set() and time.monotonic() < deadline:
        stop.wait(0.05)


def _port_free(endpoint: str) -> bool:
    host, _, port = endpoint.removeprefix("tcp/").rpartition(":")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        return s.connect_ex((host.strip("[]"), int(port))) != 0


def run_testbed(cfg: TestbedConfig, out: Path | None, procedure: str | None, params: dict[str, str],
                duration: float | None, log_dir: Path | None = None, *, yes: bool) -> int:
    """Start every node of `cfg` under a supervisor, run a procedure or wait, then stop them all in order.

    A procedure whose start is hazardous (bridge/hazards.toml: it fires thrusters) needs `yes`, asked before
    anything starts; the embedded all-simulated testbed (`hil demo`, `hil run`) has no hardware to ask about and
    passes True. Either way its start is logged as a hazardous command."""
    start = m.OperatorCommand(t=0.0, source="sim", action="start_procedure", args={"name": procedure, "params": params},
                              operator=getpass.getuser())
    em = EMConfig.load(cfg.rig_config)
    hazard = Hazards.load(em=em).hazard(start) if procedure else None
    confirm(hazard, start, yes)
    dep = cfg.deployment
    if dep.embedded and not _port_free(dep.rendezvous):
        print(f"hil: {dep.rendezvous} is taken: another testbed is running on this machine. Stop it, or give "
              f"this one its own bus with --rendezvous tcp/127.0.0.1:PORT", file=sys.stderr)
        return 2
    session_file = (out or cfg.session_file()) if cfg.record else None
    if not preflight(session_file.parent if session_file else cfg.recordings, duration):
        return 2
    stop = stop_on_signals()
    # One testbed per bus: this run's instance id goes to every node it starts; their messages carry it, and
    # whatever carries another (a second testbed, nodes left over from a dead one) is refused and counted.
    dep = replace(dep, instance=dep.instance or uuid.uuid4().hex[:12], tls_role="supervisor")
    # an onlooker: it follows the fast clock (its events carry testbed time), which never waits for it
    node = Node("supervisor", dep, rig=cfg.rig, clock=clock_factory(cfg.fast, participant=False, ledger=False))
    node.subscribe(node.keys.health("*"), lambda _msg, _k: None, m.NodeHealth)  # to see (and refuse) strangers
    node.watch_peers()  # and their liveliness tokens
    statuses: list[m.ProcedureStatus] = []
    strangers = [0.0]  # refused messages of other instances already said
    done = threading.Event()
    acked = threading.Event()

    def on_event(msg: m.SessionEvent, _k: str) -> None:
        if msg.kind == "operator_command" and msg.data.get("action") == "start_procedure":
            acked.set()
        elif msg.kind == "clock_held":  # a fast run that does not move says why, not only in the rig's log
            print(f"hil: {msg.text}", file=sys.stderr, flush=True)

    def on_status(msg: m.ProcedureStatus, _k: str) -> None:
        print(f"[{msg.t:8.2f}] {msg.procedure}: {msg.step} {msg.state}"
              f"{' -> ' + msg.verdict if msg.verdict else ''} {msg.detail}", flush=True)
        statuses.append(msg)
        if procedure and msg.procedure == procedure and msg.state in FINAL_STATES:
            done.set()

    node.subscribe(node.keys.session("procedure"), on_status, m.ProcedureStatus)
    node.subscribe(node.keys.session("event"), on_event, m.SessionEvent)
    node.start()
    deaths: dict[str, str] = {}  # node -> how it was found dead (restarted or not); the session manager's abort
    sup = Supervisor(node, log_dir or (session_file.parent if session_file else Path("recordings")) / "logs",
                     on_death=deaths.__setitem__)
    specs = {s.name: s for s in cfg.specs(session_file)}
    # Fast mode with a procedure: the manager takes part in the clock only once it holds the start request, so the
    # procedure begins at t = 0 whatever the machine's load, while the rig starts beside the other nodes.
    held = cfg.fast and procedure and "session" in specs
    if held:
        specs["session"] = replace(specs["session"], argv=[*specs["session"].argv, "--hold"])
    # Nodes the run cannot outlive, so never restarted: the session manager holds the procedure (a new one knows
    # nothing of it, and the verdict would never come), and in fast mode the rig owns testbed time (a new one starts
    # the simulation again at t = 0, under nodes already past it). Their death ends the run, said and recorded.
    vital: dict[str, str] = {}
    if procedure and "session" in specs:
        vital["session"] = "its procedure is lost"
    if cfg.fast and "rig" in specs:
        vital["rig"] = "the fast clock's master: its simulation and testbed time are lost"
    for name in vital:
        specs[name] = replace(specs[name], restart=False)
    for name in START_ORDER:
        if name in specs:
            sup.add(specs[name])
            if name == "record":
                wait_for_peer(node, "record", 20)
    sup.start()
    if "dashboard" in specs:
        print(f"dashboard: http://{cfg.dashboard_host}:{cfg.dashboard_port}", flush=True)
    if "foxglove" in specs:
        print(f"foxglove: ws://127.0.0.1:{cfg.foxglove_port}", flush=True)
    if session_file:
        print(f"session: {session_file}", flush=True)
    mode = "fast (lockstep sim clock)" if cfg.fast else "real time"
    print(f"testbed {cfg.rig} (instance {dep.instance}) up in {mode}: {', '.join(specs)}; Ctrl-C stops it",
          flush=True)
    code = 0
    try:
        if procedure:
            if not wait_for_peer(node, "session", 60):
                print("hil: the session manager did not come up", file=sys.stderr)
                return 1
            # its token is up before its subscription: a request put before that is lost (and asked again below)
            wait_for_subscribers(node, [node.keys.session("operator")], 10)
            # The manager's token is up before its subscription is: ask until the procedure reports (a repeat
            # while it runs is refused as busy, never started twice).
            deadline = time.monotonic() + 60
            lost = None
            while not (any(s.procedure == procedure for s in statuses) or (held and acked.is_set())
                       or stop.is_set() or (lost := _vital_lost(deaths, vital))):
                if time.monotonic() > deadline:
                    print(f"hil: the session manager never started {procedure}", file=sys.stderr)
                    return 1
                sent = replace_struct(start, t=node.now())
                node.publish(node.keys.session("operator"), sent)
                if hazard is not None:
                    log_sent(node, hazard, sent, sent.operator, node.keys.session("operator"))
                    hazard = None  # logged once, however often the request is repeated
                acked.wait(2.0)
            while not (lost or done.is_set() or stop.is_set() or (lost := _vital_lost(deaths, vital))):
                done.wait(0.2)
                _report_strangers(node, strangers)
            final = next((s for s in reversed(statuses) if s.state in FINAL_STATES), None)
            if final is None and "session" in deaths:
                _make_safe(node, em, stop)
            print(f"verdict: {final.verdict if final else 'none (' + (lost or 'stopped') + ')'}", flush=True)
            code = 0 if final and final.verdict == "pass" else 1
            if final is not None:
                _run_on(node, final.t + VERDICT_TAIL_S, stop)
        else:
            start = None
            while not (stop.is_set() or _vital_lost(deaths, vital)):
                if deaths.pop("session", None):  # restarted: a procedure it ran (from the dashboard) is lost
                    if statuses and statuses[-1].state not in FINAL_STATES:
                        _make_safe(node, em, stop)
                now = node.now()
                start = now if start is None else start
                if duration is not None and now - start >= duration:
                    break
                stop.wait(0.1)
                _report_strangers(node, strangers)
    finally:
        sup.stop(STOP_STAGES)
        _report_strangers(node, strangers)
        node.close()
        if session_file:
            print(f"session recorded: {session_file}", flush=True)
    return code


def _make_safe(node: Node, em: EMConfig, stop: threading.Event) -> None:
    """The session manager ended mid-procedure, and with it the abort that would have made the EM safe: make it
    here, as it would (control law off, every thruster of the model to 0, HV off, again until the EM's telemetry
    reads them off), for at most SAFE_WAIT_S (see below), then VERDICT_TAIL_S more, so that the recording
    shows them off before the nodes stop (or the testbed goes on, the manager restarted)."""
    print("hil: the session manager ended mid-procedure: making the EM safe (control law off, every thruster to 0, "
          "HV off)", file=sys.stderr, flush=True)
    node.event("critical", "procedure_lost", "the session manager ended mid-procedure: the supervisor commands the "
               "EM safe (control law off, every thruster to 0, HV off) until its telemetry reads so")
    safing = Safing(node, node.clock, em)
    safing.command_off("the session manager ended mid-procedure")
    # SAFE_WAIT_S of testbed time and of wall time alike: the supervisor is no clock participant, so in fast mode
    # its commands reach the EM whenever the machine lets them, however far the clock has run meanwhile (and a
    # clock that no longer moves holds it for twice that at most).
    until, wall = node.now() + SAFE_WAIT_S, time.monotonic()
    while not (safing.confirmed.is_set() or stop.is_set()):
        waited = time.monotonic() - wall
        if (node.now() >= until and waited >= SAFE_WAIT_S) or waited >= 2 * SAFE_WAIT_S:
            break
        stop.wait(0.05)
        safing.tick()
    safing.close()
    _run_on(node, node.now() + VERDICT_TAIL_S, stop)


def _vital_lost(deaths: dict[str, str], vital: dict[str, str]) -> str | None:
    """Whether a node the run cannot outlive has ended: then said on stderr (its event is already recorded)."""
    for name, why in vital.items():
        if (how := deaths.get(name)) is not None:
            lost = f"node {name} ended ({how}) mid-run, {why}"
            print(f"hil: {lost}; the testbed stops", file=sys.stderr, flush=True)
            return lost
    return None


def _report_strangers(node: Node, said: list[float]) -> None:
    """Say on the console when messages of another testbed instance have been refused since the last time."""
    n = node.counters["foreign_refused"]
    if n > said[0]:
        said[0] = n
        print(f"hil: refused {n:.0f} message(s) from another testbed instance on this bus (a second testbed, or "
              f"nodes left over from a dead one); this testbed is instance {node.instance}", file=sys.stderr,
              flush=True)


def preflight(folder: Path, duration: float | None) -> bool:
    """The recordings folder (and the node logs in it) checked before anything starts (bridge.preflight)."""
    from bridge.preflight import PreflightError, check_recordings

    try:
        for warning in check_recordings(folder, duration):
            print(f"hil: WARNING: {warning}", file=sys.stderr)
    except PreflightError as exc:
        print(f"hil: {exc}", file=sys.stderr)
        return False
    return True


def _params(items: list[str] | None) -> dict[str, str]:
    out = {}
    for item in items or []:
        k, sep, v = item.partition("=")
        if not sep:
            raise SystemExit(f"hil: --param wants k=v, got {item!r}")
        out[k] = v
    return out


def cmd_demo(args: argparse.Namespace) -> int:
    """The whole embedded, all-simulated testbed on this machine."""
    nodes = tuple(n for n in NODE_NAMES if n != "link" and not (args.no_dashboard and n == "dashboard")
                  and (args.camera or n != "vision"))
    cfg = TestbedConfig(rig=args.rig, deployment=Deployment.from_args(args), fast=args.fast, seed=args.seed,
                        dashboard_port=args.port, nodes=nodes + (("foxglove",) if args.foxglove else ()),
                        foxglove_port=args.foxglove_port, recordings=Path(args.recordings),
                        camera="synthetic" if args.camera else "none")
    params = _params(args.param)
    if args.procedure:
        if not preflight(cfg.recordings, args.duration):  # the set-up is written there
            return 2
        # Start the simulated rig in the procedure's initial condition, as `hil run` does (the procedures live
        # above the base: their set-up is the `procedure_setup` hook, sessions.embedded).
        try:
            rig_config, cfg.em_args = testbed_hook("procedure_setup")(args.procedure, params, cfg.recordings / "setup",
                                                                      seed=args.seed)
        except (LookupError, PluginError) as exc:
            print(f"hil demo: {exc}", file=sys.stderr)
            return 2
        cfg.rig_config = str(rig_config)
    return run_testbed(cfg, Path(args.out) if args.out else None, args.procedure, params, args.duration,
                       yes=True)  # all simulated: no hardware to ask about


def cmd_up(args: argparse.Namespace) -> int:
    """The testbed described by a config file (the real rig: hardware where it exists, simulation for the rest)."""
    cfg = TestbedConfig.load(args.config)  # TestbedConfigError: `hil`'s main says it, one line, exit 2
    if args.connect or args.listen or args.mode:
        cfg.deployment = Deployment.from_args(args)
    if args.tls:  # the multi-machine testbed: mutual TLS and the access control (bridge/trust.py)
        cfg.deployment = replace(cfg.deployment, tls=Path(args.tls))
    return run_testbed(cfg, Path(args.out) if args.out else None, args.procedure, _params(args.param), args.duration,
                       yes=args.yes)


def cmd_node(args: argparse.Namespace) -> int:
    """One node of a testbed config, in the foreground (multi-machine set-ups)."""
    cfg = TestbedConfig.load(args.config) if args.config else TestbedConfig()  # errors: as in cmd_up
    cfg.deployment = Deployment.from_args(args)
    cfg.rig = args.rig
    cfg.nodes = (args.name,)
    out = Path(args.out) if args.out else cfg.session_file()
    specs = cfg.specs(out)
    if not specs:
        print(f"hil node: {args.name} is not part of this testbed", file=sys.stderr)
        return 2
    spec = specs[0]
    argv = [sys.executable, "-m", "bridge.cli", *spec.argv, "--rig", cfg.rig, *cfg.deployment.to_args()]
    os.execv(sys.executable, argv)
    return 0  # not reached


def _common_run(p: argparse.ArgumentParser) -> None:
    p.add_argument("--procedure", help="run this procedure (see `hil procedures`), then stop")
    p.add_argument("--param", action="append", metavar="K=V", help="procedure parameter (repeatable)")
    p.add_argument("--duration", type=float, help="stop after S seconds of testbed time (default: until Ctrl-C)")
    p.add_argument("--out", help="session recording (default recordings/session-<time>.mcap)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the whole simulated testbed on this machine (the main command)",
                       description="Starts the rig truth simulator, the virtual EM behind the link on a python-can "
                                   "virtual bus, the synthetic camera feeding the vision encoder, source routing, "
                                   "the recorder and the dashboard; prints the dashboard URL and the session file.")
    bus_options(p)
    _common_run(p)
    p.add_argument("--fast", action="store_true", help="fast mode: lockstep sim clock, as fast as the machine allows")
    p.add_argument("--seed", type=int, default=1, help="random seed of the simulation (default 1)")
    p.add_argument("--no-dashboard", action="store_true", help="run without the web dashboard")
    camera_option(p)
    p.add_argument("--port", type=int, default=8080, help="dashboard port (default 8080)")
    p.add_argument("--foxglove", action="store_true", help="also serve the live bus to Foxglove (`hil foxglove`)")
    p.add_argument("--foxglove-port", type=int, default=8765, help="its port (default 8765)")
    p.add_argument("--recordings", default="recordings", help="folder for session recordings and node logs")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("up", help="the testbed described by a TESTBED.toml (see bridge/testbed.example.toml)")
    bus_options(p)
    p.add_argument("--config", required=True, help="testbed config")
    _common_run(p)
    p.add_argument("--yes", action="store_true", help="confirm a --procedure that fires thrusters (hazardous)")
    p.set_defaults(func=cmd_up)

    p = sub.add_parser("node", help="run one node of a testbed on this machine (multi-machine set-ups)")
    bus_options(p)
    p.add_argument("name", choices=ALL_NODES)
    p.add_argument("--config", help="testbed config (default: the embedded defaults)")
    p.add_argument("--out", help="recording file, for the record node")
    p.set_defaults(func=cmd_node)

    p = sub.add_parser("route", help="the sensor-source router (hw | sim | auto per channel)")
    node_options(p, "route")
    p.add_argument("--source", action="append", metavar="CHANNEL=MODE",
                   help=f"channel mode; channels: {', '.join(CHANNELS)}; modes hw, sim, auto (default sim)")
    p.add_argument("--stale-s", type=float, default=RoutingConfig.stale_s,
                   help=f"hardware silent this long (testbed seconds) -> simulation (auto; default "
                        f"{RoutingConfig.stale_s:g})")
    p.add_argument("--recover-s", type=float, default=RoutingConfig.recover_s,
                   help=f"hardware healthy this long (testbed seconds) before switching back (default "
                        f"{RoutingConfig.recover_s:g})")
    p.add_argument("--rig-config", help="rig config whose [em] table is the EM model (sensor ranges)")
    interlock_options(p)
    p.set_defaults(func=cmd_route)
