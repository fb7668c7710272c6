"""The angle encoder: dots -> rigid fit -> multi-turn angle, rate, quality, or `lost` and why.

Per frame:
1. Frame checks: unreadable, wrong size, black, overexposed, frozen (bit-identical to the previous frame: a live
   sensor's noise never repeats, so a repeat means a stuck pipeline), and time: a step back or a gap in frame
   time restarts the turn count (it is never guessed across).
2. Dots: searched in small windows around where the last fit and rate put them; a full-frame search when that
   finds fewer than two (start, after a dropout), matched to the pattern by geometry (`_match_layout`): a layout
   that fits nowhere, or fits two places, is `lost`, not guessed.
3. Trust: a dot must be round, of its learnt area, unclipped, alone in its colour, clear of clipped highlights,
   and agree with the others in the rigid fit (residual gate); the worst offender is dropped while three or more
   remain.
4. Fit: weighted least-squares rotation + translation of the pattern onto the trusted dots; the rotation
   centre, once known, is one more (softer) point.  Any two dots fix the angle.
5. Angle unwrapped against the prediction (multi-turn), rate from a short regression.

Without a calibration the plate is learnt from the first frames (`vision.learn`); a plate that shows the standard
layout is taken at once, from its first frame (the hint), and refined over the next full-plate frames.  The
rotation centre is solved once the plate has turned enough (`vision.fit.rotation_centre`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from bridge.attitude import wrap
from vision.calibration import Calibration
from vision.detect import Blob, DetectorParams, DotDetector
from vision.fit import RigidFit, rigid_fit, rotation, rotation_centre
from vision.learn import LearnParams, LearntPlate, PlateLearner
from vision.plate import (STANDARD_DOTS, STANDARD_HUE_TOLERANCE_DEG, DotColour, hue_distance, hue_tolerance,
                          nominal_layout)
from vision.sources import Frame

STANDARD_HUES = {c.name: c.hue_deg for c in STANDARD_DOTS}


@dataclass(frozen=True)
class TrackerParams:
    residual_gate_px: float = 0.3  # a trusted dot agrees with the rigid fit to this
    pair_gate_px: float = 0.8  # two dots alone: their distance matches the pattern to this
    centre_weight: float = 0.5  # weight of the rotation centre relative to one dot
    black_level: float = 12.0  # mean DN below this: black frame
    white_level: float = 235.0  # mean DN above this: overexposed frame
    detect_frozen: bool = True  # off only for noiseless synthetic footage of a resting plate
    coast_frames: int = 4  # how many frames a prediction is trusted after the last fit
    rate_window_s: float = 0.2  # regression window for the rate
    time_jump_s: float = 0.25  # a gap in frame time beyond this (and 4 frame periods) restarts the turn count
    template_frames: int = 10  # full-plate frames averaged into a pattern taken from the standard-plate hint
    centre_span_deg: float = 20.0  # rotation seen before the self-calibrated centre is solved
    layout_tolerance: float = 0.06  # how far (fraction of size) a plate may differ from the standard
    hue_follow: float = 0.05  # per frame: how fast a dot's hue follows the lamp's colour drift
    layout_gate_px: float = 2.0  # full-frame search: a dot within this (+2 % of the reach) of where the pose puts it
    detector: DetectorParams = field(default_factory=DetectorParams)
    learn: LearnParams = field(default_factory=LearnParams)


@dataclass(frozen=True)
class Measurement:
    frame_index: int
    t: float
    angle_deg: float | None  # unwrapped camera angle, CCW seen from the camera; None when lost
    rate_deg_s: float | None
    quality: float  # 0 when lost; (dots used / dots in the pattern) / (1 + (rms residual / 0.1 px)^2)
    dots: tuple[str, ...]  # trusted dots used in the fit
    residual_px: float
    reason: str | None  # why it is lost, None when not
    positions: dict[str, tuple[float, float]] = field(default_factory=dict)  # (u, v) of the trusted dots
    rejected: dict[str, tuple[float, float]] = field(default_factory=dict)  # seen but not trusted
    note: str | None = None  # something the operator should hear once: the plate learnt, a time jump

    @property
    def lost(self) -> bool:
        return self.angle_deg is None


def _yup(u: float, v: float) -> tuple[float, float]:
    return (u, -v)


class Tracker:
    """Feed frames in time order with `update`; never raises on bad frames."""

    def __init__(self, calibration: Calibration | None = None, params: TrackerParams | None = None) -> None:
        self.p = params or TrackerParams()
        self.calibration = calibration
        self.detector = DotDetector((), self.p.detector)
        self.names: list[str] = []
        self._template: np.ndarray | None = None  # (n, 2) px, y up
        self._centre: np.ndarray | None = None  # y up; the template origin when set
        self._areas: np.ndarray | None = None  # (n,) px, or None: not checked
        self._size: tuple[int, int] | None = None
        self.learnt: LearntPlate | None = None
        self._learner = PlateLearner(self.p.learn)
        self._refining = False  # a pattern taken from the standard-plate hint, being averaged
        if calibration:
            self._set_colours(calibration.colours())
            self._template = np.array([calibration.dots[n] for n in self.names])
            areas = [calibration.areas.get(n) for n in self.names]
            self._areas = None if None in areas else np.array(areas, float)
            self._size = calibration.image_size
            if calibration.centre_px is not None:
                self._centre = np.array(_yup(*calibration.centre_px))
        self._learn_centre = self._centre is None
        self._last_rate = 0.0  # rad/s, the rate before a dropout: carries the turn count across it
        self._shapes: list[np.ndarray] = []
        self._poses: deque[tuple[float, np.ndarray]] = deque(maxlen=720)  # (angle, translation), 0.5 deg apart
        self._last: tuple[float, float, RigidFit, int] | None = None  # (t, unwrapped rad, fit, frame index)
        self._history: deque[tuple[float, float]] = deque()
        self._prev_probe: np.ndarray | None = None
        self._prev_t: float | None = None
        self._period: float | None = None
        self.counts: dict[str, int] = {}

    # --- public --------------------------------------------------------------------------
    @property
    def settled(self) -> bool:
        """The pattern is known and no longer being averaged."""
        return self._template is not None and not self._refining

    def update(self, frame: Frame) -> Measurement:
        note = self._check_time(frame)
        reason = self._check_frame(frame)
        if reason is not None:
            return self._lost(frame, reason, note=note)
        image = frame.image
        assert image is not None
        if self._template is None:
            candidates = self.detector.acquire(image)
            if not self._standard_start(candidates):
                learnt = self._learner.feed(candidates)
                if learnt is None:
                    return self._lost(frame, "learning the plate: " + self._learner.status,
                                      rejected={f"?{i}": b for i, b in enumerate(candidates)}, note=note)
                self._adopt(learnt)
            note = "; ".join(filter(None, [note, "learnt the plate: " + self.describe()]))
        blobs, why = self._find_dots(image, frame)
        trusted, rejected = self._trusted(blobs)
        if len(trusted) < 2:
            return self._lost(frame, why or (f"only {len(trusted)} trustworthy dot(s)"
                                             + (f" ({', '.join(trusted)})" if trusted else "")),
                              rejected=rejected | trusted, note=note)
        fit, used, dropped = self._robust_fit(trusted)
        rejected.update(dropped)
        if fit is None:
            return self._lost(frame, "dots disagree with the pattern", rejected=rejected | trusted, note=note)
        return self._accept(frame, fit, used, rejected, note)

    def conclude_learning(self) -> bool:
        """The footage ended before the plate was learnt: learn it at rest from what was seen, if it can be."""
        if self._template is None:
            learnt = self._learner.conclude()
            if learnt is not None:
                self._adopt(learnt)
        return self._template is not None

    def describe(self) -> str:
        """What the encoder believes the plate is, in one line."""
        if self._template is None:
            return "no plate yet"
        how = ("from the calibration file" if self.calibration else
               "the standard plate (hint)" if self.learnt is None else f"learnt {self.learnt.how}")
        return f"{len(self.names)} dots ({', '.join(self.names)}), {how}"

    def export_calibration(self, notes: dict[str, str] | None = None) -> Calibration | None:
        """What has been learnt, in the form `hil vision calibrate` saves."""
        if self._template is None:
            return None
        spread = dict(zip(self.names, self.learnt.hue_spread)) if self.learnt else {}
        return replace(
            self.calibration or Calibration({}, {}),
            dots={n: (float(x), float(y)) for n, (x, y) in zip(self.names, self._template)},
            hues={c.name: c.hue_deg for c in self.detector.colours},
            areas={} if self._areas is None else {n: float(a) for n, a in zip(self.names, self._areas)},
            hue_spread=spread, centre_px=self.centre_px, image_size=self._size, notes=dict(notes or {}),
        )

    def pattern_pixels(self) -> dict[str, tuple[float, float]]:
        """Where the last fit puts every dot of the pattern (u, v): the fitted pattern, for pictures."""
        if self._last is None or self._template is None:
            return {}
        fit = self._last[2]
        origin = self._centre if self._centre is not None else fit.translation
        xy = self._template @ rotation(fit.angle).T + origin
        return {n: (float(x), float(-y)) for n, (x, y) in zip(self.names, xy)}

    @property
    def dot_radius_px(self) -> float:
        return self._dot_radius()

    @property
    def centre_px(self) -> tuple[float, float] | None:
        return None if self._centre is None else (float(self._centre[0]), float(-self._centre[1]))

    # --- frame checks --------------------------------------------------------------------
    def _check_time(self, frame: Frame) -> str | None:
        """A step back or a gap in frame time: forget the motion, so no turn is counted across it."""
        prev, self._prev_t = self._prev_t, frame.t
        if prev is None:
            return None
        dt = frame.t - prev
        if dt > 0 and (self._period is None or dt < 2 * self._period):
            self._period = dt if self._period is None else 0.9 * self._period + 0.1 * dt
        limit = max(self.p.time_jump_s, 4 * (self._period or 0.0))
        if 0 < dt <= limit:
            return None
        self._last, self._last_rate = None, 0.0
        self._history.clear()
        self._count("time jump: turn count restarted")
        return f"time jump ({dt:+.3f} s between frames): turn count restarted, re-acquiring"

    def _check_frame(self, frame: Frame) -> str | None:
        image = frame.image
        if frame.error or image is None:
            return frame.error or "no image"
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            return f"not an 8-bit BGR image (shape {image.shape}, {image.dtype})"
        size = (image.shape[1], image.shape[0])
        if self._size is None:
            self._size = size
        elif size != self._size:
            return f"frame size {size[0]}x{size[1]} differs from {self._size[0]}x{self._size[1]}"
        probe = np.ascontiguousarray(image[::8, ::8])
        mean = float(probe.mean())
        if mean < self.p.black_level:
            return "black frame"
        if mean > self.p.white_level:
            return "overexposed (white) frame"
        frozen = self.p.detect_frozen and self._prev_probe is not None and np.array_equal(probe, self._prev_probe)
        self._prev_probe = probe
        if frozen:
            return "frozen frame (identical to the previous one)"
        return None

    # --- detection -----------------------------------------------------------------------
    def _dot_radius(self) -> float:
        return math.sqrt(float(self._areas.max()) / math.pi) if self._areas is not None else 12.0

    def _predict(self, t: float, frame_index: int) -> tuple[np.ndarray, int] | None:
        """Where each dot should be now (u, v per dot), with a search half-width, if the last fit is recent."""
        if self._last is None or self._template is None:
            return None
        t_last, _, fit, index_last = self._last
        gap = frame_index - index_last
        if gap > self.p.coast_frames:
            return None
        rate = self._rate() or 0.0
        dt = t - t_last
        r = rotation(fit.angle + rate * dt)
        reach = float(np.max(np.linalg.norm(self._template, axis=1)))
        half = int(2.0 * self._dot_radius() + reach * abs(rate) * max(dt, 0.0) * 0.5 * gap + 3 * gap + 4)
        # The template origin is the rotation centre once known (fixed); before that it is the
        # pattern centroid, a few px from the axis, so its last position is a fine prediction.
        origin = self._centre if self._centre is not None else fit.translation
        xy = self._template @ r.T + origin
        return np.column_stack([xy[:, 0], -xy[:, 1]]), half

    def _find_dots(self, image: np.ndarray, frame: Frame) -> tuple[dict[str, Blob], str | None]:
        pred = self._predict(frame.t, frame.index)
        found: dict[str, Blob] = {}
        if pred is not None:
            where, half = pred
            for colour, (u, v) in zip(self.detector.colours, where):
                blob = self.detector.measure(image, colour.hue_deg, u, v, half, colour.name)
                if blob is not None:
                    found[colour.name] = blob
            if sum(self._is_trusted(b) for b in found.values()) >= 2:
                return found, None
        self._count("full-frame search")
        return self._match_layout(self.detector.acquire(image, 2.0 * self._dot_radius()))

    def _match_layout(self, candidates: list[Blob]) -> tuple[dict[str, Blob], str | None]:
        """One blob per colour where one pose of the pattern puts them (the geometric gate of a full-frame search:
        a same-coloured blob elsewhere in the picture is not where a dot can be).  A pair of candidates whose
        distance matches the pattern proposes a pose; the pose that gathers the most dots wins.  If another pose
        gathers as many different blobs, which is the plate cannot be told: nothing is guessed."""
        tpl = dict(zip(self.names, self._template))
        reach = float(np.max(np.linalg.norm(self._template, axis=1)))
        gate = self.p.layout_gate_px + 0.02 * reach
        pools = {n: sorted((b for b in candidates if b.name == n and self._is_trusted(b)), key=lambda b: -b.area)[:4]
                 for n in self.names}
        pts = {n: np.array([_yup(b.u, b.v) for b in bs]).reshape(-1, 2) for n, bs in pools.items()}
        best: tuple[int, float, dict[str, Blob]] = (0, math.inf, {})
        rivals: list[dict[str, Blob]] = []
        names = [n for n in self.names if pools[n]]
        if len(names) < 2:  # nothing to match: say how few dots there are
            return {n: pools[n][0] for n in names}, None
        for i, na in enumerate(names):
            for nb in names[i + 1:]:
                dt = tpl[nb] - tpl[na]
                lt = float(np.hypot(*dt))
                for pa in pts[na]:
                    for pb in pts[nb]:
                        dm = pb - pa
                        if abs(float(np.hypot(*dm)) - lt) > gate:
                            continue
                        r = rotation(math.atan2(dm[1], dm[0]) - math.atan2(dt[1], dt[0]))
                        members, err = {}, []
                        for n in names:
                            want = r @ (tpl[n] - tpl[na]) + pa
                            dist = np.linalg.norm(pts[n] - want, axis=1)
                            k = int(np.argmin(dist))
                            if dist[k] <= gate:
                                members[n] = pools[n][k]
                                err.append(dist[k])
                        rms = float(np.sqrt(np.mean(np.square(err))))
                        if len(members) > best[0] or (len(members) == best[0] and rms < best[1]):
                            if len(members) > best[0]:
                                rivals = []
                            elif best[2] and set(map(id, best[2].values())) != set(map(id, members.values())):
                                rivals.append(best[2])
                            best = (len(members), rms, members)
                        elif len(members) == best[0] and set(map(id, members.values())) != set(
                                map(id, best[2].values())):
                            rivals.append(members)
        count, _, members = best
        if count < 2:
            return {}, ("layout does not fit: no two dots where the pattern puts them" if candidates else
                        "no dots of the plate's colours in view")
        if any(len(r) == count for r in rivals):
            return {}, "layout fits two places (a colour seen twice): not guessing which is the plate"
        return members, None

    # --- trust and fit -------------------------------------------------------------------
    def _expected_area(self, name: str) -> float | None:
        return None if self._areas is None else float(self._areas[self.names.index(name)])

    def _is_trusted(self, blob: Blob) -> bool:
        return blob.trustworthy(self._expected_area(blob.name), self.p.detector)

    def _trusted(self, blobs: dict[str, Blob]) -> tuple[dict[str, Blob], dict[str, Blob]]:
        good = {n: b for n, b in blobs.items() if self._is_trusted(b)}
        return good, {n: b for n, b in blobs.items() if n not in good}

    def _fit(self, blobs: dict[str, Blob]) -> RigidFit:
        names = list(blobs)
        tpl = [self._template[self.names.index(n)] for n in names]
        meas = [_yup(blobs[n].u, blobs[n].v) for n in names]
        weights = [1.0] * len(names)
        if self._centre is not None:
            tpl.append(np.zeros(2))
            meas.append(tuple(self._centre))
            weights.append(self.p.centre_weight)
        fit = rigid_fit(np.array(tpl), np.array(meas), np.array(weights))
        if self._centre is not None:
            fit = RigidFit(fit.angle, fit.translation, fit.residuals[:-1])
        return fit

    def _robust_fit(self, blobs: dict[str, Blob]) -> tuple[RigidFit | None, dict[str, Blob], dict[str, Blob]]:
        used, dropped = dict(blobs), {}
        while True:
            fit = self._fit(used)
            worst = int(np.argmax(fit.residuals))
            if fit.residuals[worst] <= self.p.residual_gate_px:
                return fit, used, dropped
            if len(used) <= 2 or (len(used) == 3 and self._centre is None):
                # With two dots (or three and no centre) a bad one cannot be told from a good one.
                gate = self.p.pair_gate_px
                return (fit, used, dropped) if fit.residuals[worst] <= gate else (None, used, dropped)
            name = list(used)[worst]
            dropped[name] = used.pop(name)

    # --- output --------------------------------------------------------------------------
    def _accept(self, frame: Frame, fit: RigidFit, used: dict[str, Blob], rejected: dict[str, Blob],
                note: str | None) -> Measurement:
        if self._last is None:
            unwrapped = wrap(fit.angle)
        else:
            t_last, angle_last, _, _ = self._last
            rate = self._rate()
            travel = (self._last_rate if rate is None else rate) * (frame.t - t_last)
            if abs(travel) > math.pi / 2:
                # Past a quarter turn unseen, an unexpected acceleration could put us on the wrong turn.
                self._count("turn count uncertain after dropout")
            predicted = angle_last + travel
            unwrapped = predicted + wrap(fit.angle - predicted)
        self._last = (frame.t, unwrapped, fit, frame.index)
        self._history.append((frame.t, unwrapped))
        while self._history and self._history[0][0] < frame.t - self.p.rate_window_s:
            self._history.popleft()
        if self._refining:
            self._refine_pattern(fit, used)
        if self._learn_centre:
            self._find_centre(fit)
        self._follow_hues(used)
        q = (len(used) / len(self.names)) / (1.0 + (fit.rms / 0.1) ** 2)
        rate = self._rate()
        if rate is not None:
            self._last_rate = rate
        return Measurement(
            frame.index, frame.t, math.degrees(unwrapped), None if rate is None else math.degrees(rate), q,
            tuple(n for n in self.names if n in used), fit.rms, None,
            {n: (b.u, b.v) for n, b in used.items()}, {n: (b.u, b.v) for n, b in rejected.items()}, note,
        )

    def _count(self, what: str) -> None:
        self.counts[what] = self.counts.get(what, 0) + 1

    def _lost(self, frame: Frame, reason: str, rejected: dict[str, Blob] | None = None,
              note: str | None = None) -> Measurement:
        self._count("lost: " + reason.split(":")[0].split(" (")[0])
        if self._last is not None and frame.index - self._last[3] > self.p.coast_frames:
            self._history.clear()
        return Measurement(frame.index, frame.t, None, None, 0.0, (), 0.0, reason, {},
                           {n: (b.u, b.v) for n, b in (rejected or {}).items()}, note)

    def _rate(self) -> float | None:
        if len(self._history) < 2:
            return None
        t, a = np.array(self._history).T
        t = t - t.mean()
        denom = float(t @ t)
        return float(t @ (a - a.mean()) / denom) if denom > 0 else None

    # --- what the plate is -----------------------------------------------------------------
    def _set_colours(self, colours: tuple[DotColour, ...]) -> None:
        self.detector.colours = colours
        self.names = [c.name for c in colours]
        self.detector.p = replace(self.detector.p, hue_tolerance_deg=hue_tolerance([c.hue_deg for c in colours]))

    def _adopt(self, learnt: LearntPlate) -> None:
        self.learnt = learnt
        self._set_colours(tuple(DotColour(n, h) for n, h in zip(learnt.names, learnt.hues)))
        self._template = learnt.template.copy()
        self._areas = np.array(learnt.areas)

    def _standard_start(self, candidates: list[Blob]) -> bool:
        """The hint: three or four candidates in the standard plate's colours and layout (within 6 %) start the
        tracker at once with the standard zero.  A fourth dot not (yet) seen is placed from the layout; the
        first full-plate frames replace it with its measured place.  Two equally good sets: no hint."""
        good = [b for b in candidates if b.trustworthy(None, self.p.detector)]
        named: dict[str, list[Blob]] = {}
        for b in good:
            c = min(STANDARD_DOTS, key=lambda c: hue_distance(b.hue_deg, c.hue_deg))
            if hue_distance(b.hue_deg, c.hue_deg) <= STANDARD_HUE_TOLERANCE_DEG:
                named.setdefault(c.name, []).append(b)
        if len(named) < 3:
            return False
        nominal = nominal_layout()
        fitting = []
        for combo in _product([sorted(bs, key=lambda b: -b.area)[:3] for bs in named.values()]):
            seen = dict(zip(named, combo))
            meas = np.array([_yup(b.u, b.v) for b in seen.values()])
            fit = rigid_fit(np.array([nominal[n] for n in seen]), meas, with_scale=True)
            size = float(np.sqrt(((meas - meas.mean(axis=0)) ** 2).sum(axis=1).mean()))
            if fit.rms <= self.p.layout_tolerance * size:
                fitting.append(seen)
        if len(fitting) != 1:
            return False
        seen = fitting[0]
        names = [n for n in nominal if n in seen] + [n for n in nominal if n not in seen]
        self._set_colours(tuple(DotColour(n, seen[n].hue_deg if n in seen else STANDARD_HUES[n]) for n in names))
        meas = np.array([_yup(seen[n].u, seen[n].v) for n in seen])
        fit = rigid_fit(np.array([nominal[n] for n in seen]), meas, with_scale=True)
        r = rotation(fit.angle)
        placed = np.array([_yup(seen[n].u, seen[n].v) if n in seen else fit.scale * (r @ np.array(nominal[n]))
                           + fit.translation for n in names])
        self._template = (placed - placed.mean(axis=0)) @ r  # rotated back by the plate's angle: zero = standard
        self._areas = np.full(len(names), float(np.median([b.area for b in seen.values()])))
        self._refining = True
        return True

    def _refine_pattern(self, fit: RigidFit, used: dict[str, Blob]) -> None:
        """Average the first full-plate shapes (de-rotated by their fits) into a hint's pattern, re-zeroed on the
        standard layout while the origin is still the pattern's centroid."""
        if len(used) != len(self.names):
            return
        meas = np.array([_yup(used[n].u, used[n].v) for n in self.names])
        shape = (meas - fit.translation) @ rotation(fit.angle)
        if self._centre is None:
            shape = shape - shape.mean(axis=0)
        self._shapes.append(shape)
        areas = np.array([used[n].area for n in self.names])
        self._areas = areas if len(self._shapes) == 1 else self._areas + (areas - self._areas) / len(self._shapes)
        mean_shape = np.mean(self._shapes, axis=0)
        if self._centre is None:
            nominal = nominal_layout()
            zero = rigid_fit(np.array([nominal[n] for n in self.names]), mean_shape, with_scale=True).angle
            mean_shape = mean_shape @ rotation(zero)
        self._template = mean_shape
        if len(self._shapes) >= self.p.template_frames:
            self._refining = False

    def _follow_hues(self, used: dict[str, Blob]) -> None:
        """Let each dot's hue follow what is measured (a lamp drifting in colour), slowly, within tolerance."""
        k, tol = self.p.hue_follow, self.detector.p.hue_tolerance_deg
        colours = []
        for c in self.detector.colours:
            b = used.get(c.name)
            d = 0.0 if b is None else (b.hue_deg - c.hue_deg + 180.0) % 360.0 - 180.0
            colours.append(replace(c, hue_deg=(c.hue_deg + k * d) % 360.0) if b is not None and abs(d) < tol else c)
        self.detector.colours = tuple(colours)

    def _find_centre(self, fit: RigidFit) -> None:
        """Once the plate has turned enough, solve for the axis and move the pattern's origin onto it."""
        angle = fit.angle if not self._poses else self._poses[-1][0] + wrap(fit.angle - self._poses[-1][0])
        if self._poses and abs(angle - self._poses[-1][0]) < math.radians(0.5):
            return  # keep poses spread in angle: a resting plate adds nothing, memory stays bounded
        self._poses.append((angle, fit.translation.copy()))
        angles = np.array([a for a, _ in self._poses])
        if math.degrees(angles.max() - angles.min()) < self.p.centre_span_deg:
            return
        c, o, _ = rotation_centre(angles, np.array([tr for _, tr in self._poses]))
        self._template = self._template + o
        self._centre = c
        self._shapes = [s + o for s in self._shapes]
        self._learn_centre = False
        self._poses.clear()

def _product(pools: list[list[Blob]]):
    if not pools:
        yield ()
        return
    for first in pools[0]:
        for rest in _product(pools[1:]):
            yield (first, *rest)
