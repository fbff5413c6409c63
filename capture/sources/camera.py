"""Cameras people have, through OpenCV: a webcam (``0``, ``/dev/video0``; V4L2 on Linux) and a
network stream (a phone camera app or an IP camera: MJPEG over ``http(s)://``, ``rtsp://``;
OpenCV's FFmpeg backend).

Why a grabber thread: a live camera keeps producing whether we read or not.  Read only when
pose estimation is ready and OpenCV's own buffer hands out frames that are seconds old; so a
thread reads continuously and keeps the newest ``BUFFER`` frames (older ones are dropped and
counted, ``dropped``).  The thread also turns a camera that stops sending into a
``SourceStalledError`` after ``stall_s`` instead of a read that blocks for ever: the live app
reports it and ends the run with every output written.

Timestamps are the grab times on this machine's monotonic clock, from the first frame: what a
camera frame's "source time" means to the rest of the kit.
"""
from __future__ import annotations

import glob
import os
import re
import sys
import threading
import time
from collections import deque
from urllib.parse import urlsplit, urlunsplit

import cv2

from capture.sources.base import FrameSource, SourceError, SourceStalledError
from capture.types import Frame, Intrinsics

# FFmpeg's own chatter ("Stream ends prematurely", connection refused) goes to stderr; we raise
# one-line errors instead.  Only defaults: a user's own setting wins.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

#: URL schemes read as network streams
STREAM_SCHEMES = ("http://", "https://", "rtsp://", "rtsps://")
_DEVICE = re.compile(r"^(?:/dev/video)?(\d+)$")


def is_stream(spec: str) -> bool:
    return spec.lower().startswith(STREAM_SCHEMES)


def webcam_index(spec: str) -> int | None:
    """0 for "0" or "/dev/video0"; None when ``spec`` names no webcam."""
    m = _DEVICE.match(spec.strip())
    return int(m.group(1)) if m else None


def redact(url: str) -> str:
    """The URL without a password (IP cameras often carry user:password@ in it)."""
    parts = urlsplit(url)
    if parts.password is None:
        return url
    host = parts.hostname or ""
    host += f":{parts.port}" if parts.port else ""
    return urlunsplit(parts._replace(netloc=f"{parts.username}:***@{host}"))


def _quiet_opencv() -> None:
    try:      # "can't open camera by index" and the like: we say it in one line ourselves
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    except AttributeError:   # pragma: no cover - builds without the logging module
        pass


