"""Joint mapping: dog motion -> the 12 servo angles of a 3-DOF-per-leg quadruped rig.

Servo order (``SERVO_NAMES``): for each leg in ``t2f.skeleton.PAW_NAMES`` (front_left,
front_right, hind_left, hind_right) the three joints ``hip_abduction``, ``hip_flexion``,
``knee``.  Angles are radians, **relative to the neutral standing pose** (0 = the dog standing
still), so a rig whose servos sit at their ``neutral`` pulse stands like the dog.

Geometry (``t2f-rig convention --plot FILE`` draws it), from world joint positions only, so it
works for any ``DogMotion`` (mocap, generated, retargeted) and is independent of the skeleton's
local axes:

* body frame: forward ``f`` = from the mid-point of the hind hips to the mid-point of the front
  limb roots; left ``l`` = left-minus-right limb roots, made orthogonal to ``f``; up
  ``u = f x l`` (right-handed, Z up when the dog is level).
* per leg: hip ``H`` = the limb root fixed to the trunk (shoulder blade top for the front legs,
  hip joint for the hind legs), knee ``K`` = elbow (front) / stifle (hind), paw ``P`` = the
  paw End Site.  The rig's leg is the two-link chain H-K-P.
* hip abduction = lateral angle of the leg plane: the angle of ``P - H`` in the body's
  (outward, down) plane, measured from down; positive = paw swung **outward** (away from the
  midline) on both sides.
* hip flexion = angle of the upper leg ``K - H`` in the leg plane (spanned by ``f`` and the
  abducted down axis), measured from down; positive = swung **forward**.
* knee = angle of the lower leg ``P - K`` in the same plane minus the hip flexion: the signed
  angle between upper and lower leg, 0 = straight; positive = lower leg rotated forward.

The input is a small interface, ``AngleSource``: anything with ``servo_angles() -> (F, 12)``.
``DogMotionAngles`` derives them from a ``DogMotion``; ``ArrayAngles`` wraps a plain array
(e.g. retargeted MuJoCo joint angles from ``sim/`` later).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from t2f.convention import FPS
from t2f.dogmotion import DogMotion
from t2f.skeleton import DOG, PAW_NAMES

JOINT_NAMES = ("hip_abduction", "hip_flexion", "knee")
SERVO_NAMES = tuple(f"{leg}.{j}" for leg in PAW_NAMES for j in JOINT_NAMES)
N_SERVOS = len(SERVO_NAMES)            # 12
LEG_IS_LEFT = (True, False, True, False)   # PAW_NAMES order
LEG_IS_FRONT = (True, True, False, False)


def _leg_chains() -> np.ndarray:
    """(4, 3) node indices (hip, knee, paw) per leg, derived from the skeleton's structure:
    the hip is the first node of the limb below the trunk branch point, the knee is the
    paw's grandparent."""
    parents = DOG.parents
    n_children = np.bincount(parents[parents >= 0], minlength=DOG.n_joints)
    chains = []
    for paw in DOG.paws:
        knee = parents[parents[paw]]
        hip = knee
        while n_children[parents[hip]] == 1:
            hip = parents[hip]
        chains.append((hip, knee, paw))
    return np.array(chains)


LEG_CHAINS = _leg_chains()             # (4, 3): (hip, knee, paw)

#: Neutral standing pose, geometric angles in degrees (SERVO_NAMES order).  Produced by
#: ``t2f-rig neutral /work/shared/data/mann/D1_001_KAN01_001.bvh`` (median over the frames
#: where the dog stands still); tests/test_drivers_bus.py re-derives it from that clip.
NEUTRAL_DEG = np.array([
    -0.4, -20.7, 29.9,     # front_left
    2.0, -22.6, 36.3,      # front_right
    1.5, 31.8, -59.0,      # hind_left
    -2.9, 32.5, -62.4,     # hind_right
])


def body_frame(positions: np.ndarray) -> np.ndarray:
    """(..., J, 3) world positions -> (..., 3, 3) body axes as rows: forward, left, up."""
    hips = positions[..., LEG_CHAINS[:, 0], :]                    # (..., 4, 3)
    fwd = hips[..., :2, :].mean(-2) - hips[..., 2:, :].mean(-2)
    left = (hips[..., 0, :] - hips[..., 1, :]) + (hips[..., 2, :] - hips[..., 3, :])
    fwd = fwd / np.linalg.norm(fwd, axis=-1, keepdims=True)
    left = left - (left * fwd).sum(-1, keepdims=True) * fwd
    left = left / np.linalg.norm(left, axis=-1, keepdims=True)
    up = np.cross(fwd, left)
    return np.stack([fwd, left, up], axis=-2)


