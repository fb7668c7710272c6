"""`hil record`, `hil sessions recover`, `hil analyze`, `hil replay`, `hil procedures`, `hil run`,
`hil session-manager`: the sessions package's commands."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from bridge.commands import bus_options, camera_option, node_options
from bridge.deployment import Deployment
from bridge.errors import InputError
from bridge.interlock import add_arguments as interlock_options
from bridge.lifecycle import stop_clock_with, stop_on_signals
from bridge.node import Node


def parse_meta(items: list[str] | None) -> dict[str, dict[str, str]]:
    """`--meta k=v` into the `session` record, `--meta record.k=v` into the metadata record named `record`."""
    out: dict[str, dict[str, str]] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"hil: --meta {item!r}: expected KEY=VALUE or RECORD.KEY=VALUE")
        record, _, name = key.rpartition(".")
        out.setdefault(record or "session", {})[name] = value
    return out


def cmd_record(args: argparse.Namespace) -> int:
    import signal

    from bridge.clock import clock_factory
    from sessions.recorder import disk_fault, record

    meta = parse_meta(args.meta)
    out = Path(args.out)
    if out.is_dir():
        print(f"hil record: --out {out} is a folder: give a file name, e.g. {out / 'session.mcap'}", file=sys.stderr)
        return 2
    not_folder = next((p for p in out.parents if p.exists() and not p.is_dir()), None)
    if not_folder is not None:  # no disk fault to wait out: the path can never be written
        print(f"hil record: --out {out}: {not_folder} is a file, not a folder; give a path in a folder",
              file=sys.stderr)
        return 2
    stop = stop_on_signals()
    if hasattr(signal, "SIGXFSZ"):  # a file-size limit is a write error (EFBIG) to handle, not a signal to die of
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    # testbed time: MCAP log_time, its own events
    with Node(args.name, Deployment.from_args(args), rig=args.rig,
              clock=clock_factory(args.fast, participant=False)) as node:
        clock = node.clock
        _say(f"hil record: recording {node.keys.all} to {out}")
        try:
            result = record(node, out, meta, stop, duration_s=args.duration, flush_every_s=args.flush_every)
        except OSError as exc:
            node.event("error", "recorder_disk_fault", f"cannot record to {out}: {disk_fault(exc)}", path=str(out))
            print(f"hil record: cannot create {out}: {disk_fault(exc)}; give a writable folder (--out, "
                  f"--recordings) or free space there", file=sys.stderr)
            return 2
        finally:
            clock.stop()
    _say(json.dumps(result))
    if result["dropped"]:
        _say(f"hil record: WARNING: {result['dropped']} message(s) were not recorded", err=True)
    return 1 if "disk_faults" in result else 0


def _say(line: str, err: bool = False) -> None:
    """A line for the node's log, which may sit on the full disk being recorded to: never an error of its own."""
    try:
        print(line, file=sys.stderr if err else sys.stdout, flush=True)
    except OSError:
        pass


def cmd_recover(args: argparse.Namespace) -> int:
    """0: the input was whole; 1: recovered what was readable, data was lost (listed); 2: no recording / bad use."""
    from sessions.recover import default_out, recover
    from sessions.scan import NotMcap

    src = Path(args.file)
    dst = Path(args.out) if args.out else default_out(src)
    if not src.is_file():
        print(f"hil sessions recover: {src}: no such file", file=sys.stderr)
        return 2
    if dst.exists() or dst.resolve() == src.resolve():
        print(f"hil sessions recover: {dst} exists (recover never replaces a file): give another --out",
              file=sys.stderr)
        return 2
    try:
        r = recover(src, dst)
    except NotMcap as exc:
        print(f"hil sessions recover: {src}: not an MCAP recording ({exc}); nothing written, the file is untouched",
              file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"hil sessions recover: cannot write {dst} ({exc.strerror}): give a writable --out", file=sys.stderr)
        return 2
    print(f"{dst}: {r.messages} messages on {r.channels} channels, {r.metadata} metadata records (from {src}, "
          f"which is left as it was)")
    for x in r.lost:
        print(f"  lost bytes {x.start}-{x.end} ({x.end - x.start} B): {x.reason}")
    if r.complete:
        return 0
    cut = "" if r.lost else "the input ends without its summary (recording cut short): what was not yet written is lost"
    print(f"hil sessions recover: DATA LOST: {cut or f'{len(r.lost)} damaged range(s) skipped'}", file=sys.stderr)
    return 1


