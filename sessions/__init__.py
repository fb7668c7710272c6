"""Sessions: the MCAP recorder, crash recovery, post-test analysis and reports, replay, and the chamber procedures
as code with their runner and session manager."""

from sessions.recorder import Recorder, record
from sessions.recover import recover
from sessions.writer import SessionWriter

__all__ = ["Recorder", "record", "recover", "SessionWriter"]
