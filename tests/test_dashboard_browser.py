"""The dashboard on the embedded testbed (`hil demo`) in headless Chromium: the scene and the plots go live, a
procedure is started and aborted from the page and the commands appear on the bus, and a screenshot is kept."""

from __future__ import annotations

import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from bridge import Deployment, Node, free_loopback_port
from bridge import messages as m
from tests.conftest import spawn_hil, wait_for

sync_api = pytest.importorskip("playwright.sync_api")
from dashboard.browser import CHROMIUM, PageProbe, dismiss_notifications, launch  # noqa: E402

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium missing (.ci/setup installs it)")


class DemoTestbed:
    """`hil demo` on a private bus, its output drained so the pipes never fill."""

    def __init__(self, endpoint: str, recordings: Path) -> None:
        self.port = free_loopback_port()
        self.proc = spawn_hil("demo", "--rendezvous", endpoint, "--port", str(self.port),
                              "--recordings", str(recordings), "--duration", "600")
        self.lines: list[str] = []
        for stream in (self.proc.stdout, self.proc.stderr):
            threading.Thread(target=self._drain, args=(stream,), daemon=True).start()

    def _drain(self, stream) -> None:
        for line in stream:
            self.lines.append(line)

    def wait_up(self, timeout: float = 60.0) -> None:
        """Until the launcher says the testbed is up (it owns the rendezvous; join only after that)."""
        end = time.monotonic() + timeout
        while not any(" up in " in line for line in self.lines):
            if self.proc.poll() is not None or time.monotonic() > end:
                raise AssertionError("hil demo did not come up:\n" + "".join(self.lines[-40:]))
            time.sleep(0.1)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=40)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture
def testbed(endpoint: str, tmp_path: Path):
    tb = DemoTestbed(endpoint, tmp_path)
    tb.wait_up()
    yield tb
    tb.stop()


def open_dashboard(page, testbed: DemoTestbed, timeout: float = 90.0) -> None:
    """Load the page once the dashboard child is serving (it starts a little after the launcher prints)."""
    end = time.monotonic() + timeout
    while True:
        try:
            page.goto(testbed.url)
            break
        except sync_api.Error:
            if time.monotonic() > end or testbed.proc.poll() is not None:
                raise AssertionError("dashboard not serving; launcher said:\n" + "".join(testbed.lines[-40:]))
            page.wait_for_timeout(500)
    page.wait_for_selector(".u-wrap canvas", timeout=30_000)


def wait_page(page, pred, timeout: float, what: str) -> None:
    """Wait while letting Playwright deliver the page's events (a plain sleep would hold them back)."""
    end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > end:
            raise AssertionError(f"{what} not seen within {timeout} s")
        page.wait_for_timeout(200)


@pytest.mark.timeout(240)
def test_live_page_starts_and_aborts_a_procedure_on_the_bus(testbed, endpoint, artifacts):
    seen: list[m.OperatorCommand] = []
    events: list[m.SessionEvent] = []
    statuses: list[m.ProcedureStatus] = []
    with Node("test-watch", Deployment(rendezvous=endpoint)) as watch, sync_api.sync_playwright() as pw:
        watch.subscribe(watch.keys.session("operator"), lambda msg, _k: seen.append(msg), m.OperatorCommand)
        watch.subscribe(watch.keys.session("event"), lambda msg, _k: events.append(msg), m.SessionEvent)
        watch.subscribe(watch.keys.session("procedure"), lambda msg, _k: statuses.append(msg), m.ProcedureStatus)
        browser = launch(pw)
        page = browser.new_page(viewport={"width": 1600, "height": 1000})
        probe = PageProbe(page)
        open_dashboard(page, testbed)
        probe.start_draw_probe("Gyro rates (deg/s)")

        # Live: the EM cube turns with the truth, and plot data keeps arriving at >= 10 Hz and is drawn.
        wait_page(page, lambda: probe.pose_rate("/em", 3.0) > 1.0, 60, "the EM cube moving with the truth")
        wait_page(page, lambda: probe.plot_rate("Angle about Z (deg)", 3.0) >= 10.0, 30, "plots at 10 Hz")
        redraws_before, _ = probe.draw_count()
        page.wait_for_timeout(2000)
        assert probe.draw_count()[0] - redraws_before >= 4, "the gyro plot is not being redrawn"

        page.get_by_role("tab", name="Controls").click()
        page.get_by_role("button", name="Start procedure").click()
        wait_for(lambda: any(c.action == "start_procedure" for c in seen), timeout=10)
        start = next(c for c in seen if c.action == "start_procedure")
        assert start.args["name"] == "ad-static" and start.args["params"]["duration_s"] == 300.0
        assert re.fullmatch(r".+ \(client \d+\)", start.operator), start.operator

        page.get_by_role("button", name="ABORT (thrusters off)").click()
        wait_for(lambda: any(c.action == "abort" for c in seen), timeout=10)
        assert [c.action for c in seen] == ["start_procedure", "abort"]
        # ... and the session manager acted on them: the procedure ran and was aborted.
        wait_for(lambda: any(s.procedure == "ad-static" and s.state == "aborted" for s in statuses), timeout=20)
        wait_for(lambda: sum(e.kind == "operator_command" and e.node == "dashboard" for e in events) >= 2,
                 timeout=10)

        # The command log is on the page too.
        page.get_by_role("tab", name="Status").click()
        wait_page(page, lambda: page.get_by_text("abort", exact=False).count() > 0, 10, "the abort in the event log")
        dismiss_notifications(page)
        page.wait_for_timeout(500)
        page.screenshot(path=str(artifacts / "dashboard.png"))
        browser.close()