def cmd_analyze(args: argparse.Namespace) -> int:
    """0: every session analysed whole; 1: a session was damaged or incomplete (its verdict is marked); 2: unreadable."""
    from sessions.analysis import analyze
    from sessions.session_file import SessionFileError

    from sessions.progress import progress_bar

    runs, code = [], 0
    bar = progress_bar("analyze", len(args.sessions), "session") if len(args.sessions) > 1 else None
    for path in args.sessions:
        try:
            series, summary = analyze(path)
        except SessionFileError as exc:
            print(f"hil analyze: {exc}", file=sys.stderr)
            return 2
        finally:
            if bar is not None:
                bar.update(1)
        runs.append((_label(Path(path), args.sessions), series, summary))
        if summary["integrity"]["status"] != "complete":
            code = 1
        if args.json:
            print(json.dumps(summary), flush=True)
        else:
            _print_summary(summary)
    if bar is not None:
        bar.close()
    if args.report:
        from sessions.report import write_report

        print(f"report: {write_report(runs, Path(args.report))}", file=sys.stderr if args.json else sys.stdout)
    return code


def _label(path: Path, all_paths: list[str]) -> str:
    """The file's stem, with its folder when two sessions share a stem."""
    same = sum(Path(p).stem == path.stem for p in all_paths) > 1
    return f"{path.parent.name}/{path.stem}" if same else path.stem


def _print_summary(s: dict) -> None:
    ad, rd, c = s["attitude_determination"], s["rate_determination"], s["control"]

    def f(x, unit=""):
        return "-" if x is None else f"{x:.3g}{unit}"

    integrity = s["integrity"]
    mark = "" if integrity["status"] == "complete" else f" [{integrity['status'].upper()} SESSION]"
    print(f"{s['file']}: {s['procedure'] or 'no procedure'} -> {s['verdict'] or 'no verdict'}{mark}, "
          f"{f(s['duration_s'], ' s')}, {s['messages']['count']} messages in {len(integrity['segments'])} file(s)")
    for problem in integrity["problems"]:
        print(f"  {integrity['status'].upper()}: {problem}")
    for d in integrity["damaged_chunks"]:
        print(f"    damaged chunk in {d['file']}, bytes {d['bytes'][0]}-{d['bytes'][1]}: {d['reason']} "
              f"({d['seconds']:.2f} s missing)")
    print(f"  attitude determination: rms {f(ad['error_deg_rms'], ' deg')}, final {f(ad['error_deg_final'], ' deg')}, "
          f"max {f(ad['error_deg_max'], ' deg')}, converged after {f(ad['converged_s'], ' s')}")
    print(f"  rate determination:     rms {f(rd['error_deg_s_rms'], ' deg/s')}, final "
          f"{f(rd['error_deg_s_final'], ' deg/s')}, converged after {f(rd['converged_s'], ' s')}")
    print(f"  control: final error {f(c['error_deg_final'], ' deg')}, rate {f(c['rate_deg_s_final'], ' deg/s')}, "
          f"settled after {f(c['settling_s'], ' s')}")
    print("  thruster impulse (fraction s): " + (", ".join(
        f"{k}: {v:.3g}" for k, v in s["thrusters"]["impulse_fraction_s"].items()) or "-"))
    worst = [e for e in s["events"] if e["severity"] in ("warning", "error", "critical")]
    print(f"  events: {len(s['events'])} ({len(worst)} warning or worse)")
    for e in worst[:10]:
        print(f"    [{e['t']:9.2f}] {e['severity']:<8} {e['node']}: {e['text']}")


def cmd_replay(args: argparse.Namespace) -> int:
    from bridge.clock import clock_factory
    from bridge.peers import JOIN_TIMEOUT_S
    from sessions.replay import replay
    from sessions.session_file import SessionFile, SessionFileError

    if args.speed < 0:
        print("hil replay: --speed must be >= 0", file=sys.stderr)
        return 2
    try:
        SessionFile.open(args.session)  # a file that cannot be replayed is refused before any wait for the bus
    except SessionFileError as exc:
        print(f"hil replay: {exc}", file=sys.stderr)
        return 2
    stop = stop_on_signals()
    with Node(args.name, Deployment.from_args(args), rig=args.rig,  # its own events carry testbed time
              clock=clock_factory(args.fast, participant=False)) as node:
        clock = node.clock
        node.start()
        try:
            r = replay(args.session, node, args.speed, stop, wait_s=JOIN_TIMEOUT_S)
        except SessionFileError as exc:
            print(f"hil replay: {exc}", file=sys.stderr)
            return 2
        finally:
            clock.stop()
    if not r.heard:
        print(f"hil replay: nobody subscribed to the session's topics within {JOIN_TIMEOUT_S:g} s; replayed anyway",
              file=sys.stderr)
    print(f"replayed {r.messages} messages spanning {r.span_s:.1f} s as recorded in {r.wall_s:.1f} s")
    return 0


