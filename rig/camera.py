"""Synthetic camera: the EM's bottom plate as the rig camera below it sees it.

It lets the real vision pipeline run with no camera, and gives it footage whose truth is known
exactly.  The model, in the order light takes through it:

* Plate: a light-grey square (the EM's -Z face, 100 mm) with four ink dots near the corners,
  red, green, yellow, blue, counter-clockwise about +Z from the +X corner.  The thesis (5.1.1)
  says only "near the corners"; we read "+X corner" as the first corner met turning
  counter-clockwise from +X, i.e. red at (+a, +a), green (-a, +a), yellow (-a, -a), blue (+a, -a).
  The plate may sit slightly off the rotation axis (``plate_offset_mm``).
* Rotation about SBF-Z by ``theta``.  The camera looks *up*, so a counter-clockwise turn seen
  from +Z is clockwise in the image: the camera angle (counter-clockwise in the displayed image
  of the plate's +X axis) is ``mount_yaw_deg - theta``.  That sign and zero are the camera's
  calibration, not a law: :meth:`SyntheticCamera.camera_angle_deg` gives the truth for it.
* Pinhole camera at ``plate_distance_mm`` with Brown radial distortion (k1, k2) about the image
  centre; the rotation axis is ``axis_offset_mm`` off the optical axis.
* Defocus (Gaussian, ``defocus_px``); exposure of ``exposure_s`` centred on ``t`` (motion blur by temporal
  supersampling of the dots).
* Lighting gain and white balance (optionally ramped), vignetting, additive specular glare
  spots, dark out-of-focus cables occluding part of the view, black frames (camera blackout),
  read noise (``noise_sigma``), 8-bit quantisation.

Frames are BGR uint8, as OpenCV would deliver them.  With ``plate = "aruco"`` the plate carries an
ArUco marker instead of the dots, for comparing against OpenCV's marker pose (bench/vision.py).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

Colour = tuple[float, float, float]

# The JPEG quality of the frames the rig publishes on camera/frame (rig/node.py): 90 costs a quarter less to encode
# and decode than OpenCV's default 95, and the encoder tracks the frames as well (bench/camera.py, rig/README.md).
JPEG_QUALITY = 90


@dataclass(frozen=True)
class Dot:
    """One ink dot: colour name, centre in the plate frame (SBF x, y, mm), BGR colour."""

    name: str
    x_mm: float
    y_mm: float
    bgr: Colour


def _standard_dots() -> tuple[Dot, ...]:
    a = 38.0  # mm from the plate centre along x and y: 12 mm from each edge of the 100 mm face
    return (
        Dot("red", a, a, (40.0, 45.0, 205.0)),
        Dot("green", -a, a, (70.0, 165.0, 45.0)),
        Dot("yellow", -a, -a, (45.0, 200.0, 215.0)),
        Dot("blue", a, -a, (195.0, 95.0, 35.0)),
    )


@dataclass(frozen=True)
class Glare:
    """A specular highlight (Gaussian, additive, saturating) fixed in the image for t0 <= t < t1."""

    u: float
    v: float
    radius_px: float = 22.0
    intensity: float = 230.0
    t0: float = 0.0
    t1: float = math.inf


@dataclass(frozen=True)
class Occluder:
    """A dark cable between camera and plate: a thick soft-edged segment in image pixels."""

    u0: float
    v0: float
    u1: float
    v1: float
    width_px: float = 30.0
    t0: float = 0.0
    t1: float = math.inf


@dataclass(frozen=True)
class LightRamp:
    """Lighting change: gain and white balance go linearly from the base values to these."""

    t0: float
    t1: float
    gain_end: float
    white_balance_end: Colour = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class CameraConfig:
    """Everything the renderer needs; defaults are a plausible 640x480 lab camera 250 mm below."""

    width: int = 640
    height: int = 480
    fps: float = 30.0
    focal_px: float = 760.0  # ~45 deg horizontal field of view at 640 px
    plate_distance_mm: float = 250.0  # -> 3.04 px/mm on the plate
    dist_k1: float = -0.08
    dist_k2: float = 0.02
    axis_offset_mm: tuple[float, float] = (3.5, -2.5)  # rotation axis vs optical axis, image-right / image-up
    plate_offset_mm: tuple[float, float] = (0.6, -0.4)  # plate centre vs rotation axis, plate frame
    mount_yaw_deg: float = 0.0  # camera angle of the plate's +X axis at theta = 0
    plate_half_mm: float = 50.0
    dot_radius_mm: float = 5.0
    plate_bgr: Colour = (205.0, 210.0, 212.0)
    background_bgr: Colour = (30.0, 32.0, 34.0)
    cable_bgr: Colour = (18.0, 18.0, 20.0)
    dots: tuple[Dot, ...] = field(default_factory=_standard_dots)
    exposure_s: float = 0.012
    gain: float = 1.0
    white_balance: Colour = (1.0, 1.0, 1.0)
    vignetting: float = 0.3  # fractional fall-off of light at the image corners
    defocus_px: float = 0.7  # Gaussian blur sigma of the optics (focus, lens quality), px
    noise_sigma: float = 2.0  # read noise, DN
    light_ramp: LightRamp | None = None
    glare: tuple[Glare, ...] = ()
    occluders: tuple[Occluder, ...] = ()
    blackouts: tuple[tuple[float, float], ...] = ()
    seed: int = 0
    # The plate's face: the ink dots, or (for the benchmark's peer) an ArUco marker printed mirrored so
    # that it reads correctly from below, centred on the plate, its x axis along the plate's +X.
    plate: str = "dots"
    aruco_dictionary: str = "DICT_4X4_50"
    aruco_id: int = 7
    aruco_size_mm: float = 80.0

    @classmethod
    def from_dict(cls, d: dict[str, Any], origin: str = "camera config") -> CameraConfig:
        """Build from a plain mapping (e.g. a TOML table); unknown or ill-typed keys name themselves."""
        names = {f.name: f for f in dataclasses.fields(cls)}
        kwargs: dict[str, Any] = {}
        for key, value in d.items():
            if key not in names:
                raise ValueError(f"{origin}: unknown key {key!r} (known: {', '.join(sorted(names))})")
            try:
                kwargs[key] = _convert(key, value)
            except (TypeError, ValueError, KeyError) as exc:
                raise ValueError(f"{origin}: bad value for {key!r}: {exc}") from None
        cfg = cls(**kwargs)
        cfg.validate(origin)
        return cfg

    @classmethod
    def from_toml(cls, path: str | Path, table: str | None = None) -> CameraConfig:
        with open(path, "rb") as f:
            data = tomllib.load(f)
        if table is not None:
            data = data.get(table, {})
        return cls.from_dict(data, origin=f"{path}" + (f" [{table}]" if table else ""))

    def replace(self, **changes: Any) -> CameraConfig:
        cfg = dataclasses.replace(self, **changes)
        cfg.validate("camera config")
        return cfg

    def validate(self, origin: str) -> None:
        checks = {
            "width": self.width >= 16,
            "height": self.height >= 16,
            "fps": self.fps > 0,
            "focal_px": self.focal_px > 0,
            "plate_distance_mm": self.plate_distance_mm > 0,
            "dot_radius_mm": self.dot_radius_mm > 0,
            "exposure_s": self.exposure_s >= 0,
            "noise_sigma": self.noise_sigma >= 0,
            "vignetting": 0 <= self.vignetting < 1,
            "defocus_px": 0 <= self.defocus_px <= 20,
            "gain": self.gain >= 0,
            "dots": len(self.dots) >= 1,
            "plate": self.plate in ("dots", "aruco"),
            "aruco_dictionary": hasattr(cv2.aruco, self.aruco_dictionary),
            "aruco_size_mm": 0 < self.aruco_size_mm <= 2 * self.plate_half_mm,
        }
        for key, ok in checks.items():
            if not ok:
                raise ValueError(f"{origin}: {key!r} out of range: {getattr(self, key)!r}")

    @property
    def px_per_mm(self) -> float:
        return self.focal_px / self.plate_distance_mm


def _convert(key: str, value: Any) -> Any:
    """Turn TOML-ish values (lists, tables) into the dataclass field types."""
    if key == "dots":
        return tuple(Dot(d["name"], float(d["x_mm"]), float(d["y_mm"]), _colour(d["bgr"])) for d in value)
    if key == "glare":
        return tuple(Glare(**{k: float(v) for k, v in g.items()}) for g in value)
    if key == "occluders":
        return tuple(Occluder(**{k: float(v) for k, v in o.items()}) for o in value)
    if key == "light_ramp":
        return LightRamp(
            float(value["t0"]), float(value["t1"]), float(value["gain_end"]),
            _colour(value.get("white_balance_end", (1.0, 1.0, 1.0))),
        )
    if key == "blackouts":
        return tuple((float(a), float(b)) for a, b in value)
    if key in ("axis_offset_mm", "plate_offset_mm"):
        x, y = value
        return (float(x), float(y))
    if key.endswith("_bgr") or key == "white_balance":
        return _colour(value)
    if key in ("plate", "aruco_dictionary"):
        return str(value)
    if key in ("width", "height", "seed", "aruco_id"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"expected an integer, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"expected a number, got {value!r}")
    return float(value)


def _colour(value: Any) -> Colour:
    b, g, r = (float(c) for c in value)
    return (b, g, r)


def _rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class _Light:
    """The parts of a frame that do not move with the plate, per pixel (lighting, cables and glare applied).

    `plate` is the image over the bare plate (float32 BGR, exact); `background_dn` the image over the background
    in whole DN (uint8: within half a DN of its model, which nothing measures) and `lift_up`/`lift_down` the plate's
    rise over it, rounded (uint8, split by sign), so that most of a frame is made in integers: background plus
    rounded noise plus, where the plate covers, its lift in proportion.  Where the face differs from bare plate
    (the dots, the marker) the frame is made exactly in float32 from `plate`, `background` (consistent with the
    integers: `plate` minus the lift) and `transmission` (the light a unit of plate-face colour delivers there)."""

    background: np.ndarray
    plate: np.ndarray
    background_dn: np.ndarray
    lift_up: np.ndarray
    lift_down: np.ndarray | None  # None: the plate is nowhere darker than the background
    transmission: np.ndarray


class SyntheticCamera:
    """Renders frames for a given truth angle; deterministic for (config.seed, call sequence).

    The model is linear in light up to the 8-bit quantisation, so a frame is built from parts that do not move
    (`_Light`, cached) and the few pixels that do: the plate's coverage (a 1-channel mask around the plate) and the
    face's features (the dots, or the marker) in windows around them.  The read noise is a window at a random
    offset of a field drawn once from the seed.  The frame-wide work is a few uint8 passes."""

    def __init__(self, cfg: CameraConfig | None = None) -> None:
        self.cfg = cfg = cfg or CameraConfig()
        self._rng = np.random.default_rng(cfg.seed)
        h, w = cfg.height, cfg.width
        self._cx, self._cy = (w - 1) / 2.0, (h - 1) / 2.0
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        xu, yu = self._undistort((u - self._cx) / cfg.focal_px, (v - self._cy) / cfg.focal_px)
        # Plate-plane coordinates of every pixel, mm, y up, relative to the rotation axis.
        self._qx = (xu * cfg.plate_distance_mm - cfg.axis_offset_mm[0]).astype(np.float32)
        self._qy = (-yu * cfg.plate_distance_mm - cfg.axis_offset_mm[1]).astype(np.float32)
        r2 = ((u - self._cx) ** 2 + (v - self._cy) ** 2) / (self._cx**2 + self._cy**2)
        self._vignette = (1.0 - cfg.vignetting * r2).astype(np.float32)
        self._glare_maps = [self._glare_map(g, u, v) for g in cfg.glare]
        self._occluder_maps = [self._occluder_map(o, u, v) for o in cfg.occluders]
        self._light_key: tuple[Any, ...] | None = None
        self._light: _Light | None = None
        # Read noise: Gaussian, drawn once as a field twice the frame's width and height; each frame takes a window
        # of it at a random (row, column) offset, so two frames share the noise of a dot only once in ~100.  Kept
        # in float32 where the frame is computed exactly (the dots, the marker) and rounded to whole DN, split by
        # sign into uint8, everywhere else (added to a whole-DN level that is exact, and cheap).
        self._noise_pool = self._rng.standard_normal((2 * h, 2 * w, 3), np.float32)
        self._noise_pool *= np.float32(cfg.noise_sigma)
        whole = np.rint(self._noise_pool)
        self._noise_up = np.clip(whole, 0, 255).astype(np.uint8)
        self._noise_down = np.clip(-whole, 0, 255).astype(np.uint8)
        self._noise_at = (-1, -1)
        self._marker: np.ndarray | None = None

    # --- geometry -------------------------------------------------------------------------
    def _undistort(self, xd: np.ndarray, yd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Invert the Brown radial model by fixed-point iteration (converges fast for mild k)."""
        k1, k2 = self.cfg.dist_k1, self.cfg.dist_k2
        xu, yu = xd.copy(), yd.copy()
        for _ in range(20):
            r2 = xu * xu + yu * yu
            f = 1.0 + k1 * r2 + k2 * r2 * r2
            xu, yu = xd / f, yd / f
        return xu, yu

    def project(self, qx: Any, qy: Any) -> tuple[Any, Any]:
        """Plate-plane point(s) (mm, y up, relative to the axis) -> distorted pixel (u, v); floats or arrays."""
        cfg = self.cfg
        xu = (qx + cfg.axis_offset_mm[0]) / cfg.plate_distance_mm
        yu = -(qy + cfg.axis_offset_mm[1]) / cfg.plate_distance_mm
        r2 = xu * xu + yu * yu
        f = 1.0 + cfg.dist_k1 * r2 + cfg.dist_k2 * r2 * r2
        return self._cx + cfg.focal_px * xu * f, self._cy + cfg.focal_px * yu * f

    def camera_angle_deg(self, theta_rad: float) -> float:
        """Truth for the encoder: counter-clockwise image angle of the plate's +X axis."""
        return self.cfg.mount_yaw_deg - math.degrees(theta_rad)

    def _plate_to_q(self, x_mm: Any, y_mm: Any, theta: float) -> np.ndarray:
        """Plate-frame point(s) -> plate-plane coordinates (2, ...): rotate by theta, mirror (seen from below)."""
        ox, oy = self.cfg.plate_offset_mm
        p = _rot(theta) @ np.array([x_mm + ox, y_mm + oy])
        return _rot(math.radians(self.cfg.mount_yaw_deg)) @ np.array([p[0], -p[1]])

    def _dot_q(self, dot: Dot, theta: float) -> np.ndarray:
        return self._plate_to_q(dot.x_mm, dot.y_mm, theta)

    def dot_pixel(self, name: str, theta_rad: float) -> tuple[float, float]:
        """Where the centre of the named dot appears in the image (distorted pixels)."""
        dot = next(d for d in self.cfg.dots if d.name == name)
        q = self._dot_q(dot, theta_rad)
        return self.project(float(q[0]), float(q[1]))

    def axis_pixel(self) -> tuple[float, float]:
        return self.project(0.0, 0.0)

    def visible_dots(self, theta_rad: float, t: float) -> list[str]:
        """Dots wholly inside the frame and clear of every active cable (truth for 'can it see')."""
        if self.is_blackout(t):
            return []
        cfg = self.cfg
        r_px = cfg.dot_radius_mm * cfg.px_per_mm
        seen = []
        for dot in cfg.dots:
            u, v = self.dot_pixel(dot.name, theta_rad)
            inside = r_px + 1 <= u <= cfg.width - 2 - r_px and r_px + 1 <= v <= cfg.height - 2 - r_px
            hidden = any(
                o.t0 <= t < o.t1 and _segment_distance(u, v, o) < o.width_px / 2 + r_px + 2 for o in cfg.occluders
            )
            if inside and not hidden:
                seen.append(dot.name)
        return seen

    def is_blackout(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.cfg.blackouts)

    # --- rendering ------------------------------------------------------------------------

    @property
    def rng_state(self) -> dict[str, Any]:
        """The read noise's generator: all a frame changes (the rest is caches of what the config fixes)."""
        return self._rng.bit_generator.state

    @rng_state.setter
    def rng_state(self, state: dict[str, Any]) -> None:
        self._rng.bit_generator.state = state

    def render(self, theta_rad: float, omega_rad_s: float = 0.0, t: float = 0.0) -> np.ndarray:
        """One HxWx3 uint8 BGR frame; theta is the truth angle about SBF-Z at mid-exposure."""
        cfg = self.cfg
        noise, up, down = self._noise()
        light = self._lighting_state(t)
        # The background's frame in whole DN, saturating: the 8-bit quantisation (a black frame: a black level).
        out = cv2.subtract(cv2.add(up, 3) if self.is_blackout(t) else cv2.add(light.background_dn, up), down)
        if self.is_blackout(t):
            return out
        plate = self._plate_mask(theta_rad)
        if plate is None:
            return out
        mask, (x0, y0) = plate
        box = np.s_[y0:y0 + mask.shape[0], x0:x0 + mask.shape[1]]
        cover = cv2.cvtColor(mask, cv2.COLOR_GRAY2BGR)
        cv2.add(out[box], cv2.multiply(cover, light.lift_up[box], scale=1 / 255), dst=out[box])
        if light.lift_down is not None:
            cv2.subtract(out[box], cv2.multiply(cover, light.lift_down[box], scale=1 / 255), dst=out[box])
        face = self._marker_face(theta_rad, omega_rad_s) if cfg.plate == "aruco" else self._dot_faces(
            theta_rad, omega_rad_s)
        for (u0, v0), delta in face:
            self._composite(out, noise, light, mask, (x0, y0), (u0, v0), delta)
        return out

    def _composite(self, out: np.ndarray, noise: np.ndarray, light: _Light, mask: np.ndarray,
                   mask_at: tuple[int, int], at: tuple[int, int], delta: np.ndarray) -> None:
        """Re-expose a window where the plate's face differs from bare plate by `delta` (BGR, before lighting)."""
        (x0, y0), (u0, v0) = mask_at, at
        h, w = delta.shape[:2]
        # The window, clipped to the plate's box (the face lies on the plate; its defocus stays within the box).
        a0, b0 = max(u0, x0), max(v0, y0)
        a1, b1 = min(u0 + w, x0 + mask.shape[1]), min(v0 + h, y0 + mask.shape[0])
        if a0 >= a1 or b0 >= b1:
            return
        win = np.s_[b0:b1, a0:a1]
        cover = mask[b0 - y0:b1 - y0, a0 - x0:a1 - x0]
        val = light.transmission[win] * delta[b0 - v0:b1 - v0, a0 - u0:a1 - u0]
        if cv2.minMaxLoc(cover)[0] == 255:  # wholly on the plate
            val += light.plate[win]
        else:
            f0 = light.background[win]
            val += f0 + cover[..., None] * np.float32(1 / 255) * (light.plate[win] - f0)
        cv2.add(val, noise[win], dst=out[win], dtype=cv2.CV_8U)

    def _noise(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """This frame's read noise (views: float32, and its whole DN up and down): a window of the pool at a random
        offset, never the last one (a live sensor's noise never repeats; the encoder takes a repeated frame for a
        stuck pipeline)."""
        h, w = self.cfg.height, self.cfg.width
        at = (int(self._rng.integers(0, h + 1)), int(self._rng.integers(0, w + 1)))
        if at == self._noise_at:
            at = (at[0], (at[1] + 1) % (w + 1))
        self._noise_at = y, x = at
        return tuple(pool[y:y + h, x:x + w]  # type: ignore[return-value]
                     for pool in (self._noise_pool, self._noise_up, self._noise_down))

    def _lighting_state(self, t: float) -> _Light:
        """The parts of the frame that do not move (cached: they change only on a ramp or a cable/glare edge).

        A pixel's light is ``shade * (T * face + (1 - T) * cable) + glare`` with ``shade`` the vignetting times
        gain and white balance and ``T`` the product of the active cables' transparencies."""
        cfg = self.cfg
        gain, wb = self._lighting(t)
        glares = tuple(i for i, g in enumerate(cfg.glare) if g.t0 <= t < g.t1)
        cables = tuple(i for i, o in enumerate(cfg.occluders) if o.t0 <= t < o.t1)
        key = (gain, tuple(wb), glares, cables)
        if self._light is None or key != self._light_key:
            shade = self._vignette[..., None] * (gain * np.asarray(wb, np.float32)).astype(np.float32)
            transmission, lit = shade, None  # no cable: all of the face's light, and nothing else
            if cables:
                clear = np.prod([1.0 - self._occluder_maps[i] for i in cables], axis=0, dtype=np.float32)
                transmission = shade * clear[..., None]
                lit = (shade - transmission) * np.asarray(cfg.cable_bgr, np.float32)
            for i in glares:
                lit = self._glare_maps[i][..., None] + (0.0 if lit is None else lit)
            plate = transmission * np.asarray(cfg.plate_bgr, np.float32)
            background = transmission * np.asarray(cfg.background_bgr, np.float32)
            if lit is not None:
                plate += lit
                background += lit
            np.clip(np.rint(background, out=background), 0, 255, out=background)
            lift = np.rint(plate)
            lift -= background
            down = lift.min() < 0
            self._light = _Light(plate - lift, plate, background.astype(np.uint8),
                                 np.clip(lift, 0, 255).astype(np.uint8),
                                 np.clip(-lift, 0, 255).astype(np.uint8) if down else None, transmission)
            self._light_key = key
        return self._light

    def _lighting(self, t: float) -> tuple[float, Colour]:
        cfg, ramp = self.cfg, self.cfg.light_ramp
        if ramp is None:
            return cfg.gain, cfg.white_balance
        s = min(1.0, max(0.0, (t - ramp.t0) / max(ramp.t1 - ramp.t0, 1e-9)))
        gain = cfg.gain + s * (ramp.gain_end - cfg.gain)
        wb = tuple(a + s * (b - a) for a, b in zip(cfg.white_balance, ramp.white_balance_end))
        return gain, wb  # type: ignore[return-value]

    def _defocus_reach(self) -> int:
        """How far (px) the optics' blur spreads an edge; 0 when in focus."""
        return math.ceil(4 * self.cfg.defocus_px) + 2 if self.cfg.defocus_px > 0 else 0

    def _defocus(self, img: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(img, (0, 0), self.cfg.defocus_px) if self.cfg.defocus_px > 0 else img

    def _plate_mask(self, theta: float) -> tuple[np.ndarray, tuple[int, int]] | None:
        """The plate square's coverage (uint8, 255 = plate) in a box around it, edges anti-aliased and defocused,
        with the box's top-left pixel; None when the plate is out of view.

        Drawn as a polygon with each side sampled so lens distortion bends it; the edge's exact
        shape does not matter to the encoder, only the dots do, so this is the fast path."""
        cfg = self.cfg
        h = cfg.plate_half_mm
        s = np.linspace(-h, h, 17)[:-1] + h
        corners = [(h, -h, 0, 1), (h, h, -1, 0), (-h, h, 0, -1), (-h, -h, 1, 0)]
        x = np.concatenate([x0 + dx * s for x0, _, dx, _ in corners])
        y = np.concatenate([y0 + dy * s for _, y0, _, dy in corners])
        q = self._plate_to_q(x, y, theta)
        poly = np.round(np.stack(self.project(q[0], q[1]), axis=1) * 16).astype(np.int32)
        bx, by, bw, bh = cv2.boundingRect(poly // 16)
        reach = self._defocus_reach() + 1
        x0, y0 = max(0, bx - reach), max(0, by - reach)
        x1, y1 = min(cfg.width, bx + bw + reach + 1), min(cfg.height, by + bh + reach + 1)
        if x0 >= x1 or y0 >= y1:
            return None
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillPoly(mask, [poly - np.array([x0 * 16, y0 * 16], np.int32)], 255, cv2.LINE_AA, 4)
        return self._defocus(mask), (x0, y0)

    def _dot_faces(self, theta: float, omega: float) -> list[tuple[tuple[int, int], np.ndarray]]:
        """Each dot as a window of colour delta over the plate: coverage averaged over the exposure, defocused."""
        cfg = self.cfg
        k = cfg.px_per_mm
        r_mm = cfg.dot_radius_mm
        reach = math.hypot(cfg.plate_half_mm, cfg.plate_half_mm) * k
        blur_px = abs(omega) * cfg.exposure_s * reach
        n = max(1, math.ceil(blur_px / 0.25))
        offsets = (np.arange(n) + 0.5) / n - 0.5 if n > 1 else np.zeros(1)
        thetas = theta + offsets * omega * cfg.exposure_s
        margin = r_mm * k * 1.2 + blur_px + 4 + self._defocus_reach()
        plate = np.asarray(cfg.plate_bgr, np.float32)
        faces = []
        for dot in cfg.dots:
            centres = [self._dot_q(dot, th) for th in thetas]
            u, v = self.project(float(centres[n // 2][0]), float(centres[n // 2][1]))
            u0, u1 = max(0, int(u - margin)), min(cfg.width, int(u + margin) + 2)
            v0, v1 = max(0, int(v - margin)), min(cfg.height, int(v + margin) + 2)
            if u0 >= u1 or v0 >= v1:
                continue
            qx, qy = self._qx[v0:v1, u0:u1], self._qy[v0:v1, u0:u1]
            # Coverage: 1 inside the dot, 0 outside, a 1 px ramp across its edge (by plate-plane distance).
            cov = sum(np.clip(0.5 + (r_mm - cv2.magnitude(qx - np.float32(q[0]), qy - np.float32(q[1])))
                              * np.float32(k), 0, 1) for q in centres)
            if n > 1:
                cov *= np.float32(1 / n)
            faces.append(((u0, v0), self._defocus(cov)[..., None] * (np.asarray(dot.bgr, np.float32) - plate)))
        return faces

    def marker_texture(self) -> np.ndarray:
        """The marker as printed (white quiet zone included is the plate), float32 0..1, 8 texels/mm."""
        cfg = self.cfg
        side = int(round(cfg.aruco_size_mm * 8))
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, cfg.aruco_dictionary))
        return cv2.aruco.generateImageMarker(dictionary, cfg.aruco_id, side).astype(np.float32) / 255.0

    def _marker_face(self, theta: float, omega: float) -> list[tuple[tuple[int, int], np.ndarray]]:
        """The marker (as the camera sees it, un-mirrored) as a window of colour delta over the plate: the texture
        mapped onto it, averaged over the exposure, defocused."""
        cfg = self.cfg
        if self._marker is None:
            self._marker = self.marker_texture()
        tex, size = self._marker, cfg.aruco_size_mm
        n = max(1, math.ceil(abs(omega) * cfg.exposure_s * size * cfg.px_per_mm / 0.5))
        thetas = [theta + (((k + 0.5) / n - 0.5) * omega * cfg.exposure_s if n > 1 else 0.0) for k in range(n)]
        # Marker centre sits at the plate centre; camera angle of the marker's x axis = mount_yaw - theta.
        corners = [self._plate_to_q(0.0, 0.0, th)[:, None] + _rot(math.radians(cfg.mount_yaw_deg) - th)
                   @ (np.array([[1, -1, -1, 1], [1, 1, -1, -1]]) * size / 2) for th in thetas]
        pu, pv = self.project(*np.concatenate(corners, axis=1))
        margin = self._defocus_reach() + 2
        u0, v0 = max(0, int(pu.min()) - margin), max(0, int(pv.min()) - margin)
        u1, v1 = min(cfg.width, int(pu.max()) + margin + 2), min(cfg.height, int(pv.max()) + margin + 2)
        if u0 >= u1 or v0 >= v1:
            return []
        qx, qy = self._qx[v0:v1, u0:u1], self._qy[v0:v1, u0:u1]
        ink = np.zeros(qx.shape, np.float32)
        scale = tex.shape[1] / size
        for th in thetas:
            centre = self._plate_to_q(0.0, 0.0, th)
            phi = math.radians(cfg.mount_yaw_deg) - th
            c, s = math.cos(phi), math.sin(phi)
            dx, dy = qx - np.float32(centre[0]), qy - np.float32(centre[1])
            mx, my = c * dx + s * dy, -s * dx + c * dy
            map_x = ((mx + size / 2) * scale - 0.5).astype(np.float32)
            map_y = ((size / 2 - my) * scale - 0.5).astype(np.float32)
            ink += cv2.remap(tex, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=1.0)
        ink *= np.float32(1 / n)  # the texture is finer than the pixels; the optics' defocus smooths it
        dark = np.float32(0.12)
        shade = self._defocus(dark + (1.0 - dark) * ink - 1.0)  # printed ink darkens the plate to 12 %
        return [((u0, v0), shade[..., None] * np.asarray(cfg.plate_bgr, np.float32))]

    def _glare_map(self, g: Glare, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return (g.intensity * np.exp(-((u - g.u) ** 2 + (v - g.v) ** 2) / (2 * (g.radius_px / 2) ** 2))).astype(
            np.float32
        )

    def _occluder_map(self, o: Occluder, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Opacity of a cable: 1 on the core, a 4 px soft (out-of-focus) edge."""
        d = _segment_distance(u, v, o)
        return np.clip((o.width_px / 2 - d) / 4.0 + 0.5, 0, 1).astype(np.float32)


def _segment_distance(u: Any, v: Any, o: Occluder) -> Any:
    """Distance from pixel(s) (u, v) to the occluder's centre-line segment."""
    du, dv = o.u1 - o.u0, o.v1 - o.v0
    length2 = du * du + dv * dv or 1e-12
    s = np.clip(((u - o.u0) * du + (v - o.v0) * dv) / length2, 0.0, 1.0)
    return np.hypot(u - (o.u0 + s * du), v - (o.v0 + s * dv))
