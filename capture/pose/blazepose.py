"""BlazePose GHUM 3D tracking: detect -> refine the crop -> track the crop from the previous
frame's landmarks 33/34 -> presence gate -> One-Euro smoothing."""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from capture.pose.base import PoseEstimator
from capture.pose.detector import PersonDetector
from capture.pose.filters import OneEuroFilter
from capture.pose.gating import GateConfig, PresenceGate, plausible_pose
from capture.pose.landmark_model import HIP_CENTER, SCALE_POINT, LandmarkModel, LandmarkOutput, check_threads
from capture.pose.roi import ROI_SCALE, roi_from_alignment, rotation_2d
from capture.types import N_LANDMARKS, PoseResult, Roi


def default_detector(threads: int = 1) -> PersonDetector:
    """The BlazePose detector when a TFLite runtime (ai-edge-litert) is installed, else HOG."""
    try:
        from capture.pose.detector_blazepose import BlazePoseDetector
        return BlazePoseDetector(threads=threads)
    except ImportError:
        from capture.pose.detector_hog import HogDetector
        return HogDetector()


@dataclass
class BlazePoseConfig:
    track_score: float = 0.5        # presence below this drops the crop and re-runs the detector
    refine_steps: int = 1           # extra landmark passes on a fresh detection
    min_roi_px: float = 24.0        # a crop smaller than this is a lost track
    max_roi_frames: float = 2.0     # ... and one larger than this many frame long sides
    roi_scale: float = 1.25         # crop side over the alignment-point box (1.5 runs away, see next_roi)
    roi_bbox_range: tuple[float, float] | None = (1.3, 2.2)   # crop side over the landmarks' box
    # One-Euro: image landmarks (speed in ROI sizes / s) and world landmarks (speed in m / s)
    px_min_cutoff_hz: float = 1.5
    px_beta: float = 8.0
    world_min_cutoff_hz: float = 1.5
    world_beta: float = 4.0
    smooth: bool = True
    runtime: str = "cv2"            # landmark network runtime: "cv2" (OpenCV DNN) or "litert"
    threads: int = 1                # LiteRT threads of the networks (one per role: LandmarkModel)
    gate: GateConfig = field(default_factory=GateConfig)

    def __post_init__(self) -> None:
        check_threads(self.threads)
        if not 0.0 < self.track_score < 1.0:
            raise ValueError(f"track_score must be in (0, 1); got {self.track_score}")
        if self.refine_steps < 0:
            raise ValueError(f"refine_steps must be >= 0; got {self.refine_steps}")


def next_roi(out: LandmarkOutput, scale: float = ROI_SCALE, bbox_range: tuple[float, float] | None = None) -> Roi:
    """The crop for the next frame from this frame's auxiliary points (hip centre, scale point).

    With MediaPipe's margin (`ROI_SCALE` 1.5) this map runs away on our clips: re-cropping one
    image from its own answer grows the crop 2-10 % per pass without end (most on small, blurry
    people), and tracking shows a saw-tooth of growing crops and lost tracks.  With 1.25 it
    settles (tennis: 633 -> 617 px in five passes).  As a safety net the side is clamped to
    `bbox_range` times the long side of the 33 landmarks' box, in the crop's own axes."""
    roi = roi_from_alignment(out.points_px[HIP_CENTER, :2], out.points_px[SCALE_POINT, :2], scale)
    if bbox_range is None:
        return roi
    local = (out.points_px[:N_LANDMARKS, :2] - [roi.cx, roi.cy]) @ rotation_2d(roi.rotation)   # (33, 2)
    extent = float(np.ptp(local, axis=0).max())
    size = float(np.clip(roi.size, bbox_range[0] * extent, bbox_range[1] * extent))
    return Roi(roi.cx, roi.cy, size, roi.rotation)


class BlazePoseEstimator(PoseEstimator):
    name = "blazepose_full"

    def __init__(self, config: BlazePoseConfig | None = None, detector: PersonDetector | None = None,
                 model: LandmarkModel | None = None) -> None:
        self.config = config or BlazePoseConfig()
        self.model = model or LandmarkModel(runtime=self.config.runtime, threads=self.config.threads)
        self.detector = detector or default_detector(self.config.threads)
        self.gate = PresenceGate(self.config.gate)
        c = self.config
        self._f_px = OneEuroFilter(c.px_min_cutoff_hz, c.px_beta)
        self._f_world = OneEuroFilter(c.world_min_cutoff_hz, c.world_beta)
        self._roi: Roi | None = None
        self.n_detector_runs = 0

    def reset(self) -> None:
        self._roi = None
        self.gate.reset()
        self._f_px.reset()
        self._f_world.reset()

    @property
    def tracking(self) -> bool:
        return self._roi is not None

    def _acquire(self, rgb: np.ndarray) -> LandmarkOutput | None:
        self.n_detector_runs += 1
        roi = self.detector.detect(rgb)
        if roi is None:
            return None
        out = self.model.run(rgb, roi)
        c = self.config
        for _ in range(c.refine_steps):   # the detector's crop is rough: refine it
            if out.presence < c.track_score:
                break
            out = self.model.run(rgb, next_roi(out, c.roi_scale, c.roi_bbox_range))
        return out

    def estimate(self, image_bgr: np.ndarray, t_s: float) -> PoseResult:
        rgb = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2RGB)
        out = self.model.run(rgb, self._roi) if self._roi is not None else self._acquire(rgb)
        if out is None:
            self._lose()
            self.gate.update(None)
            return PoseResult.empty()
        c = self.config
        roi = next_roi(out, c.roi_scale, c.roi_bbox_range)
        longest = max(image_bgr.shape[:2])
        ok = out.presence >= c.track_score and c.min_roi_px <= roi.size <= c.max_roi_frames * longest
        self._roi = roi if ok else None
        plausible = plausible_pose(out.world_m, out.points_px, out.roi.size)
        present = self.gate.update(out.presence, plausible, out.points_px[HIP_CENTER, :2], out.roi.size)
        pts, world = out.points_px[:N_LANDMARKS], out.world_m[:N_LANDMARKS]
        if present and c.smooth:
            pts = pts.copy()
            pts[:, :2] = self._f_px(pts[:, :2], t_s, scale=out.roi.size)
            world = self._f_world(world, t_s)
        elif not present:
            self._f_px.reset()
            self._f_world.reset()
        return PoseResult(present, out.presence, pts, world, out.visibility[:N_LANDMARKS], out.roi)

    def _lose(self) -> None:
        self._roi = None
        self._f_px.reset()
        self._f_world.reset()
