"""The 3D view: the EM at its true attitude, a ghost at the estimate, the lamp, the sun vectors, thruster plumes and
the encoder camera under the rig, all in the lab frame (Z up, metres).

Quaternions on the bus are scalar last and rotate the lab frame into SBF with Markley's attitude matrix
A(q) (v_sbf = A v_lab). A(q) is the transpose of the Hamilton rotation matrix of the same four numbers, so the
body-to-lab orientation viser wants (Hamilton, wxyz) is simply (q[3], q[0], q[1], q[2]).
"""

from __future__ import annotations

import math
import time

import numpy as np
import viser

from bridge import messages as m
from bridge.attitude import attitude_error
from bridge.em_model import FACE_NAMES, FACE_NORMALS
from dashboard.config import DashboardConfig
from dashboard.telemetry import Scene

# The standard dot plate (vision/plate.py, rig/camera.py): red, green, yellow, blue counter-clockwise about SBF+Z
# from the +X/+Y corner, seen from above; the camera below sees them mirrored.
PLATE_DOTS = (("red", 45.0, (220, 30, 30)), ("green", 135.0, (30, 170, 60)),
              ("yellow", 225.0, (235, 200, 20)), ("blue", 315.0, (40, 80, 220)))
NO_SHADOW = {"cast_shadow": False, "receive_shadow": False}
SUN_ACTUAL_RGB = (255, 150, 0)
SUN_MEASURED_RGB = (0, 170, 220)
PLUME_RGB = (150, 90, 255)
PLUME_CMD_RGB = (90, 40, 160)


def floor_lines(size: float, step: float, z: float) -> np.ndarray:
    """(N, 2, 3) segments of a square floor grid centred under the rig."""
    ticks = np.arange(-size / 2, size / 2 + step / 2, step)
    h = size / 2
    segs = [((t, -h, z), (t, h, z)) for t in ticks] + [((-h, t, z), (h, t, z)) for t in ticks]
    return np.asarray(segs, dtype=np.float32)


def wxyz(q: m.Quat) -> tuple[float, float, float, float]:
    """viser's body-to-lab orientation of a scalar-last lab -> SBF quaternion (see the module docstring)."""
    return (q[3], q[0], q[1], q[2])


