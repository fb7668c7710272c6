"""The first glance: its rows from bus messages (pure), then the page in headless Chromium at 1280x800 and
1920x1080 with every glance row visible above the fold, on a live dashboard fed a scenario on the bus."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

from bridge import Deployment, Node, free_loopback_port
from bridge import messages as m
from dashboard import Dashboard, load_config
from dashboard.glance import AMBER, GREEN, INTERLOCK_STALE_S, RED, Glance
from dashboard.status import Status
from tests.conftest import wait_for


class FakeClock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


class ChamberState(m.Msg, tag="test.chamber"):
    """A stand-in for the chamber message another issue adds: the glance reads any message's fields."""

    pressure_pa: float
    door_interlock: str
    hv_interlock_ok: bool


def qz(deg: float) -> m.Quat:
    h = math.radians(deg) / 2
    return (0.0, 0.0, math.sin(h), math.cos(h))


def health(node: str, t: float, errors: float = 0.0) -> m.NodeHealth:
    return m.NodeHealth(t=t, node=node, pid=1, host="h", uptime_s=t,
                        counters={"msgs_in": 1.0, "loop_overruns": errors})


def procedure(state: str, verdict: str | None = None, **params: float) -> m.ProcedureStatus:
    return m.ProcedureStatus(t=0.0, procedure="rate-slew", step="slew", state=state, verdict=verdict, params=params)


def test_glance_rows_from_the_bus():
    clock = FakeClock()
    status = Status(10, clock=clock)
    g = Glance(status, att_tol_deg=1.0, rate_tol_deg_s=0.05, clock=clock)
    html = g.html(None, math.nan, None)
    assert "none running" in html and "no estimate yet" in html and "no heartbeat yet" in html
    assert 'data-glance="chamber"' not in html  # no chamber on the bus: no row

    # Procedure and verdict; the running procedure's own tolerances, else the configured ones.
    status.on_procedure(procedure("running", att_tol_deg=5.0, rate_tol_deg_s=0.2))
    row = g.procedure_row()
    assert "rate-slew" in row and "slew" in row and "running" in row
    assert g.tolerances()[:2] == (5.0, 0.2)
    assert "no truth to compare" in g.errors_row((10.0, (0.0, 0.0, 0.0, 0.0, 0.0)), 10.5, truth_since=None)
    ok = g.errors_row((10.0, (0.0, 0.0, -4.5, 0.1, 0.0)), 10.5, 0.0)
    assert f"border-left:6px solid {GREEN}" in ok and "-4.50°" in ok and "±5°" in ok and "rate-slew" in ok
    status.on_procedure(procedure("failed", verdict="fail", att_tol_deg=5.0))
    assert f"solid {RED}" in g.procedure_row() and "fail" in g.procedure_row()
    assert g.tolerances()[:2] == (1.0, 0.05)  # it no longer runs: the defaults
    over = g.errors_row((10.0, (0.0, 0.0, 0.2, -0.08, 0.0)), 10.5, 0.0)
    assert f"solid {RED}" in over and "-0.080°/s" in over and "default tolerances" in over
    assert "estimate silent 9 s" in g.errors_row((10.0, (0.0, 0.0, 0.2, 0.0, 0.0)), 19.0, 0.0)

    # Nodes: all healthy; one erring in the last 10 s (amber); one silent (red); old errors are history.
    for n in ("rig", "vision"):
        status.on_health(health(n, 1.0)), g.on_health(health(n, 1.0))
    assert "all 2 healthy" in g.nodes_row()
    clock.t += 2
    status.on_health(health("rig", 3.0, errors=4.0)), g.on_health(health("rig", 3.0, errors=4.0))
    assert "rig</b> 4 errors/overruns" in g.nodes_row() and "vision" not in g.nodes_row()
    clock.t += 20
    status.on_health(health("rig", 23.0, errors=4.0)), g.on_health(health("rig", 23.0, errors=4.0))
    row = g.nodes_row()
    assert "vision</b> silent 22 s" in row and "rig" not in row and f"solid {RED}" in row

    # Sources: only a channel meant for hardware that runs on simulation is named, with the reason.
    status.on_source(m.SourceSelection(t=0, channel="mag", mode="sim", selected="sim"))
    status.on_source(m.SourceSelection(t=0, channel="sun/2", mode="auto", selected="hw"))
    assert "all 1 hardware channels on hardware" in g.sources_row()
    status.on_source(m.SourceSelection(t=0, channel="truth", mode="auto", selected="sim", reason="camera <lost>"))
    row = g.sources_row()
    assert "truth</b> auto→sim (camera &lt;lost&gt;)" in row and "1 of 2" in row and "mag" not in row

    # The chamber row appears with the first chamber message; an interlock not made turns it red.
    g.on_chamber(ChamberState(t=0.0, pressure_pa=2e-3, door_interlock="closed", hv_interlock_ok=True))
    row = g.chamber_row()
    assert 'data-glance="chamber"' in g.html(None, 0.0, None) and "pressure_pa 0.002" in row and f"solid {GREEN}" in row
    g.on_chamber(ChamberState(t=1.0, pressure_pa=2e-3, door_interlock="open", hv_interlock_ok=True))
    assert f"solid {RED}" in g.chamber_row()


