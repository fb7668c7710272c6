"""Bridge overhead: publish-to-callback latency and throughput of a typical telemetry message through
bridge.Node (msgspec JSON encode, typed decode, counters), against the same bytes through raw zenoh put/subscriber,
in the same run, on two peer sessions over loopback.

    .venv/bin/python bench/bridge.py [--n 20000] [--burst 200000]

Latency is measured one message in flight at a time (publish, wait for the callback) so it is the path's own
latency, not queueing; throughput is a burst of messages published back to back, counted at the subscriber.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from pathlib import Path

import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the package, not this script of the same name

from bridge import Deployment, Node, free_loopback_port  # noqa: E402
from bridge import messages as m  # noqa: E402


def telemetry(i: int) -> m.EmAttitude:
    return m.EmAttitude(t=1000.0 + i * 0.5, source="hw", fsw_time=i * 0.5, q_meas=(0.1, 0.2, 0.3, 0.927),
                        q_meas_valid=True, q_est=(0.1, 0.2, 0.3, 0.927), w_est=(1e-4, -2e-4, 0.0174),
                        cov_trace=3.2e-4, seq=i % 256)


def percentile(xs: list[float], p: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(p / 100 * len(xs)))]


class Raw:
    """Raw zenoh: the same payload bytes, put on a declared publisher, read as bytes in the callback."""

    def __init__(self, pub_s: zenoh.Session, sub_s: zenoh.Session, key: str) -> None:
        self.pub = pub_s.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        self.got = 0
        self.event = threading.Event()
        self.sub = sub_s.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        sample.payload.to_bytes()
        self.got += 1
        self.event.set()

    def send(self, i: int, payload: bytes) -> None:
        self.pub.put(payload)


class Bridged:
    """The bridge: encode a message struct, publish through Node, decode to the typed struct in the callback."""

    def __init__(self, pub: Node, sub: Node, key: str) -> None:
        self.pubnode, self.key = pub, key
        self.got = 0
        self.event = threading.Event()
        sub.subscribe(key, self._on, m.EmAttitude)

    def _on(self, msg: m.EmAttitude, _k: str) -> None:
        self.got += 1
        self.event.set()

    def send(self, i: int, _payload: bytes) -> None:
        self.pubnode.publish(self.key, telemetry(i))


def latency(path, n: int) -> list[float]:
    payload = m.encode(telemetry(0))
    out = []
    for i in range(n):
        path.event.clear()
        t0 = time.perf_counter()
        path.send(i, payload)
        path.event.wait(2.0)
        out.append(time.perf_counter() - t0)
    return out


def throughput(path, n: int) -> float:
    payload = m.encode(telemetry(0))
    start_count = path.got
    t0 = time.perf_counter()
    for i in range(n):
        path.send(i, payload)
    while path.got - start_count < n and time.perf_counter() - t0 < 60:
        time.sleep(0.001)
    return (path.got - start_count) / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000, help="latency samples per path")
    ap.add_argument("--burst", type=int, default=200000, help="messages per throughput burst")
    args = ap.parse_args()
    dep = Deployment(rendezvous=f"tcp/127.0.0.1:{free_loopback_port()}")
    pub_node, sub_node = Node("bench-pub", dep), Node("bench-sub", dep)
    time.sleep(0.5)
    raw = Raw(pub_node.session, sub_node.session, "tsat/bench/raw")
    bridged = Bridged(pub_node, sub_node, "tsat/bench/bridged")
    time.sleep(0.5)
    for path in (raw, bridged):  # warm up both paths
        latency(path, 500)
    lat_raw, lat_br = [], []
    for _ in range(4):  # interleave the two so machine load hits both alike
        lat_raw += latency(raw, args.n // 4)
        lat_br += latency(bridged, args.n // 4)
    thr_raw = statistics.median(throughput(raw, args.burst // 2) for _ in range(3))
    thr_br = statistics.median(throughput(bridged, args.burst // 2) for _ in range(3))
    pub_node.close()
    sub_node.close()
    size = len(m.encode(telemetry(0)))
    print(f"message: EmAttitude, {size} bytes JSON; {args.n} latency samples per path, one in flight")
    print(f"{'path':<10}{'p50 us':>10}{'p99 us':>10}{'msgs/s':>12}")
    for name, lat, thr in (("raw zenoh", lat_raw, thr_raw), ("bridge", lat_br, thr_br)):
        print(f"{name:<10}{percentile(lat, 50) * 1e6:>10.1f}{percentile(lat, 99) * 1e6:>10.1f}{thr:>12.0f}")
    p50 = percentile(lat_br, 50) / percentile(lat_raw, 50)
    p99 = percentile(lat_br, 99) / percentile(lat_raw, 99)
    print(f"bridge/raw: p50 x{p50:.2f} (+{(p50 - 1) * 100:.0f}%), p99 x{p99:.2f} (+{(p99 - 1) * 100:.0f}%), "
          f"throughput x{thr_br / thr_raw:.2f}")


if __name__ == "__main__":
    main()
