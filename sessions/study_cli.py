"""`hil identify`, `hil resim`: what a session teaches beyond its verdict (offline tools: no bus options)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tqdm import tqdm


def _progress(desc: str, total: int | None = None) -> tqdm:
    """A progress bar on stderr (shown on a terminal only, so logs and pipes stay clean)."""
    return tqdm(total=total, desc=desc, unit="step", file=sys.stderr, disable=None, leave=False)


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
    from rig.em.fswparam import FswConfigError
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
    print(f"{out['session']}: {out['cycles']} FSW cycles ({out['procedure'] or 'no procedure'}); converged = "
          f"attitude < {crit['att_tol_deg']:g} deg and rate < {crit['rate_tol_deg_s']:g} deg/s by "
          f"{crit['converge_by_s']:g} s")
    print(f"  {'estimator':<12}{'att RMS':>9}{'att final':>10}{'rate RMS':>10}{'conv. att':>10}{'conv. rate':>11}"
          f"  verdict")
    for key in ("live", *names):
        r = out[key]

        def s_(x: float | None) -> str:
            return "never" if x is None else f"{x:.0f} s"
        print(f"  {('EM live' if key == 'live' else key):<12}{r['attitude_error_deg_rms']:>8.2f}°"
              f"{r['attitude_error_deg_final']:>9.2f}°{r['rate_error_deg_s_rms']:>9.3f}°/s"
              f"{s_(r['attitude_converged_s']):>8}{s_(r['rate_converged_s']):>11}  {r['verdict']}")
    if "ukf" in out:
        v = out["ukf"]["vs_live"]
        print(f"  ukf re-run vs the EM's recorded estimate: {v['attitude_deg_max']:.2g} deg, "
              f"{v['rate_deg_s_max']:.2g} deg/s at most")
    return 0


def _plot_resim(out: dict, names: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for key in ("live", *names):
        ser = out[key]["series"]
        label = "EM live" if key == "live" else key
        a1.semilogy(ser["t"], ser["att_err_deg"].clip(1e-3), label=label, lw=1)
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
    p.add_argument("--rig-config", metavar="RIG.toml", help="the EM model (faces it lacks), default built-in")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="write the error plot of every estimator")
    p.set_defaults(func=cmd_resim)
