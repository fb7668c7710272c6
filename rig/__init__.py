"""The rig: a truth simulator of the maglev 1-DOF testbed that can stand in for any sensor (see rig/README.md)."""
from rig.config import ConfigError, RigConfig
from rig.em_config import FACE_NAMES, FACE_NORMALS, EMConfig
from rig.faults import Fault, FaultBook
from rig.truth import ThrusterSample, Tick, TruthSample, TruthSim

__all__ = ["ConfigError", "RigConfig", "EMConfig", "FACE_NAMES", "FACE_NORMALS", "Fault", "FaultBook",
           "TruthSim", "Tick", "TruthSample", "ThrusterSample"]
