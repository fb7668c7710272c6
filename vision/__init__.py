"""Camera angle encoder: OpenCV colour-dot tracking of the EM's bottom plate (thesis 5.1.1)."""

from bridge.lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "vision.calibration": ("Calibration",),
    "vision.detect": ("Blob", "DetectorParams", "DotDetector"),
    "vision.plate": ("STANDARD_DOTS", "DotColour"),
    "vision.sources": ("Frame", "FrameSource", "SourceError", "open_source", "open_video_file"),
    "vision.tracker": ("Measurement", "Tracker", "TrackerParams"),
})

__all__ = [
    "Blob", "Calibration", "DetectorParams", "DotColour", "DotDetector", "Frame", "FrameSource", "Measurement",
    "STANDARD_DOTS", "SourceError", "Tracker", "TrackerParams", "open_source", "open_video_file",
]
