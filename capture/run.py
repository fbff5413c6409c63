"""The capture loop: frames from a source -> pose -> CaptureResult (optionally recorded) -> the
3D human (HumanSample), where the trip from a frame to a 3D human ends."""
from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from capture.human3d import Human3DConfig, HumanTrack, HumanTracker, track_human
from capture.pose.base import PoseEstimator
from capture.session import SessionRecorder
from capture.sources.base import FrameSource
from capture.sources.video import VideoFileSource
from capture.types import DEFAULT_FOV_DEG, CaptureResult, Frame, HumanSample, Intrinsics

DEPTH_WINDOW_PX = 2          # depth at a landmark: median of valid pixels within +-2 px


@dataclass
class CaptureStep:
    frame: Frame
    result: CaptureResult
    pose_ms: float            # time spent in the pose estimator (0 for a replayed frame)


def depth_at(depth_m: np.ndarray, points_px: np.ndarray, window: int = DEPTH_WINDOW_PX) -> np.ndarray:
    """(33,) metres: median valid depth around each landmark, NaN where none.
    depth_m (H, W) metres with 0 = invalid; points_px (33, 2+) px."""
    h, w = depth_m.shape
    out = np.full(len(points_px), np.nan)
    for i, (x, y) in enumerate(points_px[:, :2]):
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        xi, yi = int(round(x)), int(round(y))
        patch = depth_m[max(yi - window, 0):min(yi + window + 1, h), max(xi - window, 0):min(xi + window + 1, w)]
        valid = patch[patch > 0]
        if valid.size:
            out[i] = float(np.median(valid))
    return out


def resolve_intrinsics(frame: Frame, source: FrameSource, fov_deg: float = DEFAULT_FOV_DEG) -> Intrinsics:
    """The frame's, else the source's, else a pinhole with `fov_deg` across the image."""
    k = frame.intrinsics or source.intrinsics
    if k is not None:
        return k
    w, h = frame.image_size
    return Intrinsics.from_fov(w, h, fov_deg)


def capture_frame(frame: Frame, estimator: PoseEstimator | None, intrinsics: Intrinsics) -> tuple[CaptureResult, float]:
    """One frame -> (CaptureResult, pose ms); a replayed frame returns its recorded result.
    For pipelines that pick their own frames (e.g. drop stale ones) instead of `run_capture`."""
    if frame.capture is not None:
        return frame.capture, 0.0
    assert estimator is not None and frame.image is not None
    t = time.perf_counter()
    pose = estimator.estimate(frame.image, frame.t_s)
    ms = (time.perf_counter() - t) * 1e3
    depth = None if frame.depth_m is None else depth_at(frame.depth_m, pose.landmarks_px)
    return CaptureResult(frame.index, frame.t_s, frame.image_size, pose, intrinsics, depth), ms


def run_capture(source: FrameSource, estimator: PoseEstimator | None = None, record: str | Path | None = None,
                fov_deg: float = DEFAULT_FOV_DEG, max_frames: int | None = None) -> Iterator[CaptureStep]:
    """Yield one CaptureStep per frame of `source` (opened here if needed, closed at the end).

    A replayed session's frames carry their recorded result and skip the estimator; otherwise
    `estimator` (default: BlazePose GHUM full) runs on every frame.  With `record`, every
    result is appended to that session file (flushed per frame) before it is yielded.
    """
    if not source.is_open:
        source.open()
    recorder: SessionRecorder | None = None
    try:
        first = source.read()
        if first is None:
            return
        k0 = resolve_intrinsics(first, source, fov_deg)
        if estimator is None and first.capture is None:
            from capture.pose.blazepose import BlazePoseEstimator
            estimator = BlazePoseEstimator()
        if record is not None:
            est_info = {} if estimator is None else {"name": estimator.name}
            info = source.info()
            original = getattr(source, "header", None)
            if first.capture is not None and original:   # re-recording a replay keeps its origin
                info = {**original.get("source", {}), "replayed_from": info.get("path")}
                est_info = original.get("estimator", {})
            recorder = SessionRecorder(record, info, k0, est_info).open()
        frame: Frame | None = first
        ahead = source.read()
        if ahead is None and first.capture is None and estimator is not None:
            # a still (an image file, a one-frame video): the tracker accepts a person only
            # after several consistent frames (capture.pose.gating), so it sees the picture that
            # often; the last result is the frame's
            for _ in range(_still_passes(estimator) - 1):
                capture_frame(first, estimator, k0)
        n = 0
        while frame is not None and (max_frames is None or n < max_frames):
            result, ms = capture_frame(frame, estimator, resolve_intrinsics(frame, source, fov_deg))
            if recorder is not None:
                recorder.write(result)
            yield CaptureStep(frame, result, ms)
            n += 1
            frame, ahead = ahead, (source.read() if ahead is not None else None)
    finally:
        if recorder is not None:
            recorder.close()
        source.close()


def _still_passes(estimator: PoseEstimator) -> int:
    """How many looks at one picture the estimator's presence gate needs to accept a person."""
    gate = getattr(getattr(estimator, "gate", None), "config", None)
    return int(getattr(gate, "frames_on", 3)) + 1


def human_samples(source: FrameSource, estimator: PoseEstimator | None = None, record: str | Path | None = None,
                  fov_deg: float = DEFAULT_FOV_DEG, preview_h: int | None = None) -> Iterator[HumanSample]:
    """Each frame of ``source`` as a HumanSample: pose (``run_capture``), then the tracked 3D
    human (``capture.human3d.HumanTracker``).  ``preview_h``: also a preview image of that many
    pixels high with the landmarks drawn (None: no image, and no time spent drawing one)."""
    tracker = HumanTracker()
    for step in run_capture(source, estimator, record=record, fov_deg=fov_deg):
        hf = tracker.update(step.result)
        pos = hf.positions if hf.present and np.all(np.isfinite(hf.positions)) else None
        yield HumanSample(step.result.t_s, pos, _preview(step, preview_h), step.pose_ms,
                          _preview_landmarks(step, preview_h))


def _preview(step: CaptureStep, height: int | None) -> np.ndarray | None:
    if height is None:
        return None
    import cv2

    from capture.draw import draw_pose
    w, h = step.result.image_size
    base = step.frame.image if step.frame.image is not None else np.full((h, w, 3), 40, np.uint8)
    return cv2.resize(draw_pose(base, step.result.pose), (int(round(w * height / h)), height))


def _preview_landmarks(step: CaptureStep, height: int | None) -> np.ndarray | None:
    """(33, 2) the tracked person's landmarks in the preview image's pixels (x, y)."""
    pose = step.result.pose
    if height is None or not pose.present:
        return None
    return pose.landmarks_px[:, :2] * (height / step.result.image_size[1])


def video_to_human(path: str | Path, estimator: PoseEstimator | None = None, intrinsics: Intrinsics | None = None,
                   record: str | Path | None = None, config: Human3DConfig | None = None,
                   start_s: float = 0.0, end_s: float | None = None) -> tuple[list[CaptureResult], HumanTrack]:
    """A whole video (or a stretch of it) -> its capture results and the 3D human track."""
    c = config or Human3DConfig()
    source = VideoFileSource(path, start_s=start_s, end_s=end_s, intrinsics=intrinsics)
    results = [step.result for step in run_capture(source, estimator, record, c.fov_deg)]
    return results, track_human(results, c)
