"""Learning a plate from footage: which coloured blobs are its dots, their layout, sizes and colours.

Candidates are every round coloured blob of a frame (`DotDetector.acquire`), the plate's dots and whatever else is
in view (connectors, tape, cable ties in the same hues).  What sets the dots apart:

* **Turning** (the normal case, a few seconds of the plate turning): the dots move together as one rigid body
  about one axis; the background does not move.  Blobs are followed from frame to frame (nearest of the same hue);
  once something has moved `decide_px`, the largest set of moving blobs that one rotation + translation carries
  from the first frame to this one (a pair of blobs proposes it, the others vote, to 1.5 px) is the plate.
* **At rest** (one still frame, or a plate that does not turn for `still_frames`): the dots are the blobs that sit
  on one plate: the same plate colour around them (`Blob.plate_bgr`).  Weaker, so it is used only when nothing
  moves, and it refuses a colour it sees twice.

Either way the plate must carry 3 to 6 dots of distinct hues: two dots of one colour cannot be told apart frame to
frame, so such a plate is refused with a reason rather than guessed at.  The layout is the average of the
de-rotated shapes of every frame seen (sub-pixel), about its centroid, turned to the zero: the standard plate's
when the layout is the standard plate's, else the direction from the centroid to the dot of lowest hue is
camera angle 0.  The rotation centre is left to the tracker (it needs more turn than learning does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bridge.attitude import wrap
from vision.detect import Blob
from vision.fit import rigid_fit, rotation
from vision.plate import (STANDARD_DOTS, STANDARD_HUE_TOLERANCE_DEG, hue_distance, nominal_layout,
                          unique_names)


@dataclass(frozen=True)
class LearnParams:
    min_dots: int = 3
    max_dots: int = 6
    min_hue_separation_deg: float = 20.0  # closer than this, two dots are one colour seen twice
    track_hue_deg: float = 20.0  # a blob follows a blob of this close a hue from frame to frame
    max_step_px: float = 30.0  # ... at most this far per frame (120 deg/s at 150 px radius, 30 fps: 10 px)
    decide_px: float = 8.0  # motion after which the rigid set is decided
    still_px: float = 1.5  # a blob that moved less than this is at rest
    inlier_px: float = 1.5
    still_frames: int = 15  # frames of no motion after which the plate is learnt at rest
    max_frames: int = 150  # give up on this reference frame after this many (and start again)
    plate_colour_tolerance: float = 0.15  # dots at rest on one plate: plate colours within this (relative L1)
    standard_tolerance: float = 0.06  # a layout within this (of its size) of the standard plate is the standard


@dataclass
class LearntPlate:
    names: list[str]
    hues: list[float]  # contrast hue, deg
    hue_spread: list[float]  # std of each dot's hue over the frames, deg
    template: np.ndarray  # (n, 2) px, y up, about the centroid, at camera angle 0
    areas: list[float]  # px
    plate_bgr: tuple[float, float, float]
    frames: int  # frames it was learnt from
    turn_deg: float  # camera angle turned between the first and the last of them
    standard: bool  # the standard plate (its zero)
    how: str  # "turning" or "at rest"


@dataclass
class _Track:
    hue: float
    blobs: dict[int, Blob] = field(default_factory=dict)  # learner frame number -> blob

    def last(self) -> tuple[int, Blob]:
        k = max(self.blobs)
        return k, self.blobs[k]


def _yup(b: Blob) -> tuple[float, float]:
    return (b.u, -b.v)


class PlateLearner:
    def __init__(self, params: LearnParams | None = None) -> None:
        self.p = params or LearnParams()
        self.status = "no coloured dots seen yet"
        self._tracks: list[_Track] = []
        self._n = 0

    def reset(self) -> None:
        self._tracks, self._n = [], 0

    def feed(self, blobs: list[Blob]) -> LearntPlate | None:
        """One frame's candidates; the plate once it is known, else None (see `status`)."""
        p = self.p
        cands = [b for b in blobs if not b.clipped and not b.twins and b.roundness >= 0.8]
        if not self._tracks:
            if len(cands) < p.min_dots:
                self.status = f"{len(cands)} round coloured blob(s) in view, need {p.min_dots}"
                return None
            self._tracks = [_Track(b.hue_deg, {0: b}) for b in cands]
            self._n = 0
            self.status = f"following {len(cands)} coloured blobs"
            return None
        self._n += 1
        self._follow(cands)
        moved = [self._displacement(t) for t in self._tracks if self._n in t.blobs and 0 in t.blobs]
        if moved and max(moved) >= p.decide_px:
            plate = self._rigid_set()
            if plate is not None:
                return self._learnt(plate, "turning")
        elif self._n >= p.still_frames and (not moved or max(moved) < p.still_px):
            plate = self._at_rest()
            if plate is not None:
                return self._learnt(plate, "at rest")
            self.reset()
        if self._n >= p.max_frames:
            self.status += f"; no plate in {p.max_frames} frames, starting again"
            self.reset()
        return None

    def conclude(self) -> LearntPlate | None:
        """The footage has ended (one still frame, a short clip): learn at rest if nothing moved."""
        if not self._tracks:
            return None
        moved = [self._displacement(t) for t in self._tracks if self._n in t.blobs and 0 in t.blobs]
        if moved and max(moved) >= self.p.still_px:
            self.status += "; the footage ended while the plate was still being followed"
            return None
        plate = self._at_rest()
        return None if plate is None else self._learnt(plate, "at rest")

    # --- following blobs ------------------------------------------------------------------
    def _follow(self, cands: list[Blob]) -> None:
        p = self.p
        pairs = []
        for i, tr in enumerate(self._tracks):
            k, last = tr.last()
            reach = p.max_step_px * (self._n - k)
            for j, b in enumerate(cands):
                d = math.dist((b.u, b.v), (last.u, last.v))
                if d <= reach and hue_distance(b.hue_deg, tr.hue) <= p.track_hue_deg:
                    pairs.append((d, i, j))
        used_t, used_c = set(), set()
        for d, i, j in sorted(pairs):
            if i not in used_t and j not in used_c:
                self._tracks[i].blobs[self._n] = cands[j]
                used_t.add(i)
                used_c.add(j)

    def _displacement(self, tr: _Track) -> float:
        a, b = tr.blobs[0], tr.blobs[self._n]
        return math.dist((a.u, a.v), (b.u, b.v))

    def _rigid_set(self) -> list[_Track] | None:
        """The largest set of moving blobs one rigid motion carries from the first frame to this one."""
        p = self.p
        now = [t for t in self._tracks if 0 in t.blobs and self._n in t.blobs
               and self._displacement(t) >= p.still_px]
        if len(now) < p.min_dots:
            self.status = f"only {len(now)} blob(s) moving"
            return None
        a = np.array([_yup(t.blobs[0]) for t in now])
        b = np.array([_yup(t.blobs[self._n]) for t in now])
        best: list[int] = []
        best_rms = math.inf
        for i in range(len(now)):
            for j in range(i + 1, len(now)):
                da, db = a[j] - a[i], b[j] - b[i]
                la, lb = float(np.hypot(*da)), float(np.hypot(*db))
                if la < 4 * p.inlier_px or abs(la - lb) > p.inlier_px:
                    continue
                ang = math.atan2(db[1], db[0]) - math.atan2(da[1], da[0])
                r = rotation(ang)
                t = b[i] - r @ a[i]
                res = np.linalg.norm(a @ r.T + t - b, axis=1)
                inl = [k for k in range(len(now)) if res[k] <= p.inlier_px]
                rms = float(np.sqrt(np.mean(res[inl] ** 2)))
                if len(inl) > len(best) or (len(inl) == len(best) and rms < best_rms):
                    best, best_rms = inl, rms
        if len(best) < p.min_dots:
            self.status = "the moving blobs do not turn together as one plate"
            return None
        plate = [now[k] for k in best]
        # Every dot must have been seen on every frame it is averaged over: keep frames where all were.
        return self._check_plate(plate)

    def _at_rest(self) -> list[_Track] | None:
        """The blobs on one plate: the most distinct hues among blobs with the same plate colour around them."""
        p = self.p
        steady = [t for t in self._tracks if len(t.blobs) >= 0.9 * (self._n + 1) and self._n in t.blobs]
        best: list[_Track] = []
        for seed in steady:
            ref = np.array(seed.blobs[0].plate_bgr)
            group = [t for t in steady
                     if np.abs(np.array(t.blobs[0].plate_bgr) - ref).sum() <= p.plate_colour_tolerance * ref.sum()]
            if len(group) > len(best):
                best = group
        if len(best) < p.min_dots:
            self.status = f"at rest: only {len(best)} coloured dot(s) on one plate"
            return None
        return self._check_plate(best)

    def _check_plate(self, plate: list[_Track]) -> list[_Track] | None:
        p = self.p
        hues = [t.hue for t in plate]
        for i, a in enumerate(hues):
            for b in hues[i + 1:]:
                if hue_distance(a, b) < p.min_hue_separation_deg:
                    self.status = (f"refused: two dots of one colour on the plate (hue {a:.0f} and {b:.0f} deg): "
                                   "which is which cannot be told; give every dot its own colour")
                    return None
        if len(plate) > p.max_dots:
            self.status = f"refused: {len(plate)} dots move together, at most {p.max_dots} are supported"
            return None
        return plate

    # --- what was learnt ------------------------------------------------------------------
    def _learnt(self, plate: list[_Track], how: str) -> LearntPlate:
        frames = [k for k in range(self._n + 1) if all(k in t.blobs for t in plate)]
        shapes = [np.array([_yup(t.blobs[k]) for t in plate]) for k in frames]
        ref = shapes[0] - shapes[0].mean(axis=0)
        for _ in range(2):  # average the de-rotated shapes; refit against the average once
            fits = [rigid_fit(ref, s) for s in shapes]
            derot = [(s - f.translation) @ rotation(f.angle) for s, f in zip(shapes, fits)]
            ref = np.mean(derot, axis=0)
            ref = ref - ref.mean(axis=0)
        angles = np.unwrap([f.angle for f in fits])
        hues = [float(np.degrees(np.angle(np.mean(np.exp(1j * np.radians([t.blobs[k].hue_deg for k in frames]))))))
                % 360.0 for t in plate]
        spread = [float(np.std([wrap(t.blobs[k].hue_deg - h, 360.0) for k in frames]))
                  for t, h in zip(plate, hues)]
        areas = [float(np.median([t.blobs[k].area for k in frames])) for t in plate]
        plate_bgr = tuple(float(c) for c in np.median([t.blobs[frames[-1]].plate_bgr for t in plate], axis=0))
        names, template, standard = self._name_and_zero(hues, ref)
        self.status = f"learnt {len(plate)} dots ({', '.join(names)}) {how}, from {len(frames)} frames"
        return LearntPlate(names, hues, spread, template, areas, plate_bgr, len(frames),  # type: ignore[arg-type]
                           float(np.degrees(angles[-1] - angles[0])), standard, how)

    def _name_and_zero(self, hues: list[float], shape: np.ndarray) -> tuple[list[str], np.ndarray, bool]:
        std = standard_names(hues)
        if std is not None:
            nominal = nominal_layout()
            fit = rigid_fit(np.array([nominal[n] for n in std]), shape, with_scale=True)
            size = float(np.sqrt((shape ** 2).sum(axis=1).mean()))
            if fit.rms <= self.p.standard_tolerance * size:
                return std, shape @ rotation(fit.angle), True
        first = int(np.argmin(hues))
        zero = math.atan2(shape[first, 1], shape[first, 0])
        return unique_names(hues), shape @ rotation(zero), False


def standard_names(hues: list[float]) -> list[str] | None:
    """The standard plate's colour names for these hues, if there are four, each near a different one."""
    if len(hues) != len(STANDARD_DOTS):
        return None
    names = []
    for h in hues:
        c = min(STANDARD_DOTS, key=lambda c: hue_distance(h, c.hue_deg))
        if hue_distance(h, c.hue_deg) > STANDARD_HUE_TOLERANCE_DEG or c.name in names:
            return None
        names.append(c.name)
    return names
