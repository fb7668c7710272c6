"""Camera angle encoder: OpenCV colour-dot tracking of the EM's bottom plate (thesis 5.1.1)."""

from bridge.lazy import exports

__getattr__, __all__ = exports(__name__, {
    "vision.calibration": ("Calibration",),
    "vision.detect": ("Blob", "DetectorParams", "DotDetector"),
    "vision.plate": ("STANDARD_DOTS", "DotColour"),
    "vision.sources": ("Frame", "FrameSource", "SourceError", "open_source", "open_video_file"),
    "vision.tracker": ("Measurement", "Tracker", "TrackerParams"),
})
