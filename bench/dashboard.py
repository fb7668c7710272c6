"""Benchmark: plot update rate seen in the pages with 1 and with 5 browser clients on the live embedded testbed.

Starts `hil demo` on a private bus, opens N headless Chromium pages on its dashboard and, for each page, measures
over a window of several seconds:
- received: plot data updates arriving at the page (decoded from its websocket frames), for the gyro plot;
- drawn: redraws of that plot's canvas that changed its pixels (a probe in the page hashes the canvas every 5 ms);
- frames: the page's animation frames per second (the 3D view is rendered in software without a GPU);
- busy: the share of wall time the page's main thread spent in tasks (Chrome's TaskDuration);
and the CPU (in cores) of the dashboard process (its heartbeat's pid), of the rest of the testbed, and of
Chromium's renderers and its GPU process (where software WebGL runs without a GPU), i.e. where the machine's cores
went. The 1-page run is the peer the 5-page run is compared with.

    .venv/bin/python bench/dashboard.py [--window 10] [--clients 5] [--viewport 1280x800] [--view live|1 Hz|paused]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from playwright.sync_api import sync_playwright  # noqa: E402

from bridge import Deployment, Node, free_loopback_port  # noqa: E402
from bridge import messages as m  # noqa: E402
from dashboard.app import VIEW_RATES  # noqa: E402
from dashboard.browser import DemoTestbed, PageProbe, choose, launch  # noqa: E402

PLOT = "Gyro rates (deg/s)"
FRAMES_PROBE = "() => { window.__frames = 0; const f = () => { window.__frames++; requestAnimationFrame(f); }; " \
               "requestAnimationFrame(f); }"


def _cpu(stat_fields: list[str]) -> float:
    """utime + stime of a /proc stat line (the fields after the command name), in seconds."""
    return (int(stat_fields[11]) + int(stat_fields[12])) / os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    return _cpu(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split())


@dataclass
class CpuSnapshot:
    """CPU seconds so far: Chromium's processes summed by type, every other process by pid (with its parent)."""

    chromium: dict[str, float] = field(default_factory=dict)
    procs: dict[int, tuple[int, float]] = field(default_factory=dict)

    @classmethod
    def take(cls) -> "CpuSnapshot":
        snap = cls()
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit():
                continue
            try:
                argv = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").split()
                stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue  # gone meanwhile
            if argv and "chromium" in argv[0]:
                kind = next((a.split("=", 1)[1] for a in argv if a.startswith("--type=")), "browser")
                snap.chromium[kind] = snap.chromium.get(kind, 0.0) + _cpu(stat)
            else:
                snap.procs[int(entry.name)] = (int(stat[1]), _cpu(stat))
        return snap

    def tree(self, root: int) -> float:
        """CPU seconds of `root`'s descendants."""
        children: dict[int, list[int]] = {}
        for pid, (ppid, _cpu_s) in self.procs.items():
            children.setdefault(ppid, []).append(pid)
        total, todo = 0.0, list(children.get(root, []))
        while todo:
            pid = todo.pop()
            total += self.procs[pid][1]
            todo += children.get(pid, [])
        return total


def main_thread_s(cdp) -> float:
    """Seconds the page's main thread has spent in tasks (Chrome's TaskDuration metric)."""
    return next(x["value"] for x in cdp.send("Performance.getMetrics")["metrics"] if x["name"] == "TaskDuration")


