"""Sessions: the MCAP recorder, crash recovery, post-test analysis and reports, replay, and the chamber procedures
as code with their runner and session manager."""

from sessions.analysis import analyze
from sessions.manager import SessionManager
from sessions.procedures import PROCEDURES, Initial, Param, ParamError, Procedure
from sessions.recorder import Recorder, record
from sessions.recover import recover
from sessions.replay import replay
from sessions.report import write_report
from sessions.runner import Abort, ProcedureContext
from sessions.session_file import SessionFile, SessionFileError
from sessions.writer import SessionWriter

__all__ = ["analyze", "SessionManager", "PROCEDURES", "Initial", "Param", "ParamError", "Procedure", "Recorder",
           "record", "recover", "replay", "write_report", "Abort", "ProcedureContext", "SessionFile",
           "SessionFileError", "SessionWriter"]
