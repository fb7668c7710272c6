"""`hil identify`: what a session teaches beyond its verdict (offline tools: they take no bus options)."""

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