def cmd_procedures(args: argparse.Namespace) -> int:
    from sessions.procedures import PROCEDURES

    for proc in PROCEDURES.values():
        if args.name and proc.name != args.name:
            continue
        print(f"{proc.name:<13} {proc.summary} (thesis {proc.thesis})")
        for prm in proc.params + (proc.COMMON if args.all else ()):
            unit = f" {prm.unit}" if prm.unit else ""
            print(f"    {prm.name:<20} = {prm.default!s:<8}{unit:<7} {prm.help}")
    if not args.all:
        print("(common abort parameters of every procedure: hil procedures --all)")
    return 0


def cmd_session_manager(args: argparse.Namespace) -> int:
    from bridge.clock import clock_factory
    from bridge.em_model import EMConfig
    from bridge.tables import ConfigError
    from sessions.limits import Limits, LimitsError
    from sessions.manager import SessionManager

    try:
        em = EMConfig.load(args.rig_config)
        limits = Limits.load(args.limits)
    except (ConfigError, LimitsError) as exc:
        print(f"hil session-manager: {exc}", file=sys.stderr)
        return 2
    recordings = Path(args.recordings)
    recordings.mkdir(parents=True, exist_ok=True)  # an unusable folder is refused now (hil names --recordings)
    if not os.access(recordings, os.W_OK | os.X_OK):
        raise InputError(f"--recordings {recordings}", "not writable", "choose a folder you may write")
    stop = stop_on_signals()
    dep = Deployment.from_args(args)
    # a commander: it runs before the EM at a shared instant
    with Node(args.name, dep, rig=args.rig, clock=clock_factory(args.fast, phase=0)) as node:
        clock = node.clock
        manager = SessionManager(node, clock, dep.to_args(), recordings,
                                 echo=lambda line: print(line, flush=True), em=em, limits=limits,
                                 fresh_s=args.fresh_s)
        node.start()
        print(f"hil session-manager: listening on {node.keys.session('operator')}", flush=True)
        stop_clock_with(stop, clock)
        try:
            manager.loop(stop, hold=args.hold)
        finally:
            manager.close()
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from sessions.procedures import PROCEDURES, ParamError

    proc = PROCEDURES.get(args.name)
    if proc is None:
        print(f"hil run: no procedure {args.name!r} (known: {', '.join(PROCEDURES)})", file=sys.stderr)
        return 2
    params = dict(kv.split("=", 1) for kv in args.param or [] if "=" in kv)
    if len(params) != len(args.param or []):
        print("hil run: --param wants K=V", file=sys.stderr)
        return 2
    try:
        proc.resolve(params)
    except ParamError as exc:
        print(f"hil run: {exc}", file=sys.stderr)
        return 2
    if args.rig_config:  # refused now, whichever way the procedure runs (hil maps the error to one line)
        from bridge.em_model import EMConfig

        EMConfig.load(args.rig_config)
    if args.limits:
        from sessions.limits import Limits, LimitsError

        try:
            Limits.load(args.limits)
        except LimitsError as exc:
            print(f"hil run: {exc}", file=sys.stderr)
            return 2
    if args.connect:
        return _run_live(args, proc, params)
    return _run_embedded(args, proc, params)


