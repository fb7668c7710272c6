"""A second, independent renderer of the EM's bottom plate, so the encoder is not judged only by the model it was
tuned on (rig/camera.py).  Nothing here is shared with rig/: different plates, camera model and technique.

Technique: the plate is painted once as a texture in its own frame (mm, 8 texels/mm): a reflectance layer (card,
ink, anodised metal, stickers, screws, a label, a cable lying on it), an emission layer (LEDs: a core that clips
and a halo) and four bevel-edge masks.  Each frame maps every pixel back through OpenCV's lens model (k1, k2,
p1, p2 about an off-centre principal point) onto the plate plane and into the texture (`cv2.remap`), averaged over
sub-exposures for motion blur; the edges shine as the lamp's reflection follows their normal.  Around the plate is
a cluttered, partly coloured background (the balance's structure, cables, connectors and tape in the dots' own
hues), fixed in the image.  Then the lamp: level drift and flicker, a colour drift, vignetting; shot and read
noise; 8-bit clipping.  The camera sits below the plate (mirrored view) or above it (`mirrored=False`).

Truth: the camera angle of every frame (counter-clockwise in the displayed image, of the plate's +X axis; plus an
arbitrary constant the encoder cannot know) and every dot's pixel position (the projection of its centre).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

TEXELS_PER_MM = 8.0
FOURCC = {"huffyuv": "HFYU", "mjpg": "MJPG"}
# Ink / sticker colours (BGR, as reflectance 0..1) and LED emission colours, by hue name.
INK = {"red": (0.16, 0.16, 0.78), "orange": (0.10, 0.42, 0.88), "yellow": (0.12, 0.80, 0.85),
       "green": (0.30, 0.62, 0.12), "cyan": (0.78, 0.70, 0.10), "blue": (0.75, 0.30, 0.08),
       "magenta": (0.62, 0.15, 0.70)}
LED = {"red": (0.05, 0.10, 1.0), "orange": (0.02, 0.45, 1.0), "yellow": (0.05, 0.85, 0.95),
       "green": (0.15, 1.0, 0.05), "cyan": (1.0, 0.85, 0.05), "blue": (1.0, 0.25, 0.05),
       "magenta": (0.95, 0.10, 0.85)}


@dataclass(frozen=True)
class PlateDot:
    hue: str  # key of INK / LED
    x_mm: float  # plate frame, y up seen from +Z
    y_mm: float
    diameter_mm: float


@dataclass(frozen=True)
class Scene:
    """One plate in one setting.  `kind`: "card" (white card, ink), "metal" (dark anodised aluminium with
    stickers and shiny bevelled edges), "led" (dark board with LEDs)."""

    kind: str = "card"
    hues: tuple[str, ...] = ("red", "green", "yellow", "blue")
    dot_px: float = 24.0  # dot diameter in pixels (8-40 at 640x480)
    motion: str = "spin45"  # spin45 | spin10 | slew | static
    mirrored: bool = True  # camera below the plate looking up
    seconds: float = 1.5
    seed: int = 0
    width: int = 640
    height: int = 480
    fps: float = 30.0
    focal_px: float = 700.0
    principal: tuple[float, float] = (326.4, 233.1)
    distortion: tuple[float, float, float, float] = (-0.14, 0.06, 4e-4, -3e-4)  # k1, k2, p1, p2
    distance_mm: float = 255.0
    axis_mm: tuple[float, float] = (4.2, -3.1)  # rotation axis in the camera frame (x right, y down)
    plate_offset_mm: tuple[float, float] = (0.9, -0.6)  # plate centre from the axis, plate frame
    plate_half_mm: float = 52.0
    exposure_s: float = 0.010
    lamp_drift: float = -0.25  # fractional lamp level change over the clip
    lamp_colour_drift: tuple[float, float, float] = (-0.12, 0.0, 0.14)  # B, G, R gain change over the clip
    flicker: float = 0.05  # lamp level ripple (mains beating with the frame rate) plus random jitter
    vignetting: float = 0.35
    cable_on_plate: bool = True
    aruco: bool = False  # an ArUco marker (60 mm, on a white backing) instead of the dots: the benchmark's peer

    def with_(self, **kw) -> Scene:
        return replace(self, **kw)


@dataclass
class Clip:
    scene: Scene
    frames: list[np.ndarray]
    times: np.ndarray
    camera_angle_deg: np.ndarray  # truth (up to a constant), per frame
    dot_pixels: np.ndarray  # (frames, dots, 2) u, v of each dot's centre
    dots: tuple[PlateDot, ...] = field(default=())
    axis_pixel: tuple[float, float] = (0.0, 0.0)  # where the rotation axis is in the image

    @property
    def dot_area_px(self) -> np.ndarray:
        k = self.scene.focal_px / self.scene.distance_mm
        return np.array([math.pi * (d.diameter_mm * k / 2) ** 2 for d in self.dots])


def layout(scene: Scene) -> tuple[PlateDot, ...]:
    """Dots at random places on the plate (not only corners), clear of each other and of the screws, the
    label and the cable; the diameter varies +-15 % around the scene's."""
    rng = np.random.default_rng(1000 + scene.seed)
    k = scene.focal_px / scene.distance_mm
    base = scene.dot_px / k
    half = scene.plate_half_mm
    dots: list[PlateDot] = []
    keep_out = _keep_out(scene)
    while len(dots) < len(scene.hues):
        d = base * rng.uniform(0.85, 1.15)
        lim = half - 0.9 * d - 3.0
        x, y = rng.uniform(-lim, lim, 2)
        if math.hypot(x, y) < 12.0:
            continue  # not on the axis: a dot there carries no angle
        if any(math.hypot(x - o.x_mm, y - o.y_mm) < 1.4 * (d + o.diameter_mm) / 2 + 6 for o in dots):
            continue
        if any(math.hypot(x - kx, y - ky) < kr + 0.8 * d for kx, ky, kr in keep_out):
            continue
        dots.append(PlateDot(scene.hues[len(dots)], float(x), float(y), float(d)))
    return tuple(dots)


