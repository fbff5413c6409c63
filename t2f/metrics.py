"""Motion metrics with one definition each, used by every command and report."""
from __future__ import annotations

import numpy as np

from t2f.dogmotion import DogMotion, root_heading
from t2f.rotations import wrap_angle
from t2f.skeleton import DOG


#: a paw End Site counts as in contact below this height (MANN paws rest at 0.5-2.5 cm; the
#: 5th-25th percentiles of paw heights over the whole dataset are 0-2.3 cm)
SLIDING_CONTACT_M = 0.025


def foot_sliding(motion: DogMotion) -> float:
    """Foot sliding (m/s): the mean horizontal speed of the paws (End Sites) over the frames
    where the paw is in contact, contact meaning paw height below SLIDING_CONTACT_M in both
    frames of the difference.  Height only, no speed criterion, so sliding cannot hide behind
    the definition.  The same function scores ground truth, our output and baselines."""
    meter = SlidingMeter(motion.fps)
    meter.push(motion.positions[:, list(DOG.paws)])
    return meter.value


class SlidingMeter:
    """foot_sliding over paws that arrive in pieces (a stream): the sums, and the last frame."""

    def __init__(self, fps: float = 60.0):
        self.fps = fps
        self.total_m_s = 0.0
        self.count = 0
        self._last: np.ndarray | None = None

    def push(self, paws: np.ndarray) -> None:
        """paws (F, 4, 3): the paw End Sites' positions, the frames after those pushed before."""
        if not len(paws):
            return
        seq = paws if self._last is None else np.concatenate([self._last[None], paws])
        self._last = paws[-1].copy()
        if seq.shape[0] < 2:
            return
        v = np.linalg.norm(np.diff(seq[..., :2], axis=0), axis=-1) * self.fps
        c = np.minimum(seq[1:, :, 2], seq[:-1, :, 2]) < SLIDING_CONTACT_M
        self.total_m_s += float(v[c].sum())
        self.count += int(c.sum())

    @property
    def value(self) -> float:
        return self.total_m_s / self.count if self.count else 0.0


def heading_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.abs(wrap_angle(np.asarray(a) - np.asarray(b))))


def window_target_errors(motion: DogMotion, target_xy: np.ndarray, target_heading: np.ndarray,
                         frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Root xy distance (m) and heading error (deg) at the given frames (each window's last)."""
    root = motion.positions[frames, DOG.root, :2]
    d = np.linalg.norm(root - target_xy, axis=-1)
    h = heading_error_deg(root_heading(motion.rotations[frames, DOG.root]), target_heading)
    return d, h


def is_finite(motion: DogMotion) -> bool:
    return bool(np.isfinite(motion.positions).all() and np.isfinite(motion.rotations).all())
