"""Colour-dot detection with sub-pixel centroids.

Why saturation is the weight: on a light plate an edge pixel is a mix of ink and plate, and
HSV saturation S = (max - min) / max of that mix is linear in the ink's coverage and
*independent of the light level*, so the S-weighted centroid is unbiased by vignetting,
dimming and white-balance gradients across a dot (a brightness- or chroma-weighted centroid
is not).  A specular glare washes a dot out (S falls) instead of moving it, and a dark cable
removes pixels (V below the floor) instead of adding false ones; both then show up as a dot
of the wrong area or shape, which `Blob.trustworthy` rejects.

Hue gives identity: each pixel counts only for the dot colour whose hue it is near.

Both assume a neutral plate, which a lamp of another colour temperature breaks (a warm lamp
makes a white plate orange, i.e. saturated).  So every frame is first white-balanced on the
plate itself (`plate_white_balance`): the bright half of a sparse probe is mostly plate.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vision.plate import HUE_RANGE, DotColour, hue_distance


@dataclass(frozen=True)
class DetectorParams:
    s_floor: float = 40.0  # saturation below this is plate, not ink (0..255)
    v_floor: float = 25.0  # darker pixels carry no reliable hue (cable, black frame)
    edge_band: tuple[float, float] = (0.3, 0.7)  # of the dot's core saturation: the weight ramps 0 -> 1
    chroma_floor: float = 15.0  # max - min DN: dark JPEG blocks have high S but little chroma
    hue_tolerance: float = 14.0  # OpenCV hue units either side of the dot's hue
    min_area_px: float = 12.0  # smallest dot considered, full-resolution pixels
    max_area_px: float = 20000.0
    area_tolerance: float = 0.15  # trusted dot area within this fraction of the expected
    min_roundness: float = 0.8  # minor/major second-moment ratio of a trusted dot
    max_highlight: float = 0.15  # plate near a trusted dot no brighter than this over its level (clean: < 0.1)


@dataclass(frozen=True)
class Blob:
    name: str
    u: float  # sub-pixel centroid, image pixels (x right, y down)
    v: float
    area: float  # coverage-weighted area, px
    roundness: float  # sqrt(minor/major) of the weighted second moments; 1 for a disc
    clipped: bool  # touches the search window or the image border: its centroid is suspect
    hue: float
    glare: float = 0.0  # brightest plate pixels near the dot over their median, minus 1: a highlight

    def trustworthy(self, expected_area: float | None, p: DetectorParams) -> bool:
        if self.clipped or self.roundness < p.min_roundness or self.glare > p.max_highlight:
            return False
        return expected_area is None or abs(self.area / expected_area - 1.0) <= p.area_tolerance


WhiteBalance = tuple[float, float, float]


def plate_white_balance(image: np.ndarray) -> WhiteBalance:
    """Per-channel gains (B, G, R) that make the plate neutral.

    The plate is the large bright surface (about 30 % of a frame); dots cover a few percent
    of it, so the per-channel median over the brightest fifth of a sparse probe is the
    plate's colour.  A 1/16 probe (1200 pixels at 640x480) is plenty and costs ~50 us."""
    probe = image[::16, ::16].reshape(-1, 3)
    level = probe.max(axis=1)
    k = int(0.8 * (len(level) - 1))
    bright = probe[level >= np.partition(level, k)[k]]
    if len(bright) < 8:
        return (1.0, 1.0, 1.0)
    med = np.median(bright, axis=0).astype(float)
    if med.min() < 8:  # too dark to tell (black frame, cable over everything)
        return (1.0, 1.0, 1.0)
    g = med.mean() / med
    return (float(g[0]), float(g[1]), float(g[2]))


def _balance(image: np.ndarray, gains: WhiteBalance) -> np.ndarray:
    if gains == (1.0, 1.0, 1.0):
        return image
    return cv2.transform(image, np.diag(np.asarray(gains, np.float32)))  # saturating, 10x cv2.multiply


def _highlight(val: np.ndarray, plate: np.ndarray) -> float:
    """How far the brightest plate pixels in a window stand above the plate's level there.

    A specular highlight near a dot desaturates its near side and drags the centroid away;
    the plate around it shows the highlight plainly.  Dark pixels (background, cable) are left
    out, so only the lit plate sets the level.  Quantiles from a histogram: 10x np.partition."""
    hist = _histogram(val, plate)
    if hist.sum() < 16:
        return 0.0
    top = _quantile(hist, 0.98)
    lit = hist.copy()
    lit[: int(0.5 * top)] = 0
    level = _quantile(lit, 0.5)
    return top / level - 1.0 if level > 0 else 0.0


