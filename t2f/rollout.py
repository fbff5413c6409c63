"""Autoregressive rollout: window after window, context = the last 2 frames, blended overlap.

A *driver* supplies each window's request (targets, head orientation, inpainting) from
whatever signal is being followed: a ground-truth dog clip (reconstruction), a human
performance (retargeting) or a live stream.  The rollout owns the motion so far.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Protocol

import numpy as np

from t2f.convention import FPS
from t2f.dogmotion import DogMotion, concat_motions, dog_fk
from t2f.features import CONTEXT, WINDOW
from t2f.generator import Generator, WindowRequest
from t2f.kinematics import global_to_local_rot
from t2f.rotations import matrix_to_quat, quat_slerp, quat_to_matrix
from t2f.skeleton import DOG

POSES_FILE = Path(__file__).resolve().parent / "splits" / "default_poses.npz"

#: blend weights of the *new* window on the 2 overlapping context frames
BLEND_NEW = np.array([1.0 / 3.0, 2.0 / 3.0])


class Driver(Protocol):
    def request(self, k: int, start_frame: int, context: DogMotion) -> WindowRequest | None:
        """Window k covers output frames [start_frame, start_frame + 32); return None to stop."""


def default_pose(kind: str = "stand") -> DogMotion:
    """A 2-frame start pose taken from the MANN data (see t2f.cli.data `poses`)."""
    if kind not in ("stand", "sit"):
        raise ValueError(f"pose must be one of stand, sit; got {kind!r}")
    with np.load(POSES_FILE) as z:
        return DogMotion(z[f"{kind}_pos"].astype(np.float64), z[f"{kind}_rot"].astype(np.float64), FPS,
                         z[f"{kind}_contacts"].astype(np.float64))


def blend_frames(old: DogMotion, new: DogMotion, w: np.ndarray = BLEND_NEW) -> DogMotion:
    """Blend overlapping frames: slerp of every joint's rotation and lerp of the root position
    (``w``: the new frames' weights, one a frame; default BLEND_NEW for the 2 context frames),
    then positions by FK with the MANN bone lengths, so the result stays a valid skeleton pose."""
    w = np.asarray(w, dtype=np.float64)
    root = (1 - w[:, None]) * old.positions[:, DOG.root] + w[:, None] * new.positions[:, DOG.root]
    q = quat_slerp(matrix_to_quat(old.rotations), matrix_to_quat(new.rotations),
                   np.broadcast_to(w[:, None], old.rotations.shape[:2]))
    rot = quat_to_matrix(q)
    pos = dog_fk(global_to_local_rot(rot, DOG.parents), root)[1]
    con = None
    if old.contacts is not None and new.contacts is not None:
        con = (1 - w[:, None]) * old.contacts + w[:, None] * new.contacts
    return DogMotion(pos, rot, FPS, con)


class Rollout:
    """Holds the motion so far and extends it one window at a time.  A stream that has taken
    the frames it needs (``frames``) lets them go (``forget``), so an hour costs no more memory
    than a minute.  ``crossfade`` (a receding horizon's, t2f.transfer.stream.ReplanConfig): the
    first new frames of a window after one that kept only part of itself blend from that
    window's plan for them to the new one (weights 1/(n+1) .. n/(n+1))."""

    def __init__(self, gen: Generator, start: DogMotion, seed: int = 0, crossfade: int = 0):
        if start.n_frames < CONTEXT:
            raise ValueError(f"start pose needs {CONTEXT} frames")
        self.gen, self.seed = gen, seed
        s = start.slice(start.n_frames - CONTEXT, start.n_frames)
        # the motion as pieces (one per window), each its own copy: the blend of the overlap
        # rewrites the last CONTEXT frames in place
        self.pos = [s.positions.copy()]
        self.rot = [s.rotations.copy()]
        self.con = [s.contacts.copy() if s.contacts is not None else np.ones((CONTEXT, 4))]
        self.k = 0
        self._n = CONTEXT
        self._base = 0                    # frames forgotten (before self.pos[0])
        if isinstance(crossfade, bool) or int(crossfade) != crossfade or not 0 <= crossfade <= WINDOW - CONTEXT:
            raise ValueError(f"crossfade must be an integer in 0..{WINDOW - CONTEXT} frames; got {crossfade!r}")
        self.crossfade = int(crossfade)
        self._plan: tuple[DogMotion, int] | None = None      # the last window and its keep

    @property
    def n_frames(self) -> int:
        return self._n

    def context(self) -> DogMotion:
        return self.frames(self._n - CONTEXT, self._n)

    def frames(self, a: int, b: int) -> DogMotion:
        """Frames [a, b) of the motion so far (not forgotten ones)."""
        if not self._base <= a <= b <= self._n:
            raise IndexError(f"frames {a}..{b} are not held (held: {self._base}..{self._n})")
        out, f = [], self._base
        for p, r, c in zip(self.pos, self.rot, self.con):
            lo, hi = max(a - f, 0), min(b - f, p.shape[0])
            if lo < hi:
                out.append((p[lo:hi], r[lo:hi], c[lo:hi]))
            f += p.shape[0]
        if len(out) == 1:
            p, r, c = (x.copy() for x in out[0])
        else:
            p, r, c = (np.concatenate([o[i] for o in out]) for i in range(3))
        return DogMotion(p, r, FPS, c)

    def forget(self, before: int) -> None:
        """Let go of the pieces wholly before frame ``before`` (the last two always stay: they
        hold the context)."""
        while len(self.pos) > 2 and self._base + self.pos[0].shape[0] <= before:
            self._base += self.pos[0].shape[0]
            del self.pos[0], self.rot[0], self.con[0]

    def step(self, req: WindowRequest, keep: int = WINDOW - CONTEXT) -> DogMotion:
        """Generate the next window; returns its new frames (after blending the overlap): all 30,
        or the first ``keep`` (a receding horizon: the rest is planned again by the next window,
        see t2f.transfer.stream.ReplanConfig)."""
        if not 1 <= keep <= WINDOW - CONTEXT:
            raise ValueError(f"keep must be in 1..{WINDOW - CONTEXT} frames; got {keep}")
        out = self.gen.window(req, seed=self.seed + self.k)
        self.k += 1
        prev, self._plan = self._plan, (out, keep)
        ctx = self.context()
        b = blend_frames(ctx, out.slice(0, CONTEXT))
        # replace the last 2 frames by the blend, then append the new ones
        self._replace_tail(b)
        new = out.slice(CONTEXT, CONTEXT + keep)
        if self.crossfade and prev is not None and prev[1] < WINDOW - CONTEXT:
            old_plan, pk = prev                  # its frame j + pk is this window's frame j
            n = min(self.crossfade, keep, WINDOW - CONTEXT - pk)
            faded = blend_frames(old_plan.slice(CONTEXT + pk, CONTEXT + pk + n), new.slice(0, n),
                                 np.arange(1, n + 1) / (n + 1))
            rest = new.slice(n, keep)
            new = concat_motions([faded, rest])
        self.pos.append(new.positions.copy())
        self.rot.append(new.rotations.copy())
        self.con.append(new.contacts.copy())
        self._n += keep
        return new

    def _replace_tail(self, b: DogMotion) -> None:
        """The last CONTEXT frames := b, in place (they may span pieces)."""
        todo = CONTEXT
        for i in range(len(self.pos) - 1, -1, -1):
            k = min(todo, self.pos[i].shape[0])
            self.pos[i][-k:] = b.positions[todo - k:todo]
            self.rot[i][-k:] = b.rotations[todo - k:todo]
            self.con[i][-k:] = b.contacts[todo - k:todo]
            todo -= k
            if not todo:
                break

    def motion(self) -> DogMotion:
        if self._base:
            raise RuntimeError(f"the first {self._base} frames were let go (Rollout.forget)")
        return self.frames(0, self._n)


def run(gen: Generator, driver: Driver, start: DogMotion, seed: int = 0,
        on_window: Callable[[int, DogMotion], None] | None = None, max_windows: int = 10 ** 6) -> DogMotion:
    """Roll out until the driver returns None.  Output frame 0 = the start pose's last 2
    frames' first; window k's new frames are output frames [2 + 30k, 32 + 30k)."""
    ro = Rollout(gen, start, seed)
    for k in range(max_windows):
        req = driver.request(k, ro.n_frames - CONTEXT, ro.context())
        if req is None:
            break
        new = ro.step(req)
        if on_window is not None:
            on_window(k, new)
    return ro.motion()