def _keep_out(scene: Scene) -> list[tuple[float, float, float]]:
    """Screws (corners), the label (one side) and the cable (a band across): circles dots keep clear of."""
    h = scene.plate_half_mm
    out = [(sx * (h - 7), sy * (h - 7), 6.0) for sx in (-1, 1) for sy in (-1, 1)]
    out += [(x, -h + 12, 10.0) for x in (-16, -4, 8)]  # the label
    if scene.cable_on_plate:
        out += [(x, 0.45 * x + 6, 6.0) for x in np.linspace(-h, h, 16)]
    return out


def _truth_angle(scene: Scene, theta: float) -> float:
    return math.degrees(-theta if scene.mirrored else theta) + 17.0  # + the mounting's yaw


def trajectory(scene: Scene, t: float) -> tuple[float, float]:
    """theta (rad) and rate (rad/s) about SBF-Z at time t."""
    if scene.motion == "static":
        return 0.3, 0.0
    if scene.motion in ("spin45", "spin10"):
        w = math.radians(45.0 if scene.motion == "spin45" else 10.0)
        return 0.3 + w * t, w
    if scene.motion == "slew":  # 40 deg cosine slew over the clip
        a, T = math.radians(40.0), scene.seconds
        return 0.3 + a * 0.5 * (1 - math.cos(math.pi * t / T)), a * 0.5 * math.pi / T * math.sin(math.pi * t / T)
    raise ValueError(f"unknown motion {scene.motion!r}")


