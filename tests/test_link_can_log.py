"""CAN logs: the raw link recorded beside a session, and a log (ours or a candump from the EM's bench) played back
through `hil link --replay` as a session on the bus, recorded to MCAP and compared field by field."""

from __future__ import annotations

import itertools
import random
import signal
import threading
import time
from pathlib import Path

import can
import msgspec
import pytest

from bridge import messages as m
from conftest import spawn_hil, wait_for
from fsw_link import Dictionary, Link, open_transport
from fsw_link.node import LinkNode
from fsw_link.transport import ReplayBus, TransportError
from sessions.session_file import SessionFile
from test_link_node import Listener, em_cycle, warm_up

DICTIONARY = Dictionary.load()
EM_KEYS = ("status", "sensors", "attitude", "control")
CYCLES = 5
_channels = itertools.count()

# Two TLM_STATUS records written by hand, 0.5 s apart, between lines that are no frames and one frame of an id
# the dictionary does not have. fsw_time 12.5 s = raw 12500 = 0x30D4, time_cntr 25; frame 1: mode 1, estimator 1,
# 2 ground commands executed, the last number 5, no fault. Then fsw_time 13.0 s (0x32C8), time_cntr 26, seq 1.
CANDUMP = """\
(1700000000.100000) can0 100#0000D43000001900
(1700000000.100250) can0 100#0001010102000500
this is not a candump line
(1700000000.300000) can0 7F0#0011223344556677
(nan) can0 100#0000D43000001900
(1700000000.400000) can0 100#00112

(1700000000.600000) can0 100#0100C83200001A00
(1700000000.600250) can0 100#0101010102000500
"""
BAD_LINES = (3, 5, 6)


def test_a_candump_log_written_by_hand_becomes_em_status_messages(make_node, tmp_path):
    log = tmp_path / "candump-2026-01-05_101500.log"
    log.write_text(CANDUMP)
    finished = threading.Event()
    bus = ReplayBus(log, speed=0, finished=finished)
    node = make_node("link")
    node.attach_clock(bus)  # testbed time follows the replay clock
    link_node = LinkNode(node, bus, source="replay", session_logs=False)
    listener = Listener(make_node("listener"))
    wait_for(lambda: node.event("debug", "probe", "probe") or listener.events, every=0.1)  # the bus is through
    listener.events.clear()
    link_node.run(finished)  # returns once the log is played
    link_node.close()
    wait_for(lambda: len(listener.telemetry.get("status", [])) == 2)
    first, second = listener.telemetry["status"]
    assert (first.fsw_time, first.cycle, first.seq, second.fsw_time, second.cycle, second.seq) == (12.5, 25, 0, 13.0,
                                                                                                  26, 1)
    assert (first.mode, first.estimator, first.gnd_cmd_executed, first.last_gnd_cmd, first.flags) == (1, 1, 2, 5, 0)
    assert (first.t_capture, second.t_capture) == (1700000000.100250, 1700000000.600250)  # the log's stamps
    assert second.t - first.t == pytest.approx(0.5, abs=1e-6)  # testbed time follows the replay clock
    assert first.source == "replay" and first.t != first.t_capture
    stats = link_node.link.stats
    assert (stats.bad_log_lines, stats.unknown_ids, stats.records_published) == (len(BAD_LINES), 1, 2)
    assert [line.split(":")[1] for line in bus.bad_lines] == [str(n) for n in BAD_LINES]
    wait_for(lambda: any(e.kind == "link_errors" and e.data.get("bad_log_lines") == 3 for e in listener.events))


def test_a_replay_takes_no_commands_and_refuses_a_missing_log(tmp_path):
    with pytest.raises(TransportError, match="no such file"):
        open_transport(f"replay:{tmp_path / 'missing.log'}")
    log = tmp_path / "empty.log"
    log.write_text("")
    with pytest.raises(TransportError, match="speed"):
        open_transport(f"replay:{log}?speed=-1")


def _fields(msg: m.Msg) -> dict:
    return {k: v for k, v in msgspec.structs.asdict(msg).items() if k not in ("t", "source", "t_capture")}


