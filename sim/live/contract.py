"""The sink contract: what an output of the live app (BVH, preview video, rig, viewer, stats)
is given, as plain values.

A sink never sees the pipeline, so it cannot depend on how the pipeline counts frames or
keeps its state.  It is opened once with the run's ``LiveMeta``, then given every ``DogChunk``
as it is generated (each stamped with the source-clock time of its first frame: the raw plan,
for whatever shows the dog now), the post-processed motion once it is final (``motion``: each
frame once, in order, what a file holds; it lags the chunks by a few frames) and every
``PreviewFrame`` (a camera image with the dog frame and mode of the same instant, and the
person in 2D and 3D), a ``LiveStatus`` after every input frame (the status line's figures),
and closed exactly once with the ``LiveResult`` -- also on Ctrl-C or a crash, since the
pipeline closes from a ``finally`` -- returning the figures it wants in the stats.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from t2f.dogmotion import DogMotion
from t2f.transfer.presets import Mode
from t2f.transfer.stream import DogChunk

__all__ = ["DogChunk", "LiveMeta", "LiveResult", "LiveStatus", "PreviewFrame", "Sink"]


@dataclass(frozen=True)
class LiveMeta:
    source: str
    fps: float                  # the source's nominal frame rate (a preview video's rate)
    is_camera: bool             # a live camera drops frames rather than fall behind
    paced: bool = False         # played at the source's own rate (a camera, or --realtime): the
                                # sinks never hold the dog up (they drop their own data first)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"source fps must be a positive number; got {self.fps}")
        if self.is_camera:          # a camera runs at its own rate whatever the caller says
            object.__setattr__(self, "paced", True)


@dataclass(frozen=True)
class PreviewFrame:
    t_s: float                  # source clock
    image: np.ndarray           # BGR camera image with the landmarks drawn
    dog_positions: np.ndarray   # (27, 3) the dog at t_s, metres Z up
    mode: Mode                  # the mode of that dog frame
    human: np.ndarray | None = None          # (19, 3) the 3D human at t_s, metres Z up; None: nobody
    landmarks_px: np.ndarray | None = None   # (33, 2) the 2D landmarks in ``image``'s pixels


@dataclass(frozen=True)
class LiveStatus:
    """The status line's figures at one input instant (``t_s``, source clock), given to every
    sink after each input frame: for plots and overlays.  None: not measured yet."""
    t_s: float
    pose_ms: float              # the pose estimator on this frame (0 for a replayed one)
    gen_ms: float | None        # the latest generated window
    latency_s: float | None     # the latest dog frame: its output time minus its human frame's reading
    input_fps: float | None     # frames read per wall second so far
    mode: Mode | None           # the newest generated dog frame's mode


@dataclass(frozen=True)
class LiveResult:
    frames: int                 # post-processed dog frames given to Sink.motion
    modes: tuple[Mode, ...]     # per dog frame
    stats: dict                 # the pipeline's figures (sim.live.pipeline.Stats.summary)
    reports: dict = field(default_factory=dict)   # what the sinks closed before this one returned


class Sink:
    """Base of every output; each method may be left as is."""

    def open(self, meta: LiveMeta) -> None:
        pass

    def dog(self, chunk: DogChunk) -> None:
        pass

    def motion(self, motion: DogMotion) -> None:
        """The next post-processed frames (smoothing, grounding, paw pinning), final."""

    def preview(self, frame: PreviewFrame) -> None:
        pass

    def status(self, status: LiveStatus) -> None:
        pass

    def close(self, result: LiveResult) -> dict:
        return {}