def _run_live(args: argparse.Namespace, proc, params: dict[str, str]) -> int:
    """The procedure in this process, on a live testbed's bus, in real time."""
    import getpass

    import msgspec

    from bridge import messages as m
    from bridge.clock import WallClock
    from bridge.em_model import EMConfig
    from bridge.hazards import Hazards, confirm, log_sent
    from bridge.peers import JOIN_TIMEOUT_S, wait_for_subscribers
    from bridge.tables import ConfigError
    from sessions.runner import ProcedureContext

    try:
        em = EMConfig.load(args.rig_config)
    except ConfigError as exc:
        print(f"hil run: {exc}", file=sys.stderr)
        return 2
    # A live testbed may have hardware: a procedure that fires thrusters needs --yes (bridge/hazards.toml).
    start = m.OperatorCommand(t=0.0, source="sim", action="start_procedure",
                              args={"name": proc.name, "params": params}, operator=getpass.getuser())
    hazard = Hazards.load(em=em).hazard(start)
    confirm(hazard, start, args.yes)
    stop = stop_on_signals()
    with Node(f"run-{proc.name}", Deployment.from_args(args), rig=args.rig, clock=WallClock) as node:
        if hazard is not None:  # logged where the recorder hears it, before the procedure commands anything
            wait_for_subscribers(node, [node.keys.session("event")], JOIN_TIMEOUT_S)
            log_sent(node, hazard, msgspec.structs.replace(start, t=node.now()), start.operator, node.keys.em_cmd)
        clock = node.clock
        stop_clock_with(stop, clock)
        ctx = ProcedureContext(node, clock, proc, proc.resolve(params), operator=getpass.getuser(),
                               echo=lambda line: print(line, flush=True), em=em)
        verdict = ctx.execute()
        ctx.close()
    return 0 if verdict == "pass" else 1


