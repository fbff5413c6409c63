"""The sink contract: what an output of the live app (BVH, preview video, rig, viewer, stats)
is given, as plain values.

A sink never sees the pipeline, so it cannot depend on how the pipeline counts frames or
keeps its state.  It is opened once with the run's ``LiveMeta``, then given every ``DogChunk``
as it is generated (each stamped with the source-clock time of its first frame) and every
``PreviewFrame`` (a camera image with the dog frame and mode of the same instant), and closed
exactly once with the ``LiveResult`` -- also on Ctrl-C or a crash, since the pipeline closes
from a ``finally`` -- returning the figures it wants in the stats.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from t2f.dogmotion import DogMotion
from t2f.transfer.presets import Mode
from t2f.transfer.stream import DogChunk

__all__ = ["DogChunk", "LiveMeta", "LiveResult", "PreviewFrame", "Sink"]


@dataclass(frozen=True)
class LiveMeta:
    source: str
    fps: float                  # the source's nominal frame rate (a preview video's rate)
    is_camera: bool             # a live camera drops frames rather than fall behind

    def __post_init__(self) -> None:
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"source fps must be a positive number; got {self.fps}")


@dataclass(frozen=True)
class PreviewFrame:
    t_s: float                  # source clock
    image: np.ndarray           # BGR camera image with the landmarks drawn
    dog_positions: np.ndarray   # (27, 3) the dog at t_s, metres Z up
    mode: Mode                  # the mode of that dog frame


@dataclass(frozen=True)
class LiveResult:
    motion: DogMotion           # the whole dog motion, post-processed (smoothing, paw pinning)
    modes: tuple[Mode, ...]     # per dog frame
    stats: dict                 # the pipeline's figures (sim.live.pipeline.Stats.summary)
    reports: dict = field(default_factory=dict)   # what the sinks closed before this one returned


class Sink:
    """Base of every output; each method may be left as is."""

    def open(self, meta: LiveMeta) -> None:
        pass

    def dog(self, chunk: DogChunk) -> None:
        pass

    def preview(self, frame: PreviewFrame) -> None:
        pass

    def close(self, result: LiveResult) -> dict:
        return {}
