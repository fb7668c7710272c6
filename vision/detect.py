"""Colour-dot detection with sub-pixel centroids, on any plate: light or dark, ink, stickers or LEDs.

Everything is measured against the plate *around the dot* (the per-channel median of the search window, which a
dot covers only a fifth of), not against an assumed white:

* Identity and membership: the contrast hue and chroma of ``e = (pixel - plate) / plate`` (`vision.plate`).  A
  pixel belongs to the dot if it is coloured against the plate (relative chroma and absolute chroma above their
  floors) with a hue near the dot's.  Neutral things (screws, a label's print, a dark cable, bare metal, a shiny
  edge) have no chroma against a neutral plate, so they never join a dot.  An LED's clipped white core has no
  chroma either: it is a hole inside the coloured halo and is filled.
* Weight: the L1 contrast ``|pixel - plate|`` ramped 0 -> 1 between 30 % and 70 % of the dot's own core contrast.
  For a mix of dot and plate (an edge pixel, defocus, motion blur) the contrast is linear in the dot's coverage and
  scales with the light, so the ramp is the same at any lamp level or colour and on any plate; the interior has
  weight 1, so a gradient across it does not move the centroid.  The luminance part of the contrast is what MJPG
  keeps at full resolution (its chroma is halved), so the centroid stays sharp through the codec.
* Trust (`Blob.trustworthy`): unclipped, round, of the expected area, alone in its window (a second dot of the
  same colour next to it is not guessed between), and no highlight on the plate in a ring around it (a specular
  spot there changes the plate's level on one side of the dot and so its edge weights).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from bridge.attitude import wrap
from vision.plate import DotColour, hue_distance

SQRT3_2 = math.sqrt(3.0) / 2.0
SUM3 = np.ones((1, 3), np.float32)
OPPONENT = np.array([[-0.5, -0.5, 1.0], [-SQRT3_2, SQRT3_2, 0.0]], np.float32)  # BGR -> (x, y)


@dataclass(frozen=True)
class DetectorParams:
    rel_chroma_floor: float = 0.12  # relative chroma |e| below this is plate
    abs_chroma_floor: float = 12.0  # DN of (pixel - plate) chroma: MJPEG's coloured blocks in dark areas stay out
    edge_band: tuple[float, float] = (0.3, 0.7)  # of the dot's core contrast: the weight ramps 0 -> 1
    hue_tolerance_deg: float = 25.0  # either side of the dot's hue
    min_area_px: float = 20.0  # smallest dot considered (full-resolution px; an 8 px dot is 50)
    max_area_px: float = 20000.0
    area_tolerance: float = 0.15  # trusted dot area within this fraction of the expected
    min_roundness: float = 0.8  # minor/major second-moment ratio of a trusted dot
    max_highlight: float = 0.01  # fraction of clipped-white plate in a ring around a trusted dot
    twin_fraction: float = 0.5  # another component of the dot's colour this large (of the dot) is a twin
    acquire_rel_floor: float = 0.2  # full-frame search: relative chroma of a candidate pixel
    acquire_abs_floor: float = 15.0


@dataclass(frozen=True)
class Blob:
    name: str  # the dot colour it was measured as ("" for an unnamed candidate while learning)
    u: float  # sub-pixel centroid, image pixels (x right, y down)
    v: float
    area: float  # coverage-weighted area, px
    roundness: float  # sqrt(minor/major) of the weighted second moments; 1 for a disc
    clipped: bool  # touches the search window or the image border: its centroid is suspect
    hue_deg: float  # contrast hue of its core
    chroma: float = 0.0  # relative chroma of its core
    glare: float = 0.0  # fraction of clipped-white plate around the dot: a highlight
    twins: int = 0  # other components of its colour, comparably large, in the window
    plate_bgr: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the plate around it (what the contrast is against)
    contrast: float = 0.0  # core L1 contrast, DN
    extra: dict = field(default_factory=dict, compare=False)

    def trustworthy(self, expected_area: float | None, p: DetectorParams) -> bool:
        if self.clipped or self.twins or self.roundness < p.min_roundness or self.glare > p.max_highlight:
            return False
        return expected_area is None or abs(self.area / expected_area - 1.0) <= p.area_tolerance


def _median_bgr(win: np.ndarray) -> np.ndarray:
    """Per-channel median of a window (on a 1/4 probe): the plate, where a dot covers a fifth of it."""
    probe = win[::2, ::2].reshape(-1, 3)
    k = len(probe) // 2
    return np.maximum(np.partition(probe, k, axis=0)[k].astype(np.float32), np.float32(6.0))


def _quantile(values: np.ndarray, q: float) -> float:
    if values.size == 0:
        return 0.0
    k = int(q * (values.size - 1))
    return float(np.partition(values, k)[k])


def _fill_holes(comp: np.ndarray) -> np.ndarray:
    """The component with its holes filled (an LED's clipped core inside its coloured halo)."""
    contours, _ = cv2.findContours(comp.view(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros(comp.shape, np.uint8)
    cv2.drawContours(filled, contours, -1, 1, -1)
    return filled.view(bool)


class DotDetector:
    def __init__(self, colours: tuple[DotColour, ...] = (), params: DetectorParams | None = None) -> None:
        self.colours = colours
        self.p = params or DetectorParams()

    def measure(self, image: np.ndarray, hue_deg: float, u: float, v: float, half: int, name: str = "",
                tolerance: float | None = None) -> Blob | None:
        """The dot of this hue in a square window of +-half px around (u, v): the largest such component."""
        p = self.p
        h, w = image.shape[:2]
        u0, v0 = max(0, int(u) - half), max(0, int(v) - half)
        u1, v1 = min(w, int(u) + half + 1), min(h, int(v) + half + 1)
        if u1 - u0 < 5 or v1 - v0 < 5:
            return None
        win = image[v0:v1, u0:u1]
        plate = _median_bgr(win)
        d = cv2.subtract(win, (*plate.tolist(), 0.0), dtype=cv2.CV_32F)
        ux, uy = math.cos(math.radians(hue_deg)), math.sin(math.radians(hue_deg))
        # (x, y) opponent coordinates of e = d / plate, and e's component along the dot's hue, in one pass.
        m = OPPONENT * (1.0 / plate)
        m = np.concatenate((m, (ux * m[0] + uy * m[1])[None]))
        x, y, along = cv2.split(cv2.transform(d, m))
        chroma = cv2.magnitude(x, y)
        db, dg, dr = d[..., 0], d[..., 1], d[..., 2]
        contrast = np.maximum(np.maximum(db, dg), dr) - np.minimum(np.minimum(db, dg), dr)  # chroma of d, DN
        tol = math.radians(p.hue_tolerance_deg if tolerance is None else tolerance)
        mask = ((along >= np.float32(math.cos(tol)) * chroma) & (chroma >= p.rel_chroma_floor)
                & (contrast >= p.abs_chroma_floor))
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
        if n < 2:
            return None
        areas = stats[1:, cv2.CC_STAT_AREA]
        k = 1 + int(np.argmax(areas))
        if areas[k - 1] < p.min_area_px * 0.5:
            return None
        twins = int(np.count_nonzero(areas >= p.twin_fraction * areas[k - 1])) - 1
        bx, by, bw, bh = (int(stats[k, i]) for i in range(4))
        comp_box = labels[by:by + bh, bx:bx + bw] == k
        region = _fill_holes(comp_box)
        # The L1 contrast is needed only around the coloured core: a margin of half its size.
        margin = max(bw, bh) // 2 + 3
        ox, oy = max(0, bx - margin), max(0, by - margin)
        ox1, oy1 = min(u1 - u0, bx + bw + margin), min(v1 - v0, by + bh + margin)
        level = cv2.transform(np.abs(d[oy:oy1, ox:ox1]), SUM3)  # L1 contrast against the plate, DN
        core = _quantile(level[by - oy:by - oy + bh, bx - ox:bx - ox + bw][region], 0.9)
        if core <= 0:
            return None
        lo, hi = p.edge_band[0] * core, p.edge_band[1] * core
        # The dot is the blob of contrast above the ramp's foot that holds its coloured core (an LED's halo and
        # clipped core included, a neighbour of another colour or none not).
        m2, lab2, st2, _ = cv2.connectedComponentsWithStats((level >= lo).view(np.uint8), connectivity=8)
        overlap = np.bincount(lab2[by - oy:by - oy + bh, bx - ox:bx - ox + bw][region], minlength=m2)
        overlap[0] = 0
        j = int(np.argmax(overlap))
        if overlap[j] == 0:
            return None
        sx, sy, sw, sh = (int(st2[j, i]) for i in range(4))
        clipped = sx == 0 or sy == 0 or sx + sw == ox1 - ox or sy + sh == oy1 - oy
        wgt = np.clip((level[sy:sy + sh, sx:sx + sw] - np.float32(lo)) * np.float32(1.0 / (hi - lo)), 0, 1)
        wgt[lab2[sy:sy + sh, sx:sx + sw] != j] = 0
        x0, y0 = ox + sx, oy + sy  # window coordinates from here on
        x1, y1 = x0 + sw, y0 + sh
        mom = cv2.moments(wgt)
        total = mom["m00"]
        if total <= 0:
            return None
        cx, cy = mom["m10"] / total, mom["m01"] / total
        mxx, myy, mxy = mom["mu20"] / total, mom["mu02"] / total, mom["mu11"] / total
        tr, det = mxx + myy, mxx * myy - mxy * mxy
        disc = max(tr * tr / 4 - det, 0.0) ** 0.5
        major, minor = tr / 2 + disc, max(tr / 2 - disc, 0.0)
        inner = ((labels[y0:y1, x0:x1] == k) & (wgt >= 0.5)).view(np.uint8)
        if cv2.countNonZero(inner):
            mx, my = cv2.mean(x[y0:y1, x0:x1], inner)[0], cv2.mean(y[y0:y1, x0:x1], inner)[0]
        else:
            core_mask = comp_box.view(np.uint8)
            mx = cv2.mean(x[by:by + bh, bx:bx + bw], core_mask)[0]
            my = cv2.mean(y[by:by + bh, bx:bx + bw], core_mask)[0]
        uc, vc = x0 + cx, y0 + cy
        radius = math.sqrt(total / math.pi)
        glare = 0.0
        if win.max() >= 250:  # something clips: is it a highlight around the dot?
            coloured = labels > 0
            coloured[oy:oy1, ox:ox1] |= lab2 == j
            glare = self._highlight(win, coloured, uc, vc, radius)
        return Blob(name, u0 + uc, v0 + vc, total, (minor / major) ** 0.5 if major > 0 else 0.0, clipped,
                    math.degrees(math.atan2(my, mx)) % 360.0, math.hypot(mx, my), glare, twins,
                    (float(plate[0]), float(plate[1]), float(plate[2])), core)

    def _highlight(self, win: np.ndarray, coloured: np.ndarray, uc: float, vc: float, radius: float) -> float:
        """The fraction of the plate in a ring around the dot (1.0 to 1.8 radii) that is clipped white.

        The chroma weight does not see light added evenly to all channels (a highlight, a reflection), until it
        clips: then the dot's side under it loses its colour and the centroid moves away.  A clipping highlight
        on the dot shows in the ring around it; a label, screw or bright edge further out does not count."""
        hh, ww = coloured.shape
        yy, xx = np.ogrid[0:hh, 0:ww]
        r2 = (xx - uc) ** 2 + (yy - vc) ** 2
        ring = (r2 >= radius ** 2) & (r2 <= (1.8 * radius) ** 2) & ~coloured
        n = int(ring.sum())
        if n < 16:
            return 0.0
        return float(np.count_nonzero(win.max(axis=2)[ring] >= 250)) / n

    def acquire(self, image: np.ndarray, dot_px: float | None = None) -> list[Blob]:
        """All dot-like coloured blobs in the frame: found at half resolution against a local background (a
        median over a few dot diameters), then measured at full resolution.  Each is named after the nearest
        known colour within tolerance, or left unnamed ("") when there are no colours yet (learning)."""
        p = self.p
        h, w = image.shape[:2]
        dot_px = dot_px or 0.05 * w
        quarter = cv2.resize(image, (w // 4, h // 4), interpolation=cv2.INTER_AREA)
        k = max(5, int(dot_px / 4 * 2) | 1)
        background = cv2.resize(cv2.medianBlur(quarter, k), (w // 2, h // 2), interpolation=cv2.INTER_LINEAR)
        small = cv2.resize(image, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        plate = cv2.max(background, 6).astype(np.float32)
        d = cv2.subtract(small, background, dtype=cv2.CV_32F)
        x, y = cv2.split(cv2.transform(cv2.divide(d, plate), OPPONENT))
        db, dg, dr = cv2.split(d)
        contrast = cv2.max(cv2.max(db, dg), dr) - cv2.min(cv2.min(db, dg), dr)
        chroma = cv2.magnitude(x, y)
        mask = (chroma >= p.acquire_rel_floor) & (contrast >= p.acquire_abs_floor)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
        found: list[Blob] = []
        for i in range(1, n):
            area = stats[i, cv2.CC_STAT_AREA] * 4
            bw, bh = stats[i, cv2.CC_STAT_WIDTH], stats[i, cv2.CC_STAT_HEIGHT]
            if not (p.min_area_px <= area <= p.max_area_px) or max(bw, bh) > 3 * min(bw, bh):
                continue
            bx, by = stats[i, cv2.CC_STAT_LEFT], stats[i, cv2.CC_STAT_TOP]
            # One seed per hue the component carries: near a plate's corner the local median may be part dot and
            # part background, and the component then carries a fringe of another hue beside the dot.
            comp = labels[by:by + bh, bx:bx + bw] == i
            px, py = x[by:by + bh, bx:bx + bw][comp], y[by:by + bh, bx:bx + bw][comp]
            hues = np.degrees(np.arctan2(py, px)) % 360.0
            ys, xs = np.nonzero(comp)
            for sector in range(0, 360, 60):
                near = np.abs(wrap(hues - sector, 360.0)) <= 40.0
                if near.sum() < max(0.25 * len(hues), p.min_area_px / 8):
                    continue
                hue = math.degrees(math.atan2(float(py[near].mean()), float(px[near].mean()))) % 360.0
                name, tol = "", None
                if self.colours:
                    colour = min(self.colours, key=lambda c: hue_distance(hue, c.hue_deg))
                    if hue_distance(hue, colour.hue_deg) > p.hue_tolerance_deg:
                        continue
                    name, hue = colour.name, colour.hue_deg
                else:
                    tol = 20.0
                cu, cv = (bx + xs[near].mean()) * 2 + 0.5, (by + ys[near].mean()) * 2 + 0.5
                diameter = 4.0 * math.sqrt(near.sum() / math.pi)  # full-resolution px
                blob = self.measure(image, hue, cu, cv, int(1.1 * diameter) + 6, name, tol)
                if (blob is not None and blob.area >= p.min_area_px
                        and not any(abs(b.u - blob.u) + abs(b.v - blob.v) < 3 for b in found)):
                    found.append(blob)
        return found