def merge_rig_config(setup: Path, given: Path) -> Path:
    """The procedure's set-up with the tables of `given` over it (`given` wins key by key): a dispersed campaign row
    or a rig of one's own, started in the procedure's initial condition unless `given` says otherwise."""
    import tomllib

    import tomli_w

    from bridge.tables import merge

    try:
        table = tomllib.loads(given.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise SystemExit(f"hil run: --rig-config {given}: {exc}") from None
    merged = setup.with_name(f"{setup.stem}.merged.toml")
    merged.write_text(tomli_w.dumps(merge(tomllib.loads(setup.read_text()), table)))
    return merged


def _run_embedded(args: argparse.Namespace, proc, params: dict[str, str]) -> int:
    """The embedded simulated testbed started in the procedure's initial condition, the procedure run by its session
    manager, everything recorded (bridge.testbed_cli.run_testbed prints the steps and the verdict)."""
    import tempfile

    from bridge.testbed import NODE_NAMES, TestbedConfig
    from bridge.testbed_cli import run_testbed
    from sessions.embedded import write_setup

    from rig.em import ESTIMATORS

    try:
        fixes = _fixes(args.fixes, args.fsw)
        if args.estimator not in ESTIMATORS or (args.estimator != "ukf" and args.fsw != "python"):
            raise ValueError(f"--estimator {args.estimator!r}: expected one of {', '.join(ESTIMATORS)} (not ukf: "
                             f"with --fsw python only)")
    except ValueError as exc:
        print(f"hil run: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else None
    nodes = tuple(n for n in NODE_NAMES if n != "link" and (args.dashboard or n != "dashboard")
                  and (args.camera or n != "vision"))
    with tempfile.TemporaryDirectory(prefix=f"hil-{proc.name}-") as tmp:
        rig_config, em_args = write_setup(proc, params, Path(tmp), args.seed, args.fsw, fixes)
        if args.estimator != "ukf":
            em_args += ["--estimator", args.estimator]
        if args.rig_config:
            rig_config = merge_rig_config(rig_config, Path(args.rig_config))
        cfg = TestbedConfig(rig=args.rig, deployment=Deployment.from_args(args), fast=args.fast, seed=args.seed,
                            nodes=nodes, rig_config=str(rig_config), em_args=em_args,
                            recordings=Path(args.recordings), camera="synthetic" if args.camera else "none",
                            limits=args.limits)
        return run_testbed(cfg, out, proc.name, params, None, yes=True)  # all simulated: no hardware to ask about


def _fixes(text: str | None, fsw: str) -> list[str]:
    """`--fixes all` or `--fixes a,b`: the virtual EM's departures from the listing (rig/em/fswparam.toml)."""
    from rig.em import DEPARTURES

    names = [] if not text else list(DEPARTURES) if text == "all" else text.split(",")
    bad = sorted(set(names) - set(DEPARTURES))
    if bad:
        raise ValueError(f"--fixes: unknown departure {bad[0]!r} (known: all, {', '.join(DEPARTURES)})")
    if names and fsw != "python":
        raise ValueError("--fixes needs --fsw python: the C flight code is the listing")
    return names


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record every message of the rig to one MCAP file",
                       description="Record tsat/<rig>/** into an indexed, zstd-chunked MCAP (Foxglove-readable).")
    p.add_argument("--out", required=True, metavar="FILE.mcap", help="the session file to write")
    p.add_argument("--meta", action="append", metavar="[RECORD.]KEY=VALUE",
                   help="metadata: operator=..., notes=..., or into a named record (procedure.name=...)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: until SIGINT/SIGTERM)")
    p.add_argument("--flush-every", type=float, default=0.5, metavar="S",
                   help="close a chunk at least this often (crash safety; default 0.5 s)")
    node_options(p, "recorder")
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("sessions", help="session file tools")
    ss = p.add_subparsers(dest="sessions_command", required=True, metavar="COMMAND")
    r = ss.add_parser("recover", help="rewrite what is readable of a cut-short or damaged recording into a new, "
                                      "indexed MCAP beside it (exit 1 if data was lost)")
    r.add_argument("file", metavar="FILE.mcap")
    r.add_argument("--out", metavar="OUT.mcap", help="the new file (default FILE.recovered.mcap; never replaced)")
    r.set_defaults(func=cmd_recover)

    p = sub.add_parser("analyze", help="truth-vs-estimate analysis of recorded sessions, optionally an HTML report")
    p.add_argument("sessions", nargs="+", metavar="SESSION.mcap")
    p.add_argument("--json", action="store_true", help="print one JSON object per session")
    p.add_argument("--report", metavar="DIR", help="write DIR/index.html with a PNG of every plot (all sessions)")
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("replay", help="republish a recorded session on the bus (source=replay)")
    p.add_argument("session", metavar="SESSION.mcap")
    p.add_argument("--speed", type=float, default=1.0, help="times the original pace (default 1; 0: flat out)")
    node_options(p, "replay")
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("procedures", help="list the chamber procedures and their parameters")
    p.add_argument("name", nargs="?", help="only this procedure")
    p.add_argument("--all", action="store_true", help="also the abort parameters every procedure shares")
    p.set_defaults(func=cmd_procedures)

    p = sub.add_parser("run", help="run a procedure: on the embedded simulated testbed, or a live one (--connect)",
                       description="Runs one procedure (see `hil procedures`) to its verdict, printing its steps. "
                                   "Without --connect it starts the embedded simulated testbed in the procedure's "
                                   "initial condition and records the session.")
    p.add_argument("name", help="procedure name")
    p.add_argument("--param", action="append", metavar="K=V", help="procedure parameter (repeatable)")
    p.add_argument("--fast", action="store_true", help="fast mode: lockstep sim clock, as fast as the machine allows")
    p.add_argument("--seed", type=int, default=1, help="simulation seed (default 1)")
    p.add_argument("--out", metavar="FILE.mcap", help="session recording (default recordings/session-<time>.mcap)")
    p.add_argument("--recordings", default="recordings", help="folder for recordings and node logs")
    p.add_argument("--dashboard", action="store_true", help="also start the dashboard")
    camera_option(p)
    p.add_argument("--rig-config", help="with --connect: the live rig's config, whose [em] table is the EM model; "
                                        "embedded: tables laid over the procedure's set-up (a campaign row)")
    p.add_argument("--limits", metavar="TOML", help="embedded: the session manager's telemetry limits (default "
                                                    "fsw_link/limits.toml; with --connect the live testbed's apply)")
    p.add_argument("--fsw", choices=("python", "c"), default="python",
                   help="the virtual EM's flight code (hil em --fsw; embedded testbed only)")
    p.add_argument("--fixes", metavar="all|NAME,...",
                   help="departures from the Appendix A listing to put in force (rig/em/fswparam.toml; python only)")
    p.add_argument("--estimator", metavar="ukf|dmr|mekf", default="ukf",
                   help="the virtual EM's attitude determination (hil em --estimator; default the thesis UKF)")
    p.add_argument("--yes", action="store_true", help="with --connect: confirm a procedure that fires thrusters "
                                                      "(hazardous; the embedded testbed is all simulated)")
    bus_options(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("session-manager", help="the node that starts and aborts procedures and recordings "
                                               "on operator commands")
    node_options(p, "session", fast_help="fast mode: follow the published sim clock as a participant")
    p.add_argument("--recordings", default="recordings", help="folder for recordings it starts")
    p.add_argument("--rig-config", help="rig config whose [em] table is the EM model (the thrusters an abort stops)")
    p.add_argument("--limits", metavar="TOML", help="telemetry limits (default fsw_link/limits.toml; sessions/README.md)")
    p.add_argument("--hold", action="store_true",
                   help="fast mode: take no part in the clock until the first procedure is asked for (hil run)")
    interlock_options(p, judge=False)
    p.set_defaults(func=cmd_session_manager)
