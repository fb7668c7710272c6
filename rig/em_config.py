"""The engineering model's build as data: faces, which panels carry sensors, and where each panel sits.

Thesis 3.1.1 numbers the faces 0 +X, 1 +Y, 2 +Z, 3 -X, 4 -Y, 5 -Z, and every per-face component (sun sensor,
gyro) is indexed by face. The EM differs from flight in two ways that the FSW and the link must know about:

* 5.1.2: only the panels on faces 2, 3 and 4 (+Z, -X, -Y) carry a sun sensor and a gyro.
* 5.1.3: "panel 0 was swapped with panel 3 due to inadequate cable and harness length".

Choice (the thesis contradicts itself in 5.1.3, saying both "Sun sensor 3 ... on face 0" and "Sun sensor 3 looks in
the negative SBF-X direction"): a *panel* is a harness channel on the flight computer, a *face* is where the panel
physically is. ``panel_to_face[p]`` is the face whose light/rate channel ``p`` reads. The default EM map swaps 0 and
3, so harness channel 0 reads the -X panel and channel 3 reads the +X face (which has no sensors). The FSW's own
remap ("Sun sensor 3 looks in -X") is then exactly ``face_of_panel``; the simulator always publishes per face.
Sensors the EM lacks are still simulated so the bridge can inject them.
"""
from __future__ import annotations

from dataclasses import dataclass

FACE_NAMES: tuple[str, ...] = ("+X", "+Y", "+Z", "-X", "-Y", "-Z")
FACE_NORMALS: tuple[tuple[float, float, float], ...] = (
    (1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (0.0, 0.0, 1.0),
    (-1.0, 0.0, 0.0),
    (0.0, -1.0, 0.0),
    (0.0, 0.0, -1.0),
)
N_FACES = 6


@dataclass(frozen=True)
class EMConfig:
    """Which faces carry a sun sensor + gyro panel, and the harness map panel channel -> face."""

    panel_to_face: tuple[int, ...] = (3, 1, 2, 0, 4, 5)
    fitted_faces: tuple[int, ...] = (2, 3, 4)
    thrusters: int = 2  # the testbed configuration: two thrusters about Z (Fig. 3-2); an abort turns off every one

    def problems(self) -> list[tuple[str, str]]:
        """(key, message) for every inconsistency; the config loader turns them into errors naming the file."""
        out: list[tuple[str, str]] = []
        if sorted(self.panel_to_face) != list(range(N_FACES)):
            out.append(("panel_to_face", f"must be a permutation of 0..5, got {list(self.panel_to_face)}"))
        bad = [f for f in self.fitted_faces if not 0 <= f < N_FACES]
        if bad or len(set(self.fitted_faces)) != len(self.fitted_faces):
            out.append(("fitted_faces", f"must be distinct faces in 0..5, got {list(self.fitted_faces)}"))
        if not 1 <= self.thrusters <= 16:
            out.append(("thrusters", f"must be 1..16, got {self.thrusters}"))
        return out

    def face_of_panel(self, panel: int) -> int:
        return self.panel_to_face[panel]

    def panel_of_face(self, face: int) -> int:
        return self.panel_to_face.index(face)

    def is_fitted(self, face: int) -> bool:
        return face in self.fitted_faces

    @property
    def missing_faces(self) -> tuple[int, ...]:
        """Faces whose sun sensor and gyro exist only in simulation (the bridge supplies them to the EM)."""
        return tuple(f for f in range(N_FACES) if f not in self.fitted_faces)
