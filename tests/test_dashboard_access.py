"""A dashboard listening beyond loopback: a page without the operator token sees the testbed but every command it
tries is refused (nothing reaches the bus, each refusal is logged); with the token, commands go through, logged with
who sent them. The dashboard binds 0.0.0.0 here, but the browser connects only through 127.0.0.1."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from bridge import Deployment, Node, free_loopback_port
from bridge import messages as m
from dashboard import Dashboard, load_config
from tests.conftest import wait_for

sync_api = pytest.importorskip("playwright.sync_api")
from dashboard.browser import CHROMIUM, dismiss_notifications, field, fill, launch  # noqa: E402

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium missing (.ci/setup installs it)")
COMMAND_TYPES = (m.OperatorCommand, m.LampCommand, m.FaultInjection)


def controls(page, url: str) -> None:
    page.goto(url)
    page.get_by_role("tab", name="Controls").click()
    page.get_by_role("button", name="Start procedure").wait_for()


FOLDER_OPENING_MS = 500  # a folder's opening animation: a click while its content still moves can miss


def refused(page) -> None:
    """Wait for the page's "Refused" toast and close every toast, so none lies over the next control."""
    page.get_by_text("Refused", exact=True).first.wait_for(timeout=10_000)
    dismiss_notifications(page)
    page.locator(".mantine-Notification-root").first.wait_for(state="detached", timeout=10_000)


def try_every_control(page) -> int:
    """Click every command the page offers, each refused in turn; returns how many were tried."""
    for name in ("Start session", "Stop session", "Start procedure", "ABORT (thrusters off)"):
        page.get_by_role("button", name=name).click()
        refused(page)
    folders = (("Lamp", "Send lamp command"), ("Fault injection", "Inject fault"), ("Replay a session", "Replay"))
    for folder, button in folders:
        page.get_by_text(folder, exact=True).click()
        page.wait_for_timeout(FOLDER_OPENING_MS)
        page.get_by_role("button", name=button, exact=True).click()
        refused(page)
    page.get_by_text("Sensor sources", exact=True).click()
    page.wait_for_timeout(FOLDER_OPENING_MS)
    field(page, "sun/3").click()
    page.get_by_role("option", name="hw", exact=True).click()
    refused(page)
    return 8


@pytest.mark.timeout(180)
def test_a_viewer_without_the_token_cannot_command_anything(deployment: Deployment):
    port = free_loopback_port()
    with Dashboard(load_config(), deployment, host="0.0.0.0", port=port) as dash, \
            Node("test-watch", deployment) as watch, sync_api.sync_playwright() as pw:
        assert dash.access.required and dash.access.token
        bus: list[tuple[str, m.Msg]] = []
        watch.subscribe(watch.keys.all, lambda msg, key: bus.append((key, msg)))
        wait_for(lambda: any(isinstance(msg, m.NodeHealth) and msg.node == "dashboard" for _k, msg in bus))

        def commands() -> list[m.Msg]:
            return [msg for key, msg in bus if isinstance(msg, COMMAND_TYPES) or "/routing/set/" in key]

        def refusals() -> int:
            return sum(isinstance(msg, m.SessionEvent) and msg.kind == "command_refused" for _k, msg in bus)

        browser = launch(pw)
        url = f"http://127.0.0.1:{port}"
        viewer = browser.new_page(viewport={"width": 1400, "height": 1000})
        controls(viewer, url)
        assert viewer.get_by_text("Viewer: sign in with the operator token").count() == 1
        tried = try_every_control(viewer)
        wait_for(lambda: refusals() >= tried, timeout=15)
        assert commands() == []
        # Each refusal is in the event log, one click away on the Status tab.
        viewer.get_by_role("tab", name="Status").click()
        viewer.get_by_text("command_refused", exact=False).first.wait_for(timeout=10_000)
        viewer.get_by_role("tab", name="Controls").click()

        # A wrong token changes nothing.
        fill(viewer, "Operator name", "ana")
        fill(viewer, "Operator token", "not-the-token")
        viewer.get_by_role("button", name="Sign in").click()
        wait_for(lambda: any(isinstance(msg, m.SessionEvent) and "wrong token" in msg.text for _k, msg in bus))
        wait_for(lambda: field(viewer, "Operator token").input_value() == "")  # cleared by the dashboard, before the next
        viewer.get_by_role("button", name="ABORT (thrusters off)").click()
        wait_for(lambda: refusals() >= tried + 1, timeout=10)
        assert commands() == []

        # The token makes this page an operator, and the command is logged with her name.
        fill(viewer, "Operator token", dash.access.token)
        viewer.get_by_role("button", name="Sign in").click()
        viewer.get_by_text("Signed in as operator").wait_for()
        viewer.get_by_role("button", name="ABORT (thrusters off)").click()
        wait_for(lambda: commands(), timeout=10)
        (abort,) = commands()
        assert isinstance(abort, m.OperatorCommand) and abort.action == "abort"
        assert abort.operator.startswith("ana (client ")
        wait_for(lambda: any(isinstance(msg, m.SessionEvent) and msg.kind == "operator_command"
                             and msg.data.get("operator") == abort.operator for _k, msg in bus))

        # Signing in is per page: another viewer is still refused.
        other = browser.new_page(viewport={"width": 1400, "height": 1000})
        controls(other, url)
        before = refusals()
        other.get_by_role("button", name="ABORT (thrusters off)").click()
        wait_for(lambda: refusals() > before, timeout=10)
        time.sleep(0.5)
        assert len(commands()) == 1
        browser.close()
