"""Sessions: the MCAP recorder, crash recovery, post-test analysis and reports, replay, and the chamber procedures
as code with their runner and session manager."""

from bridge.lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "sessions.analysis": ("analyze",),
    "sessions.manager": ("SessionManager",),
    "sessions.procedures": ("PROCEDURES", "Initial", "Param", "ParamError", "Procedure"),
    "sessions.recorder": ("Recorder", "record"),
    "sessions.recover": ("recover",),
    "sessions.replay": ("replay",),
    "sessions.report": ("write_report",),
    "sessions.runner": ("Abort", "ProcedureContext"),
    "sessions.session_file": ("SessionFile", "SessionFileError"),
    "sessions.writer": ("SessionWriter",),
})

__all__ = ["analyze", "SessionManager", "PROCEDURES", "Initial", "Param", "ParamError", "Procedure", "Recorder",
           "record", "recover", "replay", "write_report", "Abort", "ProcedureContext", "SessionFile",
           "SessionFileError", "SessionWriter"]
