"""The dashboard seen from headless Chromium, for the tests and the benchmark.

Debian's `chromium` driven by Playwright (`executable_path=/usr/bin/chromium`; never `playwright install`).
A `PageProbe` watches one page two ways:
- received: it decodes the viser websocket frames the page gets (8-byte sizes, zstd msgpack, then raw buffers) and
  records when each plot's data and each scene node's pose arrive;
- drawn: a script in the page hashes one plot's canvas every 5 ms and counts the changes, i.e. redraws that
  changed pixels (a plot of noisy data, such as the gyros, changes on every update).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import msgspec
import zstandard

from bridge.deployment import free_loopback_port

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--no-first-run", "--disable-sync",
                 "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
                 "--disable-backgrounding-occluded-windows"]

_DRAW_PROBE = """
(title) => {
  const probe = window.__drawProbe = {changes: 0, last: null, start: performance.now()};
  probe.timer = setInterval(() => {
    const plot = Array.from(document.querySelectorAll('.uplot'))
      .find(p => ((p.querySelector('.u-title') || {}).textContent || '').startsWith(title));
    const canvas = plot && plot.querySelector('canvas');
    if (!canvas || !canvas.width) return;
    const d = canvas.getContext('2d').getImageData(0, 0, canvas.width, canvas.height).data;
    let h = 0;
    for (let i = 0; i < d.length; i += 28) h = (h * 31 + d[i]) | 0;
    if (h !== probe.last) { probe.changes++; probe.last = h; }
  }, 5);
}
"""


def launch(playwright: Any):
    """A headless Chromium browser (the caller closes it)."""
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)


def decode_frame(payload: bytes) -> list[dict[str, Any]]:
    """The viser messages in one websocket frame from the server (binary buffers left as placeholders)."""
    size = int.from_bytes(payload[0:8], "little")
    compressed = int.from_bytes(payload[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(payload[16:16 + compressed], max_output_size=size)
    return msgspec.msgpack.decode(inner).get("messages", [])


class PageProbe:
    """Arrival times of plot data (by plot title) and scene poses (by node name) on one page, and the latest
    orientation of each scene node."""

    def __init__(self, page: Any) -> None:
        self.page = page
        self._lock = threading.Lock()
        self._titles: dict[str, str] = {}
        self.plot_updates: dict[str, list[float]] = defaultdict(list)
        self.pose_updates: dict[str, list[float]] = defaultdict(list)
        self.orientation: dict[str, tuple[float, float, float, float]] = {}  # the latest wxyz per scene node
        self._images = 0
        self.undecodable = 0
        page.on("websocket", lambda ws: ws.on("framereceived", self._on_frame))

    def _on_frame(self, payload: bytes | str) -> None:
        if isinstance(payload, str):
            return
        try:
            messages = decode_frame(payload)
        except (zstandard.ZstdError, msgspec.DecodeError, ValueError):
            self.undecodable += 1
            return
        now = time.monotonic()
        with self._lock:
            for msg in messages:
                kind = msg.get("type")
                if kind == "GuiUplotMessage":  # titles may gain a " · no data" suffix: keyed by the base title
                    self._titles[msg["uuid"]] = (msg["props"].get("title") or msg["uuid"]).split(" · ")[0]
                elif kind == "GuiUpdateMessage" and "data" in msg.get("updates", {}):
                    title = self._titles.get(msg["uuid"])
                    if title:
                        self.plot_updates[title].append(now)
                elif kind == "GuiUpdateMessage" and "_data" in msg.get("updates", {}):
                    self._images += 1
                elif kind in ("SetOrientationMessage", "SetPositionMessage"):
                    self.pose_updates[msg["name"]].append(now)
                    if kind == "SetOrientationMessage":
                        self.orientation[msg["name"]] = tuple(msg["wxyz"])

    def image_updates(self) -> int:
        """Images (the camera pane's frames) received so far."""
        with self._lock:
            return self._images

    def plot_rate(self, title: str, over_s: float) -> float:
        """Plot updates per second received in the last `over_s` seconds."""
        return self._rate(self.plot_updates.get(title, []), over_s)

    def pose_rate(self, name: str, over_s: float) -> float:
        return self._rate(self.pose_updates.get(name, []), over_s)

    def _rate(self, times: list[float], over_s: float) -> float:
        since = time.monotonic() - over_s
        with self._lock:
            return sum(1 for t in times if t >= since) / over_s

    def start_draw_probe(self, title: str) -> None:
        """Start counting the redraws of the plot whose title starts with `title` that change its pixels."""
        self.page.evaluate(_DRAW_PROBE, title)

    def stop_draw_probe(self) -> None:
        """Stop hashing the canvas (200 reads a second: on a starved machine it is the page's main thread's work)."""
        self.page.evaluate("() => clearInterval(window.__drawProbe.timer)")

    def draw_count(self) -> tuple[int, float]:
        """(pixel-changing redraws so far, seconds since the draw probe started)."""
        got = self.page.evaluate("() => [window.__drawProbe.changes, "
                                 "(performance.now() - window.__drawProbe.start) / 1000]")
        return int(got[0]), float(got[1])


def field(page: Any, label: str) -> Any:
    """The text input or text area a viser GUI label names (viser's labels are not bound to their inputs)."""
    row = page.locator(f"xpath=//label[normalize-space()='{label}']/ancestor::div[1]/following-sibling::*[1]")
    return row.locator("input, textarea").first


GUI_SEND_MS = 50  # viser's client: one sender for all of a panel's GUI messages, throttled, keeping only the latest


def fill(page: Any, label: str, text: str) -> None:
    """Type `text` into the field `label` names, and give the change time to leave the page before anything else is
    sent: viser's client sends a panel's GUI messages through one sender throttled to GUI_SEND_MS that keeps only
    the latest (client/src/WebsocketUtils.ts), so a click within that window can replace the field's change, and
    the server then reads the field's old value (a token typed, Sign in clicked at once: "wrong token")."""
    field(page, label).fill(text)
    page.wait_for_timeout(6 * GUI_SEND_MS)  # a few periods: a busy page runs its timers late


def choose(page: Any, label: str, option: str, timeout_s: float = 120.0) -> None:
    """Pick `option` in the viser dropdown that `label` names, until the dropdown shows it. A starved page (software
    rendering on a busy machine) answers each round trip through its main thread late: the clicks wait for no
    navigation, the option (which the dropdown animates in) gets its click as a DOM event, since a pointer click
    waits for animation frames in which it stands still, and a click the page lost is made again."""
    deadline = time.monotonic() + timeout_s
    box, item = field(page, label), page.get_by_role("option", name=option, exact=True)
    while box.input_value() != option:
        if time.monotonic() > deadline:
            raise AssertionError(f"dropdown {label!r}: {option!r} not chosen within {timeout_s:g} s")
        if not item.count():  # the list is closed
            box.click(no_wait_after=True)
            item.wait_for(state="attached")
        item.dispatch_event("click")
        page.wait_for_timeout(300)


def dismiss_notifications(page: Any) -> None:
    """Close the toasts (viser warns about software WebGL in a GPU-less browser) before a screenshot."""
    for button in page.locator(".mantine-Notification-root button").all():
        button.click()


class DemoTestbed:
    """`hil demo` (the whole embedded testbed) on a private bus for a browser to look at; its output is kept
    (and drained, so the pipes never fill)."""

    def __init__(self, endpoint: str, recordings: Path, duration_s: float = 600.0, extra: tuple[str, ...] = ()) -> None:
        self.port = free_loopback_port()
        argv = [sys.executable, "-m", "bridge.cli", "demo", "--rendezvous", endpoint, "--port", str(self.port),
                "--recordings", str(recordings), "--duration", str(duration_s), *extra]
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        self.lines: list[str] = []
        for stream in (self.proc.stdout, self.proc.stderr):
            threading.Thread(target=self._drain, args=(stream,), daemon=True).start()

    def _drain(self, stream: Any) -> None:
        for line in stream:
            self.lines.append(line)

    def _fail(self, what: str) -> AssertionError:
        return AssertionError(f"{what}; hil demo said:\n" + "".join(self.lines[-40:]))

    def wait_up(self, timeout: float = 60.0) -> None:
        """Until the launcher says the testbed is up (it owns the rendezvous: join the bus only after that)."""
        end = time.monotonic() + timeout
        while not any(" up in " in line for line in self.lines):
            if self.proc.poll() is not None or time.monotonic() > end:
                raise self._fail("the testbed did not come up")
            time.sleep(0.1)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def open(self, page: Any, query: str = "", timeout: float = 90.0) -> None:
        """Load the dashboard in `page` once its node serves (it starts a little after the launcher prints)."""
        end = time.monotonic() + timeout
        while True:
            try:
                page.goto(self.url + (f"/?{query}" if query else ""))
                break
            except Exception:  # playwright.sync_api.Error: not serving yet
                if time.monotonic() > end or self.proc.poll() is not None:
                    raise self._fail("the dashboard is not serving") from None
                page.wait_for_timeout(500)
        page.wait_for_selector(".u-wrap canvas", timeout=max(0.0, end - time.monotonic()) * 1000 + 30_000)

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=40)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
