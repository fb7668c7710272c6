"""The encoder's calibration: the pattern, the rotation centre, the dots' look, the SBF map.

Saved as TOML: per dot its place in the pattern (px at camera angle 0, y up, about the rotation centre when known),
its contrast hue (`vision.plate`), the spread of that hue over the frames it was learnt from, and its area.  The camera angle (counter-clockwise as the camera looking up sees it) maps to
the EM's rotation about SBF-Z as ``theta_deg = sbf_sign * camera_angle_deg + sbf_zero_deg``;
seen from below the turn is mirrored, hence the default sign -1.  The zero depends on how the
plate and camera were mounted, so it is measured on the rig (e.g. against the lamp) and
entered with ``hil vision calibrate --sbf-zero-deg``.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from vision.plate import DotColour


@dataclass(frozen=True)
class Calibration:
    dots: dict[str, tuple[float, float]]  # pattern at camera angle 0, px, y up, about the centre (or centroid)
    hues: dict[str, float]  # contrast hue of each dot as this camera sees it, deg
    areas: dict[str, float] = field(default_factory=dict)  # px; empty: not checked
    hue_spread: dict[str, float] = field(default_factory=dict)  # deg, std over the learning frames
    centre_px: tuple[float, float] | None = None  # rotation axis (u, v); pattern origin when set
    image_size: tuple[int, int] | None = None  # (width, height)
    sbf_sign: int = -1
    sbf_zero_deg: float = 0.0
    notes: dict[str, str] = field(default_factory=dict)

    def colours(self) -> tuple[DotColour, ...]:
        """The dot colours with the hues this camera sees."""
        return tuple(DotColour(name, self.hues[name]) for name in self.dots)

    def sbf_angle_deg(self, camera_angle_deg: float) -> float:
        return self.sbf_sign * camera_angle_deg + self.sbf_zero_deg

    def with_sbf(self, sign: int, zero_deg: float) -> Calibration:
        return replace(self, sbf_sign=sign, sbf_zero_deg=zero_deg)

    def save(self, path: str | Path) -> None:
        lines = ["# hil vision calibration", "[calibration]"]
        if self.image_size:
            lines += [f"image_width = {self.image_size[0]}", f"image_height = {self.image_size[1]}"]
        if self.centre_px is not None:
            lines += [f"centre_u = {self.centre_px[0]:.5f}", f"centre_v = {self.centre_px[1]:.5f}"]
        lines += [f"sbf_sign = {self.sbf_sign}", f"sbf_zero_deg = {self.sbf_zero_deg:.6f}"]
        for key, text in self.notes.items():
            lines.append(f"{key} = {json.dumps(text)}")  # a JSON string is a valid TOML basic string
        for name, (x, y) in self.dots.items():
            lines += ["", f'[dots."{name}"]', f"x = {x:.5f}", f"y = {y:.5f}", f"hue_deg = {self.hues[name]:.3f}"]
            if name in self.hue_spread:
                lines.append(f"hue_spread_deg = {self.hue_spread[name]:.3f}")
            if name in self.areas:
                lines.append(f"area_px = {self.areas[name]:.3f}")
        Path(path).write_text("\n".join(lines) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        try:
            with open(path, "rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError:
            raise ValueError(f"calibration file not found: {path}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML: {exc}") from None
        head = data.get("calibration", {})
        dots_table = data.get("dots")
        if not isinstance(dots_table, dict) or len(dots_table) < 2:
            raise ValueError(f"{path}: [dots] must define at least two dots ([dots.red] x, y, hue_deg)")

        def num(table: dict, key: str, where: str) -> float:
            v = table.get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{path}: {where}.{key} must be a finite number, got {v!r}")
            return float(v)

        dots, hues, areas, spread = {}, {}, {}, {}
        for name, t in dots_table.items():
            if not isinstance(t, dict):
                raise ValueError(f"{path}: dots.{name} must be a table (x, y, hue_deg)")
            if "hue" in t and "hue_deg" not in t:
                raise ValueError(f"{path}: dots.{name} has an OpenCV 'hue' (the old format): run hil vision "
                                 "calibrate again to learn the contrast hues")
            dots[name] = (num(t, "x", f"dots.{name}"), num(t, "y", f"dots.{name}"))
            hues[name] = num(t, "hue_deg", f"dots.{name}") % 360.0
            if "area_px" in t:
                areas[name] = num(t, "area_px", f"dots.{name}")
                if areas[name] <= 0:
                    raise ValueError(f"{path}: dots.{name}.area_px must be positive")
            if "hue_spread_deg" in t:
                spread[name] = num(t, "hue_spread_deg", f"dots.{name}")
        centre = None
        if "centre_u" in head or "centre_v" in head:
            centre = (num(head, "centre_u", "calibration"), num(head, "centre_v", "calibration"))
        size = None
        if "image_width" in head:
            size = (int(num(head, "image_width", "calibration")), int(num(head, "image_height", "calibration")))
        sign = head.get("sbf_sign", -1)
        if sign not in (1, -1):
            raise ValueError(f"{path}: calibration.sbf_sign must be 1 or -1, got {sign!r}")
        zero = num(head, "sbf_zero_deg", "calibration") if "sbf_zero_deg" in head else 0.0
        notes = {k: v for k, v in head.items() if isinstance(v, str)}
        return cls(dots, hues, areas, spread, centre, size, sign, zero, notes)
