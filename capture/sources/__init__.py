"""Frame sources: a video file, a webcam, a network stream, an OAK camera, or a recorded session."""
from __future__ import annotations

from pathlib import Path

from capture.sources.base import FrameSource, SourceError, SourceNotOpenError, SourceStalledError
from capture.sources.camera import StreamSource, WebcamSource, is_stream, webcam_index
from capture.sources.replay import SessionSource
from capture.sources.video import VideoFileSource
from capture.types import Intrinsics

#: file suffixes read as recorded sessions (everything else is tried as a video)
SESSION_SUFFIXES = (".jsonl", ".session")


def is_live(spec: str) -> bool:
    """A camera (webcam, stream, OAK), which drops stale frames, rather than a file."""
    return spec == "oak" or spec.startswith("oak:") or is_stream(spec) or webcam_index(spec) is not None


def open_source(spec: str, intrinsics: Intrinsics | None = None, start_s: float = 0.0,
                end_s: float | None = None, camera_size: tuple[int, int] | None = None,
                camera_fps: float | None = None) -> FrameSource:
    """A (not yet opened) source for `spec`: a webcam ("0", "/dev/video0"), a network stream
    (http(s)://, rtsp://), "oak" or "oak:DEVICE_ID", a session file (*.jsonl), or a video file.
    `intrinsics` overrides a camera's or a video's unknown calibration; `camera_size` (w, h) px
    and `camera_fps` are asked of a webcam or an OAK camera."""
    if spec == "oak" or spec.startswith("oak:"):
        from capture.sources.oak import OakSource   # depthai loads only when asked for
        kw = {k: v for k, v in (("size", camera_size), ("fps", camera_fps)) if v is not None}
        return OakSource(device_id=spec[4:] or None, **kw)
    if is_stream(spec):
        return StreamSource(spec, intrinsics=intrinsics)
    if webcam_index(spec) is not None and not Path(spec).is_file():
        return WebcamSource(spec, size=camera_size, fps=camera_fps, intrinsics=intrinsics)
    if Path(spec).suffix.lower() in SESSION_SUFFIXES:
        return SessionSource(spec)
    return VideoFileSource(spec, start_s=start_s, end_s=end_s, intrinsics=intrinsics)


__all__ = ["FrameSource", "SourceError", "SourceNotOpenError", "SourceStalledError", "StreamSource", "WebcamSource",
           "VideoFileSource", "SessionSource", "is_live", "open_source"]