def _histogram(channel: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return cv2.calcHist([channel], [0], mask.view(np.uint8), [256], [0, 256]).ravel()


def _quantile(hist: np.ndarray, q: float) -> float:
    """The q-quantile (0..1) of 8-bit values from their histogram."""
    cum = np.cumsum(hist)
    return float(np.searchsorted(cum, q * cum[-1]))


def _hue_mask(h: np.ndarray, centre: float, tol: float) -> np.ndarray:
    d = np.abs(h.astype(np.int16) - int(round(centre))) % int(HUE_RANGE)
    return np.minimum(d, int(HUE_RANGE) - d) <= tol


class DotDetector:
    def __init__(self, colours: tuple[DotColour, ...], params: DetectorParams | None = None) -> None:
        self.colours = colours
        self.p = params or DetectorParams()

    def _ink(self, sat: np.ndarray, val: np.ndarray) -> np.ndarray:
        """Pixels that can be ink: saturated, bright enough to have a hue, and truly coloured."""
        chroma = sat.astype(np.uint16) * val  # = (max - min) * 255
        return (sat >= self.p.s_floor) & (val >= self.p.v_floor) & (chroma >= int(self.p.chroma_floor * 255))

    def measure(self, image: np.ndarray, colour: DotColour, u: float, v: float, half: int,
                gains: WhiteBalance = (1.0, 1.0, 1.0)) -> Blob | None:
        """The dot of this colour nearest (u, v) within a square window of +-half px."""
        h, w = image.shape[:2]
        u0, v0 = max(0, int(u) - half), max(0, int(v) - half)
        u1, v1 = min(w, int(u) + half + 1), min(h, int(v) + half + 1)
        if u1 - u0 < 3 or v1 - v0 < 3:
            return None
        hsv = cv2.cvtColor(_balance(image[v0:v1, u0:u1], gains), cv2.COLOR_BGR2HSV)
        hue, sat, val = hsv[..., 0], hsv[..., 1], hsv[..., 2]
        mask = self._ink(sat, val) & _hue_mask(hue, colour.hue, self.p.hue_tolerance)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
        if n < 2:
            return None
        areas = stats[1:, cv2.CC_STAT_AREA]
        k = 1 + int(np.argmax(areas))
        if areas[k - 1] < self.p.min_area_px:
            return None
        x, y, bw, bh = (int(stats[k, i]) for i in range(4))
        comp = labels[y : y + bh, x : x + bw] == k
        sat_box = sat[y : y + bh, x : x + bw]
        core = _quantile(_histogram(np.ascontiguousarray(sat_box), comp), 0.9)  # the ink's own saturation
        s = sat_box.astype(np.float32)
        lo, hi = self.p.edge_band[0] * core, self.p.edge_band[1] * core
        wgt = np.clip((s - np.float32(lo)) * np.float32(1.0 / max(hi - lo, 1.0)), 0, 1)
        wgt[~comp] = 0
        mom = cv2.moments(wgt)
        total = mom["m00"]
        if total <= 0:
            return None
        cx, cy = mom["m10"] / total, mom["m01"] / total
        mxx, myy, mxy = mom["mu20"] / total, mom["mu02"] / total, mom["mu11"] / total
        tr, det = mxx + myy, mxx * myy - mxy * mxy
        disc = max(tr * tr / 4 - det, 0.0) ** 0.5
        major, minor = tr / 2 + disc, max(tr / 2 - disc, 0.0)
        clipped = (x == 0 or y == 0 or x + bw == u1 - u0 or y + bh == v1 - v0)
        d = (hue[y : y + bh, x : x + bw][comp].astype(np.int16) - int(round(colour.hue)) + 90) % 180 - 90
        mean_hue = (colour.hue + float(d.mean())) % HUE_RANGE
        return Blob(colour.name, u0 + x + cx, v0 + y + cy, total, (minor / major) ** 0.5 if major > 0 else 0.0,
                    clipped, mean_hue, _highlight(val, sat < self.p.s_floor))

    def acquire(self, image: np.ndarray, gains: WhiteBalance = (1.0, 1.0, 1.0)) -> dict[str, list[Blob]]:
        """Search the whole frame (at half resolution) for dot candidates, refined at full."""
        small = cv2.resize(image, (image.shape[1] // 2, image.shape[0] // 2), interpolation=cv2.INTER_AREA)
        hsv = cv2.cvtColor(_balance(small, gains), cv2.COLOR_BGR2HSV)
        ink = self._ink(hsv[..., 1], hsv[..., 2]).view(np.uint8)
        n, labels, stats, centroids = cv2.connectedComponentsWithStats(ink, connectivity=8)
        found: dict[str, list[Blob]] = {c.name: [] for c in self.colours}
        for k in range(1, n):
            area = stats[k, cv2.CC_STAT_AREA] * 4
            bw, bh = stats[k, cv2.CC_STAT_WIDTH], stats[k, cv2.CC_STAT_HEIGHT]
            if not (self.p.min_area_px <= area <= self.p.max_area_px) or max(bw, bh) > 3 * min(bw, bh):
                continue
            x, y = stats[k, cv2.CC_STAT_LEFT], stats[k, cv2.CC_STAT_TOP]
            comp = labels[y : y + bh, x : x + bw] == k
            hues = hsv[y : y + bh, x : x + bw, 0][comp].astype(np.float32) * (2 * np.pi / HUE_RANGE)
            hue = float(np.angle(np.exp(1j * hues).mean()) * HUE_RANGE / (2 * np.pi)) % HUE_RANGE
            colour = min(self.colours, key=lambda c: hue_distance(hue, c.hue))
            if hue_distance(hue, colour.hue) > self.p.hue_tolerance:
                continue
            cu, cv = centroids[k] * 2 + 0.5
            blob = self.measure(image, colour, cu, cv, int(max(bw, bh) * 1.5) + 4, gains)
            if blob is not None:
                found[colour.name].append(blob)
        return found

