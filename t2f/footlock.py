"""Contact clean-up: pin a paw while the model says it is planted, by CCD IK on its leg.

The stage-2 network predicts paw contacts next to the pose; where a paw is predicted in
contact (probability > CONTACT_P) and is near the floor, its End Site is held at the point where
the contact began (never below its stance height, t2f.ground.PAW_STANCE_M; a paw that is not
planted but has gone through the floor is brought up to it too), and the three leg
joints above it are turned (cyclic coordinate descent, rigid rotations about each joint, so bone
lengths stay exact) to reach it.  When the contact ends
the correction fades out over RELEASE_FRAMES, so nothing pops, and the paw makes that catch-up
through the air (SWING_LIFT_M): held back while the body moved on, it would otherwise skim the
floor at a speed no planted paw has.  A free paw moving fast is kept at least as high as nine
in ten MANN paws at that speed (SWING_CLEARANCE_M): a swing that skims the floor is a skate
the metric and the eye both see.  Animators expect planted feet
that do not skate; the raw model output stays available (``--no-footlock``) and every report
states which one it measured.
"""
from __future__ import annotations

import numpy as np

from t2f.dogmotion import DogMotion
from t2f.ground import PAW_STANCE_M, SINK_M
from t2f.skeleton import DOG

CONTACT_P = 0.5            # a pin starts where the predicted contact exceeds this ...
RELEASE_P = 0.3            # ... and ends where it falls below this (hysteresis)
MAX_HEIGHT_M = 0.04        # a paw higher than this is never pinned: a lifting paw releases
MAX_PULL_M = 0.20          # a pin further than this from the paw is released (the body moved on)
RELEASE_FRAMES = 6
#: a released paw catches up with the body over RELEASE_FRAMES; where that is fast, it goes
#: through the air as a stepping paw does, up to this far above its stance height at mid-fade:
#: the median height of MANN paws moving over the floor at 1-2 m/s (their 25th percentile is
#: 2 cm, at 0.5-1 m/s the median is 2.6 cm)
SWING_LIFT_M = 0.041
#: ... the full lift for a catch-up at 1 m/s over the fade (0.1 m), less for a slower one
SWING_LIFT_FULL_M = 1.0 * RELEASE_FRAMES / 60.0
#: a free paw (not pinned, not fading) is kept at least this far above its stance height at
#: this horizontal speed: the 10th percentile of the height of MANN paws above their stance
#: height in speed bins (all 46 clips, 60 fps; tests/test_footlock.py derives it again); a
#: slower paw is left alone
SWING_CLEARANCE_M = np.array([[0.25, 0.375, 0.625, 0.875, 1.25, 1.75, 2.5, 3.5, 5.0],
                              [0.0, 0.0003, 0.0034, 0.0062, 0.0087, 0.0122, 0.0156, 0.0223, 0.0328]])
CCD_ITERS = 8           # a paw 3 cm short of its target is within 1 mm of it after ~8


def _chain(end: int) -> list[int]:
    """The 3 joints above a paw End Site, top first (e.g. LeftArm, LeftForeArm, LeftHand)."""
    c, j = [], int(DOG.parents[end])
    for _ in range(3):
        c.append(j)
        j = int(DOG.parents[j])
    return c[::-1]


CHAINS = [_chain(p) for p in DOG.paws]


