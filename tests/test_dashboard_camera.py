"""The camera pane shows the encoder's annotated frame and quality; bad input (a frame that does not decode, a
payload that is not a message) is counted and shown, and the page carries on."""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from bridge import Deployment, Node, free_loopback_port
from bridge import messages as m
from dashboard import Dashboard, load_config
from tests.conftest import put_raw, wait_for

sync_api = pytest.importorskip("playwright.sync_api")
from dashboard.browser import CHROMIUM, PageProbe, launch  # noqa: E402

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium missing (.ci/setup installs it)")


def jpeg(rgb: tuple[int, int, int]) -> bytes:
    img = np.zeros((120, 160, 3), np.uint8)
    img[:] = rgb[::-1]
    cv2.circle(img, (80, 60), 20, (0, 0, 255), -1)
    return cv2.imencode(".jpg", img)[1].tobytes()


@pytest.mark.timeout(120)
def test_camera_pane_and_bad_input(deployment: Deployment):
    port = free_loopback_port()
    with Dashboard(load_config(), deployment, port=port) as dash, Node("test-vision", deployment) as vision, \
            sync_api.sync_playwright() as pw:
        k = vision.keys
        browser = launch(pw)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        probe = PageProbe(page)
        page.goto(dash.url)
        page.get_by_role("tab", name="Camera").click()
        wait_for(lambda: "test-vision" in dash.status.health, timeout=10)  # the two nodes have met on the bus
        t = time.time()
        vision.publish(k.vision_frame, m.CameraFrame(t=t, source="vision", frame_index=7, width=160, height=120,
                                                     encoding="jpeg", data=jpeg((40, 200, 40)), annotated=True))
        vision.publish(k.vision_angle, m.VisionAngle(t=t, source="vision", frame_index=7, angle_deg=12.5,
                                                     rate_deg_s=0.25, quality=0.87, dots=4, residual_px=0.6))
        page.get_by_text("quality 0.87").wait_for(timeout=10_000)
        assert page.get_by_text("12.50°").count() == 1

        # The image element received the frame: a new JPEG payload reached the page.
        page.wait_for_timeout(500)
        assert probe.image_updates() >= 2   # the placeholder at start-up, then the frame

        # A frame that does not decode is counted, the last good one stays, the page keeps working.
        vision.publish(k.vision_frame, m.CameraFrame(t=t + 1, source="vision", frame_index=8, width=160, height=120,
                                                     encoding="jpeg", data=b"\xff\xd8 not a jpeg", annotated=True))
        vision.publish(k.vision_angle, m.VisionAngle(t=t + 1, source="vision", frame_index=8, angle_deg=None,
                                                     rate_deg_s=None, quality=0.0, dots=1, lost=True,
                                                     reason="2 dots: too few"))
        wait_for(lambda: dash.node.counters["camera_frames_undecodable"] >= 1, timeout=10)
        page.get_by_text("LOST").wait_for(timeout=10_000)

        # Garbage on a key the dashboard reads: counted as a decode error, nothing raised.
        put_raw(vision, k.truth(), b"\x00garbage")
        wait_for(lambda: dash.node.counters["decode_errors"] >= 1, timeout=10)
        assert dash.node.counters["refresh_errors"] == 0
        browser.close()
