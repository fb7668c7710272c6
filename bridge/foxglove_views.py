"""Foxglove's well-known schemas (JSON encoding) for the parts of a session Foxglove can draw: the truth and the
estimated attitude as frame transforms (a 3D view of both bodies), camera frames as images, events as a log.

The recorder (sessions/writer.py) writes these as extra channels beside the testbed's own (`foxglove/...` topics),
so the tsat channels stay exactly what was on the bus, and `hil foxglove` (dashboard/foxglove_live.py) serves the
same views live: pure conversions of bus messages, here in the base so that both layers above use one copy.
Schemas follow foxglove-sdk's schemas/jsonschema (only the fields used here).
"""

from __future__ import annotations

import base64
from typing import Any

from bridge import messages as m

_TIME = {"type": "object", "title": "time", "properties": {
    "sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}


def _obj(title: str, required: tuple[str, ...], **props: Any) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": props, "required": list(required)}


def _numbers(title: str, names: str) -> dict[str, Any]:
    return _obj(title, tuple(names), **{n: {"type": "number"} for n in names})


SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.FrameTransform": _obj(
        "foxglove.FrameTransform", ("timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"),
        timestamp=_TIME, parent_frame_id={"type": "string"}, child_frame_id={"type": "string"},
        translation=_numbers("foxglove.Vector3", "xyz"), rotation=_numbers("foxglove.Quaternion", "xyzw")),
    "foxglove.CompressedImage": _obj(
        "foxglove.CompressedImage", ("timestamp", "frame_id", "data", "format"),
        timestamp=_TIME, frame_id={"type": "string"},
        data={"type": "string", "contentEncoding": "base64"}, format={"type": "string"}),
    "foxglove.Log": _obj(
        "foxglove.Log", ("timestamp", "level", "message", "name", "file", "line"),
        timestamp=_TIME, level={"type": "integer", "minimum": 0, "maximum": 5}, message={"type": "string"},
        name={"type": "string"}, file={"type": "string"}, line={"type": "integer", "minimum": 0}),
}

LAB_FRAME = "lab"
LOG_LEVEL = {"debug": 1, "info": 2, "warning": 3, "error": 4, "critical": 5}


def stamp(t: float) -> dict[str, int]:
    """A Foxglove time from testbed seconds (negative times clamp to 0: the schema's time is unsigned)."""
    ns = max(0, round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def attitude_transform(t: float, q: m.Quat, child: str) -> dict[str, Any]:
    """The body's pose in the lab. The testbed's q maps lab vectors into SBF (scalar last); the same four numbers,
    read as a Hamilton rotation, turn the lab axes onto the body axes, which is the child frame's orientation in the
    parent that Foxglove expects (a +10 deg turn about Z is q = (0, 0, sin 5deg, cos 5deg) in both)."""
    return {"timestamp": stamp(t), "parent_frame_id": LAB_FRAME, "child_frame_id": child,
            "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
            "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}}


def derived(msg: m.Msg) -> tuple[str, str, dict[str, Any]] | None:
    """The Foxglove view of one bus message, if it has one: (topic suffix, schema name, JSON object)."""
    if isinstance(msg, m.TruthAttitude):
        return "foxglove/tf/truth", "foxglove.FrameTransform", attitude_transform(msg.t, msg.q, "sbf_truth")
    if isinstance(msg, m.EmAttitude):
        return "foxglove/tf/estimate", "foxglove.FrameTransform", attitude_transform(msg.t, msg.q_est, "sbf_estimate")
    if isinstance(msg, m.CameraFrame) and msg.encoding in ("jpeg", "png"):
        name = "vision" if msg.annotated else "camera"
        return f"foxglove/image/{name}", "foxglove.CompressedImage", {
            "timestamp": stamp(msg.t), "frame_id": "camera", "format": msg.encoding,
            "data": base64.b64encode(msg.data).decode("ascii")}
    if isinstance(msg, m.SessionEvent):
        return "foxglove/log", "foxglove.Log", {
            "timestamp": stamp(msg.t), "level": LOG_LEVEL.get(msg.severity, 0), "name": msg.node,
            "message": f"[{msg.kind}] {msg.text}", "file": "", "line": 0}
    return None


def view_on(key: str, msg: m.Msg) -> tuple[str, str, dict[str, Any]] | None:
    """The Foxglove view of `msg` as it arrived on `key`: (topic beside the rig's own keys,
    `tsat/<rig>/foxglove/...`, schema name, JSON object), or None. One 3D truth: the selected one on
    `truth/attitude`, not also each origin's own (`sim/`, `hw/`). The recorder and `hil foxglove` both use this."""
    parts = key.split("/")
    if isinstance(msg, m.TruthAttitude) and len(parts) > 2 and parts[2] in ("sim", "hw"):
        return None
    view = derived(msg)
    if view is None:
        return None
    suffix, schema_name, obj = view
    return "/".join(parts[:2] + [suffix]), schema_name, obj
