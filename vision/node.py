"""The encoder on the bus: frames in, `VisionAngle` at the camera rate and throttled annotated JPEGs out.

Frames come from any `FrameSource`; from the bus (`camera/frame`, e.g. the rig's synthetic camera) they are
queued by the subscriber and processed in order; each message carries its frame's capture time.  In real time
the queue is short and drops the oldest frame (counted as `frames_dropped`): a late angle is worth less than a
current one.  In fast mode nothing is dropped and each frame is processed inside its subscription's handler
(`track_bus_in_lockstep`): a frame then counts as handled only once its angle is published, so the clock master,
which waits until every node has handled what was sent before it lets the EM or a procedure run, cannot run past
a frame the encoder has not answered (bridge/clock.py), however slow this machine is.

The published angle is the EM's rotation about SBF-Z (`Calibration.sbf_angle_deg`, sign -1 by default: the
camera looks up); the camera's own counter-clockwise angle is in `camera_angle_deg`.
"""

from __future__ import annotations

import logging
import threading

import cv2
import numpy as np

from bridge import messages as m
from bridge.node import Node
from vision.calibration import Calibration
from vision.draw import annotate
from vision.sources import Frame, FrameSource, QueueSource
from vision.tracker import Measurement, Tracker

log = logging.getLogger(__name__)

# Annotated JPEGs a second of testbed time on vision/frame.  In real time that is what the dashboard shows live; in
# fast mode a testbed second passes in a fraction of one, nobody follows 5 pictures of it, and each costs an
# encode: 1 Hz of testbed time is already several a wall second at the fast-mode pace (and deterministic).
JPEG_HZ_REALTIME = 5.0
JPEG_HZ_FAST = 1.0


def frame_from_message(msg: m.CameraFrame) -> Frame:
    """Decode a bus camera frame; a bad one becomes a Frame with `error`, never an exception."""
    t, i = msg.t, msg.frame_index
    if msg.encoding == "raw-bgr8":
        expected = msg.width * msg.height * 3
        if len(msg.data) != expected or expected == 0:
            return Frame(i, t, None, f"raw frame of {len(msg.data)} bytes, expected {msg.width}x{msg.height}x3")
        return Frame(i, t, np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3))
    if msg.encoding in ("jpeg", "png"):
        image = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            return Frame(i, t, None, f"undecodable {msg.encoding} frame ({len(msg.data)} bytes)")
        return Frame(i, t, image)
    return Frame(i, t, None, f"unknown frame encoding {msg.encoding!r}")


def bus_source(node: Node) -> QueueSource:
    """Camera frames from the bus as a FrameSource (real time); `read()` gives None after 0.5 s of silence."""
    source = QueueSource("bus camera/frame", maxsize=4, timeout=0.5,
                         on_drop=lambda: node.count("frames_dropped"))
    node.subscribe(node.keys.camera_frame, lambda msg, _k: source.put(frame_from_message(msg)), m.CameraFrame)
    return source




class EncoderNode:
    """One tracker publishing on one node."""

    def __init__(self, node: Node, calibration: Calibration | None = None, jpeg_hz: float = JPEG_HZ_REALTIME,
                 jpeg_quality: int = 80) -> None:
        self.node, self.calibration = node, calibration or Calibration({}, {})
        self.tracker = Tracker(calibration)
        self._jpeg_period = 1.0 / jpeg_hz if jpeg_hz > 0 else float("inf")
        self._jpeg_quality = jpeg_quality
        self._last_jpeg_t = float("-inf")
        self._lost_reason: str | None = "starting"
        if calibration is None:
            node.event("info", "vision_learning", "no calibration file: learning the plate from the first frames "
                       "(hil vision calibrate writes one)")

    def process(self, frame: Frame) -> m.VisionAngle:
        """Track one frame and publish its angle (and a JPEG when one is due)."""
        meas = self.tracker.update(frame)
        cal = self.calibration
        msg = m.VisionAngle(
            t=frame.t, source="vision", frame_index=frame.index,
            angle_deg=None if meas.lost else cal.sbf_angle_deg(meas.angle_deg),
            rate_deg_s=None if meas.rate_deg_s is None else cal.sbf_sign * meas.rate_deg_s,
            quality=meas.quality, dots=len(meas.dots), residual_px=None if meas.lost else meas.residual_px,
            lost=meas.lost, reason=meas.reason or "", camera_angle_deg=meas.angle_deg,
        )
        self.node.publish(self.node.keys.vision_angle, msg)
        self.node.count("frames")
        if meas.note:
            self.node.event("info", "vision_note", f"camera encoder: {meas.note}", frame_index=meas.frame_index)
        self._report_transition(meas)
        if frame.image is not None and frame.t - self._last_jpeg_t >= self._jpeg_period:
            self._publish_jpeg(frame, meas, msg.angle_deg)
        return msg

    def _report_transition(self, meas: Measurement) -> None:
        if meas.lost:
            self.node.count("frames_lost")
            if self._lost_reason is None:
                self.node.event("warning", "vision_lost", f"camera encoder lost the plate: {meas.reason}",
                                frame_index=meas.frame_index)
            self._lost_reason = meas.reason
        elif self._lost_reason is not None:
            self.node.event("info", "vision_tracking", f"camera encoder tracking ({len(meas.dots)} dots) after: "
                            f"{self._lost_reason}", frame_index=meas.frame_index)
            self._lost_reason = None

    def _publish_jpeg(self, frame: Frame, meas: Measurement, sbf_angle_deg: float | None) -> None:
        hues = {c.name: c.hue_deg for c in self.tracker.detector.colours}
        ok, buf = cv2.imencode(".jpg", annotate(frame.image, meas, self.tracker.centre_px, sbf_angle_deg, hues),
                               [cv2.IMWRITE_JPEG_QUALITY, self._jpeg_quality])
        if not ok:
            self.node.count("jpeg_errors")
            return
        h, w = frame.image.shape[:2]
        self.node.publish(self.node.keys.vision_frame, m.CameraFrame(
            t=frame.t, source="vision", frame_index=frame.index, width=w, height=h, encoding="jpeg",
            data=buf.tobytes(), annotated=True))
        self._last_jpeg_t = frame.t

    def process_safely(self, frame: Frame) -> None:
        """`process`, with a failing frame counted and reported, never fatal (the truth sensor carries on)."""
        try:
            self.process(frame)
        except Exception as exc:
            self.node.count("frame_errors")
            log.exception("vision: frame %s failed", frame.index)
            self.node.event("error", "vision_frame_error", f"frame {frame.index} failed: {exc}")

    def run(self, source: FrameSource, stop: threading.Event) -> int:
        """Process until the source ends or `stop` is set."""
        while not stop.is_set():
            frame = source.read()
            if frame is None:
                if not isinstance(source, QueueSource):
                    return 0
                continue  # a quiet bus is not the end; read() timed out
            self.process_safely(frame)
        return 0

    def track_bus_in_lockstep(self) -> None:
        """Fast mode: process each bus frame in its subscription's handler (see the module docstring)."""
        self.node.subscribe(self.node.keys.camera_frame,
                            lambda msg, _k: self.process_safely(frame_from_message(msg)), m.CameraFrame)
