"""The dashboard node: a viser web app that shows the testbed live and sends the operator's commands.

Bus callbacks only append to Telemetry/Status; one refresh thread pushes the scene, the plots, the camera frame and
the status board to the pages at `update_hz`. What every page shares (status, camera) is built once on the
server; what a page chooses for itself (the plot window, its 3D view and its rate, the controls it is typing into) is
built per client.

Testbed time: the plots end at the latest `t` seen on the bus, so they follow a fast-mode run exactly as a
real-time one; operator commands are stamped from the node's clock like every node's (`--fast`: the published sim
clock; real time: Unix time).
"""

from __future__ import annotations

import dataclasses
import getpass
import logging
import threading
import time

import cv2
import numpy as np
import viser

from bridge import messages as m
from bridge.clock import clock_factory
from bridge.deployment import Deployment
from bridge.hazards import Hazards
from bridge.node import Node
from dashboard.access import Access, Commander
from dashboard.config import DashboardConfig
from dashboard.controls import Controls
from dashboard.glance import Glance
from dashboard.limits import LimitBoard
from dashboard.plots import headings, plot_specs, scales, uplot_options, window_data
from dashboard.scene import RigScene
from dashboard.status import Status, block, esc
from dashboard.telemetry import Telemetry

log = logging.getLogger(__name__)
CAMERA_MIN_INTERVAL_S = 0.2   # the camera pane refreshes at up to 5 Hz: enough to see the dots, cheap to send
STATUS_INTERVAL_S = 1.0       # the status board re-renders this often (node ages and counters) ...
STATUS_MIN_INTERVAL_S = 0.25  # ... and on a change of procedure, sources or events, but not more often than this


VIEW_RATES = {"live": None, "1 Hz": 1.0, "paused": 0.0}  # the 3D view's choices (None: the configured scene rate)


class _Page:
    """What one connected client has of its own: its plot window, rate and plots, its 3D view and its controls.

    The 3D view and the plot rate are per page so that a page on a weak machine can slow them down for itself:
    without a GPU (software WebGL) a live 3D view costs a page about a core, and a page that cannot draw what it is
    sent queues it up and stops answering its own clicks (README, Benchmark)."""

    def __init__(self, dash: "Dashboard", client: viser.ClientHandle) -> None:
        self.client = client
        cfg = dash.cfg
        self.scene = RigScene(client.scene, cfg)
        labels = {f"{w:g} s": w for w in cfg.windows_s}
        with dash.plots_tab:
            self.view = client.gui.add_dropdown("3D view", tuple(VIEW_RATES), initial_value="live",
                                                hint="live, once a second, or paused: a page without a GPU keeps "
                                                     "its plots smooth with the 3D view slowed or paused")

            def set_view(_e: viser.GuiEvent) -> None:
                rate = VIEW_RATES[self.view.value]
                self.scene.hz = cfg.scene_hz if rate is None else rate

            self.view.on_update(set_view)
            rates = {f"{hz:g} Hz": 1.0 / hz for hz in dict.fromkeys((cfg.update_hz, min(5.0, cfg.update_hz), 1.0))}
            self.rate = client.gui.add_dropdown("Plot rate", tuple(rates), initial_value=f"{cfg.update_hz:g} Hz",
                                                hint="how often this page's plots are redrawn")
            self._slack = 0.5 / cfg.update_hz  # a refresh a little early still counts, so 5 Hz is not every 4th
            self._plot_period, self._plots_due = 1.0 / cfg.update_hz, 0.0

            def set_rate(_e: viser.GuiEvent) -> None:
                self._plot_period = rates[self.rate.value]

            self.rate.on_update(set_rate)
            self.window = client.gui.add_dropdown("Time window", tuple(labels),
                                                  initial_value=f"{cfg.default_window_s:g} s")
            self.window_s = cfg.default_window_s

            def set_window(_e: viser.GuiEvent) -> None:
                self.window_s = labels[self.window.value]
                for handle, spec in zip(self.plots, dash.specs):
                    handle.scales = scales(spec, self.window_s)

            self.window.on_update(set_window)
            self._sent: list[tuple[np.ndarray, ...] | None] = [None] * len(dash.specs)
            self.plots = [client.gui.add_uplot(tuple(np.zeros(2) for _ in range(len(spec.series) + 1)),
                                               **uplot_options(spec, self.window_s)) for spec in dash.specs]
        with dash.controls_tab:
            self.controls = Controls(client, dash.commander, cfg,
                                     getpass.getuser() if not dash.access.required else "")

    def show(self, data: list[tuple[np.ndarray, ...]] | None, titles: list[str], now: float) -> None:
        for handle, title in zip(self.plots, titles):
            if handle.title != title:
                handle.title = title
        if data is None or now < self._plots_due:
            return
        self._plots_due = now + self._plot_period - self._slack
        for i, (handle, d) in enumerate(zip(self.plots, data)):
            last = self._sent[i]
            if last is not None and all(np.array_equal(a, b) for a, b in zip(last, d)):
                continue  # nothing new in this plot's window (say, no EM yet): it costs the page nothing
            handle.data = d
            self._sent[i] = d