class LiveCameraSource(FrameSource):
    """Base of the webcam and network-stream sources: the grabber thread, the newest-frames
    buffer and stall detection.  Backends open their ``cv2.VideoCapture`` in ``_capture()``."""

    kind = "camera"
    #: frames kept while pose estimation is busy (~0.13 s at 30 fps): absorbs a slow frame
    #: without adding latency
    BUFFER = 4

    def __init__(self, stall_s: float = 3.0, first_frame_s: float = 5.0,
                 intrinsics: Intrinsics | None = None) -> None:
        super().__init__()
        if not stall_s > 0 or not first_frame_s > 0:
            raise ValueError(f"stall_s and first_frame_s must be > 0 s; got {stall_s}, {first_frame_s}")
        self.stall_s, self.first_frame_s = float(stall_s), float(first_frame_s)
        self._given_intrinsics = intrinsics
        self._buf: deque = deque()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ended = False            # the capture's read failed (end of stream, unplugged)
        self._end_gap_s = 0.0          # how long the last failed read came after the last frame
        self.grabbed = self.dropped = self.delivered = 0
        self._fps, self._size = 30.0, (0, 0)
        self._t0: float | None = None
        self._intr: Intrinsics | None = None

    # -- what backends give -------------------------------------------------------------------
    @property
    def name(self) -> str:
        """How the user named the camera, for messages."""
        raise NotImplementedError

    def _capture(self) -> cv2.VideoCapture:
        """An opened capture; raise SourceError with the reason when it cannot be."""
        raise NotImplementedError

    def _lost(self) -> SourceError | None:
        """What a failed read means: None = the stream ended (a normal end), else the error."""
        return SourceStalledError(f"{self.name} stopped sending frames after {self.grabbed} frames (unplugged?)")

    # -- the contract -------------------------------------------------------------------------
    def _open_impl(self) -> None:
        _quiet_opencv()
        cap = self._capture()
        fps = cap.get(cv2.CAP_PROP_FPS)
        self._fps = float(fps) if fps and 1.0 <= fps <= 240.0 else 30.0
        self._buf.clear()
        self._stop.clear()
        self._ended = False
        self.grabbed = self.dropped = self.delivered = 0
        self._t0 = None
        self._thread = threading.Thread(target=self._grab_loop, args=(cap,), name=f"{self.kind}-grab", daemon=True)
        self._thread.start()
        with self._cond:      # a camera that opens but never sends is an open error, not a stall
            if not self._cond.wait_for(lambda: self._buf or self._ended, timeout=self.first_frame_s):
                self._close_impl()
                raise SourceError(f"{self.name} opened but sent no frame in {self.first_frame_s:.0f} s "
                                  "(in use by another program, or not a video camera?)")
            if not self._buf:
                self._close_impl()
                raise SourceError(f"{self.name} opened but its first read failed (not a video camera, or "
                                  "the stream is not MJPEG / H.264?)")
            h, w = self._buf[0][1].shape[:2]
        self._size = (w, h)
        k = self._given_intrinsics
        self._intr = k.scaled(w, h) if k is not None and (k.width, k.height) != (w, h) else k

    def _grab_loop(self, cap: cv2.VideoCapture) -> None:
        last = time.monotonic()
        try:
            while not self._stop.is_set():
                ok, image = cap.read()
                now = time.monotonic()
                if not ok or image is None:
                    self._end_gap_s = now - last
                    break
                last = now
                with self._cond:
                    self._t0 = now if self._t0 is None else self._t0
                    self._buf.append((self.grabbed, image, now - self._t0))
                    self.grabbed += 1
                    if len(self._buf) > self.BUFFER:
                        self._buf.popleft()
                        self.dropped += 1
                    self._cond.notify_all()
        finally:
            cap.release()             # in this thread: never while another thread is in read()
            with self._cond:
                self._ended = True
                self._cond.notify_all()

    def _read_impl(self) -> Frame | None:
        with self._cond:
            if not self._cond.wait_for(lambda: self._buf or self._ended, timeout=self.stall_s):
                raise SourceStalledError(f"{self.name} sent no frame for {self.stall_s:.1f} s after "
                                         f"{self.grabbed} frames (camera hung or network gone)")
            if not self._buf:
                err = self._lost()
                if err is not None:
                    raise err
                return None
            index, image, t = self._buf.popleft()
        self.delivered += 1
        return Frame(index, t, image, self._intr)

    def _close_impl(self) -> None:
        self._stop.set()
        if self._thread is not None:
            # a read blocked in FFmpeg returns within its read timeout; the thread is a daemon
            self._thread.join(timeout=self.stall_s + 1.0)
            self._thread = None

    def _fps_impl(self) -> float:
        return self._fps

    def _intrinsics_impl(self) -> Intrinsics | None:
        return self._intr

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) px of the frames."""
        self._require_open()
        return self._size

    def info(self) -> dict:
        d = {"kind": self.kind, "name": self.name}
        if self.is_open:
            d.update(fps=self._fps, width=self._size[0], height=self._size[1])
        return d

    def counts(self) -> dict:
        """Frames the camera sent, that were handed on, and that were dropped as stale."""
        return {"camera_frames": self.grabbed, "camera_frames_used": self.delivered,
                "camera_frames_dropped": self.dropped}


def list_webcams() -> list[str]:
    """The /dev/videoN devices of this machine (Linux), sorted by N."""
    return sorted(glob.glob("/dev/video[0-9]*"), key=lambda p: int(re.sub(r"\D", "", p) or 0))


class WebcamSource(LiveCameraSource):
    """A webcam by index or device path.  ``size`` (w, h) px and ``fps`` are asked of the
    camera (V4L2 picks the nearest mode it has; what it picked is ``size`` / ``fps`` after
    open); None keeps the camera's default."""

    kind = "webcam"

    def __init__(self, device: int | str, size: tuple[int, int] | None = None, fps: float | None = None,
                 **kw) -> None:
        super().__init__(**kw)
        index = device if isinstance(device, int) else webcam_index(str(device))
        if index is None or index < 0:
            raise SourceError(f"a webcam is an index (0, 1, ...) or /dev/videoN; got {device!r}")
        if size is not None and not (len(size) == 2 and min(size) > 0):
            raise ValueError(f"camera size must be two positive pixel counts; got {size}")
        if fps is not None and not 0 < fps <= 240:
            raise ValueError(f"camera fps must be in (0, 240]; got {fps}")
        self.index, self.want_size, self.want_fps = index, size, fps

    @property
    def name(self) -> str:
        return f"camera /dev/video{self.index}" if sys.platform.startswith("linux") else f"camera {self.index}"

    def _capture(self) -> cv2.VideoCapture:
        linux = sys.platform.startswith("linux")
        if linux and not os.path.exists(f"/dev/video{self.index}"):
            found = list_webcams()
            raise SourceError(f"no camera at index {self.index}: /dev/video{self.index} does not exist "
                              f"(cameras here: {', '.join(found) if found else 'none'})")
        cap = cv2.VideoCapture(self.index, cv2.CAP_V4L2) if linux else cv2.VideoCapture(self.index)
        if not cap.isOpened():
            cap.release()
            raise SourceError(f"cannot open {self.name} (used by another program, no permission, or not a "
                              "capture device?)")
        if self.want_size is not None:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.want_size[0])
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.want_size[1])
        if self.want_fps is not None:
            cap.set(cv2.CAP_PROP_FPS, self.want_fps)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)    # the grabber thread is the buffer
        return cap

    def info(self) -> dict:
        return {**super().info(), "device": f"/dev/video{self.index}"}


