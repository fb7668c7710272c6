"""Offline use of the encoder: track footage to CSV, and calibrate from a still or a slow spin."""

from __future__ import annotations

import csv
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from vision.calibration import Calibration
from vision.sources import FrameSource
from vision.tracker import Measurement, Tracker

CSV_COLUMNS = ("frame_index", "t_seconds", "angle_deg", "quality", "dots")


@dataclass
class TrackSummary:
    frames: int = 0
    tracked: int = 0
    lost_reasons: Counter = field(default_factory=Counter)

    def add(self, m: Measurement) -> None:
        self.frames += 1
        if m.lost:
            self.lost_reasons[m.reason] += 1
        else:
            self.tracked += 1

    def __str__(self) -> str:
        lines = [f"{self.frames} frames, {self.tracked} with an angle, {self.frames - self.tracked} lost"]
        lines += [f"  lost {n}x: {reason}" for reason, n in self.lost_reasons.most_common()]
        return "\n".join(lines)


def csv_row(m: Measurement) -> tuple[object, ...]:
    """One CSV row; the angle is empty when lost (never a stale value)."""
    angle = "" if m.angle_deg is None else f"{m.angle_deg:.5f}"
    return (m.frame_index, f"{m.t:.6f}", angle, f"{m.quality:.4f}", len(m.dots))


def track_to_csv(source: FrameSource, out: str | Path, calibration: Calibration | None = None) -> TrackSummary:
    """Write one row per frame: counter-clockwise camera angle as seen looking up."""
    tracker = Tracker(calibration)
    summary = TrackSummary()
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for frame in source:
            m = tracker.update(frame)
            summary.add(m)
            w.writerow(csv_row(m))
    return summary


def calibrate(source: FrameSource, max_frames: int = 900, sbf_sign: int = -1,
              sbf_zero_deg: float = 0.0) -> tuple[Calibration, TrackSummary]:
    """Self-calibrate over the footage: pattern (from the full-plate frames), dot size and hues,
    and the rotation centre if the plate turned enough.  Raises ValueError if no plate was seen."""
    tracker = Tracker()
    summary = TrackSummary()
    for frame in source:
        summary.add(tracker.update(frame))
        if summary.frames >= max_frames:
            break
    notes = {"source": getattr(source, "name", "?"),
             "centre_from": "rotation seen" if tracker.centre_px else "none: the plate did not turn enough"}
    cal = tracker.export_calibration(notes)
    if cal is None:
        raise ValueError(f"no standard plate found in {summary.frames} frames of {notes['source']}\n{summary}")
    return cal.with_sbf(sbf_sign, sbf_zero_deg), summary
