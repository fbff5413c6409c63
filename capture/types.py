"""Plain data passed between the capture stages: camera intrinsics, frames, pose results.

Image conventions: pixels, x right, y down, origin at the top-left corner of the image.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: BlazePose's 33 body landmarks, model order ("left" = the person's left).
BLAZEPOSE_LANDMARKS = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
    "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_pinky", "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb",
    "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_heel", "right_heel", "left_foot_index", "right_foot_index",
)
N_LANDMARKS = len(BLAZEPOSE_LANDMARKS)  # 33
LM = {n: i for i, n in enumerate(BLAZEPOSE_LANDMARKS)}

#: default field of view across the image's longer side when a source has no calibration
#: (a typical webcam / phone main camera; portrait video keeps the sensor's long side)
DEFAULT_FOV_DEG = 60.0


class IntrinsicsError(ValueError):
    """An intrinsics file is missing, unreadable or incomplete."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera intrinsics in pixels for an image of `width` x `height` pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    origin: str = "unknown"   # "calibration", "file", "default_fov"

    def __post_init__(self) -> None:
        if not (self.fx > 0 and self.fy > 0 and self.width > 0 and self.height > 0):
            raise IntrinsicsError(f"intrinsics need fx, fy, width, height > 0; got {self}")

    @classmethod
    def from_fov(cls, width: int, height: int, fov_deg: float = DEFAULT_FOV_DEG) -> Intrinsics:
        """Square pixels, principal point at the centre, `fov_deg` across the longer side."""
        if not 1.0 < fov_deg < 179.0:
            raise IntrinsicsError(f"field of view must be in (1, 179) degrees; got {fov_deg}")
        f = 0.5 * max(width, height) / math.tan(math.radians(fov_deg) / 2.0)
        return cls(f, f, width / 2.0, height / 2.0, int(width), int(height), "default_fov")

    @classmethod
    def from_matrix(cls, k: np.ndarray, width: int, height: int, origin: str = "calibration") -> Intrinsics:
        k = np.asarray(k, dtype=np.float64)  # (3, 3)
        return cls(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), int(width), int(height), origin)

    @classmethod
    def from_dict(cls, d: dict) -> Intrinsics:
        try:
            if "K" in d:
                return cls.from_matrix(np.array(d["K"]), d["width"], d["height"], d.get("origin", "file"))
            return cls(float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]),
                       int(d["width"]), int(d["height"]), d.get("origin", "file"))
        except (KeyError, TypeError, IndexError) as e:
            raise IntrinsicsError(
                f"intrinsics need fx, fy, cx, cy, width, height (or K, width, height); got keys {sorted(d)}") from e

    @classmethod
    def load(cls, path: str | Path) -> Intrinsics:
        """Read a JSON file {"fx", "fy", "cx", "cy", "width", "height"} or {"K": 3x3, "width", "height"}."""
        p = Path(path)
        try:
            d = json.loads(p.read_text())
        except FileNotFoundError as e:
            raise IntrinsicsError(f"intrinsics file not found: {p}") from e
        except (OSError, json.JSONDecodeError) as e:
            raise IntrinsicsError(f"cannot read intrinsics file {p}: {e}") from e
        if not isinstance(d, dict):
            raise IntrinsicsError(f"intrinsics file {p} must hold a JSON object")
        return cls.from_dict({"origin": "file", **d})

    def to_dict(self) -> dict:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "width": self.width, "height": self.height, "origin": self.origin}

    def scaled(self, width: int, height: int) -> Intrinsics:
        """The same camera seen through an image resized to `width` x `height`."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy, width, height, self.origin)

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Roi:
    """A square, rotated crop: centre (px), side length (px), rotation (rad, image plane).

    The crop's "up" axis maps to the image direction (sin r, -cos r): r > 0 turns the crop
    clockwise on screen, following the person's lean.
    """

    cx: float
    cy: float
    size: float
    rotation: float

    def to_list(self) -> list[float]:
        return [self.cx, self.cy, self.size, self.rotation]

    @classmethod
    def from_list(cls, v: list[float]) -> Roi:
        return cls(float(v[0]), float(v[1]), float(v[2]), float(v[3]))


@dataclass
class PoseResult:
    """One frame's pose.  Arrays are filled even when `present` is False (they then hold the
    raw, rejected estimate, or NaN when the landmark model did not run)."""

    present: bool                    # the gated decision: a person is being tracked
    presence: float                  # the landmark model's pose presence score in [0, 1]
    landmarks_px: np.ndarray         # (33, 3) x, y in image px; z relative depth in px units
    world_m: np.ndarray              # (33, 3) metres, hip-centred, camera-aligned (x right, y down, z away)
    visibility: np.ndarray           # (33,) in [0, 1]
    roi: Roi | None                  # the crop the landmarks came from

    @classmethod
    def empty(cls) -> PoseResult:
        nan3 = np.full((N_LANDMARKS, 3), np.nan)
        return cls(False, 0.0, nan3, nan3.copy(), np.zeros(N_LANDMARKS), None)


@dataclass
class CaptureResult:
    """What the capture front end hands downstream (and records) for one frame."""

    index: int                       # frame number from the start of the source
    t_s: float                       # timestamp, seconds from the start of the source
    image_size: tuple[int, int]      # (width, height) px
    pose: PoseResult
    intrinsics: Intrinsics | None = None
    depth_m: np.ndarray | None = None    # (33,) metres at each image landmark, NaN = no depth


@dataclass
class Frame:
    """One frame from a FrameSource."""

    index: int
    t_s: float                           # seconds from the start of the source
    image: np.ndarray | None             # (H, W, 3) uint8 BGR; None for a session replay without video
    intrinsics: Intrinsics | None = None
    depth_m: np.ndarray | None = None    # (H, W) float32 metres aligned to `image`, 0 = invalid
    capture: CaptureResult | None = None  # set by a session replay: the recorded result
    image_size: tuple[int, int] | None = field(default=None)  # (width, height) px

    def __post_init__(self) -> None:
        if self.image_size is None and self.image is not None:
            self.image_size = (int(self.image.shape[1]), int(self.image.shape[0]))


@dataclass
class HumanSample:
    """One instant of the source turned into a 3D human: what the rest of the kit is made from.

    ``t_s`` is the source's own clock (a file's timestamps, a camera's capture time), never a
    frame count, so a consumer pairs it with anything else of the same instant."""
    t_s: float
    positions: np.ndarray | None    # (19, 3) metres, Z up, floor at 0; None: nobody in view
    image: np.ndarray | None        # preview image (BGR, landmarks drawn), or None when not asked
    pose_ms: float                  # time the pose estimator took (0 for a replayed frame)
    landmarks_px: np.ndarray | None = None   # (33, 2) the person's 2D landmarks in ``image``'s
                                             # pixels; None: no image asked, or nobody tracked