def _rotations_between(a: np.ndarray, b: np.ndarray, max_angle: float = 0.5) -> np.ndarray:
    """(N, 3, 3) smallest rotations taking directions a (N, 3) to b (N, 3), each capped at
    max_angle radians; identity where a direction is degenerate or already aligned."""
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    ok = (na >= 1e-6) & (nb >= 1e-6)
    a = a / np.where(ok, na, 1.0)[:, None]
    b = b / np.where(ok, nb, 1.0)[:, None]
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    ang = np.arctan2(s, np.einsum("ni,ni->n", a, b))
    ok &= (s >= 1e-9) & (ang >= 1e-6)
    axis = axis / np.where(ok, s, 1.0)[:, None]
    ang = np.where(ok, np.minimum(ang, max_angle), 0.0)
    k = np.zeros((len(a), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = axis[:, 2], -axis[:, 1], axis[:, 0]
    return np.eye(3) + np.sin(ang)[:, None, None] * k + (1 - np.cos(ang))[:, None, None] * (k @ k)


def reach(pos: np.ndarray, rot: np.ndarray, chain: list[int], end: int, target: np.ndarray) -> None:
    """CCD IK in place on N frames at once: pos (N, J, 3), rot (N, J, 3, 3) global, target
    (N, 3).  A frame stops once its paw is within 1 mm of the target."""
    below = {j: chain[i + 1:] + [end] for i, j in enumerate(chain)}
    todo = np.ones(len(pos), dtype=bool)
    for _ in range(CCD_ITERS):
        idx = np.flatnonzero(todo)
        if not len(idx):
            break
        p, r, tg = pos[idx], rot[idx], target[idx]
        for j in reversed(chain):
            q = _rotations_between(p[:, end] - p[:, j], tg - p[:, j])
            for k in [j] + below[j]:
                r[:, k] = q @ r[:, k]
                if k != j:
                    p[:, k] = p[:, j] + np.einsum("nij,nj->ni", q, p[:, k] - p[:, j])
        pos[idx], rot[idx] = p, r
        todo[idx] = np.linalg.norm(p[:, end] - tg, axis=-1) >= 1e-3


class FootLocker:
    """Stateful, frame by frame, so the live stream and offline clips share it.  ``plan``
    decides per frame where each paw must go (cheap, sequential); the IK runs batched."""

    def __init__(self, fps: float = 60.0):
        self.fps = fps
        self.anchor: list[np.ndarray | None] = [None] * 4
        self.fade = [0] * 4
        self.last_offset = [np.zeros(3) for _ in range(4)]
        self.last_xy: list[np.ndarray | None] = [None] * 4     # the paw's input position, frame before

    def plan(self, paws: np.ndarray, contact: np.ndarray) -> list[np.ndarray | None]:
        """Paw End Site positions (4, 3) and predicted contacts (4,) of one frame -> per paw
        the position to pull it to, or None to leave it."""
        out: list[np.ndarray | None] = [None] * 4
        for k in range(4):
            p = paws[k]
            prev, self.last_xy[k] = self.last_xy[k], p[:2].copy()
            held = self.anchor[k] is not None
            planted = contact[k] > (RELEASE_P if held else CONTACT_P) and p[2] < MAX_HEIGHT_M
            planted = planted and (held or self.fade[k] == 0)     # a fading paw is not re-pinned
            if planted and self.anchor[k] is None:
                self.anchor[k] = np.array([p[0], p[1], max(p[2], PAW_STANCE_M[k])])
            if not planted and self.anchor[k] is not None:
                self.anchor[k], self.fade[k] = None, RELEASE_FRAMES
            if self.anchor[k] is not None:
                target = self.anchor[k].copy()
                target[2] = max(min(p[2], target[2]), PAW_STANCE_M[k])
                if np.linalg.norm(target - p) > MAX_PULL_M:
                    # the body moved on: fade out from the last correction, starting now
                    self.anchor[k], self.fade[k] = None, RELEASE_FRAMES
                else:
                    self.last_offset[k] = target - p
                    out[k] = target
            if self.anchor[k] is None and self.fade[k] > 0:
                w = self.fade[k] / (RELEASE_FRAMES + 1)
                self.fade[k] -= 1
                out[k] = p + w * self.last_offset[k]
                # the paw catches up with the body: in the air, as a stepping paw, not along the floor
                catch_up = float(np.linalg.norm(self.last_offset[k][:2]))
                lift = SWING_LIFT_M * min(1.0, catch_up / SWING_LIFT_FULL_M) * np.sin(np.pi * w)
                out[k][2] = max(out[k][2], PAW_STANCE_M[k] + lift)
            floor = PAW_STANCE_M[k] - SINK_M
            if out[k] is None and prev is not None:     # a free paw: a swing clears the floor
                speed = float(np.linalg.norm(p[:2] - prev)) * self.fps
                clear = PAW_STANCE_M[k] + float(np.interp(speed, *SWING_CLEARANCE_M, left=0.0))
                if speed > SWING_CLEARANCE_M[0, 0] and p[2] < clear:
                    out[k] = np.array([p[0], p[1], clear])
            if out[k] is None and p[2] < floor:         # never left in the floor: the leg folds
                out[k] = np.array([p[0], p[1], PAW_STANCE_M[k]])
            elif out[k] is not None and out[k][2] < floor:
                out[k][2] = PAW_STANCE_M[k]
        return out

    def frame(self, pos: np.ndarray, rot: np.ndarray, contact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pos, rot = pos[None].copy(), rot[None].copy()
        for k, tgt in enumerate(self.plan(pos[0, DOG.paws], contact)):
            if tgt is not None:
                reach(pos, rot, CHAINS[k], DOG.paws[k], tgt[None])
        return pos[0], rot[0]


def lock_feet(motion: DogMotion, locker: FootLocker | None = None) -> DogMotion:
    """The whole motion with planted paws pinned (needs predicted contacts).  Each leg is
    solved for all its pinned frames at once (the legs do not share joints).  ``locker``: the
    state carried from the frames before (a motion given in pieces, t2f.transfer.post)."""
    if motion.contacts is None:
        return motion
    fl = locker or FootLocker(motion.fps)
    pos, rot = motion.positions.copy(), motion.rotations.copy()
    plans = [fl.plan(motion.positions[i, DOG.paws], motion.contacts[i]) for i in range(motion.n_frames)]
    for k, (end, chain) in enumerate(zip(DOG.paws, CHAINS)):
        idx = np.array([i for i, pl in enumerate(plans) if pl[k] is not None], dtype=int)
        if not len(idx):
            continue
        p, r = pos[idx], rot[idx]
        reach(p, r, chain, end, np.stack([plans[i][k] for i in idx]))
        pos[idx], rot[idx] = p, r
    return DogMotion(pos, rot, motion.fps, motion.contacts.copy())
