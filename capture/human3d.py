"""Capture results -> the canonical 3D human: world positions in metres, Z up, floor at z = 0.

Per frame:
1. The world landmarks (hip-centred, camera-aligned; crop rotation already undone) are turned
   into a gravity-aligned frame: X right, Y away from the camera (horizontal), Z up.  The
   camera's pitch is given, or estimated as the median lean of the standing body's up axis
   (mid-ankles -> mid-shoulders) in camera coordinates.
2. The hip centre's position in camera coordinates comes from fitting the metric landmarks to
   the image landmarks through the pinhole model (least squares on the translation); with OAK
   depth at the torso the distance comes from depth instead.  The distance is smoothed hard
   (it only drifts), then the translation is re-solved so the body lands exactly on the image
   hips: a jump shows as the image hips rising at constant distance.
3. The floor is the recent median height of the planted feet (visible and slow in the image);
   the root height is the body's own pelvis-over-lowest-foot height (world landmarks) plus the
   feet's clearance above that floor (image), so sitting and jumping both show.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from capture.body import (  # noqa: F401
    ANKLE_HEIGHT_M,
    FIT_POINTS,
    FOOT_POINTS,
    HJ,
    HUMAN_JOINTS,
    LEG_POINTS,
    SURFACE_TO_JOINT_M,
    TORSO_POINTS,
    _mix,
    body_yaw,
    camera_to_world,
    fit_translation,
    standing_pitch,  # (HUMAN_JOINTS, HJ, ... re-exported)
    to_canonical,
)
from capture.pose.filters import OneEuroFilter
from capture.types import DEFAULT_FOV_DEG, LM, CaptureResult, Intrinsics


@dataclass
class Human3DConfig:
    fov_deg: float = DEFAULT_FOV_DEG   # camera model when a result carries no intrinsics
    camera_pitch_deg: float | None = None  # None: estimate from standing frames
    pitch_min_samples: int = 10          # standing frames before the estimate replaces 0
    distance_cutoff_hz: float = 0.3      # One-Euro on the camera distance
    distance_beta: float = 0.5
    position_cutoff_hz: float = 3.0      # One-Euro on the root's horizontal position
    position_beta: float = 1.0
    contact_speed: float = 1.0           # a foot moving slower than this (torso lengths / s) in the image stands
    min_foot_visibility: float = 0.5
    floor_window_s: float = 3.0          # floor: median lowest standing-foot height over this window
    clearance_deadband_m: float = 0.03   # foot clearance below this counts as contact

    def __post_init__(self) -> None:
        if self.camera_pitch_deg is not None and not -80.0 <= self.camera_pitch_deg <= 80.0:
            raise ValueError(f"camera_pitch_deg must be in [-80, 80]; got {self.camera_pitch_deg}")
        if self.floor_window_s <= 0 or self.contact_speed <= 0:
            raise ValueError("floor_window_s and contact_speed must be > 0")


@dataclass
class HumanFrame:
    t_s: float
    present: bool
    positions: np.ndarray        # (19, 3) metres, world Z up, floor z = 0; NaN when not present
    root_height_m: float         # pelvis above the floor (NaN when not present)
    clearance_m: float           # lowest foot point above the floor (NaN when not present)


FEET = ((LM["left_ankle"], LM["left_heel"], LM["left_foot_index"]),
        (LM["right_ankle"], LM["right_heel"], LM["right_foot_index"]))


class HumanTracker:
    """Streaming: feed CaptureResults in time order, get HumanFrames."""

    def __init__(self, config: Human3DConfig | None = None) -> None:
        self.config = c = config or Human3DConfig()
        self._pitch_samples: deque[float] = deque(maxlen=600)
        self._floor: deque[tuple[float, float]] = deque()      # (t_s, standing-foot height)
        self._floor_z: float | None = None
        self._f_dist = OneEuroFilter(c.distance_cutoff_hz, c.distance_beta)
        self._f_pos = OneEuroFilter(c.position_cutoff_hz, c.position_beta)
        self._last_feet: tuple[float, np.ndarray] | None = None   # (t_s, (2, 2) foot px)
        self._feet_seen = False
        self._last_legs: tuple[float, np.ndarray] | None = None   # (facing yaw, leg points)

    @property
    def pitch_rad(self) -> float:
        if self.config.camera_pitch_deg is not None:
            return math.radians(self.config.camera_pitch_deg)
        if len(self._pitch_samples) < self.config.pitch_min_samples:
            return 0.0
        return float(np.median(self._pitch_samples))

    @property
    def floor_z_camera_m(self) -> float | None:
        """The current floor height relative to the camera (negative: below it)."""
        return self._floor_z

    def observe_pitch(self, result: CaptureResult) -> None:
        if result.pose.present:
            p = standing_pitch(result.pose.world_m)
            if p is not None:
                self._pitch_samples.append(p)

    def _lose(self) -> None:
        self._f_dist.reset()
        self._f_pos.reset()
        self._last_feet = None
        self._last_legs = None

    def update(self, result: CaptureResult) -> HumanFrame:
        c, pose = self.config, result.pose
        if not pose.present or not np.all(np.isfinite(pose.world_m)):
            self._lose()
            return HumanFrame(result.t_s, False, np.full((len(HUMAN_JOINTS), 3), np.nan), math.nan, math.nan)
        self.observe_pitch(result)
        k = result.intrinsics or Intrinsics.from_fov(*result.image_size, c.fov_deg)
        w, px, vis = pose.world_m, pose.landmarks_px, pose.visibility
        idx = list(FIT_POINTS)
        tz = None
        if result.depth_m is not None:
            d = result.depth_m[list(TORSO_POINTS)] - w[list(TORSO_POINTS), 2]
            d = d[np.isfinite(d)]
            tz = float(np.median(d)) + SURFACE_TO_JOINT_M if d.size >= 2 else None
        t = fit_translation(w[idx], px[idx], vis[idx], k, tz)
        tz_s = float(self._f_dist(np.array([t[2]]), result.t_s)[0])
        t = fit_translation(w[idx], px[idx], vis[idx], k, max(tz_s, 0.3))
        a = camera_to_world(self.pitch_rad)
        body = w @ a.T                                    # (33, 3) hip-centred, gravity frame
        root = a @ t                                      # hip centre, camera at the origin
        root[:2] = self._f_pos(root[:2], result.t_s, scale=1.0)
        clearance = self._clearance(result, body, root)
        body = self._legs_if_unseen(body)
        lowest_local = float(body[list(FOOT_POINTS), 2].min())
        pelvis_z = -lowest_local + clearance              # own pose plus the image's airborne part
        joints = to_canonical(body) + np.array([root[0], root[1], pelvis_z])
        return HumanFrame(result.t_s, True, joints, pelvis_z, clearance)

    def _legs_if_unseen(self, body: np.ndarray) -> np.ndarray:
        """With no foot in the picture (out of the image or hidden) the network's legs are a
        guess, and a crouched guess reads as sitting (the sofa video: a man walking in with
        his legs below the image sat the dog down).  Then the legs of the last frame that
        showed a foot are kept (turned with the body), or straight standing legs before any."""
        legs = list(LEG_POINTS)
        yaw = float(body_yaw(to_canonical(body)))
        if self._feet_seen:
            self._last_legs = (yaw, body[legs].copy())
            return body
        body = body.copy()
        if self._last_legs is not None:
            y0, lg = self._last_legs
            c, s_ = math.cos(yaw - y0), math.sin(yaw - y0)
            body[legs] = lg @ np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]).T
            return body
        fwd = np.array([-math.sin(yaw), math.cos(yaw), 0.0])      # body_yaw: 0 faces +Y
        down = np.array([0.0, 0.0, -1.0])
        for side in ("left", "right"):
            hip, knee, ankle = (LM[f"{side}_{j}"] for j in ("hip", "knee", "ankle"))
            thigh = float(np.linalg.norm(body[knee] - body[hip]))
            shin = float(np.linalg.norm(body[ankle] - body[knee]))
            body[knee] = body[hip] + thigh * down
            body[ankle] = body[knee] + shin * down
            body[LM[f"{side}_heel"]] = body[ankle] + ANKLE_HEIGHT_M * down - 0.05 * fwd
            body[LM[f"{side}_foot_index"]] = body[ankle] + ANKLE_HEIGHT_M * down + 0.15 * fwd
        return body

    def _clearance(self, result: CaptureResult, body: np.ndarray, root: np.ndarray) -> float:
        """Height of the lowest foot point above the floor (m), 0 while the feet are unseen.

        The floor follows the standing feet: a foot that is visible, inside the image and slow
        in the image (a planted foot; walking always has one) samples the floor.  A jump moves
        both feet fast, so the floor holds and the rise shows as clearance."""
        c, pose = self.config, result.pose
        px, vis = pose.landmarks_px, pose.visibility
        w, h = result.image_size
        torso_px = float(np.linalg.norm(_mix(("left_shoulder", "right_shoulder"), px)[:2]
                                        - _mix(("left_hip", "right_hip"), px)[:2]))
        feet_px = np.stack([px[list(f), :2].mean(axis=0) for f in FEET])         # (2, 2)
        seen = [bool(vis[list(f)].min() >= c.min_foot_visibility
                     and np.all((px[list(f), 0] >= 0) & (px[list(f), 0] < w) & (px[list(f), 1] >= 0) & (px[list(f), 1] < h)))
                for f in FEET]
        standing = [False, False]
        if self._last_feet is not None and result.t_s > self._last_feet[0]:
            dt = result.t_s - self._last_feet[0]
            speed = np.linalg.norm(feet_px - self._last_feet[1], axis=1) / dt / max(torso_px, 1.0)
            standing = [seen[i] and speed[i] < c.contact_speed for i in range(2)]
        self._last_feet = (result.t_s, feet_px)
        foot_z = [root[2] + float(body[list(f), 2].min()) for f in FEET]          # camera-relative heights
        if any(standing):   # the lowest planted foot: the feet's own height differences cancel
            self._floor.append((result.t_s, min(z for z, s in zip(foot_z, standing) if s)))
        while self._floor and self._floor[0][0] < result.t_s - c.floor_window_s:
            self._floor.popleft()
        if self._floor:
            self._floor_z = float(np.median([z for _, z in self._floor]))
        self._feet_seen = any(seen)
        if not any(seen) or self._floor_z is None:
            return 0.0
        lowest = min(z for z, s in zip(foot_z, seen) if s)
        return max(lowest - self._floor_z - c.clearance_deadband_m, 0.0)


@dataclass
class HumanTrack:
    """A whole clip: per-frame canonical joints (NaN where nobody is tracked)."""

    t_s: np.ndarray              # (T,) seconds
    positions: np.ndarray        # (T, 19, 3) metres, Z up, floor z = 0
    present: np.ndarray          # (T,) bool
    root_height_m: np.ndarray    # (T,) pelvis above the floor
    clearance_m: np.ndarray      # (T,) lowest foot point above the floor
    camera_pitch_rad: float
    floor_z_camera_m: float      # the last floor height relative to the camera (negative: below it)

    def resample(self, fps: float) -> HumanTrack:
        """Linear interpolation onto a regular grid at `fps` (the kit's rate is t2f.convention.FPS); a grid
        time counts as present when both neighbouring frames are."""
        if len(self.t_s) < 2:
            return self
        grid = np.arange(self.t_s[0], self.t_s[-1] + 1e-9, 1.0 / fps)
        j = np.clip(np.searchsorted(self.t_s, grid, side="right"), 1, len(self.t_s) - 1)
        t0, t1 = self.t_s[j - 1], self.t_s[j]
        a = np.clip((grid - t0) / np.maximum(t1 - t0, 1e-9), 0.0, 1.0)
        lerp = lambda v: v[j - 1] + (v[j] - v[j - 1]) * a.reshape(-1, *[1] * (v.ndim - 1))  # noqa: E731
        present = self.present[j - 1] & self.present[j]
        pos = np.where(present[:, None, None], lerp(self.positions), np.nan)
        return HumanTrack(grid, pos, present, np.where(present, lerp(self.root_height_m), np.nan),
                          np.where(present, lerp(self.clearance_m), np.nan), self.camera_pitch_rad, self.floor_z_camera_m)


def track_human(results: Iterable[CaptureResult], config: Human3DConfig | None = None) -> HumanTrack:
    """Batch version for a recorded clip: the camera pitch is estimated from the whole clip
    first (a live stream estimates it as it goes), then every frame runs through the streaming
    tracker, so a replay gives the same numbers as the live run after the pitch settles."""
    results = list(results)
    c = config or Human3DConfig()
    probe = HumanTracker(c)
    for r in results:
        probe.observe_pitch(r)
    tracker = HumanTracker(Human3DConfig(**{**c.__dict__, "camera_pitch_deg": math.degrees(probe.pitch_rad)}))
    frames = [tracker.update(r) for r in results]
    n = len(HUMAN_JOINTS)
    return HumanTrack(
        t_s=np.array([f.t_s for f in frames]),
        positions=np.stack([f.positions for f in frames]) if frames else np.zeros((0, n, 3)),
        present=np.array([f.present for f in frames], bool),
        root_height_m=np.array([f.root_height_m for f in frames]), clearance_m=np.array([f.clearance_m for f in frames]),
        camera_pitch_rad=probe.pitch_rad,
        floor_z_camera_m=math.nan if tracker.floor_z_camera_m is None else tracker.floor_z_camera_m)


def head_direction(positions: np.ndarray) -> np.ndarray:
    """(..., 3) unit vector from the head (ear midpoint) to the nose: where the face points."""
    v = positions[..., HJ["nose"], :] - positions[..., HJ["head"], :]
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def head_yaw_pitch(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Head yaw (rad about Z, 0 = facing +Y, away from the camera; + = turning left) and pitch
    (rad, + = looking up) from the nose and ears.  positions (..., 19, 3)."""
    d = head_direction(positions)
    return np.arctan2(-d[..., 0], d[..., 1]), np.arcsin(np.clip(d[..., 2], -1.0, 1.0))
