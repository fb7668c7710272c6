"""The analysis against a synthetic session with known answers (a spinning body whose angle wraps many times, an
estimate error decaying exponentially, the EM clock 3 s behind), the report, and replay onto the bus."""

from __future__ import annotations

import json
import math
import threading
from collections import Counter

import numpy as np
import pytest

from bridge import messages as m
from conftest import run_hil, wait_for
from sessions.analysis import analyze, errors
from sessions.replay import replay
from sessions.report import PLOTS
from sessions.session_file import SessionFile
from sessions.synthetic import estimate_error_deg, write_session

ERR0, TAU, OFFSET = 20.0, 30.0, 3.0


@pytest.fixture(scope="module")
def spinning(tmp_path_factory):
    path = tmp_path_factory.mktemp("syn") / "spin.mcap"
    write_session(path, 120.0, rate_deg_s=10.0, err0_deg=ERR0, tau_s=TAU, clock_offset_s=OFFSET)
    return path


def test_figures_match_the_known_answers(spinning):
    _, r = analyze(spinning)
    t_est = np.arange(0.0, 120.0 + 1e-9, 0.5)
    expected = np.array([estimate_error_deg(t, ERR0, TAU) for t in t_est])
    ad = r["attitude_determination"]
    # the angle wrapped 3 times and the estimate was stamped 3 s late: either mishandled gives errors of tens of deg
    assert ad["error_deg_final"] == pytest.approx(expected[-1], abs=0.01)
    assert ad["error_deg_max"] == pytest.approx(ERR0, abs=0.01)
    assert ad["error_deg_rms"] == pytest.approx(math.sqrt(np.mean(expected ** 2)), rel=1e-3)
    first_below = t_est[np.argmax(expected < 1.0)]  # 30 ln 20 = 89.9 s, on the 2 Hz grid
    assert ad["converged_s"] == pytest.approx(first_below, abs=1e-6)
    assert r["rate_determination"]["error_deg_s_final"] == pytest.approx(0.0, abs=1e-6)
    assert r["control"]["error_deg_final"] == pytest.approx(0.0, abs=0.01)
    assert r["thrusters"]["impulse_fraction_s"]["0"] == pytest.approx(0.25 * 120.0, rel=0.01)
    assert r["thrusters"]["impulse_fraction_s"]["1"] == 0.0
    assert r["procedure"] == "ad-rotating" and r["verdict"] == "pass"
    assert r["duration_s"] == pytest.approx(120.0)  # the procedure's run, first to final status, testbed time
    sf = SessionFile.open(spinning)
    assert r["messages"]["count"] == sf.message_count == sum(r["messages"]["by_topic"].values())


def test_the_link_clock_offset_is_applied(tmp_path):
    # records reach the bus 0.3 s after their cycle; at 10 deg/s, placing estimates by arrival adds 3 deg of error
    # that the link's clock estimate (fsw_time + offset) takes away
    with_link, without = tmp_path / "offset.mcap", tmp_path / "no_offset.mcap"
    write_session(with_link, 10.0, clock_offset_s=OFFSET, link_latency_s=0.3)
    write_session(without, 10.0, clock_offset_s=OFFSET, link_latency_s=0.3, report_offset=False)
    mid = 10  # the estimate of the cycle at t = 5 s
    truth_err = estimate_error_deg(5.0, ERR0, TAU)
    placed = analyze(with_link)[0]
    assert placed.est_t[mid] == pytest.approx(5.0)
    assert errors(placed)["att_err_deg"][mid] == pytest.approx(truth_err, abs=0.01)
    late = analyze(without)[0]
    assert late.est_t[mid] == pytest.approx(5.3)
    assert errors(late)["att_err_deg"][mid] == pytest.approx(truth_err - 3.0, abs=0.01)


def test_json_cli_and_report_for_two_sessions(spinning, tmp_path):
    other = tmp_path / "slow.mcap"
    write_session(other, 60.0, rate_deg_s=-3.0, err0_deg=5.0)
    out = run_hil("analyze", str(spinning), str(other), "--json", "--report", str(tmp_path / "report"))
    assert out.returncode == 0, out.stderr
    lines = [json.loads(x) for x in out.stdout.strip().splitlines()]
    assert len(lines) == 2
    for r in lines:
        assert {"procedure", "verdict", "duration_s", "attitude_determination", "rate_determination", "control",
                "thrusters", "messages", "events"} <= set(r)
        assert set(r["attitude_determination"]) == {"error_deg_rms", "error_deg_final", "error_deg_max",
                                                    "converged_s"}
        assert set(r["rate_determination"]) == {"error_deg_s_rms", "error_deg_s_final", "converged_s"}
        assert set(r["control"]) == {"error_deg_final", "rate_deg_s_final", "settling_s"}
        assert set(r["messages"]) == {"count", "by_topic"}
    assert lines[1]["attitude_determination"]["converged_s"] == pytest.approx(48.5, abs=0.01)  # 30 ln 5 = 48.3
    html = (tmp_path / "report" / "index.html").read_text()
    for name in PLOTS:
        png = tmp_path / "report" / f"{name}.png"
        assert png.stat().st_size > 5000 and f'src="{name}.png"' in html
    assert "spin" in html and "slow" in html


def test_truncated_session_is_analysed_and_marked_with_the_fix(spinning, tmp_path):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(spinning.read_bytes()[: spinning.stat().st_size // 2])
    out = run_hil("analyze", str(cut))
    assert out.returncode == 1 and "INCOMPLETE SESSION" in out.stdout and "hil sessions recover" in out.stdout
    r = json.loads(run_hil("analyze", "--json", str(cut)).stdout)
    assert r["integrity"]["status"] in ("incomplete", "damaged") and r["verdict_note"]
    assert 0 < r["messages"]["count"] < json.loads(run_hil("analyze", "--json", str(spinning)).stdout)[
        "messages"]["count"]


def test_replay_republishes_everything_marked_replay(tmp_path, make_node):
    path = tmp_path / "short.mcap"
    written = write_session(path, 2.0)
    expected = {k.replace("tsat/rig1/", "tsat/rig2/"): n for k, n in written.items() if "/foxglove/" not in k}
    got: Counter = Counter()
    sources: Counter = Counter()
    lock = threading.Lock()

    def on(msg: m.Msg, key: str) -> None:
        if key in expected:  # (the nodes' own heartbeats are live, not replayed)
            with lock:
                got[key] += 1
                sources[msg.source] += 1

    listener = make_node("listener", rig="rig2")
    listener.subscribe(listener.keys.all, on)
    player = make_node("replay", rig="rig2")  # replayed into another rig's key space
    r = replay(path, player, speed=2.0)
    wait_for(lambda: sum(got.values()) >= sum(expected.values()), timeout=10)
    assert dict(got) == expected
    assert set(sources) == {"replay"}
    assert r.span_s == pytest.approx(2.3, abs=0.01)  # the last EM record arrived 0.3 s after the last cycle
    assert 2.3 / 2.0 - 0.1 < r.wall_s < 2.3 / 2.0 + 1.0  # paced at twice real time (a busy machine only lags)
