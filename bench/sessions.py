"""Sessions benchmarks: recorder throughput against the bare mcap writer, and the analysis of a one-hour session.

    .venv/bin/python bench/sessions.py [--messages N] [--hours H]

1. Recorder: N bus payloads of a real session's mix (truth, sensors, EM telemetry, heartbeats ...) offered to the
   Recorder from a producer thread as fast as it can (as the Zenoh callback does), drained by its writer thread into
   an MCAP with zstd chunks flushed twice a second; the figure is messages/s from the first offer until the file is
   closed, and it must lose nothing. Peer: the same payloads written straight through mcap.writer.Writer on the
   same channels in one loop (no queue, no schemas by type, no Foxglove views, no fsync).
   Also over the bus: one publisher node and the recorder node on loopback Zenoh, sustained rate with no loss.
2. Analysis: a synthetic session of H hours at full rate (sessions/synthetic.py: ~900 messages/s), analysed by
   sessions.analysis; peer: reading every message of the same file with mcap's own reader.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import zenoh  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.writer import CompressionType, Writer  # noqa: E402

from bridge import Deployment, Node, free_loopback_port  # noqa: E402
from sessions.analysis import analyze  # noqa: E402
from sessions.recorder import Recorder  # noqa: E402
from sessions.session_file import SessionFile  # noqa: E402
from sessions.synthetic import write_session  # noqa: E402
from sessions.writer import SessionWriter  # noqa: E402


def payload_mix(tmp: Path) -> list[tuple[str, bytes]]:
    """One synthetic minute of bus traffic: (key, payload) in arrival order."""
    src = tmp / "mix.mcap"
    write_session(src, 60.0)
    sf = SessionFile.open(src)
    return [(t, bytes(d)) for t, _ns, d in sf.raw({t for t in sf.counts if "/foxglove/" not in t})]


def bench_recorder(mix: list[tuple[str, bytes]], n: int, tmp: Path) -> tuple[float, int, int]:
    rec = Recorder(SessionWriter(tmp / "rec.mcap"), queue_max=n + 1)
    rec.start()
    msgs = (mix[i % len(mix)] for i in range(n))
    t0 = time.perf_counter()
    producer = threading.Thread(target=lambda: [rec.offer(k, p) for k, p in msgs])
    producer.start()
    producer.join()
    stats = rec.close()
    dt = time.perf_counter() - t0
    return n / dt, stats.written, rec.dropped_total


def bench_bare(mix: list[tuple[str, bytes]], n: int, tmp: Path) -> float:
    with open(tmp / "bare.mcap", "wb") as f:
        w = Writer(f, chunk_size=4 << 20, compression=CompressionType.ZSTD)
        w.start(profile="bench", library="bench")
        sid = w.register_schema("any", "jsonschema", b"{}")
        channels: dict[str, int] = {}
        t0 = time.perf_counter()
        for i in range(n):
            key, data = mix[i % len(mix)]
            cid = channels.get(key)
            if cid is None:
                cid = channels[key] = w.register_channel(key, "json", sid)
            ns = time.time_ns()
            w.add_message(cid, ns, data, ns)
        w.finish()
        return n / (time.perf_counter() - t0)


def bench_bus(mix: list[tuple[str, bytes]], n: int, tmp: Path) -> tuple[float, int, int]:
    """Publisher node -> Zenoh loopback -> recorder node: the recorder's rate as deployed."""
    dep = Deployment(rendezvous=f"tcp/127.0.0.1:{free_loopback_port()}")
    with Node("bench-recorder", dep, rig="rig1") as rnode, Node("bench-pub", dep, rig="rig1") as pnode:
        rec = Recorder(SessionWriter(tmp / "bus.mcap"), queue_max=n + 1).start()
        rnode.subscribe_raw("tsat/rig1/bench/**", rec.offer)
        time.sleep(0.5)
        pubs = {}
        t0 = time.perf_counter()
        for i in range(n):
            key, data = mix[i % len(mix)]
            key = "tsat/rig1/bench/" + key.split("/", 2)[2]
            pub = pubs.get(key) or pubs.setdefault(key, pnode.session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK))  # as Node.publish: never drop
            pub.put(data)
        deadline = time.monotonic() + 30
        while bus_messages(rec.writer.stats.by_topic) + rec.depth < n and time.monotonic() < deadline:
            time.sleep(0.01)
        stats = rec.close()
        dt = time.perf_counter() - t0
        for p in pubs.values():
            p.undeclare()
    got = bus_messages(stats.by_topic)
    return n / dt, got, n - got


def bus_messages(by_topic: dict[str, int]) -> int:
    """Messages that came off the bus (without the recorder's own Foxglove views)."""
    return sum(v for k, v in by_topic.items() if "/foxglove/" not in k)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--messages", type=int, default=300_000)
    ap.add_argument("--hours", type=float, default=1.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        mix = payload_mix(tmp)
        print(f"payload mix: {len(mix)} messages, {sum(len(p) for _, p in mix) / len(mix):.0f} B mean")
        rate, written, dropped = bench_recorder(mix, args.messages, tmp)
        bare = bench_bare(mix, args.messages, tmp)
        print(f"recorder (queue + writer thread + schemas + Foxglove views + fsync): {rate:,.0f} msg/s, "
              f"{written:,} written incl. views, {dropped} dropped")
        print(f"bare mcap.writer.Writer, same payloads:                              {bare:,.0f} msg/s")
        print(f"ratio recorder / bare writer: {rate / bare:.2f}")
        bus_n = min(args.messages, 100_000)
        bus_rate, bus_written, bus_lost = bench_bus(mix, bus_n, tmp)
        print(f"over the bus (Zenoh loopback, one publisher): {bus_rate:,.0f} msg/s, {bus_lost} of {bus_n:,} lost")

        long = tmp / "hour.mcap"
        t0 = time.perf_counter()
        write_session(long, 3600.0 * args.hours)
        size = os.path.getsize(long)
        sf = SessionFile.open(long)
        print(f"synthetic session: {args.hours:g} h, {sf.message_count:,} messages, {size / 1e6:.0f} MB, "
              f"written in {time.perf_counter() - t0:.1f} s")
        t0 = time.perf_counter()
        _, summary = analyze(long)
        t_analysis = time.perf_counter() - t0
        t0 = time.perf_counter()
        with open(long, "rb") as f:
            n_read = sum(1 for _ in make_reader(f).iter_messages())
        t_read = time.perf_counter() - t0
        print(f"hil analyze: {t_analysis:.2f} s (AD converged after {summary['attitude_determination']['converged_s']} s)")
        print(f"mcap reader, every message of the same file: {t_read:.2f} s ({n_read:,} messages)")
        print(f"ratio analysis / full read: {t_analysis / t_read:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