@pytest.mark.timeout(120)
def test_a_session_can_log_replayed_through_hil_link_records_the_same_telemetry(make_node, deployment, tmp_path):
    # 1. A live session: the link node writes session-1.can.log beside session-1.mcap while it is recorded.
    channel = f"can:virtual:can-log-{next(_channels)}"
    em = Link(open_transport(channel), DICTIONARY)
    link_node = LinkNode(make_node("link"), open_transport(channel), source="hw")
    listener = Listener(make_node("listener"))
    stop = threading.Event()
    thread = threading.Thread(target=link_node.run, args=(stop,))
    thread.start()
    pub = listener.node
    try:
        warm_up(em, listener)
        session = tmp_path / "session-1.mcap"
        pub.publish(pub.keys.session("event"), m.SessionEvent(t=0.0, severity="info", node="session",
                                                              kind="session_started", text="", data={"path": str(session)}))
        wait_for(lambda: link_node.session_log is not None)
        rng = random.Random(18)
        for k in range(CYCLES):
            for name, values in em_cycle(rng, 100.0 + 0.5 * k):
                em.send(name, values)
        pub.publish(pub.keys.em_cmd, m.GroundCommand(t=1.0, t_exec=0.0, command="ESTIMATOR", int_arg=1))  # not thrust-making: no interlock permit needed
        wait_for(lambda: all(len(listener.telemetry.get(k, [])) == CYCLES for k in EM_KEYS))
        wait_for(lambda: any(r.name == "CMD_GROUND" for r in em.records(timeout=0.05)))
        pub.publish(pub.keys.session("event"), m.SessionEvent(t=0.0, severity="info", node="session",
                                                              kind="session_stopped", text=""))
        wait_for(lambda: link_node.session_log is None)
    finally:
        stop.set()
        thread.join()
        link_node.close()
        em.close()
    log = tmp_path / "session-1.can.log"
    lines = log.read_text().splitlines()
    frames_up = CYCLES * sum(DICTIONARY.spec(n).frames for n in DICTIONARY.telemetry)
    assert sum(line.endswith(" R") for line in lines) == frames_up
    assert sum(line.endswith(" T") for line in lines) == DICTIONARY.spec("CMD_GROUND").frames
    live = {k: list(listener.telemetry[k]) for k in EM_KEYS}
    listener.telemetry.clear()
    lines.insert(7, "garbage from a flaky SD card")  # a damaged log still replays, its bad line reported

    # 2. The log played back by `hil link --replay`, flat out, recorded to MCAP by `hil record`.
    damaged = tmp_path / "bench.log"
    damaged.write_text("\n".join(lines) + "\n")
    replayed = tmp_path / "replayed.mcap"
    recorder = spawn_hil("record", "--out", str(replayed), "--name", "record", *deployment.to_args())
    try:
        wait_for(lambda: any(r.ok for r in pub.session.liveliness().get(pub.keys.alive("record"), timeout=1.0)),
                 timeout=30)
        link = spawn_hil("link", "--replay", str(damaged), "--speed", "0", "--name", "link-replay",
                         "--session", str(replayed), *deployment.to_args())
        out, err = link.communicate(timeout=60)
        assert link.returncode == 0, err
        assert "Traceback" not in err and "bench.log:8: " in err
        assert f"replayed {frames_up} frames" in out and "1 bad lines" in out and "5 frames the testbed sent" in out
        wait_for(lambda: any(e.kind == "link_replay_finished" for e in listener.events), timeout=20)
        time.sleep(1.0)  # margin for the recorder, another process, to take in what the listener already has
    finally:
        recorder.send_signal(signal.SIGINT)
        recorder.communicate(timeout=30)
    assert recorder.returncode == 0
    # the replay's own raw link, beside its recording (--session): the EM's frames line for line, stamps and all
    assert (tmp_path / "replayed.can.log").read_text().splitlines() == [line for line in lines if line.endswith(" R")]

    # 3. The recording decoded: the same telemetry, field by field; the log's stamps in t_capture; t on the replay clock.
    sf = SessionFile.open(replayed)
    recorded = {k: [msg for _, msg in sf.messages({sf.key(f"em/telemetry/{k}")})] for k in EM_KEYS}
    for key in EM_KEYS:
        assert [_fields(msg) for msg in recorded[key]] == [_fields(msg) for msg in live[key]]
        assert [msg.t_capture for msg in recorded[key]] == pytest.approx([msg.t_capture for msg in live[key]], abs=1e-6)
        assert all(msg.source == "replay" for msg in recorded[key])
        t0, c0 = recorded[key][0].t, recorded[key][0].t_capture
        assert [msg.t - t0 for msg in recorded[key]] == pytest.approx([msg.t_capture - c0 for msg in recorded[key]],
                                                                      abs=1e-6)


def test_a_restarted_log_never_truncates_the_last(tmp_path: Path) -> None:
    """A link node restarted into the same session continues in a new file; the first keeps every line."""
    from fsw_link.can_log import CanLog, session_log_path

    first = CanLog(session_log_path(tmp_path / "s.mcap"))
    first.write(can.Message(arbitration_id=0x100, data=bytes(8), is_extended_id=False), received=True)
    first.close()
    before = first.path.read_bytes()
    second = CanLog(session_log_path(tmp_path / "s.mcap"))
    second.close()
    assert first.path.name == "s.can.log" and second.path.name == "s.seg2.can.log"
    assert first.path.read_bytes() == before and before.count(b"\n") == 1
