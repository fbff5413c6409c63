"""Temporal smoothing of generated motion: a small Gaussian over time on every joint's
rotation (sign-aligned quaternions, renormalised) and on the root position, then positions by
FK with the MANN bone lengths.  Removes frame-to-frame jitter of the sampled poses (which shows
as high paw accelerations, large inverse-dynamics residuals and foot skating) while leaving
motion at gait frequencies (1-4 Hz) untouched: sigma = 1 frame at 60 fps attenuates 10 Hz by
~10 % and 30 Hz by ~99 %.
"""
from __future__ import annotations

import numpy as np

from t2f.dogmotion import DogMotion, concat_motions, dog_fk
from t2f.kinematics import global_to_local_rot
from t2f.rotations import matrix_to_quat, quat_to_matrix
from t2f.skeleton import DOG

SIGMA_FRAMES = 1.0


def _kernel(sigma: float) -> np.ndarray:
    r = max(1, int(np.ceil(3 * sigma)))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    return k / k.sum()


def _filter(x: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Along axis 0 with edge padding; x (F, ...)."""
    r = len(k) // 2
    return _filter_span(np.concatenate([np.repeat(x[:1], r, 0), x, np.repeat(x[-1:], r, 0)]), k, x.shape[0])


def _align_signs(q: np.ndarray, prev: np.ndarray | None = None) -> None:
    """Flip quaternions q (F, J, 4) in place so each is in the hemisphere of the one before
    (``prev``: the frame before q[0]), so averaging over time does not cancel."""
    for t in range(q.shape[0]):
        ref = q[t - 1] if t else prev
        if ref is not None:
            q[t, np.sum(q[t] * ref, axis=-1) < 0] *= -1


def smooth_motion(motion: DogMotion, sigma: float = SIGMA_FRAMES) -> DogMotion:
    if motion.n_frames < 3 or sigma <= 0:
        return motion
    k = _kernel(sigma)
    q = matrix_to_quat(motion.rotations)                       # (F, J, 4)
    _align_signs(q)
    q = _filter(q, k)
    rot = quat_to_matrix(q / np.linalg.norm(q, axis=-1, keepdims=True))
    root = _filter(motion.positions[:, DOG.root], k)
    _, pos = dog_fk(global_to_local_rot(rot, DOG.parents), root)
    con = None if motion.contacts is None else motion.contacts.copy()
    return DogMotion(pos, rot, motion.fps, con)


class SmoothStream:
    """smooth_motion over a motion that arrives in pieces, in constant memory: frame i is out
    once frame i + r (the kernel's radius) is in, and equals what smooth_motion gives on the
    whole clip (the same sign alignment, carried, and the same edge padding at both ends)."""

    def __init__(self, sigma: float = SIGMA_FRAMES):
        self.k = _kernel(sigma) if sigma > 0 else None
        self.r = len(self.k) // 2 if self.k is not None else 0
        self.n_in = 0                       # frames pushed
        self.n_out = 0                      # frames given out
        # frames [n_out - r, n_in) (fewer at the clip start): aligned quaternions, roots, inputs
        self._q = np.zeros((0, DOG.n_joints, 4))
        self._root = np.zeros((0, 3))
        self._held: list[DogMotion] = []    # the input frames not out yet (for their contacts)
        self._first_q = self._first_root = None

    def push(self, m: DogMotion) -> DogMotion | None:
        if self.k is None:
            return m
        q = matrix_to_quat(m.rotations)
        _align_signs(q, self._q[-1] if len(self._q) else None)
        if self._first_q is None:
            self._first_q, self._first_root = q[0].copy(), m.positions[0, DOG.root].copy()
        self._q = np.concatenate([self._q, q])
        self._root = np.concatenate([self._root, m.positions[:, DOG.root]])
        self._held.append(m)
        self.n_in += m.n_frames
        return self._emit(self.n_in - self.r, final=False)

    def flush(self) -> DogMotion | None:
        if self.k is None:
            return None
        if self.n_in < 3:                   # as smooth_motion: too short to smooth
            out, self._held, self.n_out = concat_motions(self._held), [], self.n_in
            return out
        return self._emit(self.n_in, final=True)

    def _emit(self, stop: int, final: bool) -> DogMotion | None:
        """Frames [n_out, stop) smoothed; needs frames up to stop + r - 1 (replicated past the
        clip's end when ``final``)."""
        if stop <= self.n_out or self.n_in < 3 and not final:
            return None
        r, a = self.r, self.n_out
        base = self.n_in - len(self._q)                     # clip frame of self._q[0]
        lo, hi = a - r, stop + r                            # the padded span

        def span(x, first):
            left = np.repeat(first[None], max(0, base - lo), 0) if lo < base else np.zeros((0,) + x.shape[1:])
            mid = x[max(lo, base) - base:min(hi, self.n_in) - base]
            right = np.repeat(x[-1:], max(0, hi - self.n_in), 0)
            return np.concatenate([left, mid, right])

        q = _filter_span(span(self._q, self._first_q), self.k, stop - a)
        root = _filter_span(span(self._root, self._first_root), self.k, stop - a)
        rot = quat_to_matrix(q / np.linalg.norm(q, axis=-1, keepdims=True))
        _, pos = dog_fk(global_to_local_rot(rot, DOG.parents), root)
        src = concat_motions(self._held)
        con = None if src.contacts is None else src.contacts[:stop - a].copy()
        rest = src.slice(stop - a, src.n_frames)
        self._held = [rest] if rest.n_frames else []
        self.n_out = stop
        keep = self.n_in - (stop - r)                       # frames stop - r .. n_in stay
        self._q, self._root = self._q[-keep:].copy(), self._root[-keep:].copy()
        return DogMotion(pos, rot, src.fps, con)


def _filter_span(pad: np.ndarray, k: np.ndarray, n: int) -> np.ndarray:
    """The kernel's weighted sum over a span already padded by its radius on each side: n frames."""
    out = np.zeros((n,) + pad.shape[1:])
    for i, w in enumerate(k):
        out += w * pad[i:i + n]
    return out
