"""The dashboard on the embedded testbed (`hil demo`) in headless Chromium: the scene and the plots go live, a
procedure is started and aborted from the page and the commands appear on the bus, a hazardous one only once its
confirmation is accepted, and a screenshot is kept."""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import pytest

from bridge import Deployment, Node
from bridge import messages as m
from tests.conftest import wait_for

sync_api = pytest.importorskip("playwright.sync_api")
from dashboard.browser import (CHROMIUM, DemoTestbed, PageProbe, choose, dismiss_notifications, fill,  # noqa: E402
                               launch)

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium missing (.ci/setup installs it)")


@pytest.fixture
def testbed(endpoint: str, tmp_path: Path):
    tb = DemoTestbed(endpoint, tmp_path)
    tb.wait_up()
    yield tb
    tb.stop()


def wait_page(page, pred, timeout: float, what: str) -> None:
    """Wait while letting Playwright deliver the page's events (a plain sleep would hold them back)."""
    end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > end:
            raise AssertionError(f"{what} not seen within {timeout} s")
        page.wait_for_timeout(200)


def near(q: m.Quat, wxyz: tuple[float, float, float, float], tol_deg: float = 0.5) -> bool:
    """Whether the scene node's orientation (wxyz) is the bus quaternion `q` (scalar last) to `tol_deg`."""
    w, x, y, z = wxyz
    return abs(q[3] * w + q[0] * x + q[1] * y + q[2] * z) > math.cos(math.radians(tol_deg) / 2)


