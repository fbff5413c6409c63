"""Video-file source through cv2.VideoCapture (FFmpeg backend)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import cv2

from capture.sources.base import FrameSource, SourceError
from capture.types import Frame, Intrinsics

# FFmpeg prints "moov atom not found" and the like on stderr for corrupt files; we raise our own
# one-line error instead.  Only a default: a user's own setting wins.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")


class VideoFileSource(FrameSource):
    """Frames of a video file, BGR uint8, with timestamps in seconds.

    Timestamps come from the container (CAP_PROP_POS_MSEC) while they increase, else from
    index / fps.  `start_s` / `end_s` cut a stretch (frames are decoded and skipped, which is
    exact where seeking is not); `index` and `t_s` still count from the file's start.
    `intrinsics` is what `read()` attaches to each frame (None = unknown; the caller may use a
    default field of view).
    """

    kind = "video"

    def __init__(self, path: str | Path, start_s: float = 0.0, end_s: float | None = None,
                 intrinsics: Intrinsics | None = None) -> None:
        super().__init__()
        self.path = Path(path)
        if end_s is not None and end_s <= start_s:
            raise SourceError(f"end_s ({end_s}) must be after start_s ({start_s})")
        self.start_s, self.end_s = float(start_s), end_s
        self._given_intrinsics = intrinsics
        self._cap: cv2.VideoCapture | None = None
        self._fps = 0.0
        self._index = 0
        self._last_t = -1.0
        self._size: tuple[int, int] = (0, 0)
        self.frame_count = 0
        self.truncated = False         # the file ended well before the frame count its header gives

    def _open_impl(self) -> None:
        p = self.path
        if not p.exists():
            raise SourceError(f"video file not found: {p}")
        if not p.is_file():
            raise SourceError(f"not a file: {p}")
        if not os.access(p, os.R_OK):
            raise SourceError(f"video file is not readable (permissions): {p}")
        log = cv2.utils.logging
        level = log.getLogLevel()
        log.setLogLevel(log.LOG_LEVEL_ERROR)     # our message replaces OpenCV's "can't capture" warning
        try:
            cap = cv2.VideoCapture(str(p), cv2.CAP_FFMPEG)
        finally:
            log.setLogLevel(level)
        if not cap.isOpened():
            cap.release()
            raise SourceError(f"cannot decode video file (corrupt or not a video): {p}")
        fps = cap.get(cv2.CAP_PROP_FPS)
        self._size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if not (fps and 0.0 < fps < 1000.0) or min(self._size) <= 0:
            cap.release()
            raise SourceError(f"video file has no usable frame rate or size (corrupt?): {p}")
        self._cap, self._fps = cap, float(fps)
        self.frame_count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self._index, self._last_t = 0, -1.0
        if self._given_intrinsics is not None and (self._given_intrinsics.width, self._given_intrinsics.height) != self._size:
            self._given_intrinsics = self._given_intrinsics.scaled(*self._size)
        first = self._grab()
        if first is None:
            cap.release()
            raise SourceError(f"video file has no decodable frames (corrupt?): {p}")
        self._pending = first
        while self._pending is not None and self._pending.t_s < self.start_s - 1e-6:
            self._pending = self._grab()

    def _grab(self) -> Frame | None:
        assert self._cap is not None
        ok, image = self._cap.read()
        if not ok or image is None:
            self._check_complete()
            return None
        t = self._cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
        if not t > self._last_t:       # missing or non-monotonic container timestamps
            t = self._index / self._fps
        self._last_t = t
        frame = Frame(self._index, t, image, self._given_intrinsics)
        self._index += 1
        return frame

    def _check_complete(self) -> None:
        """Warn once (one line on stderr) when the file decodes fewer frames than its header
        says: a copy cut short or a recording killed mid-write plays silently short otherwise.
        The header's count may be an estimate (duration x fps), hence the slack."""
        missing = self.frame_count - self._index
        if self.truncated or missing <= max(2, 0.01 * self.frame_count):
            return
        self.truncated = True
        print(f"warning: {self.path}: decoded {self._index} of the {self.frame_count} frames its header "
              f"announces (truncated or damaged file?); using those {self._index}", file=sys.stderr)

    def _read_impl(self) -> Frame | None:
        frame, self._pending = self._pending, None
        if frame is None:
            frame = self._grab()
        if frame is None or (self.end_s is not None and frame.t_s >= self.end_s):
            return None
        return frame

    def _close_impl(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def _fps_impl(self) -> float:
        return self._fps

    def _intrinsics_impl(self) -> Intrinsics | None:
        return self._given_intrinsics

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) px."""
        self._require_open()
        return self._size

    def info(self) -> dict:
        d = {"kind": self.kind, "path": str(self.path), "start_s": self.start_s, "end_s": self.end_s}
        if self.is_open:
            d.update(fps=self._fps, width=self._size[0], height=self._size[1], frame_count=self.frame_count)
        return d