def measure(browsers: list, testbed: DemoTestbed, dashboard_pid: int, n: int, window_s: float,
            viewport: tuple[int, int], query: str, view: str) -> dict[str, list[float] | float]:
    contexts = [browsers[i % len(browsers)].new_context(viewport={"width": viewport[0], "height": viewport[1]})
                for i in range(n)]
    pages = [c.new_page() for c in contexts]
    probes = [PageProbe(p) for p in pages]
    for p in pages:  # each page takes its 3D view choice before the next opens, as its engineer would
        testbed.open(p, query)
        if view != "live":
            choose(p, "3D view", view)
    pages[0].wait_for_timeout(3000)  # settle: every page connected and drawing
    for p, probe in zip(pages, probes):
        probe.start_draw_probe(PLOT)
        p.evaluate(FRAMES_PROBE)
    cdps = [c.new_cdp_session(p) for c, p in zip(contexts, pages)]
    for cdp in cdps:
        cdp.send("Performance.enable")
    busy0 = [main_thread_s(cdp) for cdp in cdps]
    cpu0, all0 = cpu_seconds(dashboard_pid), CpuSnapshot.take()
    pages[0].wait_for_timeout(window_s * 1000)
    cpu, all1 = (cpu_seconds(dashboard_pid) - cpu0) / window_s, CpuSnapshot.take()
    out: dict[str, list[float] | float] = {"received": [], "drawn": [], "frames": [], "dashboard_cpu": cpu,
                                           "busy": [(main_thread_s(c) - b) / window_s for c, b in zip(cdps, busy0)]}
    for kind in ("renderer", "gpu-process"):
        out[kind] = (all1.chromium.get(kind, 0.0) - all0.chromium.get(kind, 0.0)) / window_s
    out["chromium"] = sum(v - all0.chromium.get(k, 0.0) for k, v in all1.chromium.items()) / window_s
    out["testbed"] = (all1.tree(testbed.proc.pid) - all0.tree(testbed.proc.pid)) / window_s - cpu
    for p, probe in zip(pages, probes):
        draws, elapsed = probe.draw_count()
        out["received"].append(probe.plot_rate(PLOT, window_s))
        out["drawn"].append(draws / elapsed)
        out["frames"].append(p.evaluate("() => window.__frames") / elapsed)
    for c in contexts:
        c.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window", type=float, default=10.0, help="measurement window per run (s)")
    ap.add_argument("--clients", type=int, default=5, help="pages at once in the second run")
    ap.add_argument("--viewport", default="1280x800", help="page size WxH")
    ap.add_argument("--browser-per-client", action="store_true",
                    help="a separate Chromium (own GPU process) per page instead of one browser with N contexts")
    ap.add_argument("--view", choices=tuple(VIEW_RATES), default="live",
                    help="each page's 3D view: live, 1 Hz or paused (the page's own choice on its Plots tab)")
    ap.add_argument("--query", default="", help="page URL query, e.g. fixedDpr=0.5 (viser's 3D render scale)")
    args = ap.parse_args()
    viewport = tuple(int(v) for v in args.viewport.split("x"))
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    with tempfile.TemporaryDirectory() as tmp:
        testbed = DemoTestbed(endpoint, Path(tmp))
        try:
            testbed.wait_up()
            beats: dict[str, m.NodeHealth] = {}
            with Node("bench-watch", Deployment(rendezvous=endpoint)) as watch, sync_playwright() as pw:
                watch.subscribe(watch.keys.health("dashboard"), lambda h, _k: beats.__setitem__("d", h), m.NodeHealth)
                # One browser per client (as five machines would be), or all pages in one browser.
                browsers = [launch(pw) for _ in range(args.clients if args.browser_per_client else 1)]
                runs = {}
                for n in sorted({1, args.clients}):
                    runs[n] = measure(browsers, testbed, _dashboard_pid(beats), n, args.window, viewport,
                                      args.query, args.view)
                for b in browsers:
                    b.close()
        except Exception:
            print("bench/dashboard.py: failed; hil demo said:\n" + "".join(testbed.lines[-40:]), file=sys.stderr)
            raise
        finally:
            testbed.stop()
    print(f"dashboard plot updates seen in the pages ({PLOT}), {args.window:g} s windows, viewport {args.viewport}, "
          f"refresh {_refresh_hz()} Hz, on {os.cpu_count()} cores" + (f", ?{args.query}" if args.query else "")
          + f", 3D view {args.view}"
          + (", one browser per page" if args.browser_per_client else ", one browser"))
    print(f"{'clients':>7} {'received Hz min/mean':>22} {'drawn Hz min/mean':>19} {'page fps min/mean':>19} "
          f"{'page busy mean':>15} | CPU (cores): {'dashboard':>9} {'rest of testbed':>15} {'renderers':>9} "
          f"{'GPU process':>11} {'Chromium':>8}")
    for n, r in runs.items():
        print(f"{n:>7} {min(r['received']):>10.1f} / {statistics.mean(r['received']):<9.1f} "
              f"{min(r['drawn']):>8.1f} / {statistics.mean(r['drawn']):<8.1f} "
              f"{min(r['frames']):>8.1f} / {statistics.mean(r['frames']):<8.1f} "
              f"{100 * statistics.mean(r['busy']):>13.0f} % | {'':12} {r['dashboard_cpu']:>9.2f} {r['testbed']:>15.2f} "
              f"{r['renderer']:>9.2f} {r['gpu-process']:>11.2f} {r['chromium']:>8.2f}")
    one, many = runs[1], runs[args.clients]
    def ratio(key: str) -> float:
        return min(many[key]) / max(min(one[key]), 1e-9)

    print(f"ratio {args.clients} clients / 1 client (slowest page): received {ratio('received'):.2f}, "
          f"drawn {ratio('drawn'):.2f}, dashboard CPU {many['dashboard_cpu'] / max(one['dashboard_cpu'], 1e-9):.2f}; "
          f"load average {os.getloadavg()[0]:.1f}")
    return 0


def _dashboard_pid(beats: dict[str, m.NodeHealth], timeout_s: float = 20.0) -> int:
    """The dashboard child's pid, from its heartbeat."""
    end = time.monotonic() + timeout_s
    while "d" not in beats:
        if time.monotonic() > end:
            raise SystemExit("bench/dashboard.py: no heartbeat from the dashboard node")
        time.sleep(0.1)
    return beats["d"].pid


def _refresh_hz() -> str:
    from dashboard.config import load_config

    return f"{load_config().update_hz:g}"


if __name__ == "__main__":
    sys.exit(main())
