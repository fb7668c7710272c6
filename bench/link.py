"""Decoded telemetry records per second: the link over the virtual bus and a pty, against the peer,
cantools' bare decode of the same frames (no transport, no sequencing, no checks), in one run; and encoded
records per second of every kind, the link's encode against cantools' strict encode of the same frames.

    .venv/bin/python -m bench.link [--records N] [--repeat K]

Each figure is the best of K runs (default 3): the machine is shared, and the best run is the one least
disturbed by other work.
"""

from __future__ import annotations

import argparse
import itertools
import random
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the packages, not bench/'s scripts of the same names

from fsw_link import Dictionary, Link, encode_frame, open_pty, open_transport  # noqa: E402


def telemetry_frames(dictionary: Dictionary, records: int):
    rng = random.Random(0)
    names = itertools.islice(itertools.cycle(dictionary.telemetry), records)
    return [f for seq, name in enumerate(names) for f in dictionary.encode(name, dictionary.sample(name, rng), seq)]


def cantools_bare(dictionary: Dictionary, frames) -> float:
    decode = dictionary.db.decode_message
    start = time.perf_counter()
    for frame in frames:
        decode(frame.arbitration_id, frame.data, decode_choices=False)
    return time.perf_counter() - start


def assembler_only(dictionary: Dictionary, frames, records: int) -> float:
    push = dictionary.assembler().push
    start = time.perf_counter()
    got = sum(push(frame) is not None for frame in frames)
    elapsed = time.perf_counter() - start
    assert got == records, got
    return elapsed


def receive(link: Link, records: int, start: float) -> float:
    for got, _ in enumerate(link.records(timeout=2.0), 1):
        if got == records:
            return time.perf_counter() - start
    raise RuntimeError(f"only {got} of {records} records arrived; {link.health()}")


def over_virtual_bus(dictionary: Dictionary, frames, records: int) -> float:
    sender, receiver = open_transport("can:virtual:bench"), Link(open_transport("can:virtual:bench"), dictionary)
    for frame in frames:  # the virtual bus queues without bound: time the receiving end alone
        sender.send(frame)
    try:
        return receive(receiver, records, time.perf_counter())
    finally:
        sender.shutdown()
        receiver.close()


def over_pty(dictionary: Dictionary, frames, records: int) -> float:
    bus, slave = open_pty()
    receiver = Link(open_transport(f"serial:{slave}"), dictionary)
    wire = b"".join(encode_frame(f.arbitration_id, f.data) for f in frames)
    writer = threading.Thread(target=bus.port.write, args=(wire,))  # os.write leaves the GIL to the reader
    start = time.perf_counter()
    writer.start()
    try:
        return receive(receiver, records, start)
    finally:
        writer.join()
        bus.shutdown()
        receiver.close()


def encode_work(dictionary: Dictionary, records: int) -> list[tuple[str, dict[str, float], int]]:
    """Records of every kind in turn (telemetry, commands, injections), as the two ends send them."""
    rng = random.Random(1)
    names = itertools.islice(itertools.cycle(dictionary.specs), records)
    return [(name, dictionary.sample(name, rng), seq) for seq, name in enumerate(names)]


def cantools_strict_encode(dictionary: Dictionary, work) -> float:
    """cantools' strict encode of each frame's signals, laid out beforehand (so only the encode is timed)."""
    jobs = []
    for name, values, seq in work:
        spec = dictionary.spec(name)
        jobs += [(spec.message.encode, spec.frame_data(index, values, seq)) for index in range(spec.frames)]
    start = time.perf_counter()
    for encode, data in jobs:
        encode(data, strict=True, padding=True)
    return time.perf_counter() - start


def link_encode(dictionary: Dictionary, work) -> float:
    encode = dictionary.encode
    start = time.perf_counter()
    for name, values, seq in work:
        encode(name, values, seq)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=20_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    records = args.records
    dictionary = Dictionary.load()
    frames = telemetry_frames(dictionary, records)
    print(f"{records} telemetry records ({', '.join(dictionary.telemetry)}), {len(frames)} frames, "
          f"{len(frames) / records:.2f} frames/record")
    peer = records / min(cantools_bare(dictionary, frames) for _ in range(args.repeat))
    print(f"{'cantools bare decode (peer)':34s} {peer:10.0f} records/s")
    runs = (("link assembler, no transport", assembler_only), ("link over python-can virtual bus", over_virtual_bus),
            ("link over pty (COBS+CRC, pyserial)", over_pty))
    for label, run in runs:
        rate = records / min(run(dictionary, frames, records) for _ in range(args.repeat))
        print(f"{label:34s} {rate:10.0f} records/s   ratio to peer {rate / peer:5.2f}")
    work = encode_work(dictionary, records)
    print(f"{records} records of all {len(dictionary.specs)} kinds encoded")
    peer = records / min(cantools_strict_encode(dictionary, work) for _ in range(args.repeat))
    print(f"{'cantools strict encode (peer)':34s} {peer:10.0f} records/s")
    rate = records / min(link_encode(dictionary, work) for _ in range(args.repeat))
    print(f"{'link encode (checks, frames)':34s} {rate:10.0f} records/s   ratio to peer {rate / peer:5.2f}")


if __name__ == "__main__":
    main()