class PlateRenderer:
    def __init__(self, scene: Scene) -> None:
        self.s = s = scene
        self.rng = np.random.default_rng(scene.seed)
        self.dots = layout(scene)
        self.K = np.array([[s.focal_px, 0, s.principal[0]], [0, s.focal_px, s.principal[1]], [0, 0, 1.0]])
        self.D = np.array(s.distortion + (0.0,))
        u, v = np.meshgrid(np.arange(s.width, dtype=np.float32), np.arange(s.height, dtype=np.float32))
        pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        und = cv2.undistortPoints(pts.astype(np.float64), self.K, self.D, None, None, np.eye(3),
                                  (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-9)).reshape(
            s.height, s.width, 2)
        # Display coordinates (x right, y up) on the plate plane, mm, about the rotation axis.
        self.dx = (und[..., 0] * s.distance_mm - s.axis_mm[0]).astype(np.float32)
        self.dy = (-(und[..., 1] * s.distance_mm - s.axis_mm[1])).astype(np.float32)
        r2 = ((u - s.width / 2) ** 2 + (v - s.height / 2) ** 2) / ((s.width / 2) ** 2 + (s.height / 2) ** 2)
        self.vignette = (1.0 - s.vignetting * r2).astype(np.float32)[..., None]
        self._paint()
        self.background = self._background()

    # --- geometry ---------------------------------------------------------------------------
    def _to_plate(self, theta: float, roi: tuple[slice, slice]) -> tuple[np.ndarray, np.ndarray]:
        """Plate-frame coordinates (mm) of every pixel's ray in the window at rotation theta."""
        s = self.s
        dx, dy = self.dx[roi], self.dy[roi]
        a = math.radians(_truth_angle(s, theta))  # display angle of the plate's +X axis
        c, sn = math.cos(a), math.sin(a)
        px = c * dx + sn * dy
        py = -sn * dx + c * dy
        if s.mirrored:
            py = -py
        return px - np.float32(s.plate_offset_mm[0]), py - np.float32(s.plate_offset_mm[1])

    def project(self, x_mm: float, y_mm: float, theta: float) -> tuple[float, float]:
        """Plate-frame point -> distorted pixel (u, v)."""
        s = self.s
        x, y = x_mm + s.plate_offset_mm[0], y_mm + s.plate_offset_mm[1]
        if s.mirrored:
            y = -y
        a = math.radians(_truth_angle(s, theta))
        dx, dy = math.cos(a) * x - math.sin(a) * y, math.sin(a) * x + math.cos(a) * y
        X, Y = dx + s.axis_mm[0], -dy + s.axis_mm[1]
        p, _ = cv2.projectPoints(np.array([[X, Y, s.distance_mm]]), np.zeros(3), np.zeros(3), self.K, self.D)
        return float(p[0, 0, 0]), float(p[0, 0, 1])

    # --- the plate texture --------------------------------------------------------------------
    def _paint(self) -> None:
        s, rng, T = self.s, self.rng, TEXELS_PER_MM
        margin = 6.0
        half = s.plate_half_mm + margin
        n = int(round(2 * half * T))
        self.tex_half = half
        yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
        x = (xx + 0.5) / T - half
        y = half - (yy + 0.5) / T
        h = s.plate_half_mm
        corner = 4.0  # rounded corners
        qx, qy = np.maximum(np.abs(x) - (h - corner), 0), np.maximum(np.abs(y) - (h - corner), 0)
        inside = np.clip((corner - np.hypot(qx, qy)) * T + 0.5, 0, 1)
        alpha = inside
        refl = np.empty((n, n, 3), np.float32)
        emit = np.zeros((n, n, 3), np.float32)
        if s.kind == "card":
            refl[:] = (0.80, 0.83, 0.85)
            refl += rng.normal(0, 0.012, (n, n, 1)).astype(np.float32)  # paper
        elif s.kind == "metal":
            refl[:] = (0.17, 0.16, 0.15)
            streak = rng.normal(0, 0.02, (1, n, 1)).astype(np.float32)  # brushed: streaks along y
            refl += cv2.GaussianBlur(streak, (0, 0), 2.0).reshape(1, n, 1) + rng.normal(0, 0.006, (n, n, 1))
        else:  # led board: matte black solder mask
            refl[:] = (0.09, 0.10, 0.09)
        # Bevel edges (metal): four masks, lit later according to their normal and the lamp.
        bevel = 2.2 if s.kind == "metal" else 0.0
        self.edges = np.zeros((n, n, 4), np.float32)
        if bevel:
            for k, (ex, ey) in enumerate(((1, 0), (0, 1), (-1, 0), (0, -1))):
                d = h - (x * ex + y * ey)
                self.edges[..., k] = np.clip((bevel - d) * T, 0, 1) * (np.abs(x * ey - y * ex) < h - 0.5)
        # Screws: grey heads with a cross slot (shiny on metal).
        for sx in (-1, 1):
            for sy in (-1, 1):
                cx, cy = sx * (h - 7), sy * (h - 7)
                disc = np.clip((3.2 - np.hypot(x - cx, y - cy)) * T + 0.5, 0, 1)[..., None]
                head = 0.55 + 0.3 * np.exp(-((x - cx - 0.8) ** 2 + (y - cy - 0.8) ** 2) / 1.5)[..., None]
                refl += disc * (head - refl)
                slot = ((np.abs(x - cx) < 0.4) | (np.abs(y - cy) < 0.4)) & (np.hypot(x - cx, y - cy) < 2.4)
                refl[slot] *= 0.3
        # The label: a white sticker with black print.
        lx0, lx1, ly0, ly1 = -24.0, 16.0, -h + 5.0, -h + 19.0
        box = ((x > lx0) & (x < lx1) & (y > ly0) & (y < ly1))
        refl[box] = (0.88, 0.89, 0.90)
        canvas = np.zeros((n, n), np.uint8)
        org = (int((lx0 + 2 + half) * T), int((half - ly0 - 4) * T))
        cv2.putText(canvas, "TSat EM-2 S/N 004", org, cv2.FONT_HERSHEY_SIMPLEX, 0.07 * T, 255, max(1, int(T / 4)),
                    cv2.LINE_AA)
        cv2.putText(canvas, "-Z", (org[0], org[1] - int(6 * T)), cv2.FONT_HERSHEY_SIMPLEX, 0.08 * T, 255,
                    max(1, int(T / 4)), cv2.LINE_AA)
        refl *= 1.0 - (canvas.astype(np.float32) / 255.0 * 0.9)[..., None]
        # A cable lying on the plate: a dark soft band with a faint sheen, clear of the dots.
        if s.cable_on_plate:
            pts = np.array([[(xc + half) * T, (half - (0.45 * xc + 6 + 2.0 * math.sin(xc / 9))) * T]
                            for xc in np.linspace(-h - 4, h + 4, 40)], np.int32)
            band = np.zeros((n, n), np.uint8)
            cv2.polylines(band, [pts], False, 255, int(4.0 * T), cv2.LINE_AA)
            b = cv2.GaussianBlur(band.astype(np.float32) / 255.0, (0, 0), 0.4 * T)[..., None]
            refl += b * (np.float32(0.05) - refl)
            alpha = np.maximum(alpha, b[..., 0])  # it hangs a little over the edge
        if s.aruco:
            self._paint_marker(refl, x, y)
        # The dots.
        for dot in () if s.aruco else self.dots:
            r = dot.diameter_mm / 2
            dist = np.hypot(x - dot.x_mm, y - dot.y_mm)
            cov = np.clip((r - dist) * T + 0.5, 0, 1)[..., None]
            if s.kind == "led":
                colour = np.array(LED[dot.hue], np.float32)
                package = np.clip((0.35 * r - dist) * T + 0.5, 0, 1)[..., None]
                refl += package * (np.float32(0.7) - refl)  # the white LED package, seen when dark
                glow = np.exp(-(dist / (0.5 * r)) ** 2)[..., None]
                emit += glow * colour * 1.1 + np.exp(-(dist / (0.18 * r)) ** 2)[..., None] * 1.6  # halo, white core
            else:
                ink = np.array(INK[dot.hue], np.float32)
                if s.kind == "metal":  # vinyl sticker: a little brighter towards the middle, glossy
                    ink = ink * 1.05
                else:  # ink: slightly uneven, a darker rim where it dried
                    ink = ink * (1.0 - 0.06 * np.clip(1 - (r - dist) / 0.6, 0, 1)[..., None])
                refl += cov * (ink - refl)
        refl = np.clip(refl, 0, 1)
        # Pre-filter to the pixel footprint (a texel is ~1/3 px): what the optics and the pixel area do.
        sigma = 0.55 * T / (s.focal_px / s.distance_mm) + 0.3 * T / 3
        self.refl = cv2.GaussianBlur(np.dstack([refl, alpha]).astype(np.float32), (0, 0), sigma)
        self.emit = cv2.GaussianBlur(emit, (0, 0), sigma)
        self.edges = cv2.GaussianBlur(self.edges, (0, 0), sigma)

    MARKER_MM = 60.0

    def _paint_marker(self, refl: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
        """DICT_4X4_50 id 7, centred on the plate, its x axis along the plate's +X, printed so that it reads
        correctly from where the camera is (mirrored when the camera is below)."""
        side = self.MARKER_MM
        backing = (np.abs(x) < side / 2 + 8) & (np.abs(y) < side / 2 + 8)
        refl[backing] = (0.86, 0.87, 0.88)
        texels = int(round(side * TEXELS_PER_MM))
        marker = cv2.aruco.generateImageMarker(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), 7, texels)
        if self.s.mirrored:
            marker = marker[::-1]
        n = refl.shape[0]
        c0 = (n - texels) // 2
        window = refl[c0:c0 + texels, c0:c0 + texels]
        window *= (0.07 + 0.93 * marker.astype(np.float32) / 255.0)[..., None]

    def _background(self) -> np.ndarray:
        """What is around the plate: chamber ceiling, the balance's bars, cables, coloured connectors and tape."""
        s, rng = self.s, np.random.default_rng(500 + self.s.seed)
        h, w = s.height, s.width
        bg = np.empty((h, w, 3), np.float32)
        gy = np.linspace(0.18, 0.30, h, dtype=np.float32)[:, None, None]
        bg[:] = gy * np.array([1.0, 1.0, 0.95], np.float32)
        bg += rng.normal(0, 0.02, (h // 8, w // 8, 1)).repeat(8, 0).repeat(8, 1).astype(np.float32)
        canvas = (bg * 255).astype(np.uint8)
        for k in range(3):  # the balance's aluminium bars
            y0 = int(rng.uniform(0, h))
            cv2.line(canvas, (0, y0), (w, int(y0 + rng.uniform(-80, 80))), (150, 150, 155), int(rng.uniform(10, 25)))
        for k in range(4):  # cables: black and red
            pts = np.cumsum(rng.normal(0, 30, (8, 2)), axis=0) + rng.uniform(0, [w, h])
            col = (20, 20, 25) if k % 2 else (30, 40, 170)
            cv2.polylines(canvas, [pts.astype(np.int32)], False, col, int(rng.uniform(4, 9)), cv2.LINE_AA)
        names = list(INK)
        for k in range(10):  # connectors, tape, labels: some round, in the dots' hues
            c = tuple(int(255 * v) for v in INK[names[k % len(names)]])
            u, v = int(rng.uniform(0, w)), int(rng.uniform(0, h))
            if k % 2:
                cv2.circle(canvas, (u, v), int(rng.uniform(4, 16)), c, -1, cv2.LINE_AA)
            else:
                cv2.rectangle(canvas, (u, v), (u + int(rng.uniform(10, 40)), v + int(rng.uniform(6, 20))), c, -1)
        return canvas.astype(np.float32) / 255.0

    # --- frames ---------------------------------------------------------------------------------
    def _sample(self, tex: np.ndarray, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        mx = (px + np.float32(self.tex_half)) * np.float32(TEXELS_PER_MM) - 0.5
        my = (np.float32(self.tex_half) - py) * np.float32(TEXELS_PER_MM) - 0.5
        return cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def lamp(self, t: float) -> np.ndarray:
        s = self.s
        f = t / max(s.seconds, 1e-9)
        level = (1.0 + s.lamp_drift * f) * (1.0 + s.flicker * math.sin(2 * math.pi * 3.7 * t)
                                             + 0.3 * s.flicker * self.rng.uniform(-1, 1))
        colour = 1.0 + np.array(s.lamp_colour_drift) * f
        return (level * colour).astype(np.float32)

    def _roi(self, theta: float) -> tuple[slice, slice]:
        """The image window the plate can cover (its circumscribed circle, plus the blur): only there is the
        texture sampled."""
        s = self.s
        u, v = self.project(0.0, 0.0, theta)
        r = (s.plate_half_mm + 8.0) * 1.45 * s.focal_px / s.distance_mm + 4
        return (slice(max(0, int(v - r)), min(s.height, int(v + r) + 1)),
                slice(max(0, int(u - r)), min(s.width, int(u + r) + 1)))

    def render(self, t: float) -> np.ndarray:
        s = self.s
        theta, omega = trajectory(s, t)
        blur_px = abs(omega) * s.exposure_s * s.plate_half_mm * 1.42 * s.focal_px / s.distance_mm
        n = max(1, math.ceil(blur_px / 0.4))
        roi = self._roi(theta)
        refl = emit = edges = None
        for k in range(n):
            th = theta + ((k + 0.5) / n - 0.5) * omega * s.exposure_s
            px, py = self._to_plate(th, roi)
            r = self._sample(self.refl, px, py)
            refl = r if refl is None else refl + r
            if s.kind == "led":
                e = self._sample(self.emit, px, py)
                emit = e if emit is None else emit + e
            if s.kind == "metal":
                spec = self._sample(self.edges, px, py) @ self._edge_light(th)
                edges = spec if edges is None else edges + spec
        lamp = self.lamp(t)
        img = self.background * (lamp * 0.8) * self.vignette
        refl = refl / n
        alpha = refl[..., 3:4]
        vig = self.vignette[roi]
        plate = refl[..., :3] * (lamp * 0.95)
        if emit is not None:
            plate += emit / n
        if edges is not None:
            plate += (edges / n)[..., None] * lamp
        img[roi] = alpha * plate * vig + (1 - alpha) * img[roi]
        img = img * 255.0
        img += self.rng.normal(0, 1.0, img.shape).astype(np.float32) * np.sqrt(2.0 + 0.02 * np.maximum(img, 0))
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)

    def _edge_light(self, theta: float) -> np.ndarray:
        """Brightness of the four bevels: the lamp's reflection is strong when an edge faces it (Phong)."""
        base = math.radians(_truth_angle(self.s, theta))
        return np.array([0.12 + 2.5 * max(0.0, math.cos(base + k * math.pi / 2 - 0.6)) ** 12 for k in range(4)],
                        np.float32)

    def clip(self) -> Clip:
        s = self.s
        n = int(round(s.seconds * s.fps))
        times = np.arange(n) / s.fps
        frames, truth, pix = [], [], []
        for t in times:
            theta, _ = trajectory(s, t)
            frames.append(self.render(t))
            truth.append(_truth_angle(s, theta))
            pix.append([self.project(d.x_mm, d.y_mm, theta) for d in self.dots])
        axis = self.project(-s.plate_offset_mm[0], -s.plate_offset_mm[1], 0.0)
        return Clip(s, frames, times, np.array(truth), np.array(pix), self.dots, axis)


def render_clip(scene: Scene) -> Clip:
    return PlateRenderer(scene).clip()


def write_clip(clip: Clip, path: str | Path, codec: str) -> Path:
    """A real video file, as a camera pipeline would record it."""
    path = Path(path)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*FOURCC[codec]), clip.scene.fps,
                             (clip.scene.width, clip.scene.height))
    if not writer.isOpened():
        raise RuntimeError(f"cannot write {codec} to {path}")
    for f in clip.frames:
        writer.write(f)
    writer.release()
    return path


# The matrix: every plate kind, 3 to 6 hues in any order and places, dots 8 to 40 px, mirrored or not, at rest,
# turning slowly, slewing and at 45 deg/s.
MATRIX: dict[str, Scene] = {
    "card4-spin45": Scene("card", ("blue", "red", "yellow", "green"), 24.0, "spin45", seed=1),
    "card6-small": Scene("card", ("magenta", "yellow", "cyan", "red", "green", "blue"), 12.0, "spin10",
                         mirrored=False, seed=2),
    "card3-large": Scene("card", ("orange", "cyan", "magenta"), 40.0, "slew", seed=3),
    "metal5-spin45": Scene("metal", ("green", "red", "blue", "yellow", "magenta"), 30.0, "spin45", seed=4),
    "metal4-tiny": Scene("metal", ("yellow", "blue", "red", "cyan"), 8.0, "spin10", seed=5),
    "led4-spin45": Scene("led", ("red", "green", "blue", "yellow"), 16.0, "spin45", seed=6),
    "led6-large": Scene("led", ("cyan", "magenta", "orange", "green", "blue", "red"), 36.0, "slew",
                        mirrored=False, seed=7),
}
