"""Pictures for the operator: a frame with what the encoder saw and fitted drawn over it."""

from __future__ import annotations

import cv2
import numpy as np

from vision.tracker import Measurement


def hue_bgr(hue_deg: float) -> tuple[int, int, int]:
    """A vivid BGR colour for a contrast hue (red 0, green 120, blue 240), to draw a dot in its own colour."""
    px = cv2.cvtColor(np.uint8([[[round(hue_deg / 2) % 180, 255, 255]]]), cv2.COLOR_HSV2BGR)[0, 0]
    return int(px[0]), int(px[1]), int(px[2])


def _text(out: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.5) -> None:
    cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)


def annotate(image: np.ndarray, meas: Measurement, centre: tuple[float, float] | None,
             sbf_angle_deg: float | None = None, hues: dict[str, float] | None = None,
             pattern: dict[str, tuple[float, float]] | None = None, radius_px: float = 12.0,
             lines: tuple[str, ...] = ()) -> np.ndarray:
    """The frame with the fit drawn: trusted dots ringed in their colour and named, rejected ones crossed in grey,
    the fitted pattern (where the pose puts every dot) as small rings, the rotation axis as a cross."""
    out = image.copy()
    hues = hues or {}
    r = max(6, round(radius_px * 1.35))
    for name, (u, v) in (pattern or {}).items():
        p = (round(u), round(v))
        if centre is not None:
            cv2.line(out, (round(centre[0]), round(centre[1])), p, (255, 255, 255), 1, cv2.LINE_AA)
        cv2.circle(out, p, 3, (255, 255, 255), 1, cv2.LINE_AA)
    for name, (u, v) in meas.positions.items():
        colour = hue_bgr(hues[name]) if name in hues else (255, 255, 255)
        cv2.circle(out, (round(u), round(v)), r, (0, 0, 0), 4, cv2.LINE_AA)
        cv2.circle(out, (round(u), round(v)), r, colour, 2, cv2.LINE_AA)
        if pattern is not None:
            _text(out, name, (round(u) + r + 2, round(v) + 5), 0.45)
    for u, v in meas.rejected.values():
        cv2.drawMarker(out, (round(u), round(v)), (128, 128, 128), cv2.MARKER_TILTED_CROSS, 2 * r, 2, cv2.LINE_AA)
    if centre is not None:
        cv2.drawMarker(out, (round(centre[0]), round(centre[1])), (255, 255, 255), cv2.MARKER_CROSS, 16, 1)
    sbf = "" if sbf_angle_deg is None else f"SBF-Z {sbf_angle_deg:.3f} deg, "
    text = (f"#{meas.frame_index} LOST: {meas.reason}" if meas.lost else
            f"#{meas.frame_index} {sbf}camera {meas.angle_deg:.3f} deg  q={meas.quality:.2f}  dots={len(meas.dots)}")
    for k, line in enumerate((text, *lines)):
        _text(out, line, (8, 22 + 20 * k), 0.55)
    return out
