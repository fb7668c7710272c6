"""Frame sources behind one interface: camera device, video file, image folder, GStreamer, the bus.

Every frame carries the testbed time of its capture.  Live sources stamp it with the clock right
after the grab (the earliest moment the host knows the frame exists); recorded sources carry the
time the recording holds.  A frame that cannot be decoded is still a frame, with ``error`` set,
so the encoder can say "lost: unreadable frame" at the right time instead of skipping it.
"""

from __future__ import annotations

import queue
import re
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

Now = Callable[[], float]
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp"}


class SourceError(RuntimeError):
    """The source cannot be opened at all (missing file, no such device, unsupported pipeline)."""


@dataclass
class Frame:
    index: int
    t: float  # testbed time of capture, s
    image: np.ndarray | None  # HxWx3 uint8 BGR, None when error is set
    error: str | None = None


class FrameSource(ABC):
    """Iterate frames until the source ends; `read()` returns None at the end."""

    name: str = "source"

    @abstractmethod
    def read(self) -> Frame | None: ...

    def close(self) -> None:
        """Release the device or file."""

    def __iter__(self) -> Iterator[Frame]:
        while (frame := self.read()) is not None:
            yield frame

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _as_bgr(image: np.ndarray) -> np.ndarray:
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    return image


class CaptureSource(FrameSource):
    """A cv2.VideoCapture: a file (timestamps from the container) or a live device (clock).

    A file ends when it ends.  A live camera never "ends": a failed grab (unplugged, dead driver) becomes an
    error frame, at most ten a second, so the encoder keeps saying why it has no angle until the camera is back."""

    RETRY_S = 0.1

    def __init__(self, cap: cv2.VideoCapture, name: str, now: Now | None, t0: float = 0.0) -> None:
        self._cap, self.name, self._now, self._t0 = cap, name, now, t0
        self._index = 0
        fps = cap.get(cv2.CAP_PROP_FPS)
        self.fps = fps if fps and fps > 0 else None

    def read(self) -> Frame | None:
        if not self._cap.grab():
            if self._now is None:
                return None
            time.sleep(self.RETRY_S)
            frame = Frame(self._index, self._now(), None, "camera delivered no frame")
            self._index += 1
            return frame
        t = self._now() if self._now is not None else None
        ok, image = self._cap.retrieve()
        if t is None:
            t = self._t0 + self._file_time()
        frame = Frame(self._index, t, _as_bgr(image) if ok and image is not None else None)
        if frame.image is None:
            frame.error = "frame could not be decoded"
        self._index += 1
        return frame

    def _file_time(self) -> float:
        ms = self._cap.get(cv2.CAP_PROP_POS_MSEC)
        if ms > 0 or self._index == 0 or self.fps is None:
            return ms / 1000.0
        return self._index / self.fps

    def close(self) -> None:
        self._cap.release()


def open_video_file(path: str | Path, t0: float = 0.0) -> CaptureSource:
    path = Path(path)
    if not path.is_file():
        raise SourceError(f"video file not found: {path}")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise SourceError(f"cannot open {path} as a video (unknown container or codec, or a corrupt header)")
    return CaptureSource(cap, str(path), now=None, t0=t0)


def open_device(device: int | str, now: Now, width: int | None = None, height: int | None = None,
                fps: float | None = None) -> CaptureSource:
    """A V4L2 camera by index or /dev/videoN path."""
    cap = cv2.VideoCapture(device, cv2.CAP_V4L2)
    if not cap.isOpened():
        raise SourceError(f"cannot open camera device {device!r} (not present, busy, or no permission)")
    for prop, value in ((cv2.CAP_PROP_FRAME_WIDTH, width), (cv2.CAP_PROP_FRAME_HEIGHT, height),
                        (cv2.CAP_PROP_FPS, fps)):
        if value:
            cap.set(prop, value)
    return CaptureSource(cap, f"device {device}", now=now)


def gstreamer_supported() -> bool:
    return re.search(r"GStreamer:\s+YES", cv2.getBuildInformation()) is not None


def open_gstreamer(pipeline: str, now: Now) -> CaptureSource:
    """A GStreamer pipeline ending in appsink, where this OpenCV build has GStreamer."""
    if not gstreamer_supported():
        raise SourceError("this OpenCV build has no GStreamer support (see cv2.getBuildInformation()); "
                          "use a device index, a video file or an image folder")
    cap = cv2.VideoCapture(pipeline, cv2.CAP_GSTREAMER)
    if not cap.isOpened():
        raise SourceError(f"GStreamer pipeline did not start: {pipeline}")
    return CaptureSource(cap, "gstreamer", now=now)


class ImageFolderSource(FrameSource):
    """Images in a folder, in name order, at a nominal frame rate from t0."""

    def __init__(self, folder: str | Path, fps: float = 30.0, t0: float = 0.0) -> None:
        folder = Path(folder)
        self.files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise SourceError(f"no images ({', '.join(sorted(IMAGE_SUFFIXES))}) in folder {folder}")
        self.name, self.fps, self._t0, self._index = str(folder), fps, t0, 0

    def read(self) -> Frame | None:
        if self._index >= len(self.files):
            return None
        path, i = self.files[self._index], self._index
        self._index += 1
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        t = self._t0 + i / self.fps
        if image is None:
            return Frame(i, t, None, f"unreadable image {path.name}")
        return Frame(i, t, image)


class QueueSource(FrameSource):
    """Frames pushed by another thread (the bus subscriber); read() waits up to `timeout` for one.

    ``maxsize`` > 0 bounds the queue and drops the oldest frame when full (``on_drop`` is told), so a slow encoder
    falls behind by at most that many frames in real time, never unboundedly; 0 keeps every frame (fast mode,
    where the producer is paced by the sim clock).
    """

    def __init__(self, name: str = "bus", maxsize: int = 8, timeout: float | None = None,
                 on_drop: Callable[[], None] = lambda: None) -> None:
        self.name, self._q = name, queue.Queue(maxsize)
        self._timeout, self._on_drop = timeout, on_drop

    def put(self, frame: Frame) -> None:
        while True:
            try:
                self._q.put_nowait(frame)
                return
            except queue.Full:
                try:
                    self._q.get_nowait()
                    self._on_drop()
                except queue.Empty:
                    pass

    def read(self) -> Frame | None:
        try:
            return self._q.get(timeout=self._timeout)
        except queue.Empty:
            return None


def open_source(spec: str, now: Now | None = None, fps: float = 30.0) -> FrameSource:
    """Open a source from a command-line spec.

    ``0`` or ``/dev/video0``: camera device; a folder: images; a string with ``!``: GStreamer;
    otherwise a video file.  ``now`` (testbed clock) stamps live frames; default monotonic time.
    """
    clock = now or time.monotonic
    if spec.isdigit():
        return open_device(int(spec), clock)
    if spec.startswith("/dev/video"):
        return open_device(spec, clock)
    if "!" in spec:
        return open_gstreamer(spec, clock)
    path = Path(spec)
    if path.is_dir():
        return ImageFolderSource(path, fps=fps)
    return open_video_file(path)