@pytest.mark.timeout(600)
def test_live_page_starts_and_aborts_a_procedure_on_the_bus(testbed, endpoint, artifacts):
    seen: list[m.OperatorCommand] = []
    events: list[m.SessionEvent] = []
    statuses: list[m.ProcedureStatus] = []
    truth: list[m.TruthAttitude] = []
    estimates: list[m.EmAttitude] = []
    with Node("test-watch", Deployment(rendezvous=endpoint)) as watch, sync_api.sync_playwright() as pw:
        watch.subscribe(watch.keys.truth(), lambda msg, _k: truth.append(msg), m.TruthAttitude)
        watch.subscribe(watch.keys.em_telemetry("attitude"), lambda msg, _k: estimates.append(msg), m.EmAttitude)
        watch.subscribe(watch.keys.session("operator"), lambda msg, _k: seen.append(msg), m.OperatorCommand)
        watch.subscribe(watch.keys.session("event"), lambda msg, _k: events.append(msg), m.SessionEvent)
        watch.subscribe(watch.keys.session("procedure"), lambda msg, _k: statuses.append(msg), m.ProcedureStatus)
        browser = launch(pw)
        page = browser.new_page(viewport={"width": 1600, "height": 1000})
        # A saturated 2-core machine (the testbed, the software-rendered page, other work) keeps a page's main thread
        # busy for seconds at a time: a click waits for it, up to 2 minutes rather than Playwright's 30 s.
        page.set_default_timeout(120_000)
        probe = PageProbe(page)
        testbed.open(page, timeout=240)  # a starved page has taken over 2 minutes to draw its first plot
        probe.start_draw_probe("Gyro rates (deg/s)")

        # Live: the EM cube is at the truth attitude and the ghost at the FSW's latest estimate (to the scene's
        # min_turn_deg: each is resent only for a visible turn, so a resting EM's converged estimate, which creeps
        # by hundredths of a degree, leaves the ghost still), and plot data keeps arriving at >= 10 Hz and is drawn.
        wait_page(page, lambda: "/em" in probe.orientation and truth, 60, "the EM cube's attitude")
        assert near(truth[-1].q, probe.orientation["/em"])
        wait_page(page, lambda: "/estimate" in probe.orientation and estimates
                  and near(estimates[-1].q_est, probe.orientation["/estimate"]), 60, "the ghost at the estimate")
        # (The gyro plot: its noise changes every update; a plot whose data did not change is not resent.)
        wait_page(page, lambda: probe.plot_rate("Gyro rates (deg/s)", 3.0) >= 10.0, 60, "plots at 10 Hz")
        # (How fast a page draws is the machine's: a starved one draws under 1 Hz what it receives at 15.)
        redraws_before, _ = probe.draw_count()
        wait_page(page, lambda: probe.draw_count()[0] - redraws_before >= 2, 120, "the gyro plot redrawn")
        probe.stop_draw_probe()

        # This page pauses its own 3D view: no more poses reach it, its plots go on ...
        choose(page, "3D view", "paused")

        def poses_now() -> int:
            return sum(len(v) for v in probe.pose_updates.values())

        def quiet_for_1_s() -> bool:  # what was in flight when the pause took effect has been drawn (a starved page
            before = poses_now()      # drains its backlog late)
            page.wait_for_timeout(1000)
            return poses_now() == before

        wait_page(page, quiet_for_1_s, 60, "the 3D view paused")
        poses = poses_now()
        page.wait_for_timeout(3000)
        assert poses_now() == poses
        wait_page(page, lambda: probe.plot_rate("Gyro rates (deg/s)", 3.0) >= 10.0, 60, "plots at 10 Hz, paused")
        assert poses_now() == poses
        choose(page, "3D view", "live")
        # ... and slows its own plots down. The commands below are clicked on this page at 1 Hz with its 3D view
        # paused, as an operator on a weak machine would (README: a page that cannot draw what it is sent answers
        # its own clicks late).
        choose(page, "Plot rate", "1 Hz")
        page.wait_for_timeout(1000)
        wait_page(page, lambda: 0.3 <= probe.plot_rate("Gyro rates (deg/s)", 3.0) <= 2.0, 60, "plots at 1 Hz")
        choose(page, "3D view", "paused")

        page.get_by_role("tab", name="Controls").click(no_wait_after=True)
        page.get_by_role("button", name="Start procedure").click(no_wait_after=True)
        wait_for(lambda: any(c.action == "start_procedure" for c in seen), timeout=60)
        start = next(c for c in seen if c.action == "start_procedure")
        assert start.args["name"] == "ad-static" and start.args["params"]["duration_s"] == 300.0
        assert re.fullmatch(r".+ \(client \d+\)", start.operator), start.operator

        page.get_by_role("button", name="ABORT (thrusters off)").click(no_wait_after=True)
        wait_for(lambda: any(c.action == "abort" for c in seen), timeout=60)
        assert [c.action for c in seen] == ["start_procedure", "abort"]
        # ... and the session manager acted on them: the procedure ran and was aborted.
        wait_for(lambda: any(s.procedure == "ad-static" and s.state == "aborted" for s in statuses), timeout=60)
        wait_for(lambda: sum(e.kind == "operator_command" and e.node == "dashboard" for e in events) >= 2,
                 timeout=60)

        # A hazardous command asks first (bridge/hazards.toml): rate-nulling closes the loop and fires the
        # thrusters. The dialog names it, its arguments and who sends it; Cancel sends nothing ...
        fill(page, "Operator name", "Ana Tester")
        choose(page, "Procedure", "rate-nulling")
        # Start pressed at once: the chosen procedure's parameters go, not the last one's (viser would run a plain
        # on_update callback on a thread pool, beside the click's)
        page.get_by_role("button", name="Start procedure").click(no_wait_after=True)
        dialog = page.get_by_role("dialog")
        wait_page(page, lambda: "Sent as Ana Tester" in dialog.inner_text(), 60, "the confirmation naming the operator")
        asked = dialog.inner_text()
        assert "thruster fire" in asked and "start_procedure rate-nulling" in asked, asked
        assert '"initial_rate_deg_s":2.0' in asked, asked
        page.screenshot(path=str(artifacts / "dashboard-confirm.png"))
        dialog.get_by_role("button", name="Cancel").click(no_wait_after=True)
        dialog.wait_for(state="detached")
        page.wait_for_timeout(3000)  # time enough for a command to cross the bus, had one been sent
        assert [c.action for c in seen] == ["start_procedure", "abort"]
        assert not any(e.kind == "hazardous_command" for e in events)
        # ... Confirm sends it, with the operator's name, and logs it as a hazardous command.
        page.get_by_role("button", name="Start procedure").click(no_wait_after=True)
        page.get_by_role("dialog").get_by_role("button", name="Confirm: thruster fire").click(no_wait_after=True)
        wait_for(lambda: len(seen) == 3, timeout=60)
        assert seen[2].action == "start_procedure" and seen[2].args["name"] == "rate-nulling"
        assert re.fullmatch(r"Ana Tester \(client \d+\)", seen[2].operator), seen[2].operator
        logged = wait_for(lambda: [e for e in events if e.kind == "hazardous_command"], timeout=60)
        assert logged[0].data["operator"] == seen[2].operator and logged[0].data["hazard"] == "thruster fire"
        page.get_by_role("button", name="ABORT (thrusters off)").click(no_wait_after=True)
        wait_for(lambda: [c.action for c in seen][-1] == "abort", timeout=60)
        assert [c.action for c in seen] == ["start_procedure", "abort", "start_procedure", "abort"]  # Cancel sent none

        # The command log is on the page too.
        page.get_by_role("tab", name="Status").click(no_wait_after=True)
        wait_page(page, lambda: page.get_by_text("abort", exact=False).count() > 0, 60, "the abort in the event log")
        dismiss_notifications(page)
        page.wait_for_timeout(500)
        page.screenshot(path=str(artifacts / "dashboard.png"))
        browser.close()
