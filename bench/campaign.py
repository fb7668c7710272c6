"""Benchmark of campaign runs: one procedure flown on the in-process loop (sessions/loop.py, what `hil campaign`
uses) against the same procedure on the whole embedded testbed in fast mode (`hil run --fast`: every node its own
process on the bus, camera and vision included), same seed, same run.

    .venv/bin/python bench/campaign.py [--procedure ad-static] [--duration 60] [--runs 4]

Prints runs per second and the real-time factor of each, and their ratio; the in-process loop on one core and on a
Dask local cluster of one worker per core.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Run as a script, bench/ is sys.path[0] and bench/rig.py would shadow the rig package: put the repo root there.
sys.path[0] = str(Path(__file__).resolve().parents[1])

from bridge import free_loopback_port  # noqa: E402
from sessions.campaign import Spec, run_campaign  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--procedure", default="ad-static")
    ap.add_argument("--duration", type=float, default=60.0, help="duration_s of the procedure")
    ap.add_argument("--runs", type=int, default=4, help="in-process runs")
    args = ap.parse_args()
    spec = Spec.from_dict({"procedure": args.procedure, "runs": args.runs, "seed": 1,
                           "params": {"duration_s": args.duration, "converge_by_s": args.duration}})
    t0 = time.perf_counter()
    rows = run_campaign(spec, workers=0)
    serial = time.perf_counter() - t0
    sim_s = sum(r["duration_s"] for r in rows)
    cores = os.cpu_count() or 1
    t0 = time.perf_counter()
    run_campaign(spec, workers=cores)
    parallel = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "bridge.cli", "run", args.procedure, "--fast", "--seed", "1",
                        "--param", f"duration_s={args.duration}", "--param", f"converge_by_s={args.duration}",
                        "--recordings", tmp,
                        "--rendezvous", f"tcp/127.0.0.1:{free_loopback_port()}"], check=False,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        bus = time.perf_counter() - t0
    per_run_sim = sim_s / len(rows)
    print(f"{args.procedure}, {args.duration:g} s of procedure ({per_run_sim:.0f} s of testbed time per run), "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"in-process, 1 core:        {len(rows) / serial:6.3f} runs/s, {sim_s / serial:6.0f}x real time")
    print(f"in-process, Dask {cores} workers: {len(rows) / parallel:6.3f} runs/s, {sim_s / parallel:6.0f}x real time")
    print(f"whole testbed (hil run):   {1 / bus:6.3f} runs/s, {per_run_sim / bus:6.1f}x real time "
          f"(start-up and shutdown included)")
    print(f"ratio in-process (1 core) / whole testbed: {(len(rows) / serial) / (1 / bus):.1f}x")


if __name__ == "__main__":
    main()
