"""The rig: a truth simulator of the maglev 1-DOF testbed that can stand in for any sensor (see rig/README.md)."""

from bridge.lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "rig.config": ("ConfigError", "RigConfig"),
    "rig.faults": ("Fault", "FaultBook"),
    "rig.truth": ("ThrusterSample", "Tick", "TruthSample", "TruthSim"),
})

__all__ = ["ConfigError", "RigConfig", "Fault", "FaultBook",
           "TruthSim", "Tick", "TruthSample", "ThrusterSample"]