class StreamSource(LiveCameraSource):
    """A network stream: MJPEG over http(s) (phone camera apps, most IP cameras) or RTSP.

    The end of the stream (the server closes it) is the end of the source; a stream that stays
    open but sends nothing for ``stall_s`` is a ``SourceStalledError``.  ``open_timeout_s``:
    how long to wait for the server to answer."""

    kind = "stream"

    def __init__(self, url: str, open_timeout_s: float = 5.0, **kw) -> None:
        super().__init__(**kw)
        if not is_stream(url):
            raise SourceError(f"a stream is an http://, https://, rtsp:// or rtsps:// URL; got {redact(url)!r}")
        self.url, self.open_timeout_s = url, float(open_timeout_s)

    @property
    def name(self) -> str:
        return f"stream {redact(self.url)}"

    def _capture(self) -> cv2.VideoCapture:
        # FFmpeg's own read timeout comes after ours (stall_s), so a hung stream is reported as
        # a stall rather than read as the stream's end
        params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(self.open_timeout_s * 1000),
                  cv2.CAP_PROP_READ_TIMEOUT_MSEC, int((self.stall_s + 2.0) * 1000)]
        cap = cv2.VideoCapture(self.url, cv2.CAP_FFMPEG, params)
        if not cap.isOpened():
            cap.release()
            raise SourceError(f"cannot open {self.name}: unreachable, or not a video stream (is the camera "
                              "app streaming, and the address, port and path right?)")
        return cap

    def _lost(self) -> SourceError | None:
        if self._end_gap_s >= self.stall_s:        # FFmpeg gave up waiting: a hung stream
            return SourceStalledError(f"{self.name} sent no frame for {self._end_gap_s:.1f} s after "
                                      f"{self.grabbed} frames (camera hung or network gone)")
        return None        # the server closed the stream: its end

    def info(self) -> dict:
        return {**super().info(), "url": redact(self.url)}


def parse_size(text: str) -> tuple[int, int]:
    """"640x480" -> (640, 480)."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m or min(int(m.group(1)), int(m.group(2))) <= 0:
        raise ValueError(f"camera size must be WIDTHxHEIGHT in pixels, e.g. 640x480; got {text!r}")
    return int(m.group(1)), int(m.group(2))


__all__ = ["LiveCameraSource", "SourceStalledError", "StreamSource", "WebcamSource", "is_stream", "list_webcams",
           "parse_size", "redact", "webcam_index"]
