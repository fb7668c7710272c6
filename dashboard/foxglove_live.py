"""`hil foxglove`: the live bus in the Foxglove (or Lichtblick) app, over the Foxglove WebSocket protocol.

The server is the Foxglove SDK's own (`foxglove-sdk`); this node only feeds it. Every testbed key becomes a channel
of the same name (`tsat/<rig>/truth/attitude`, ...) with its message's JSON Schema from `bridge/messages.py`, and
the payload as it was on the bus (re-encoded after validation: what reaches the app decoded here first). Beside
them, the Foxglove views the recorder also writes (`bridge/foxglove_views.py`: frame transforms of truth and estimate,
the camera as compressed images, events as a log), so one layout (`dashboard/foxglove-layout.json`) serves the live
bus and a recording alike; and one live-only view, `tsat/<rig>/foxglove/error`: the attitude- and rate-
determination errors computed exactly as the dashboard computes them (`dashboard/telemetry.py`).

A channel costs nothing until an app subscribes to it (the views are built only for subscribed channels). The
server advertises no client capabilities: an app can watch, not publish or call anything. It binds 127.0.0.1 unless
told otherwise.
"""

from __future__ import annotations

import threading
from typing import Any

import foxglove
from foxglove.websocket import ChannelView, Client

from bridge import foxglove_views as views
from bridge import messages as m
from bridge.node import Node
from dashboard.telemetry import Telemetry

ERROR_SCHEMA: dict[str, Any] = {
    "title": "tsat.EstimateError", "type": "object",
    "description": "The FSW estimate against the truth at the estimate's testbed time (as on the dashboard).",
    "required": ["t", "attitude_deg", "rate_deg_s"],
    "properties": {"t": {"type": "number"}, "attitude_deg": {"type": "number"}, "rate_deg_s": {"type": "number"}}}


def log_time(t: float) -> int:
    """Testbed seconds as the SDK's log time (ns; the protocol's time is unsigned)."""
    return max(0, round(t * 1e9))


class FoxgloveLive:
    """The bus of one rig, served to Foxglove clients by the SDK's WebSocket server."""

    def __init__(self, node: Node, host: str = "127.0.0.1", port: int = 8765) -> None:
        self.node = node
        self.context = foxglove.Context()
        self._channels: dict[tuple[str, str], foxglove.Channel] = {}
        self._views: dict[str, foxglove.Channel] = {}  # bus key -> its view's channel, once known
        self._lock = threading.Lock()
        self._errors = Telemetry(history_s=10.0)
        self.server = foxglove.start_server(name=f"tsat {node.keys.rig}", host=host, port=port,
                                            context=self.context, server_listener=_Listener(node))
        node.subscribe(node.keys.all, self.on_message)

    @property
    def port(self) -> int:
        return self.server.port

    def _channel(self, topic: str, schema: str, make: Any) -> foxglove.Channel:
        ch = self._channels.get((topic, schema))
        if ch is None:
            with self._lock:
                ch = self._channels.get((topic, schema))
                if ch is None:
                    ch = self._channels[(topic, schema)] = foxglove.Channel(topic, schema=make(),
                                                                           context=self.context)
        return ch

    def on_message(self, msg: m.Msg, key: str) -> None:
        """One decoded bus message (the bridge Node has counted and reported anything undecodable)."""
        ch = self._channel(key, m.type_name(type(msg)), lambda: m.json_schema(type(msg)))
        if ch.has_sinks():
            ch.log(m.encode(msg), log_time=log_time(msg.t))
        known = self._views.get(key)
        if known is None or known.has_sinks():  # (a camera frame's view base64-encodes it: only when watched)
            view = views.view_on(key, msg)
            if view is not None:
                topic, schema_name, obj = view
                vch = self._views[key] = self._channel(topic, schema_name, lambda: views.SCHEMAS[schema_name])
                if vch.has_sinks():
                    vch.log(obj, log_time=log_time(msg.t))
        if isinstance(msg, m.TruthAttitude) and key == self.node.keys.truth():
            self._errors.on_truth(msg)
        elif isinstance(msg, m.EmAttitude):
            self._estimate_error(msg, key)

    def _estimate_error(self, msg: m.EmAttitude, key: str) -> None:
        """The dashboard's error computation; published when the estimate meets a known truth."""
        with self._errors.lock:
            has_truth = len(self._errors.truth) > 0
        self._errors.on_em_attitude(msg)
        latest = self._errors.estimate.latest()
        if not has_truth or latest is None:
            return
        _, (_angle, _rate, att_err, rate_err, _cov) = latest
        topic = "/".join(key.split("/")[:2] + ["foxglove", "error"])
        ch = self._channel(topic, ERROR_SCHEMA["title"], lambda: ERROR_SCHEMA)
        if ch.has_sinks():
            ch.log({"t": msg.t, "attitude_deg": float(att_err), "rate_deg_s": float(rate_err)},
                   log_time=log_time(msg.t))

    def close(self) -> None:
        self.server.stop()


class _Listener:
    """Counts what the apps subscribe to, in the node's heartbeat (shown on the dashboard's Status tab)."""

    def __init__(self, node: Node) -> None:
        self.node = node

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.node.count("foxglove_subscriptions")

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self.node.count("foxglove_subscriptions", -1)
