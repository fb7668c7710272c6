"""The six procedures of the rig, by name: the attitude-determination tests of thesis 5.2 and the attitude-control
tests of Table 6.1."""

from sessions.procedures.ad_rotating import AdRotating
from sessions.procedures.ad_static import AdStatic
from sessions.procedures.angle_slew import AngleSlew
from sessions.procedures.base import Initial, Param, ParamError, Procedure
from sessions.procedures.rate_nulling import RateNulling
from sessions.procedures.rate_slew import RateSlew
from sessions.procedures.sun_tracking import SunTracking

PROCEDURES: dict[str, Procedure] = {p.name: p for p in (AdStatic(), AdRotating(), RateNulling(), AngleSlew(),
                                                         RateSlew(), SunTracking())}

__all__ = ["PROCEDURES", "Initial", "Param", "ParamError", "Procedure"]
