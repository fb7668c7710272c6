"""`hil identify`, `hil resim`, `hil campaign`: what sessions teach beyond a verdict (offline tools: no bus
options; a campaign's `--bus` check starts its own embedded testbed through `hil run`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sessions.progress import progress_bar as _progress


def cmd_identify(args: argparse.Namespace) -> int:
    from rig.config import ConfigError, RigConfig
    from sessions.identify import IdentifyError, identify, load_inputs, write_parameter_files
    from sessions.session_file import SessionFile, SessionFileError

    path = Path(args.session)
    try:
        cfg = RigConfig.load(args.rig_config)
        sf = SessionFile.open(path)
        with _progress(f"identify {path.name}") as bar:
            inp = load_inputs(sf, args.angle_source)
            res = identify(inp, cfg, progress=lambda: bar.update(1))
    except (ConfigError, SessionFileError, IdentifyError) as exc:
        print(f"hil identify: {exc}", file=sys.stderr)
        return 2
    written = [] if args.no_params else write_parameter_files(res, cfg, path, Path(args.params_dir or path.parent))
    summary = {"session": str(path), **res.summary(), "parameter_files": [str(p) for p in written]}
    if args.report:
        from sessions.identify_report import write_report
        summary["report"] = str(write_report(res, inp, path.name, Path(args.report)))
    if args.json:
        print(json.dumps(summary, default=float))
    else:
        _print_identification(summary)
    return 0


def _print_identification(s: dict) -> None:
    from sessions.identify import _fmt

    print(f"{s['session']}: {s['measurements']} angle measurements ({s['angle_source']}) over {s['duration_s']:.0f} s, "
          f"camera noise {s['camera_noise_deg']:.3g} deg, {s['outliers']} outlier(s) dropped")
    for t in s["thrusters"]:
        tq = t["torque_Nm"]
        print(f"  thruster {t['index']}: torque {_fmt(tq)}, efficiency {_fmt(t['efficiency'])}"
              f"{'' if tq['identified'] else '  NOT IDENTIFIED: ' + tq['note']}")
    for name, key in (("constant torque", "constant_torque"), ("yaw stiffness", "stiffness"),
                      ("random-walk torque", "random_walk")):
        e = s[key]
        print(f"  {name}: {_fmt(e)}{'  (' + e['note'] + ')' if e['note'] else ''}")
        if key == "stiffness" and s["equilibrium_deg"] is not None:
            print(f"  balance equilibrium: {s['equilibrium_deg']:.1f} deg")
    for p in s["parameter_files"]:
        print(f"  wrote {p}")
    if s.get("report"):
        print(f"  report {s['report']}")


def cmd_resim(args: argparse.Namespace) -> int:
    from rig.em import FswConfigError
    from sessions.resim import ResimError, resim
    from sessions.session_file import SessionFileError

    names = [n for item in args.estimator for n in item.split(",") if n]
    try:
        with _progress(f"resim {Path(args.session).name}") as bar:
            out = resim(args.session, names, args.fswparam, args.rig_config, progress=lambda: bar.update(1))
    except (ResimError, SessionFileError, FswConfigError, ValueError) as exc:
        print(f"hil resim: {exc}", file=sys.stderr)
        return 2
    if args.plot:
        _plot_resim(out, names, Path(args.plot))
    for key in ("live", *names):
        out[key].pop("series")
    if args.json:
        print(json.dumps(out))
        return 0
    crit = out["live"]["criteria"]
    print(f"{out['session']}: {out['cycles']} FSW cycles ({out['procedure'] or 'no procedure'}), against the "
          f"{'simulator' if out['truth'] == 'simulation' else 'session'}'s truth; converged = "
          f"attitude < {crit['att_tol_deg']:g} deg and rate < {crit['rate_tol_deg_s']:g} deg/s by "
          f"{crit['converge_by_s']:g} s")
    print(f"  {'estimator':<12}{'estimates':>10}{'att RMS':>9}{'att final':>10}{'rate RMS':>10}{'conv. att':>10}"
          f"{'conv. rate':>11}  verdict")
    for key in ("live", *names):
        r = out[key]

        def s_(x: float | None) -> str:
            return "never" if x is None else f"{x:.0f} s"
        print(f"  {('EM live' if key == 'live' else key):<12}{r['estimates']:>5}/{r['cycles']:<4}"
              f"{r['attitude_error_deg_rms']:>8.2f}°"
              f"{r['attitude_error_deg_final']:>9.2f}°{r['rate_error_deg_s_rms']:>9.3f}°/s"
              f"{s_(r['attitude_converged_s']):>8}{s_(r['rate_converged_s']):>11}  {r['verdict']}")
    if out["live_estimator"] in out:
        v = out[out["live_estimator"]]["vs_live"]
        print(f"  {out['live_estimator']} re-run vs the EM's recorded estimate: {v['attitude_deg_max']:.2g} deg, "
              f"{v['rate_deg_s_max']:.2g} deg/s at most, over the cycles it sent one")
    return 0


def _plot_resim(out: dict, names: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for key in ("live", *names):
        ser = out[key]["series"]
        label = "EM live" if key == "live" else key
        a1.semilogy(ser["t"], ser["att_err_deg"].clip(1e-3), label=label, lw=1)  # NaN (no estimate): a gap
        a2.semilogy(ser["t"], ser["rate_err_deg_s"].clip(1e-4), label=label, lw=1)
    crit = out["live"]["criteria"]
    a1.axhline(crit["att_tol_deg"], color="k", ls=":", lw=0.8)
    a2.axhline(crit["rate_tol_deg_s"], color="k", ls=":", lw=0.8)
    a1.set(ylabel="attitude error (deg)", title=f"Estimators on {Path(out['session']).name}")
    a2.set(ylabel="rate error (deg/s)", xlabel="time from the first estimate (s)")
    a1.legend()
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def cmd_campaign(args: argparse.Namespace) -> int:
    from sessions.campaign import CampaignError, Spec, run_campaign, write_outputs

    if args.workers is not None and args.workers < 0:
        print(f"hil campaign: --workers {args.workers}: give 0 (run here) or more worker processes", file=sys.stderr)
        return 2
    try:
        spec = Spec.load(args.spec)
    except CampaignError as exc:
        print(f"hil campaign: {exc}", file=sys.stderr)
        return 2
    if args.rerun is not None:
        return _rerun(args, spec)
    with _progress(f"campaign {spec.procedure}", spec.runs) as bar:
        rows = run_campaign(spec, args.workers, args.scheduler, progress=lambda: bar.update(1))
    out = write_outputs(spec, rows, Path(args.out))
    if args.json:
        print(json.dumps(out, default=float))
    else:
        lo, hi = out["pass_rate_95"]
        print(f"{spec.procedure}: {out['passed']}/{out['runs']} passed ({out['pass_rate']:.0%}, 95 % {lo:.0%}-"
              f"{hi:.0%}); verdicts {out['verdicts']}; table {out['table']}")
        for name, f in out["figures"].items():
            if f["median"] is not None:
                print(f"  {name}: median {f['median']:.4g}, 95th percentile {f['p95']:.4g} ({f['finite']} runs)")
    return 0


def _rerun(args: argparse.Namespace, spec) -> int:
    """One row again: in this process (must give the campaign's figures), or on the whole testbed (--bus)."""
    import math
    import subprocess
    import tempfile
    import time

    import tomli_w

    from sessions.campaign import FIGURES, _tables, read_row, run_row, setup

    if not 0 <= args.rerun < spec.runs:
        print(f"hil campaign: --rerun {args.rerun}: the campaign has runs 0..{spec.runs - 1}", file=sys.stderr)
        return 2
    values = spec.draw(args.rerun)
    seed = spec.seed + args.rerun
    row = run_row(spec, args.rerun)
    if args.bus:
        from bridge import free_loopback_port
        from sessions.analysis import analyze

        cfg, _param, _p = setup(spec.procedure, spec.params_of(values), spec.rig, spec.rig_values(values), seed)
        Path(args.out).mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix="hil-campaign-") as tmp:
            rig_file = Path(tmp) / "row.rig.toml"
            rig_file.write_text(tomli_w.dumps(_tables(cfg)))
            session = Path(args.out) / f"{spec.procedure}-run{args.rerun}-seed{seed}-{int(time.time())}.mcap"
            argv = [sys.executable, "-m", "bridge.cli", "run", spec.procedure, "--fast", "--seed", str(seed),
                    "--rig-config", str(rig_file), "--recordings", args.out, "--out", str(session),
                    "--rendezvous", f"tcp/127.0.0.1:{free_loopback_port()}",
                    *[a for k, v in spec.params_of(values).items() for a in ("--param", f"{k}={v}")]]
            print("$ " + " ".join(argv[2:]), flush=True)
            subprocess.call(argv, stdout=subprocess.DEVNULL)
        if not session.exists():
            print(f"hil campaign: the testbed run of row {args.rerun} recorded nothing", file=sys.stderr)
            return 1
        _s, bus = analyze(session)
        ad, rd = bus["attitude_determination"], bus["rate_determination"]
        print(f"{'':<28}{'in-process':>12}{'bus (hil run)':>15}")
        for name, a, b in (("verdict", row["verdict"], bus["verdict"]),
                           ("attitude error final (deg)", row["attitude_error_deg_final"], ad["error_deg_final"]),
                           ("rate error final (deg/s)", row["rate_error_deg_s_final"], rd["error_deg_s_final"]),
                           ("attitude converged (s)", row["attitude_converged_s"], ad["converged_s"])):
            fmt = (lambda x: f"{x:.4g}" if isinstance(x, float) else str(x))
            print(f"{name:<28}{fmt(a):>12}{fmt(b):>15}")
        print(f"recording: {session}")
        return 0
    print(json.dumps({k: row[k] for k in ("run", "seed", *sorted(values), "verdict", *FIGURES)}, default=float))
    if args.table:
        stored = next(read_row(Path(args.table), args.rerun), None)
        if stored is None:
            print(f"hil campaign: {args.table} has no run {args.rerun}", file=sys.stderr)
            return 2
        def same(f: str) -> bool:  # the figures (not wall time) as the table wrote them: text, or a float, or NaN
            s = stored[f]
            return s == str(row[f]) or (f != "verdict" and s != "" and (
                math.isclose(float(s), float(row[f]), rel_tol=1e-12) or (s == "nan" and math.isnan(float(row[f])))))
        differ = [f for f in ("verdict", *FIGURES[:5]) if not same(f)]
        print("same figures as the campaign" if not differ else f"differs from the campaign in {', '.join(differ)}")
        return 0 if not differ else 1
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("identify", help="thruster torques, disturbances and balance stiffness from a session",
                       description="Fits the rig's rigid-body model to the session's camera angle and thrust "
                                   "commands by maximum likelihood (sessions/identify.py), with 95 %% intervals, "
                                   "and writes rig and FSW parameter files for review.")
    p.add_argument("session", metavar="SESSION.mcap")
    p.add_argument("--rig-config", metavar="RIG.toml", help="inertia, PPU rise time and design torques (default: "
                                                             "the built-in rig defaults)")
    p.add_argument("--angle-source", default="auto", choices=("auto", "vision", "truth", "sim"),
                   help="the angle to fit: the camera (vision), the routed truth, or the simulator's (default auto: "
                        "the camera when the session has it)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--report", metavar="DIR", help="write DIR/index.html with the fit's plots")
    p.add_argument("--params-dir", metavar="DIR", help="where to write the parameter files (default: beside the "
                                                        "session)")
    p.add_argument("--no-params", action="store_true", help="do not write parameter files")
    p.set_defaults(func=cmd_identify)

    p = sub.add_parser("resim", help="re-run estimators on a session's recorded sensor stream and compare",
                       description="Re-runs the thesis UKF (the EM's own code), the gyro-driven dynamic-model-"
                                   "replacement filter (6.1.4) and a multiplicative EKF on what the EM read each "
                                   "cycle, against the truth and the EM's live estimate (sessions/resim.py).")
    p.add_argument("session", metavar="SESSION.mcap")
    p.add_argument("--estimator", action="append", default=[], metavar="NAME[,NAME]", required=True,
                   help="ukf, dmr or mekf (repeatable, or comma-separated)")
    p.add_argument("--fswparam", metavar="FILE", help="the FSW parameters the session ran with (default: rebuilt "
                                                       "from the recorded procedure, else the packaged defaults)")
    p.add_argument("--rig-config", metavar="RIG.toml",
                   help="the EM model (faces it lacks), its size and the lamp distance (dmr), default built-in")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="write the error plot of every estimator")
    p.set_defaults(func=cmd_resim)

    p = sub.add_parser("campaign", help="Monte Carlo: a procedure over seeds and dispersed parameters (in-process)",
                       description="Runs SPEC.toml's procedure over its seeds and dispersions on the in-process loop "
                                   "(sessions/loop.py), in parallel on Dask (local worker processes, or --scheduler); "
                                   "writes campaign.csv, campaign.json and plots (sessions/campaign.py).")
    p.add_argument("spec", metavar="SPEC.toml")
    p.add_argument("--out", default="campaigns", metavar="DIR", help="results folder (default campaigns)")
    p.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: one per core; 0: "
                                                             "run here)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786", help="an existing Dask cluster instead")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--rerun", type=int, metavar="RUN", help="fly one run again (its seed and values) and print its "
                                                            "figures")
    p.add_argument("--table", metavar="campaign.csv", help="with --rerun: check the figures against this table")
    p.add_argument("--bus", action="store_true", help="with --rerun: on the whole embedded testbed (hil run --fast)")
    p.set_defaults(func=cmd_campaign)