def test_chamber_row_reads_the_interlock_verdict_and_the_pressure():
    """PERMITS in green, OVERRIDDEN in amber naming who, CLOSED in red with its reason, and a verdict older than
    INTERLOCK_STALE_S of testbed time read as closed; the pressure beside it with its gauge and status."""
    g = Glance(Status(10), att_tol_deg=1.0, rate_tol_deg_s=0.05, clock=FakeClock())
    g.on_chamber(m.ChamberPressure(t=10.0, source="hw", gauge="tpg", status="ok", pressure_pa=2.5e-3))
    g.on_chamber(m.Interlock(t=10.0, permit=True, reason="2.5e-03 Pa below 0.01 Pa", limit_pa=1e-2))
    row = g.chamber_row(10.5)
    assert f"solid {GREEN}" in row and "PERMITS" in row and "2.5e-03 Pa below" in row
    assert "pressure <b>0.0025 Pa</b> (hw, tpg ok)" in row
    stale = g.chamber_row(10.0 + INTERLOCK_STALE_S + 1.0)
    assert f"solid {RED}" in stale and "CLOSED (no verdict for 2 s)" in stale and "PERMITS" not in stale
    g.on_chamber(m.Interlock(t=11.0, permit=True, reason="OVERRIDE", limit_pa=1e-2, override=True,
                             override_by="<ana>"))
    row = g.chamber_row(11.0)
    assert f"solid {AMBER}" in row and "OVERRIDDEN by &lt;ana&gt;" in row
    g.on_chamber(m.Interlock(t=12.0, permit=False, reason="gauge tpg silent", limit_pa=1e-2))
    g.on_chamber(m.ChamberPressure(t=12.0, source="hw", gauge="tpg", status="sensor_error", pressure_pa=None))
    row = g.chamber_row(12.0)
    assert f"solid {RED}" in row and "CLOSED" in row and "gauge tpg silent" in row
    assert "pressure <b>no reading</b> (hw, tpg sensor_error)" in row


sync_api = pytest.importorskip("playwright.sync_api")
from dashboard.browser import CHROMIUM, dismiss_notifications, launch  # noqa: E402

ROWS = ("procedure", "errors", "nodes", "sources")
ROWS_JS = """(keys) => Object.fromEntries(keys.map((k) => {
  const el = document.querySelector(`[data-glance="${k}"]`);
  if (!el) return [k, null];
  const r = el.getBoundingClientRect(), style = getComputedStyle(el);
  return [k, {top: r.top, bottom: r.bottom, left: r.left, right: r.right, text: el.innerText,
              visible: r.width > 0 && r.height > 0 && style.visibility !== "hidden" && el.checkVisibility()}];
}))"""


def feed(node: Node, stop_at: float) -> None:
    """A chamber run as the glance sees it: a procedure running, errors over tolerance, a node gone silent, the
    truth on simulation while it is meant to come from the camera."""
    k = node.keys
    node.publish(k.session("procedure"), m.ProcedureStatus(
        t=time.time(), procedure="ad-static", step="observe", state="running",
        params={"att_tol_deg": 1.0, "rate_tol_deg_s": 0.05}))
    node.publish(k.routing("truth"), m.SourceSelection(t=time.time(), channel="truth", mode="auto", selected="sim",
                                                       reason="camera lost"))
    node.publish(k.routing("sun/2"), m.SourceSelection(t=time.time(), channel="sun/2", mode="auto", selected="hw"))
    while time.time() < stop_at:
        t = time.time()
        node.publish(k.truth(), m.TruthAttitude(t=t, q=qz(10.0), w=(0.0, 0.0, 0.0), angle_deg=10.0, rate_deg_s=0.0))
        node.publish(k.em_telemetry("attitude"), m.EmAttitude(
            t=t, source="hw", fsw_time=t, q_meas=qz(12.5), q_meas_valid=True, q_est=qz(12.5),
            w_est=(0.0, 0.0, math.radians(0.02)), cov_trace=0.1))
        time.sleep(0.25)


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium missing (.ci/setup installs it)")
@pytest.mark.timeout(150)
def test_the_page_opens_on_the_glance_above_the_fold_at_both_sizes(deployment: Deployment, artifacts):
    port = free_loopback_port()
    with Dashboard(load_config(), deployment, port=port) as dash, Node("test-rig", deployment) as rig, \
            sync_api.sync_playwright() as pw:
        with Node("vision", deployment, heartbeat_s=0.2):  # beats, then dies: silent on the glance
            wait_for(lambda: "vision" in dash.status.health, timeout=15)
        wait_for(lambda: "test-rig" in dash.status.health, timeout=15)
        feed(rig, time.time() + 5.0)
        browser = launch(pw)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(dash.url)
        expect = {"procedure": ("ad-static", "observe", "running"), "errors": ("+2.50°", "±1°", "ad-static"),
                  "nodes": ("vision", "silent"), "sources": ("truth", "auto→sim", "camera lost")}
        for width, height in ((1280, 800), (1920, 1080)):
            page.set_viewport_size({"width": width, "height": height})
            feed(rig, time.time() + 2.0)  # fresh errors: the estimate is not stale

            def shown() -> dict | None:
                rows = page.evaluate(ROWS_JS, list(ROWS))  # one look at all rows: the fragment is re-rendered
                done = all(r and all(w in r["text"] for w in expect[k]) for k, r in rows.items())
                return rows if done else None

            end = time.monotonic() + 60
            while (rows := shown()) is None:
                assert time.monotonic() < end, page.evaluate(ROWS_JS, list(ROWS))
                page.wait_for_timeout(300)
            for key, r in rows.items():
                assert r["visible"], key
                assert 0 <= r["top"] and r["bottom"] <= height and 0 <= r["left"] and r["right"] <= width, \
                    (key, r, width, height)
            assert page.evaluate("window.scrollY") == 0
            assert page.locator('[data-glance="chamber"]').count() == 0  # no chamber on the bus: no row
            dismiss_notifications(page)
            page.screenshot(path=str(artifacts / f"glance-{width}x{height}.png"))
        # Everything else is one click away: the whole node table on Status.
        page.get_by_role("tab", name="Status").click()
        page.get_by_text("errors, overruns").wait_for(timeout=10_000)
        browser.close()
