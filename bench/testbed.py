"""Benchmark of fast mode end to end: the real-time factor of `hil run ad-static --fast` (every node a separate
process on the bus, lockstep), with the synthetic camera and vision (10 fps) and without them, against the peer
measured in the same run: the in-process closed loop of the same FSW and rig (`rig.em.sim_loop.fly`, no bus).

    .venv/bin/python bench/testbed.py [--duration S] [--seed N] [--no-camera]

Two figures per testbed run: "run" is the procedure's testbed seconds over the wall seconds between its start and
its verdict (what lockstep costs per simulated second); "end to end" divides by the whole command's wall time,
start-up and shutdown of the processes included. Also printed, per simulated second: the clock master's ledger
rounds (the quantity the lockstep's round trips scale with) and the rig's Zenoh puts (batched: bridge/README.md);
and the CPU seconds each node process used over the whole command (start-up included), the load average beside.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import NamedTuple

# Run as a script, bench/ is sys.path[0] and bench/rig.py would shadow the rig package: put the repo root there.
ROOT = Path(__file__).resolve().parents[1]
sys.path[0] = str(ROOT)

from bridge import free_loopback_port  # noqa: E402
from rig import RigConfig, TruthSim  # noqa: E402
from rig.em import load_fswparam  # noqa: E402
from rig.em.computer import EmComputer  # noqa: E402
from rig.em.sim_loop import fly  # noqa: E402

STATUS = re.compile(r"^\[\s*([0-9.]+)\] ad-static: (\w+)")
NODE = re.compile(r"bridge\.cli (\S+)")
TICK = os.sysconf("SC_CLK_TCK")


def _cpu_by_node(root: int, seen: dict[int, tuple[str, float]]) -> None:
    """Note the CPU seconds (user + system) of every process under `root`, by node command (`rig`, `em`, ...)."""
    parent: dict[int, int] = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat") as f:
                parent[int(pid)] = int(f.read().rpartition(")")[2].split()[1])
        except (OSError, ValueError, IndexError):
            pass
    tree, grew = {root}, True
    while grew:
        new = {p for p, pp in parent.items() if pp in tree} - tree
        tree |= new
        grew = bool(new)
    for pid in tree:
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rpartition(")")[2].split()
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        hit = NODE.search(cmd)  # none before the exec, nor for a zombie (its command line is empty)
        name = ("hil " if pid == root else "") + hit.group(1) if hit else seen.get(pid, ("?", 0.0))[0]
        seen[pid] = (name, (int(fields[11]) + int(fields[12])) / TICK)


def in_process(duration_s: float) -> float:
    """Testbed seconds per wall second of the same FSW flown on the same rig in one process."""
    cfg = RigConfig.load(None)
    truth, em = TruthSim(cfg, 1), EmComputer(load_fswparam().with_(control_enabled=False), cfg.em)
    t0 = time.perf_counter()
    fly(truth, em, duration_s)
    return duration_s / (time.perf_counter() - t0)


class Run(NamedTuple):
    run: float  # testbed s per wall s, the procedure's start to its verdict
    end_to_end: float  # the same over the whole command
    rounds: float  # the clock master's ledger rounds per testbed s
    puts: float  # the rig's Zenoh puts per testbed s
    cpu_s: dict[str, float]  # CPU seconds per node process over the whole command


def testbed(duration_s: float, seed: int, camera: bool) -> Run:
    """One `hil run ad-static --fast`, measured."""
    with tempfile.TemporaryDirectory(prefix="bench-testbed-") as tmp:
        argv = [sys.executable, "-m", "bridge.cli", "run", "ad-static", "--fast", "--seed", str(seed),
                "--param", f"duration_s={duration_s}", "--param", f"converge_by_s={duration_s}",
                "--recordings", tmp, "--out", f"{tmp}/s.mcap",
                "--rendezvous", f"tcp/127.0.0.1:{free_loopback_port()}", *([] if camera else ["--no-camera"])]
        t0 = time.monotonic()
        proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        cpu: dict[int, tuple[str, float]] = {}
        done = threading.Event()

        def sample() -> None:
            while not done.wait(0.2):
                _cpu_by_node(proc.pid, cpu)

        watch = threading.Thread(target=sample, daemon=True)
        watch.start()
        first = last = None
        for line in proc.stdout:
            if (hit := STATUS.match(line)) is not None:
                now = time.monotonic(), float(hit.group(1))
                first = first or now
                last = now
        done.set()
        watch.join()
        proc.wait()
        total = time.monotonic() - t0
        rounds = puts = 0.0
        log = Path(tmp, "logs", "rig.log").read_text()
        if (hit := re.search(r"at t = ([0-9.]+) s: .*?(\d+) ledger rounds, (\d+) puts", log)) is not None:
            rig_t = max(float(hit.group(1)), 1e-9)  # the rig steps on after the verdict: puts over its own span
            rounds, puts = int(hit.group(2)), int(hit.group(3)) / rig_t
    if first is None or last is None or last[1] <= first[1]:
        raise SystemExit(f"bench: `hil run` printed no procedure progress (exit {proc.returncode})")
    span = last[1] - first[1]
    by_node: dict[str, float] = {}
    for name, seconds in cpu.values():
        by_node[name] = by_node.get(name, 0.0) + seconds
    return Run(span / (last[0] - first[0]), span / total, rounds / max(span, 1e-9), puts, by_node)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=30.0, help="procedure length, testbed seconds (default 30)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--no-camera", action="store_true", help="only the run without the camera (A/B of the sim path)")
    args = ap.parse_args()
    peer = in_process(args.duration)
    print(f"in-process closed loop (rig.em.sim_loop.fly, no bus): {peer:8.1f}x real time")
    for camera in (False,) if args.no_camera else (True, False):
        r = testbed(args.duration, args.seed, camera)
        what = "with camera + vision (10 fps)" if camera else "without camera"
        print(f"hil run ad-static --fast, {what:<30}: run {r.run:6.2f}x real time, end to end {r.end_to_end:6.2f}x "
              f"({r.run / peer:.3f} of the peer; per testbed second {r.rounds:.0f} ledger rounds, {r.puts:.0f} rig "
              "puts)")
        print("    CPU s per node, start-up included: " + ", ".join(
            f"{n} {c:.1f}" for n, c in sorted(r.cpu_s.items(), key=lambda kv: -kv[1])) +
            f"; {sum(r.cpu_s.values()):.1f} in all, load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
