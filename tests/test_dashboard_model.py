"""The dashboard's pure parts: derived errors, traces and windows, configuration, the access rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bridge import messages as m
from bridge.attitude import quat_z
from dashboard.access import Access, is_loopback
from dashboard.controls import FAULT_KINDS, fault_targets
from dashboard.config import ConfigError, load_config
from dashboard.plots import plot_specs, window_data
from dashboard.telemetry import Telemetry, Trace


def qz(deg: float) -> m.Quat:
    return quat_z(math.radians(deg))


def truth(t: float, angle: float, rate: float) -> m.TruthAttitude:
    return m.TruthAttitude(t=t, q=qz(angle), w=(0.0, 0.0, math.radians(rate)), angle_deg=angle, rate_deg_s=rate)


def estimate(t: float, angle: float, rate: float, cov: float = 0.1) -> m.EmAttitude:
    return m.EmAttitude(t=t, fsw_time=t, q_meas=qz(angle), q_meas_valid=True, q_est=qz(angle),
                        w_est=(0.0, 0.0, math.radians(rate)), cov_trace=cov)


def test_errors_are_taken_against_the_truth_at_the_estimates_time():
    tm = Telemetry(history_s=60)
    for k in range(1001):  # 100 Hz for 10 s, turning at 2 deg/s
        tm.on_truth(truth(k / 100, 2.0 * k / 100, 2.0))
    tm.on_em_attitude(estimate(5.0, 10.5, 2.25))      # truth at t=5 is 10 deg, 2 deg/s
    _, row = tm.estimate.latest()
    assert row[2] == pytest.approx(0.5, abs=1e-6)     # AD error
    assert row[3] == pytest.approx(0.25, abs=1e-6)    # rate error


def test_estimated_angle_is_unwrapped_into_the_truths_turn():
    tm = Telemetry(history_s=60)
    tm.on_truth(truth(0.0, 370.0, 0.0))
    tm.on_em_attitude(estimate(0.0, 12.0, 0.0))       # the filter's quaternion only knows 12 deg
    assert tm.estimate.latest()[1][0] == pytest.approx(372.0)
    tm.on_em_attitude(estimate(0.5, -170.0, 0.0))     # and it then keeps counting turns on its own
    assert tm.estimate.latest()[1][0] == pytest.approx(550.0)


def test_trace_keeps_the_history_beyond_its_first_capacity_and_holds_samples():
    tr = Trace(1, history_s=5.0, capacity=8)
    for k in range(100):
        tr.append(k * 0.1, (float(k),))
    got = tr.at(np.array([5.0, 5.05, 9.9, 100.0]))[:, 0]
    assert list(got) == [50.0, 50.0, 99.0, 99.0]
    assert len(tr) < 100                              # rows older than the history are dropped as it fills
    tr.append(1.0, (-1.0,))                           # out of order: refused, the plot stays a function of time
    assert tr.latest()[1][0] == 99.0


def test_windows_end_at_the_latest_testbed_time_with_a_fixed_number_of_points():
    tm = Telemetry(history_s=60)
    assert window_data(tm, plot_specs(2), 10.0, 50) is None
    for k in range(300):
        tm.on_truth(truth(1000.0 + k / 100, float(k), 0.0))
    data = window_data(tm, plot_specs(2), 10.0, 50)
    assert all(len(col) == 50 for plot in data for col in plot)
    x, truth_angle = data[2][0], data[2][1]
    assert x[-1] == 0.0 and x[0] == pytest.approx(-2.99)   # 3 s of truth in a 10 s window: starts at its first sample
    assert truth_angle[0] == 0.0 and truth_angle[-1] == 299.0
    assert data[0][0][0] == pytest.approx(-10.0)           # no estimate at all: the whole window (titled "no data")
    assert len(data[5]) == 1 + 4                      # thrusters: commanded and actual for each of two


def test_config_errors_name_the_key_and_the_file(tmp_path):
    bad = tmp_path / "dash.toml"
    bad.write_text("[server]\nupdate_hz = -3\n")
    with pytest.raises(ConfigError, match=r"dash.toml: server.update_hz: must be > 0"):
        load_config(bad)
    bad.write_text("[server]\ndefault_window_s = 7\n")
    with pytest.raises(ConfigError, match="not one of server.windows_s"):
        load_config(bad)
    bad.write_text("[server\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


def test_token_is_required_beyond_loopback_and_made_up_if_not_given():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5") and not is_loopback("lab-pc")
    local = Access("127.0.0.1", None)
    assert not local.required and local.operator(3, "ana") == "ana (client 3)"
    open_ = Access("0.0.0.0", None)
    assert open_.required and open_.token and len(open_.token) >= 12
    assert open_.operator(3, "ana") is None
    assert not open_.sign_in(3, "ana", "guess")
    assert open_.operator(3, "ana") is None
    assert open_.sign_in(3, "ana", open_.token)
    assert open_.operator(3, "someone else") == "ana (client 3)"   # the name given at sign-in is the one logged
    assert open_.operator(4, "ana") is None                        # signing in is per page
    open_.forget(3)
    assert open_.operator(3, "ana") is None


def test_status_marks_a_silent_node_and_keeps_bus_text_inert():
    from dashboard.status import STALE_S, Status

    clock = [100.0]
    st = Status(event_lines=3, clock=lambda: clock[0])
    st.on_health(m.NodeHealth(t=0, node="link", pid=1, host="h", uptime_s=5,
                              counters={"msgs_in": 10, "decode_errors": 2, "link_crc_errors": 4}))
    st.on_health(m.NodeHealth(t=0, node="rig", pid=2, host="h", uptime_s=5, counters={"msgs_out": 3}))
    clock[0] += STALE_S + 1
    st.on_health(m.NodeHealth(t=0, node="rig", pid=2, host="h", uptime_s=9, counters={"msgs_out": 9}))
    board = st.nodes_html()
    rows = board.split("<tr>")
    link_row = next(r for r in rows if ">link</td>" in r)
    rig_row = next(r for r in rows if ">rig</td>" in r)
    assert "SILENT" in link_row and "<b>2</b>" in link_row and "SILENT" not in rig_row
    assert "link.crc_errors 4" in board
    for i in range(5):
        st.on_event(m.SessionEvent(t=float(i), severity="error", node="x", kind="k", text=f"<script>|{i}"))
    log = st.events_html()
    assert "<script>" not in log and "&lt;script&gt;|4" in log
    assert "|0" not in log  # only the last `event_lines` are kept, newest first
    st.on_source(m.SourceSelection(t=0, channel="sun/3", mode="hw", selected="hw"), "tsat/rig1/routing/set/sun/3")
    assert st.source_of("sun/3") is None  # an operator's request is not the router's map
    st.on_source(m.SourceSelection(t=0, channel="sun/3", mode="auto", selected="sim"), "tsat/rig1/routing/sun/3")
    assert st.source_of("sun/3").selected == "sim"
    assert "sun/3 auto→<b>sim</b>" in st.sources_html()


def test_a_plot_says_when_it_has_no_data_or_its_feed_went_silent():
    tm = Telemetry(history_s=60)
    specs = {s.title: s for s in plot_specs(2)}
    ad = specs["Attitude-determination error (deg)"]
    angle = specs["Angle about Z (deg)"]
    tm.on_truth(truth(0.0, 0.0, 0.0))
    assert ad.heading(tm).endswith("· no data")     # zeros there are not a perfect estimate
    assert angle.heading(tm) == angle.title
    tm.on_em_attitude(estimate(0.5, 0.0, 0.0))
    assert ad.heading(tm) == ad.title
    tm.on_truth(truth(9.0, 0.0, 0.0))
    assert ad.heading(tm).endswith("· silent 8 s")


def test_the_3d_view_moves_only_for_a_visible_turn_at_most_at_its_rate_and_not_when_paused():
    import viser

    from dashboard.scene import RigScene
    from dashboard.telemetry import Scene

    cfg = load_config()
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        scene = RigScene(server.scene, cfg)
        turn = lambda: 2 * math.degrees(math.atan2(scene.em.wxyz[3], scene.em.wxyz[0]))  # noqa: E731
        scene.update(Scene(q_true=qz(10.0)), now=0.0)
        assert turn() == pytest.approx(10.0)
        scene.update(Scene(q_true=qz(12.0)), now=0.5 / cfg.scene_hz)
        assert turn() == pytest.approx(10.0)                 # visible, but too soon after the last push
        scene.update(Scene(q_true=qz(10.0 + 0.5 * cfg.min_turn_deg)), now=1.0)
        assert turn() == pytest.approx(10.0)                 # too small to see: not sent
        scene.update(Scene(q_true=qz(12.0)), now=1.0)
        assert turn() == pytest.approx(12.0)
        scene.hz = 0.0                                       # the page paused its 3D view
        scene.update(Scene(q_true=qz(40.0)), now=100.0)
        assert turn() == pytest.approx(12.0)
        scene.hz = cfg.scene_hz                              # resumed: the current attitude at once
        scene.update(Scene(q_true=qz(40.0)), now=100.0)
        assert turn() == pytest.approx(40.0)
    finally:
        server.stop()


def test_the_fault_form_offers_every_target_and_kind_the_rig_takes():
    """The page's fault dropdowns are the rig's own lists (rig/faults.py): each target offered has a kind the rig
    takes for it, and each kind offered (but `clear`) a target."""
    from rig.faults import Fault

    def takes(target: str, kind: str) -> bool:
        return not any(key in ("target", "kind") for key, _ in Fault(target=target, kind=kind).problems())

    targets = fault_targets(4)
    assert {"chamber", "gauge", "sun/5", "thruster/3"} <= set(targets) and FAULT_KINDS[-1] == "clear"
    assert all(any(takes(t, k) for k in FAULT_KINDS) for t in targets)
    assert all(any(takes(t, k) for t in targets) for k in FAULT_KINDS[:-1])
    assert {"leak", "vent", "arc", "blackout"} <= set(FAULT_KINDS)
