"""Human features from canonical joint *positions* only.

Every human source (BVH clips, the SAMP npz, live BlazePose) ends up as (T, 19, 3) positions
in metres, Z up, 60 fps, so one path computes: root xy, heading (from hips and shoulders),
head yaw/pitch (from head and nose), pelvis height, hand heights, foot heights.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from t2f.skeleton import H

UP = np.array([0.0, 0.0, 1.0])


@dataclass
class HumanFeatures:
    root_xy: np.ndarray        # (T, 2) pelvis on the floor, metres
    heading: np.ndarray        # (T,) radians, unwrapped (continuous through +-pi)
    head_yaw: np.ndarray       # (T,) radians, world, unwrapped
    head_pitch: np.ndarray     # (T,) radians, + looks up, relative to the clip's neutral
    pelvis_z: np.ndarray       # (T,) metres above the floor
    hand_z: np.ndarray         # (T, 2) left, right wrist heights, metres
    shoulder_z: np.ndarray     # (T,) mean shoulder height
    foot_z: np.ndarray         # (T, 2) lower of ankle/toe per foot, metres
    standing_pelvis_z: float   # calibrated standing pelvis height m_h (metres)
    _foot_lift: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def n_frames(self) -> int:
        return self.root_xy.shape[0]

    def hand_height(self) -> np.ndarray:
        """(T, 2) left, right wrist heights above the performer's lower foot (m): an arm raised
        on a bench or a playground deck reads as on the floor (world heights would put the
        dog's paw ~0.6 m higher for a 0.75 m deck)."""
        return self.hand_z - self.foot_z.min(axis=1, keepdims=True)

    def jump_rise(self, sl: slice = slice(None)) -> np.ndarray:
        """The body's rise above standing over frames ``sl`` (m): the pelvis's, or the lower
        foot's clearance when that is more (a tucked jump lifts the feet more than the
        pelvis)."""
        return np.maximum(self.pelvis_z[sl] - self.standing_pelvis_z, self.foot_lift()[sl])

    def foot_lift(self) -> np.ndarray:
        """(T,) height of the lower foot above the clip's floor level (its 5th percentile), m:
        both feet off the floor by this much.  Computed once (treat the result as read-only)."""
        if self._foot_lift is None:
            low = self.foot_z.min(axis=1)
            self._foot_lift = low - np.percentile(low, 5)
        return self._foot_lift


def facing_yaw(pos: np.ndarray) -> np.ndarray:
    """(T, 19, 3) -> (T,) body facing from the hip and shoulder lines: (left - right) x up."""
    lr = (pos[:, H["l_hip"]] - pos[:, H["r_hip"]]) + (pos[:, H["l_shoulder"]] - pos[:, H["r_shoulder"]])
    f = np.cross(lr, UP)
    return np.unwrap(np.arctan2(f[:, 1], f[:, 0]))


#: a standing pelvis is at least this many leg lengths (hip-knee-ankle) above the floor: over
#: the human clips the ratio is 1.031-1.177 (the ankle's height and the skeleton's hip joints)
STANDING_OVER_LEG = 1.03


def leg_length(pos: np.ndarray) -> float:
    """Median hip-knee-ankle length over both legs and all frames (m); pose independent."""
    legs = [np.linalg.norm(pos[:, H[f"{s}_hip"]] - pos[:, H[f"{s}_knee"]], axis=-1)
            + np.linalg.norm(pos[:, H[f"{s}_knee"]] - pos[:, H[f"{s}_ankle"]], axis=-1) for s in "lr"]
    return float(np.median(np.concatenate(legs)))


def standing_height(pelvis_z: np.ndarray, foot_z: np.ndarray, leg: float = 0.0) -> float:
    """Standing pelvis height: the 75th percentile of pelvis height over frames with both feet
    near the floor (walking and standing dominate those; sitting lowers, jumping has feet up).
    Falls back to the whole clip's 75th percentile.  Never below STANDING_OVER_LEG x ``leg``:
    a live session that starts with a person crouching into view, or sitting, would otherwise
    calibrate low and read standing up as a jump (the sofa video: 0.56-0.68 m in the first
    3 s against 0.82 m standing)."""
    both_down = foot_z.max(axis=1) < 0.15
    sel = pelvis_z[both_down] if both_down.sum() >= 10 else pelvis_z
    return max(float(np.percentile(sel, 75)), STANDING_OVER_LEG * leg)


def human_features(pos: np.ndarray, standing_pelvis_z: float | None = None) -> HumanFeatures:
    """Positions (T, 19, 3) -> features.  ``standing_pelvis_z`` overrides the calibration."""
    pos = np.asarray(pos, dtype=np.float64)
    head_v = pos[:, H["nose"]] - pos[:, H["head"]]
    head_yaw = np.unwrap(np.arctan2(head_v[:, 1], head_v[:, 0]))
    pitch = np.arctan2(head_v[:, 2], np.linalg.norm(head_v[:, :2], axis=-1) + 1e-9)
    pitch = np.clip(pitch - np.median(pitch), -np.radians(45), np.radians(45))
    foot = np.stack([np.minimum(pos[:, H["l_ankle"], 2], pos[:, H["l_toe"], 2]),
                     np.minimum(pos[:, H["r_ankle"], 2], pos[:, H["r_toe"], 2])], axis=1)
    pelvis_z = pos[:, H["pelvis"], 2]
    m_h = standing_pelvis_z if standing_pelvis_z is not None else standing_height(pelvis_z, foot, leg_length(pos))
    return HumanFeatures(
        root_xy=pos[:, H["pelvis"], :2].copy(), heading=facing_yaw(pos), head_yaw=head_yaw,
        head_pitch=pitch, pelvis_z=pelvis_z.copy(),
        hand_z=np.stack([pos[:, H["l_wrist"], 2], pos[:, H["r_wrist"], 2]], axis=1),
        shoulder_z=0.5 * (pos[:, H["l_shoulder"], 2] + pos[:, H["r_shoulder"], 2]),
        foot_z=foot, standing_pelvis_z=m_h)
