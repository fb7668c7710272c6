"""Time from starting a node command to its first heartbeat on the bus, against a peer measured in the same run: a
bare Python process that imports zenoh, joins the same bus and puts one message (the floor any node pays).

    .venv/bin/python bench/heartbeat.py [--repeat N] [--busy N]

Besides the wall time it prints the CPU seconds the process had used by its first heartbeat (from /proc): what
the start costs whatever else the machine runs. `--busy N` runs N CPU-bound processes (a Python busy loop each)
beside the measurement, so a figure "beside two busy processes" on a 2-core machine means every core already has
a process that wants all of it.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path[0] = str(Path(__file__).resolve().parents[1])  # the package, not bench/bridge.py of the same name

from bridge import Deployment, Node, free_loopback_port  # noqa: E402
from bridge import messages as m  # noqa: E402

COMMANDS = {"route": ["route"], "em": ["em", "--can", "virtual:bench-heartbeat", "--with-link"],
            "rig": ["rig", "run", "--no-camera"], "vision": ["vision", "run", "--source", "bus"]}
PEER = ("import sys, zenoh; c = zenoh.Config(); c.insert_json5('scouting/multicast/enabled', 'false'); "
        "c.insert_json5('connect/endpoints', '[\"' + sys.argv[1] + '\"]'); s = zenoh.open(c); "
        "s.put('tsat/rig1/bench/peer', b'x'); import time; time.sleep(2)")


def cpu_s(pid: int) -> float:
    """CPU seconds (user + system, all threads) process `pid` has used so far, from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def first_arrival(argv: list[str], seen: dict[str, float], name: str, timeout_s: float = 60.0) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the process) from the start of `argv` to the first heartbeat of `name`."""
    seen.pop(name, None)
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while name not in seen and time.monotonic() - t0 < timeout_s:
            time.sleep(0.005)
        cpu = cpu_s(proc.pid)
        return seen.get(name, float("nan")) - t0, cpu
    finally:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:  # a saturated machine: stop it the hard way
            proc.kill()
            proc.wait()


@contextlib.contextmanager
def busy(n: int):
    """`n` busy-looping processes for the duration of the block."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--busy", type=int, default=0, help="CPU-bound processes to run beside the measurement")
    args = ap.parse_args()
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    seen: dict[str, float] = {}
    print(f"load average before: {os.getloadavg()[0]:.1f}; {args.busy} busy process(es) beside", flush=True)
    with busy(args.busy), Node("bench-observer", Deployment(rendezvous=endpoint)) as obs:
        obs.subscribe(obs.keys.health("*"), lambda h, _k: seen.setdefault(h.node, time.monotonic()), m.NodeHealth)
        obs.subscribe_raw("tsat/rig1/bench/peer", lambda _k, _p: seen.setdefault("peer", time.monotonic()))
        time.sleep(0.5)
        peer = [first_arrival([sys.executable, "-c", PEER, endpoint], seen, "peer") for _ in range(args.repeat)]
        floor, floor_cpu = (statistics.median(x) for x in zip(*peer))
        print(f"peer (import zenoh, join, put one message): median {floor:.2f} s, {floor_cpu:.2f} CPU s")
        for name, argv in COMMANDS.items():
            runs = [first_arrival([sys.executable, "-m", "bridge.cli", *argv, "--rendezvous", endpoint], seen, name)
                    for _ in range(args.repeat)]
            med, cpu = (statistics.median(x) for x in zip(*runs))
            print(f"hil {name:<7} first heartbeat: median {med:.2f} s (runs {', '.join(f'{r:.2f}' for r, _c in runs)}),"
                  f" {med / floor:.1f}x the peer; {cpu:.2f} CPU s by then ({cpu / floor_cpu:.1f}x the peer)")


if __name__ == "__main__":
    main()
