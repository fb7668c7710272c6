"""Camera angle encoder: OpenCV colour-dot tracking of the EM's bottom plate (thesis 5.1.1)."""

from vision.calibration import Calibration
from vision.detect import Blob, DetectorParams, DotDetector
from vision.plate import STANDARD_DOTS, DotColour
from vision.sources import Frame, FrameSource, SourceError, open_source, open_video_file
from vision.tracker import Measurement, Tracker, TrackerParams

__all__ = [
    "Blob", "Calibration", "DetectorParams", "DotColour", "DotDetector", "Frame", "FrameSource", "Measurement",
    "STANDARD_DOTS", "SourceError", "Tracker", "TrackerParams", "open_source", "open_video_file",
]