def geometric_angles(positions: np.ndarray) -> np.ndarray:
    """(F, J, 3) world positions (metres) -> (F, 12) absolute geometric angles (radians),
    SERVO_NAMES order, as defined in the module docstring (not yet relative to neutral)."""
    positions = np.asarray(positions, dtype=np.float64)
    axes = body_frame(positions)                                   # (F, 3, 3)
    f, l, u = axes[:, 0], axes[:, 1], axes[:, 2]                   # (F, 3) each
    out = np.empty(positions.shape[:1] + (4, 3))
    for leg, (h, k, p) in enumerate(LEG_CHAINS):
        out_dir = l if LEG_IS_LEFT[leg] else -l                    # outward, (F, 3)
        hp = positions[:, p] - positions[:, h]
        hk = positions[:, k] - positions[:, h]
        kp = positions[:, p] - positions[:, k]
        abd = np.arctan2(_dot(hp, out_dir), -_dot(hp, u))
        down = np.cos(abd)[:, None] * -u + np.sin(abd)[:, None] * out_dir   # leg-plane down
        flex = np.arctan2(_dot(hk, f), _dot(hk, down))
        lower = np.arctan2(_dot(kp, f), _dot(kp, down))
        out[:, leg] = np.stack([abd, flex, _wrap(lower - flex)], axis=-1)
    return out.reshape(-1, N_SERVOS)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a * b).sum(-1)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class AngleSource(Protocol):
    """Input of the rig: servo angles (F, 12) radians relative to neutral, 60 fps."""
    fps: float

    def servo_angles(self) -> np.ndarray: ...


@dataclass
class DogMotionAngles:
    """Servo angles derived geometrically from a DogMotion's world positions."""
    motion: DogMotion
    neutral_deg: np.ndarray | None = None   # (12,) geometric standing pose; default NEUTRAL_DEG

    def __post_init__(self) -> None:
        if self.neutral_deg is None:
            self.neutral_deg = NEUTRAL_DEG
        self.neutral_deg = np.asarray(self.neutral_deg, dtype=np.float64)
        if self.neutral_deg.shape != (N_SERVOS,):
            raise ValueError(f"neutral_deg must have shape ({N_SERVOS},); got {self.neutral_deg.shape}")

    @property
    def fps(self) -> float:
        return self.motion.fps

    def servo_angles(self) -> np.ndarray:
        return positions_to_servo_angles(self.motion.positions, self.neutral_deg)


@dataclass
class ArrayAngles:
    """A plain (F, 12) array of servo angles in radians relative to neutral."""
    angles: np.ndarray
    fps: float = FPS

    def __post_init__(self) -> None:
        self.angles = np.asarray(self.angles, dtype=np.float64)
        if self.angles.ndim != 2 or self.angles.shape[1] != N_SERVOS:
            raise ValueError(f"angles must have shape (F, {N_SERVOS}); got {self.angles.shape}")

    def servo_angles(self) -> np.ndarray:
        return self.angles


def positions_to_servo_angles(positions: np.ndarray, neutral_deg: np.ndarray | None = None
                              ) -> np.ndarray:
    """(F, J, 3) or (J, 3) world positions -> (F, 12) or (12,) radians relative to neutral."""
    positions = np.asarray(positions, dtype=np.float64)
    single = positions.ndim == 2
    neutral = np.radians(NEUTRAL_DEG if neutral_deg is None else neutral_deg)
    a = _wrap(geometric_angles(positions[None] if single else positions) - neutral)
    return a[0] if single else a


def neutral_from_motion(motion: DogMotion, speed_mps: float = 0.05) -> np.ndarray:
    """(12,) degrees: median geometric angles over the frames where the dog stands still
    (root horizontal speed over 0.5 s below ``speed_mps``)."""
    root = motion.positions[:, DOG.root, :2]
    w = max(1, int(round(0.5 * motion.fps)))
    if motion.n_frames <= w:
        raise ValueError(f"need more than {w} frames to find standing frames")
    speed = np.linalg.norm(root[w:] - root[:-w], axis=1) / (w / motion.fps)   # (F - w,)
    still = np.where(speed < speed_mps)[0]
    if still.size == 0:
        raise ValueError(f"the dog never stands still (root speed < {speed_mps} m/s)")
    ang = geometric_angles(motion.positions[still])
    return np.degrees(np.median(ang, axis=0))
