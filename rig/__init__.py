"""The rig: a truth simulator of the maglev 1-DOF testbed that can stand in for any sensor (see rig/README.md)."""

from bridge.lazy import exports

__getattr__, __all__ = exports(__name__, {
    "rig.config": ("ConfigError", "RigConfig"),
    "rig.em_config": ("FACE_NAMES", "FACE_NORMALS", "EMConfig"),
    "rig.faults": ("Fault", "FaultBook"),
    "rig.truth": ("ThrusterSample", "Tick", "TruthSample", "TruthSim"),
})
