"""Fast mode is lockstep end to end: the same procedure with the same seed gives the same session, message for
message on every topic that carries physics, estimates or commands, and the same `hil analyze` figures, whether
the machine is idle or has more busy processes than cores. With camera and vision on (the embedded default), and
without them, where the rig steps on beside the settle of each EM cycle and redoes those steps if a reaction to the
cycle comes (SimClockMaster.overlap)."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

from bridge import free_loopback_port
from bridge import messages as m
from conftest import ROOT, run_hil
from sessions.session_file import SessionFile

# Physics, estimates and commands: what a seed must fix (heartbeats, events and the routing map's periodic
# announcements run on wall-clock timers and are left out).
COMPARED = ("truth/", "sim/", "hw/", "sensor/", "vision/angle", "camera/frame", "em/telemetry/", "em/cmd",
            "em/inject", "actuator/", "lamp", "session/procedure")
WALL_FIELDS = ("t_capture",)  # another clock's stamp in its own field: the wall time a CAN frame was captured
DURATION_S = 3.0
HOG = "while True: pass"


def _run(tmp: Path, name: str, camera: bool) -> tuple[dict[str, list[str]], dict]:
    out = tmp / f"{name}.mcap"
    done = run_hil("run", "ad-static", "--fast", "--seed", "5", "--param", f"duration_s={DURATION_S}",
                   "--param", f"converge_by_s={DURATION_S}", "--out", str(out), "--recordings", str(tmp / name),
                   "--rendezvous", f"tcp/127.0.0.1:{free_loopback_port()}", *([] if camera else ["--no-camera"]),
                   timeout=240)
    assert "verdict:" in done.stdout, done.stdout + done.stderr
    sf = SessionFile.open(out)
    rel = lambda topic: topic.split("/", 2)[2]  # noqa: E731
    topics = {t for t in sf.counts if rel(t).startswith(COMPARED)}
    statuses = [msg for _t, msg in sf.messages({sf.key("session/procedure")})]
    t_end = statuses[-1].t  # the tail after the verdict is the shutdown, not the run
    seen: dict[str, list[str]] = defaultdict(list)
    for topic, _ns, data in sf.raw(topics):
        if m.decode(data).t <= t_end + 1e-9:
            fields = {k: v for k, v in json.loads(bytes(data)).items() if k not in WALL_FIELDS}
            seen[rel(topic)].append(hashlib.sha1(json.dumps(fields, sort_keys=True).encode()).hexdigest())
    report = run_hil("analyze", "--json", str(out))
    assert report.returncode == 0, report.stderr
    figures = json.loads(report.stdout)
    for volatile in ("file", "messages", "events"):  # the path; wall-timed heartbeats and events
        figures.pop(volatile)
    figures["integrity"].pop("segments")  # the file names
    return dict(seen), figures


@pytest.mark.timeout(900)  # two whole testbeds, one beside three busy loops on a shared 2-core machine
@pytest.mark.parametrize("camera", [True, False], ids=["camera", "no-camera"])
def test_same_seed_same_session_idle_and_loaded(tmp_path: Path, camera: bool) -> None:
    quiet, quiet_figures = _run(tmp_path, "idle", camera)
    hogs = [subprocess.Popen([sys.executable, "-c", HOG], cwd=ROOT) for _ in range(3)]  # more hogs than cores
    try:
        loaded, loaded_figures = _run(tmp_path, "loaded", camera)
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    assert {"truth/attitude", "sensor/mag", "em/telemetry/attitude", "em/cmd", "actuator/thrusters/cmd",
            *(("vision/angle", "camera/frame") if camera else ())} <= quiet.keys()
    assert sorted(quiet) == sorted(loaded)
    for topic in quiet:
        assert quiet[topic] == loaded[topic], f"{topic}: {len(quiet[topic])} vs {len(loaded[topic])} messages differ"
    assert quiet_figures == loaded_figures
    # duration_s is testbed time: the procedure's own length (its observation from the filter's first estimate, at
    # most one 0.5 s EM cycle after the 0.1 s set-up tick, plus that tick)
    assert DURATION_S + 0.1 - 0.05 < quiet_figures["duration_s"] < DURATION_S + 0.6 + 0.05
