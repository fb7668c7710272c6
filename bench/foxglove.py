"""Benchmark: what `hil foxglove` costs on the live embedded testbed, idle and with a Foxglove client on every channel.

Starts `hil demo --foxglove` on a private bus and measures over a window the CPU (in cores) of the foxglove node
and, as its peer in the same run, of the recorder (which also takes every message off the bus and writes it):
first with no client, then with one Foxglove client (`@foxglove/ws-protocol` under Node.js,
tests/js/foxglove_client.mjs) subscribed to every channel, counting the messages it received.

    .venv/bin/python bench/foxglove.py [--window 20]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.dashboard import cpu_seconds  # noqa: E402
from bridge import Deployment, Node, free_loopback_port  # noqa: E402
from bridge import messages as m  # noqa: E402
from dashboard.browser import ROOT, DemoTestbed  # noqa: E402

CLIENT = ROOT / "tests" / "js" / "foxglove_client.mjs"


def pids(beats: dict[str, m.NodeHealth], names: tuple[str, ...], timeout_s: float = 60.0) -> dict[str, int]:
    """The nodes' pids, from their heartbeats."""
    end = time.monotonic() + timeout_s
    while not all(n in beats for n in names):
        if time.monotonic() > end:
            raise SystemExit(f"bench/foxglove.py: no heartbeat from {', '.join(n for n in names if n not in beats)}")
        time.sleep(0.2)
    return {n: beats[n].pid for n in names}


def cores(procs: dict[str, int], window_s: float) -> dict[str, float]:
    before = {n: cpu_seconds(p) for n, p in procs.items()}
    time.sleep(window_s)
    return {n: (cpu_seconds(p) - before[n]) / window_s for n, p in procs.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window", type=float, default=20.0, help="measurement window per run (s)")
    args = ap.parse_args()
    node = shutil.which("node")
    if not node or not (CLIENT.parent / "node_modules").exists():
        raise SystemExit("bench/foxglove.py: needs Node.js and tests/js/node_modules (bash .ci/setup)")
    endpoint, port = f"tcp/127.0.0.1:{free_loopback_port()}", free_loopback_port()
    with tempfile.TemporaryDirectory() as tmp:
        testbed = DemoTestbed(endpoint, Path(tmp), extra=("--foxglove", "--foxglove-port", str(port)))
        try:
            testbed.wait_up()
            beats: dict[str, m.NodeHealth] = {}
            with Node("bench-watch", Deployment(rendezvous=endpoint)) as watch:
                watch.subscribe(watch.keys.health("*"), lambda h, _k: beats.__setitem__(h.node, h), m.NodeHealth)
                procs = pids(beats, ("foxglove", "record"))
                time.sleep(5.0)  # past the start-up
                idle = cores(procs, args.window)
                client = subprocess.Popen([node, str(CLIENT), f"ws://127.0.0.1:{port}", "0",
                                           str(int((args.window + 5.0) * 1000)), "*"], cwd=CLIENT.parent,
                                          stdout=subprocess.PIPE, text=True)
                time.sleep(2.5)  # subscribed
                busy = cores(procs, args.window)
                out, _ = client.communicate(timeout=60)
        except Exception:
            print("bench/foxglove.py: failed; hil demo said:\n" + "".join(testbed.lines[-40:]), file=sys.stderr)
            raise
        finally:
            testbed.stop()
    summary = next(json.loads(line) for line in out.splitlines() if '"summary"' in line)
    rate = summary["received"] / (args.window + 5.0 - 2.5)
    print(f"hil foxglove on hil demo, {args.window:g} s windows, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}; CPU in cores")
    print(f"{'':34} {'foxglove':>8} {'recorder':>8} {'ratio':>6}")
    for label, c in (("no client", idle), (f"1 client, all {summary['channels']} channels", busy)):
        print(f"{label:34} {c['foxglove']:>8.3f} {c['record']:>8.3f} {c['foxglove'] / max(c['record'], 1e-9):>6.2f}")
    print(f"the client received {rate:.0f} messages/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
