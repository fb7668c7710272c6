"""The angle encoder: dots -> rigid fit -> multi-turn angle, rate, quality, or `lost` and why.

Per frame:
1. Frame checks: unreadable, wrong size, black, overexposed, frozen (bit-identical to the
   previous frame: a live sensor's noise never repeats, so a repeat means a stuck pipeline).
2. Dots: searched in small windows around where the last fit and rate put them; a full-frame
   search when that finds fewer than two (start, after a dropout).
3. Trust: a dot must be round, of the expected area, unclipped, and agree with the others in
   the rigid fit (residual gate); the worst offender is dropped while three or more remain.
4. Fit: weighted least-squares rotation + translation of the pattern onto the trusted dots; the
   rotation centre, once known, is one more (softer) point.  Any two dots fix the angle.
5. Angle unwrapped against the prediction (multi-turn), rate from a short regression.

Without a calibration the pattern is taken from the first frames that show the whole standard
plate (its layout fixes the zero) and the rotation centre is solved once the plate has turned
enough (`vision.fit.rotation_centre`): self-calibration.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from bridge.attitude import wrap
from vision.calibration import Calibration
from vision.detect import Blob, DetectorParams, DotDetector, plate_white_balance
from vision.fit import RigidFit, rigid_fit, rotation, rotation_centre
from vision.plate import STANDARD_DOTS, nominal_layout
from vision.sources import Frame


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
    template_frames: int = 10  # full-plate frames averaged into a self-calibrated pattern
    centre_span_deg: float = 20.0  # rotation seen before the self-calibrated centre is solved
    layout_tolerance: float = 0.06  # how far (fraction of size) a plate may differ from the standard
    detector: DetectorParams = field(default_factory=DetectorParams)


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
        colours = calibration.colours() if calibration else STANDARD_DOTS
        self.detector = DotDetector(colours, self.p.detector)
        self.names = [c.name for c in colours]
        self._template: np.ndarray | None = None  # (n, 2) px, y up
        self._centre: np.ndarray | None = None  # y up; the template origin when set
        self._area: float | None = None
        self._size: tuple[int, int] | None = None
        if calibration:
            self._template = np.array([calibration.dots[n] for n in self.names])
            self._area = calibration.dot_area_px
            self._size = calibration.image_size
            if calibration.centre_px is not None:
                self._centre = np.array(_yup(*calibration.centre_px))
        self._learn_pattern = calibration is None
        self._learn_centre = self._centre is None
        self._last_rate = 0.0  # rad/s, the rate before a dropout: carries the turn count across it
        self._shapes: list[np.ndarray] = []  # de-rotated full-plate shapes (self-calibration)
        self._areas: list[float] = []
        self._poses: deque[tuple[float, np.ndarray]] = deque(maxlen=720)  # (angle, translation), 0.5 deg apart
        self._last: tuple[float, float, RigidFit, int] | None = None  # (t, unwrapped rad, fit, frame index)
        self._history: deque[tuple[float, float]] = deque()
        self._prev_probe: np.ndarray | None = None
        self.counts: dict[str, int] = {}

    # --- public --------------------------------------------------------------------------
    def update(self, frame: Frame) -> Measurement:
        reason = self._check_frame(frame)
        if reason is not None:
            return self._lost(frame, reason)
        image = frame.image
        assert image is not None
        blobs = self._find_dots(image, frame)
        if self._template is None:
            self._bootstrap(blobs)
            if self._template is None:
                return self._lost(frame, "no pattern yet: waiting for three dots of the standard plate",
                                  rejected=blobs)
        trusted, rejected = self._trusted(blobs)
        if len(trusted) < 2:
            return self._lost(frame, f"only {len(trusted)} trustworthy dot(s)"
                              + (f" ({', '.join(trusted)})" if trusted else ""), rejected=rejected | trusted)
        fit, used, dropped = self._robust_fit(trusted)
        rejected.update(dropped)
        if fit is None:
            return self._lost(frame, "dots disagree with the pattern", rejected=rejected | trusted)
        return self._accept(frame, fit, used, rejected)

    def export_calibration(self, notes: dict[str, str] | None = None) -> Calibration | None:
        """What self-calibration has learnt, in the form `hil vision calibrate` saves."""
        if self._template is None:
            return None
        return replace(
            self.calibration or Calibration({}, {}),
            dots={n: (float(x), float(y)) for n, (x, y) in zip(self.names, self._template)},
            hues={c.name: c.hue for c in self.detector.colours}, dot_area_px=self._area,
            centre_px=self.centre_px, image_size=self._size, notes=dict(notes or {}),
        )

    @property
    def centre_px(self) -> tuple[float, float] | None:
        return None if self._centre is None else (float(self._centre[0]), float(-self._centre[1]))

    # --- frame checks --------------------------------------------------------------------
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
        probe = image[::8, ::8]
        mean = float(probe.mean())
        if mean < self.p.black_level:
            return "black frame"
        if mean > self.p.white_level:
            return "overexposed (white) frame"
        frozen = self.p.detect_frozen and self._prev_probe is not None and np.array_equal(probe, self._prev_probe)
        self._prev_probe = probe.copy()
        if frozen:
            return "frozen frame (identical to the previous one)"
        return None

    # --- detection -----------------------------------------------------------------------
    def _predict(self, t: float, frame_index: int) -> dict[str, tuple[float, float, int]] | None:
        """Where each dot should be now, with a search half-width, if the last fit is recent."""
        if self._last is None or self._template is None:
            return None
        t_last, angle_last, fit, index_last = self._last
        gap = frame_index - index_last
        if gap > self.p.coast_frames:
            return None
        rate = self._rate() or 0.0
        dt = t - t_last
        da = rate * dt
        r = rotation(fit.angle + da)
        reach = float(np.max(np.linalg.norm(self._template, axis=1)))
        dot_r = math.sqrt(self._area / math.pi) if self._area else 12.0
        half = int(2.0 * dot_r + reach * abs(rate) * max(dt, 0.0) * 0.5 * gap + 3 * gap + 4)
        # The template origin is the rotation centre once known (fixed); before that it is the
        # pattern centroid, a few px from the axis, so its last position is a fine prediction.
        origin = self._centre if self._centre is not None else fit.translation
        out = {}
        for name, tpl in zip(self.names, self._template):
            x, y = r @ tpl + origin
            out[name] = (x, -y, half)
        return out

    def _find_dots(self, image: np.ndarray, frame: Frame) -> dict[str, Blob]:
        pred = self._predict(frame.t, frame.index)
        gains = plate_white_balance(image)
        found: dict[str, Blob] = {}
        if pred is not None:
            for colour in self.detector.colours:
                u, v, half = pred[colour.name]
                blob = self.detector.measure(image, colour, u, v, half, gains)
                if blob is not None:
                    found[colour.name] = blob
            if sum(self._is_trusted(b) for b in found.values()) >= 2:
                return found
        self._count("full-frame search")
        return self._best_candidates(self.detector.acquire(image, gains))

    def _best_candidates(self, candidates: dict[str, list[Blob]]) -> dict[str, Blob]:
        """One blob per colour: the combination most consistent with the pattern's distances (the geometric
        gate of a full-frame search: a same-coloured blob elsewhere in the picture is not where a dot can be)."""
        names = [n for n in self.names if candidates.get(n)]
        if self._template is None:
            plausible = {n: [b for b in candidates[n] if b.trustworthy(None, self.p.detector)] for n in names}
            return {n: max(bs, key=lambda b: b.area) for n, bs in plausible.items() if bs}
        tpl = dict(zip(self.names, self._template))
        best: dict[str, Blob] = {}
        best_score = -1
        for combo in _product([sorted(candidates[n], key=lambda b: -b.area)[:4] for n in names]):
            score = 0
            for i, a in enumerate(combo):
                for b in combo[i + 1 :]:
                    d_tpl = float(np.linalg.norm(tpl[a.name] - tpl[b.name]))
                    score += abs(math.dist((a.u, a.v), (b.u, b.v)) - d_tpl) < 0.02 * d_tpl + 2.0
            if score > best_score:
                best, best_score = {b.name: b for b in combo}, score
        return best

    # --- trust and fit -------------------------------------------------------------------
    def _is_trusted(self, blob: Blob) -> bool:
        return blob.trustworthy(self._area, self.p.detector)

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
    def _accept(self, frame: Frame, fit: RigidFit, used: dict[str, Blob], rejected: dict[str, Blob]) -> Measurement:
        if self._last is None:
            unwrapped = fit.angle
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
        if self._learn_pattern:
            self._refine_pattern(fit, used)
        if self._learn_centre:
            self._find_centre(fit, used)
        q = (len(used) / len(self.names)) / (1.0 + (fit.rms / 0.1) ** 2)
        rate = self._rate()
        if rate is not None:
            self._last_rate = rate
        return Measurement(
            frame.index, frame.t, math.degrees(unwrapped), None if rate is None else math.degrees(rate), q,
            tuple(n for n in self.names if n in used), fit.rms, None,
            {n: (b.u, b.v) for n, b in used.items()}, {n: (b.u, b.v) for n, b in rejected.items()},
        )

    def _count(self, what: str) -> None:
        self.counts[what] = self.counts.get(what, 0) + 1

    def _lost(self, frame: Frame, reason: str, rejected: dict[str, Blob] | None = None) -> Measurement:
        self._count("lost: " + reason.split(":")[0].split(" (")[0])
        if self._last is not None and frame.index - self._last[3] > self.p.coast_frames:
            self._history.clear()
        return Measurement(frame.index, frame.t, None, None, 0.0, (), 0.0, reason, {},
                           {n: (b.u, b.v) for n, b in (rejected or {}).items()})

    def _rate(self) -> float | None:
        if len(self._history) < 2:
            return None
        t, a = np.array(self._history).T
        t = t - t.mean()
        denom = float(t @ t)
        return float(t @ (a - a.mean()) / denom) if denom > 0 else None

    # --- self-calibration ----------------------------------------------------------------
    def _bootstrap(self, blobs: dict[str, Blob]) -> None:
        """Take the pattern from a frame showing at least three dots of the standard plate.

        A dot not (yet) trusted, say behind glare, is placed where the standard layout puts it;
        the first frames that show all four replace it with its measured place."""
        good = {n: b for n, b in blobs.items() if b.trustworthy(None, self.p.detector)}
        seen = [n for n in self.names if n in good]
        if len(seen) < 3:
            return
        nominal = nominal_layout(self.detector.colours)
        meas = np.array([_yup(good[n].u, good[n].v) for n in seen])
        fit = rigid_fit(np.array([nominal[n] for n in seen]), meas, with_scale=True)
        size = float(np.sqrt(((meas - meas.mean(axis=0)) ** 2).sum(axis=1).mean()))
        if fit.rms > self.p.layout_tolerance * size:
            self._count("not the standard plate")
            return
        r = rotation(fit.angle)
        placed = np.array([
            _yup(good[n].u, good[n].v) if n in good else fit.scale * (r @ np.array(nominal[n])) + fit.translation
            for n in self.names
        ])
        self._template = (placed - placed.mean(axis=0)) @ r  # rotated back by the plate's angle: zero = standard
        self._area = float(np.median([b.area for b in good.values()]))
        self._adapt_hues(good)

    def _adapt_hues(self, blobs: dict[str, Blob]) -> None:
        """Follow the dots' measured hue (white balance) so the hue window stays centred."""
        colours = []
        for c in self.detector.colours:
            colours.append(replace(c, hue=blobs[c.name].hue) if c.name in blobs else c)
        self.detector.colours = tuple(colours)

    def _refine_pattern(self, fit: RigidFit, used: dict[str, Blob]) -> None:
        """Average the first full-plate shapes (de-rotated by their fits) into the pattern, re-zeroed on the
        standard layout while the origin is still the pattern's centroid."""
        if len(used) != len(self.names) or len(self._shapes) >= self.p.template_frames:
            return
        meas = np.array([_yup(used[n].u, used[n].v) for n in self.names])
        shape = (meas - fit.translation) @ rotation(fit.angle)
        if self._centre is None:
            shape = shape - shape.mean(axis=0)
        self._shapes.append(shape)
        self._areas.append(float(np.median([b.area for b in used.values()])))
        mean_shape = np.mean(self._shapes, axis=0)
        if self._centre is None:
            nominal = nominal_layout(self.detector.colours)
            zero = rigid_fit(np.array([nominal[n] for n in self.names]), mean_shape, with_scale=True).angle
            mean_shape = mean_shape @ rotation(zero)
        self._template = mean_shape
        self._area = float(np.median(self._areas))

    def _find_centre(self, fit: RigidFit, used: dict[str, Blob]) -> None:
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