class RigScene:
    """The scene nodes of one page (or of every page, given the server's scene), moved by `update` from the latest
    telemetry at up to `hz` times a second (0: paused)."""

    LEGEND = ("<b>3D view:</b> grey cube = EM at the truth attitude, blue ghost = FSW estimate; "
              "orange arrow = actual sun direction, cyan = the FSW's measured sun vector; "
              "violet = thruster plumes (thick: actual thrust, thin: command); camera below looks up at the dot plate.")

    def __init__(self, scene: viser.SceneApi, cfg: DashboardConfig) -> None:
        self.cfg = cfg
        s = cube = cfg.cube_m
        half = s / 2
        scene.set_up_direction("+z")
        # No shadows and no environment map: in a browser without a GPU (software WebGL, as in CI and on many lab
        # laptops' remote sessions) they cut the page to ~4 frames/s and drag the plots down with it.
        scene.configure_environment_map(None)
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        scene.add_light_ambient("/ambient", intensity=1.2)
        scene.add_line_segments("/floor", floor_lines(1.2, 0.1, -cfg.camera_below_m - 0.05), colors=(205, 205, 205),
                                thickness=1.0, thickness_units="screen")  # lines, not viser's grid shader: cheap
        self.em = scene.add_frame("/em", show_axes=True, axes_length=0.09, axes_radius=0.002)
        scene.add_box("/em/body", **NO_SHADOW, color=(185, 190, 200), dimensions=(cube, cube, cube), opacity=0.9)
        for label, n in zip((f"{name} {f}" for f, name in enumerate(FACE_NAMES)), FACE_NORMALS):
            scene.add_label(f"/em/face{label[-1]}", label, position=tuple(0.62 * s * c for c in n),
                            font_screen_scale=0.8, anchor="center-center")
        plate_z = -half - 0.002
        scene.add_cylinder("/em/plate", radius=0.45 * s, height=0.003, **NO_SHADOW, color=(245, 245, 245),
                           position=(0.0, 0.0, plate_z))  # viser's cylinder axis is Z
        for name, az, rgb in PLATE_DOTS:
            r = 0.3 * s
            at = (r * math.cos(math.radians(az)), r * math.sin(math.radians(az)), plate_z - 0.002)
            scene.add_icosphere(f"/em/plate_{name}", radius=0.06 * s, **NO_SHADOW, color=rgb, subdivisions=2,
                                position=at)
        # Per thruster: the plume at the actual thrust (thick) and the command as a thin line beside it; the
        # difference is the PPU's voltage rise (several hundred ms, 2.2.4) or a fault.
        self.plumes = [(self._plume(scene, f"/em/plume{i}", PLUME_RGB, 0.005),
                        self._plume(scene, f"/em/plume_cmd{i}", PLUME_CMD_RGB, 0.0015))
                       for i in range(cfg.em.n_thrusters)]
        self.sun_measured = scene.add_arrows("/em/sun_measured", points=np.zeros((1, 2, 3), np.float32),
                                             colors=SUN_MEASURED_RGB, shaft_radius=0.003, head_radius=0.008,
                                             head_length=0.02, visible=False)
        self.ghost = scene.add_box("/estimate", **NO_SHADOW, color=(60, 120, 255), dimensions=(cube, cube, cube),
                                   opacity=0.25, visible=False)
        self.lamp = scene.add_icosphere("/lamp", radius=0.03, **NO_SHADOW, color=(255, 230, 120), visible=False)
        self.lamp_label = scene.add_label("/lamp/label", "lamp", position=(0.0, 0.0, 0.07), anchor="bottom-center")
        self.lamp_beam = scene.add_arrows("/lamp_beam", points=np.zeros((1, 2, 3), np.float32), colors=(255, 230, 120),
                                          shaft_radius=0.004, head_radius=0.012, head_length=0.03, visible=False)
        self.sun_actual = scene.add_arrows("/sun_actual", points=np.zeros((1, 2, 3), np.float32),
                                           colors=SUN_ACTUAL_RGB, shaft_radius=0.003, head_radius=0.008,
                                           head_length=0.02, visible=False)
        scene.add_camera_frustum("/camera", fov=math.radians(60), aspect=4 / 3, scale=0.05, color=(40, 40, 40),
                                 thickness=0.002, **NO_SHADOW,
                                 position=(0.0, 0.0, -cfg.camera_below_m))  # looks along its +Z: up at the plate
        scene.add_label("/camera/label", "camera", position=(0.0, 0.0, -0.03), anchor="top-center")
        self._last: dict[str, object] = {}
        self._pushed_at = -math.inf
        self.hz = cfg.scene_hz

    def _changed(self, key: str, value: object) -> bool:
        if self._last.get(key) == value:
            return False
        self._last[key] = value
        return True

    def _turned(self, key: str, q: m.Quat) -> bool:
        """Whether q is at least `min_turn_deg` from the attitude last shown under `key` (then it is shown)."""
        last = self._last.get(key)
        if last is not None:
            if abs(math.degrees(attitude_error(q, last))) < self.cfg.min_turn_deg:  # type: ignore[arg-type]
                return False
        self._last[key] = q
        return True

    def update(self, s: Scene, now: float | None = None) -> None:
        """Move what visibly moved since it was last shown, at most `hz` times a second: every change is a
        message to the page, and each one makes it render its 3D view for a while."""
        now = time.monotonic() if now is None else now
        if self.hz <= 0 or now - self._pushed_at < 1.0 / self.hz:
            return
        shown = dict(self._last)
        if s.q_true is not None and self._turned("q_true", s.q_true):
            self.em.wxyz = wxyz(s.q_true)
        if s.q_est is not None and self._turned("q_est", s.q_est):
            self.ghost.wxyz = wxyz(s.q_est)
            self.ghost.visible = True
        self._update_vectors(s)
        if self._last != shown:
            self._pushed_at = now

    def _update_vectors(self, s: Scene) -> None:
        """The sun vectors, the lamp and the plumes, each when its drawn shape changes (to 1 mm, 1 % thrust)."""
        if self._changed("sun", (s.sun_body, s.sun_valid)):
            if s.sun_body is not None and s.sun_valid:
                v = np.asarray(s.sun_body, dtype=np.float32)
                v = v / max(float(np.linalg.norm(v)), 1e-9) * self.cfg.sun_arrow_m
                self.sun_measured.points = np.stack([np.zeros(3, np.float32), v])[None]
            self.sun_measured.visible = bool(s.sun_body is not None and s.sun_valid)
        if s.lamp is not None and self._changed("lamp", (tuple(round(c, 3) for c in s.lamp.position_m), s.lamp.on)):
            self._update_lamp(s.lamp)
        if self._changed("thrust", tuple(round(v, 2) for v in (*s.thrust, *s.thrust_cmd))):
            self._update_plumes(s.thrust, s.thrust_cmd)

    def _update_lamp(self, lamp: m.Lamp) -> None:
        pos = np.asarray(lamp.position_m, dtype=np.float32)
        dist = float(np.linalg.norm(pos))
        self.lamp.position = tuple(pos)
        self.lamp.color = (255, 230, 120) if lamp.on else (90, 90, 90)
        self.lamp.visible = True
        self.lamp_label.text = f"lamp {'on' if lamp.on else 'off'} · az {lamp.azimuth_deg:.0f}°"
        if dist < 1e-6:
            return
        toward = -pos / dist
        self.lamp_beam.points = np.stack([pos + 0.06 * toward, pos + 0.35 * dist * toward])[None]
        self.lamp_beam.visible = lamp.on
        self.sun_actual.points = np.stack([np.zeros(3, np.float32), -toward * self.cfg.sun_arrow_m])[None]
        self.sun_actual.visible = lamp.on

    @staticmethod
    def _plume(scene: viser.SceneApi, name: str, rgb: tuple[int, int, int], radius: float):
        return scene.add_arrows(name, points=np.zeros((1, 2, 3), np.float32), colors=rgb, shaft_radius=radius,
                                head_radius=1.6 * radius, head_length=0.01, visible=False)

    def _update_plumes(self, actual: tuple[float, ...], commanded: tuple[float, ...]) -> None:
        for i, (handles, th) in enumerate(zip(self.plumes, self.cfg.em.thrusters.units)):
            p = np.asarray(th.position_m, dtype=np.float32)
            d = np.asarray(th.direction, dtype=np.float32)
            d = d / float(np.linalg.norm(d))
            for handle, levels in zip(handles, (actual, commanded)):
                level = min(levels[i], 1.0) if i < len(levels) else 0.0
                handle.visible = level >= 0.01
                if handle.visible:  # exhaust leaves against the force on the body
                    handle.points = np.stack([p, p - d * self.cfg.plume_m * level])[None]