class Dashboard:
    """The web app on one rig's bus. `url` says where to point a browser; `close()` stops it."""

    def __init__(self, cfg: DashboardConfig, deployment: Deployment | None = None, rig: str = "rig1",
                 host: str | None = None, port: int | None = None, token: str | None = None,
                 name: str = "dashboard", fast: bool = False) -> None:
        self.cfg = cfg
        self.host = host or cfg.host
        self.access = Access(self.host, token)
        self.telemetry = Telemetry(cfg.history_s)
        self.status = Status(cfg.event_lines)
        self.limit_board = LimitBoard()
        self.glance = Glance(self.status, cfg.att_tol_deg, cfg.rate_tol_deg_s)
        self.specs = plot_specs(cfg.em.n_thrusters)
        # Operator commands carry testbed time; an onlooker, the fast clock never waits for the dashboard.
        self.node = Node(name, deployment, rig, clock=clock_factory(fast, participant=False, ledger=False))
        self.clock = self.node.clock
        self.commander = Commander(self.node, self.access, self.now, Hazards.load(em=cfg.em))
        self._pages: dict[int, _Page] = {}
        self._pages_lock = threading.Lock()
        self._frame: m.CameraFrame | None = None
        self._frame_shown = -1
        self._camera_at = 0.0
        self._status_version = -1
        self._status_at = 0.0
        self._glance_at = 0.0
        self._glance_seen: tuple[int, float | None] = (-1, None)  # status version and estimate time last shown

        self.server = viser.ViserServer(host=self.host, port=cfg.port if port is None else port,
                                        label=f"TSat HIL · {rig}", verbose=False)
        # A share tunnel would publish the testbed on the internet through viser's relay: never.
        self.server.request_share_url = lambda *a, **k: None  # type: ignore[method-assign]
        self.server.gui.configure_theme(show_share_button=False, control_width="large", show_logo=False)
        self.server.initial_camera.position = (0.28, -0.32, 0.18)
        self.server.initial_camera.look_at = (0.0, 0.0, -0.02)
        self._build_shared_gui()
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self._subscribe()

        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._refresh_loop, name="dashboard-refresh", daemon=True)
        self._thread.start()

    # --- wiring -------------------------------------------------------------------------------------------------

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "::") else self.host
        return f"http://{host}:{self.port}"

    def now(self) -> float:
        return self.clock.now()

    def _subscribe(self) -> None:
        k, tm, st, sub = self.node.keys, self.telemetry, self.status, self.node.subscribe
        sub(k.truth(), tm.on_truth, m.TruthAttitude)
        sub(k.em_telemetry("attitude"), tm.on_em_attitude, m.EmAttitude)
        sub(k.em_telemetry("control"), tm.on_em_control, m.EmControl)
        sub(k.em_telemetry("sensors"), tm.on_em_sensors, m.EmSensors)
        sub(k.sun("*"), tm.on_sun, m.SunSensor)
        sub(k.gyro("*"), tm.on_gyro, m.Gyro)
        sub(k.thrusters, tm.on_thrusters, m.ThrusterState)
        sub(k.lamp, tm.on_lamp, m.Lamp)
        sub(k.vision_angle, tm.on_vision, m.VisionAngle)
        sub(k.vision_frame, self._on_frame, m.CameraFrame)
        sub(k.health("*"), st.on_health, m.NodeHealth)
        sub(k.health("*"), self.glance.on_health, m.NodeHealth)
        sub(k.chamber(), self.glance.on_chamber)  # any testbed message: see glance.py
        sub(k.pressure(), tm.on_pressure, m.ChamberPressure)
        sub(k.interlock, tm.on_interlock, m.Interlock)
        sub(k.routing("**"), st.on_source, m.SourceSelection)
        sub(k.session("procedure"), st.on_procedure, m.ProcedureStatus)
        sub(k.session("event"), st.on_event, m.SessionEvent)
        sub(k.session("event"), self.limit_board.on_event, m.SessionEvent)
        sub(k.ppu(), self.limit_board.on_ppu, m.PpuTelemetry)

    def _build_shared_gui(self) -> None:
        gui = self.server.gui
        plots = gui.add_panel()
        self.plots_tab = plots.add_tab("Plots", viser.Icon.CHART_LINE)
        plots.dock_left()
        plots.set_width(520)
        tabs = gui.add_tab_group()
        with tabs.add_tab("Glance", viser.Icon.GAUGE):  # the first tab: what the page opens on
            self.glance_html = gui.add_html(self.glance.html(None, 0.0, None))
        with tabs.add_tab("Status", viser.Icon.HEART_RATE_MONITOR):
            gui.add_html(block(RigScene.LEGEND))
            self.procedure_html = gui.add_html(self.status.procedure_html())
            self.sources_html = gui.add_html(self.status.sources_html())
            self.limits_html = gui.add_html(self.limit_board.html())
            self.nodes_html = gui.add_html(self.status.nodes_html())
            self.events_html = gui.add_html(self.status.events_html())
        with tabs.add_tab("Camera", viser.Icon.CAMERA):
            self.camera_html = gui.add_html(block("<b>Camera encoder:</b> no measurement yet"))
            self.camera_img = gui.add_image(np.full((120, 160, 3), 30, np.uint8), label="annotated camera frame",
                                            format="jpeg", jpeg_quality=85)
        self.controls_tab = tabs.add_tab("Controls", viser.Icon.ADJUSTMENTS)
        if self.access.required:
            with self.controls_tab:
                gui.add_markdown("Commands need the operator token (this dashboard listens beyond loopback).")

    def _on_connect(self, client: viser.ClientHandle) -> None:
        page = _Page(self, client)
        with self._pages_lock:
            self._pages[client.client_id] = page
        self.node.count("clients_connected")
        self._status_version = -1  # show the current source map to the new page too

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._pages_lock:
            self._pages.pop(client.client_id, None)
        self.access.forget(client.client_id)

    def _on_frame(self, msg: m.CameraFrame, _key: str) -> None:
        self._frame = msg

    # --- refresh ------------------------------------------------------------------------------------------------

    def _refresh_loop(self) -> None:
        period = 1.0 / self.cfg.update_hz
        due = time.monotonic()
        while not self._stop.wait(max(0.0, due - time.monotonic())):
            due += period
            if due < time.monotonic():  # fell behind: skip the missed refreshes rather than burst
                self.node.count("loop_overruns")
                due = time.monotonic() + period
            try:
                self.refresh()
            except Exception:  # one bad refresh must not stop the page
                self.node.count("refresh_errors")
                log.exception("dashboard refresh failed")

    def refresh(self) -> None:
        """Push the latest state to every page (called by the refresh thread; public for tests and benchmarks)."""
        with self._pages_lock:
            pages = list(self._pages.values())
        tm = self.telemetry
        with tm.lock:
            data = {w: window_data(tm, self.specs, w, self.cfg.max_points) for w in {p.window_s for p in pages}}
            titles = headings(tm, self.specs)
            scene = dataclasses.replace(tm.scene)
            vision = tm.vision_latest
        now = time.monotonic()
        for p in pages:
            try:
                p.show(data[p.window_s], titles, now)
                p.scene.update(scene, now)
            except RuntimeError:  # the page closed between the snapshot and now: viser removed its plots
                continue
        since = now - self._status_at
        if since > STATUS_INTERVAL_S or (self.status.version != self._status_version and since > STATUS_MIN_INTERVAL_S):
            self._status_version, self._status_at = self.status.version, now
            self.procedure_html.content = self.status.procedure_html()
            self.sources_html.content = self.status.sources_html()
            self.nodes_html.content = self.status.nodes_html()
            self.events_html.content = self.status.events_html()
            self.limits_html.content = self.limit_board.html()
            sources = dict(self.status.sources)
            for p in pages:
                p.controls.show_sources(sources)
        with tm.lock:
            estimate, truth_since = tm.estimate.latest(), tm.truth.first_t()
        seen = (self.status.version, estimate[0] if estimate else None)
        since = now - self._glance_at
        if since > STATUS_INTERVAL_S or (seen != self._glance_seen and since > STATUS_MIN_INTERVAL_S):
            self._glance_at, self._glance_seen = now, seen
            glance = self.glance.html(estimate, self.now(), truth_since)
            if glance != self.glance_html.content:  # unchanged: nothing sent to the pages
                self.glance_html.content = glance
        if vision is not None and now - self._camera_at > CAMERA_MIN_INTERVAL_S:
            self._show_camera(vision)
            self._camera_at = now
        self.node.count("refreshes")

    def _show_camera(self, v: m.VisionAngle) -> None:
        if v.lost or v.angle_deg is None:
            text = (f"<b>Camera encoder: LOST</b> ({esc(v.reason or 'no angle')}) · dots {v.dots} · "
                    f"quality {v.quality:.2f}")
        else:
            res = f" · residual {v.residual_px:.2f} px" if v.residual_px is not None else ""
            text = (f"<b>Camera encoder:</b> {v.angle_deg:.2f}° · {v.rate_deg_s or 0.0:.2f} °/s · "
                    f"quality <b>{v.quality:.2f}</b> · dots {v.dots}{res}")
        self.camera_html.content = block(text)
        frame = self._frame
        if frame is None or frame.frame_index == self._frame_shown:
            return
        image = decode_frame(frame)
        if image is None:
            self.node.count("camera_frames_undecodable")
            return
        self.camera_img.image = image
        self._frame_shown = frame.frame_index

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.server.stop()
        self.clock.stop()
        self.node.close()

    def __enter__(self) -> "Dashboard":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def decode_frame(frame: m.CameraFrame) -> np.ndarray | None:
    """RGB pixels of a camera frame (jpeg, png or raw-bgr8), or None if it does not decode."""
    if frame.encoding == "raw-bgr8":
        if len(frame.data) != frame.width * frame.height * 3:
            return None
        bgr = np.frombuffer(frame.data, np.uint8).reshape(frame.height, frame.width, 3)
    else:
        bgr = cv2.imdecode(np.frombuffer(frame.data, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            return None
    return np.ascontiguousarray(bgr[..., ::-1])


__all__ = ["Dashboard", "decode_frame"]
