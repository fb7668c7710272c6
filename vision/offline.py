"""Offline use of the encoder: track footage to CSV, and calibrate a plate from a clip of it turning (or a still).

Without a calibration file `track` first learns the plate from the clip's first frames (as the node does live),
then tracks the clip from its first frame with what it learnt: a recording loses no frames to learning.
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field, replace
from itertools import chain
from pathlib import Path

import numpy as np

from vision.calibration import Calibration
from vision.draw import annotate
from vision.sources import Frame, FrameSource
from vision.tracker import Measurement, Tracker

CSV_COLUMNS = ("frame_index", "t_seconds", "angle_deg", "quality", "dots")
LEARN_FRAMES = 150  # frames kept in memory while learning (5 s at 30 fps, 140 MB at 640x480)
MIN_TURN_DEG = 3.0  # turn needed to tell the direction (and so the SBF sign) from a clip


@dataclass
class TrackSummary:
    frames: int = 0
    tracked: int = 0
    lost_reasons: Counter = field(default_factory=Counter)
    notes: list[str] = field(default_factory=list)

    def add(self, m: Measurement) -> None:
        self.frames += 1
        if m.lost:
            self.lost_reasons[m.reason] += 1
        else:
            self.tracked += 1

    def __str__(self) -> str:
        lines = list(self.notes)
        lines += [f"{self.frames} frames, {self.tracked} with an angle, {self.frames - self.tracked} lost"]
        lines += [f"  lost {n}x: {reason}" for reason, n in self.lost_reasons.most_common(8)]
        return "\n".join(lines)


def csv_row(m: Measurement) -> tuple[object, ...]:
    """One CSV row; the angle is empty when lost (never a stale value)."""
    angle = "" if m.angle_deg is None else f"{m.angle_deg:.5f}"
    return (m.frame_index, f"{m.t:.6f}", angle, f"{m.quality:.4f}", len(m.dots))


def learn(frames: Iterable[Frame], max_frames: int = LEARN_FRAMES) -> tuple[Calibration | None, list[Frame], str]:
    """Learn the plate from the first frames: (what was learnt or None, the frames read, how it went)."""
    tracker = Tracker()
    seen: list[Frame] = []
    last = None
    for frame in frames:
        seen.append(frame)
        last = tracker.update(frame)
        if tracker.settled or len(seen) >= max_frames:
            break
    if not tracker.settled:
        why = last.reason if last is not None and last.lost else "the pattern did not settle"
        return None, seen, f"no plate learnt in the first {len(seen)} frames: {why}"
    return tracker.export_calibration(), seen, f"learnt the plate from the first {len(seen)} frames: " \
                                                f"{tracker.describe()}"


def track(source: FrameSource, calibration: Calibration | None = None) -> Iterator[Measurement]:
    """Every frame's measurement.  Without a calibration the plate is learnt first (see module doc); `notes`
    of the first measurement say what was learnt."""
    frames: Iterable[Frame] = source
    note = None
    if calibration is None:
        calibration, seen, note = learn(iter(source))
        frames = chain(seen, source)
        note = "no calibration file: " + note
    tracker = Tracker(calibration)
    for k, frame in enumerate(frames):
        m = tracker.update(frame)
        if k == 0 and note:
            m = replace(m, note="; ".join(filter(None, [note, m.note])))
        yield m


def track_to_csv(source: FrameSource, out: str | Path, calibration: Calibration | None = None) -> TrackSummary:
    """Write one row per frame: counter-clockwise camera angle as seen looking up."""
    summary = TrackSummary()
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for m in track(source, calibration):
            if m.note:
                summary.notes.append(m.note)
            summary.add(m)
            w.writerow(csv_row(m))
    return summary


@dataclass
class CalibrationResult:
    calibration: Calibration
    summary: TrackSummary
    picture: np.ndarray  # a frame with the fitted pattern drawn: for the operator to check
    turn_deg: float  # camera angle turned over the clip (counter-clockwise positive)


def calibrate(source: FrameSource, max_frames: int = 900, sbf_sign: int = -1, sbf_zero_deg: float = 0.0,
              turn: str | None = None) -> CalibrationResult:
    """Learn the plate over the footage: its colours, each dot's place, size and hue statistics, and the rotation
    centre if the plate turned enough (20 deg).  `turn` ("+z" or "-z"), the way the EM turned about SBF-Z
    during the clip, sets the image-to-SBF sign from the turn seen.  Raises ValueError with the reason if no
    plate was learnt or the turn cannot be told."""
    tracker = Tracker()
    summary = TrackSummary()
    first = last = best = frame = None
    for frame in source:
        m = tracker.update(frame)
        summary.add(m)
        if m.note:
            summary.notes.append(m.note)
        if not m.lost:
            first = first or m
            last = m
            if best is None or len(m.dots) >= len(best[1].dots):  # the latest full view: the centre is known
                best = (frame, m, tracker.pattern_pixels())
        if summary.frames >= max_frames:
            break
    name = getattr(source, "name", "?")
    if best is None and tracker.conclude_learning() and frame is not None:  # a still: learnt at rest at the end
        still = Tracker(tracker.export_calibration())
        m = still.update(frame)
        if not m.lost:
            first = last = m
            best = (frame, m, still.pattern_pixels())
    cal = tracker.export_calibration()
    if cal is None or best is None:
        raise ValueError(f"no plate learnt from {summary.frames} frames of {name}\n{summary}")
    turned = last.angle_deg - first.angle_deg
    if turn is not None:
        if abs(turned) < MIN_TURN_DEG:
            raise ValueError(f"{name}: the plate turned {turned:+.1f} deg, too little to tell the direction of turn "
                             f"(need {MIN_TURN_DEG:g}); record it turning, or give --sbf-sign instead of --turn")
        sbf_sign = int(math.copysign(1, turned)) * (1 if turn == "+z" else -1)
    learnt = tracker.learnt
    notes = {
        "source": name,
        "learnt": "the standard plate (hint)" if learnt is None else
        f"{learnt.how}, from {learnt.frames} frames ({learnt.turn_deg:+.1f} deg)",
        "centre_from": "rotation seen" if cal.centre_px else "none: the plate did not turn enough (20 deg)",
        "sbf_sign_from": f"turn {turn} seen as {turned:+.1f} deg" if turn else "given",
    }
    cal = replace(cal, notes=notes).with_sbf(sbf_sign, sbf_zero_deg)
    frame, m, pattern = best
    hues = cal.hues
    centre = cal.centre_px
    lines = (f"{len(cal.dots)} dots: {', '.join(cal.dots)}; rotation centre "
             + (f"({centre[0]:.1f}, {centre[1]:.1f})" if centre else "not found"),
             f"SBF-Z = {sbf_sign:+d} x camera + {sbf_zero_deg:g} deg; {notes['learnt']}")
    picture = annotate(frame.image, m, centre, None, hues, pattern, tracker.dot_radius_px, lines)
    return CalibrationResult(cal, summary, picture, turned)
