"""The baseline a user could pick instead: root from the human, pose from motion matching.

The Walk-the-Dog protocol of the paper's comparison: the dog's root xy and heading are copied
from the human (gamma = 1: the pelvis path on the floor and the body facing from hips and
shoulders, frame by frame, exactly), and every other degree of freedom (root height and tilt,
all joint rotations) comes from a standard game-industry motion matcher over the dog
training clips:

* feature vector per database frame, in that frame's root frame (on the floor, x = heading):
  future root positions (xy) and facing directions (cos, sin) at +10/+20/+30 frames, current
  paw positions (4 x 3) and velocities (4 x 3, m/s), root velocity (xy, m/s);
* each feature group is centred and divided by the group's mean standard deviation (so the
  groups weigh alike whatever their units; weights in ``MatcherConfig``);
* the query takes the future trajectory and root velocity from the human and the paw features
  from the pose being played; a search runs every ``search_every`` frames (and whenever the
  played clip runs out), and switches when the best candidate beats continuing by
  ``margin``; a switch cross-fades the old and new clips over ``blend_frames`` frames
  (slerp of rotations, lerp of root height and contacts).
The pose is placed on the human root and positions come from forward kinematics with the
MANN bone lengths.  The database is brute-force searched (numpy), with left/right mirrored
copies of the clips by default.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from t2f.convention import FPS
from t2f.dogmotion import DogMotion, dog_fk
from t2f.features import mirror
from t2f.human import HumanMotion
from t2f.kinematics import global_to_local_rot
from t2f.rotations import matrix_to_6d, matrix_to_quat, quat_slerp, quat_to_matrix, sixd_to_matrix, yaw_matrix
from t2f.skeleton import DOG
from t2f.transfer.features import human_features

FUTURE = (10, 20, 30)
#: frames where every paw stays this high (metres) for ELEVATED_FRAMES or more are not on the
#: floor (MANN has ~65 s of a dog standing on a raised surface, D1_ex03_KAN02_006; no jump is
#: airborne for a second): they are never matched, since our dog walks on the floor
ELEVATED_M, ELEVATED_FRAMES = 0.2, int(FPS)    # 1 s
GROUPS = {"traj_pos": 6, "traj_dir": 6, "paw_pos": 12, "paw_vel": 12, "root_vel": 2}


@dataclass
class MatcherConfig:
    search_every: int = 10
    blend_frames: int = 8
    margin: float = 0.0
    mirror: bool = True
    weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)   # in GROUPS order

    def __post_init__(self):
        if self.search_every < 1 or self.blend_frames < 1:
            raise ValueError(f"search_every and blend_frames must be >= 1; got {self.search_every}, {self.blend_frames}")
        if len(self.weights) != len(GROUPS):
            raise ValueError(f"weights needs {len(GROUPS)} values ({', '.join(GROUPS)}); got {len(self.weights)}")


def _rot2(yaw: np.ndarray) -> np.ndarray:
    """(...,) -> (..., 2, 2) planar rotation."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def trajectory_features(xy: np.ndarray, heading: np.ndarray, fps: float) -> np.ndarray:
    """Root path (F, 2) metres + heading (F,) radians -> (F, 14): future positions and facing
    at FUTURE frames (clamped at the end) and the root velocity, in each frame's root frame."""
    f = xy.shape[0]
    rt = _rot2(-heading)                                                   # (F, 2, 2)
    out = []
    idx = np.arange(f)
    for k in FUTURE:
        j = np.minimum(idx + k, f - 1)
        out.append(np.einsum("fij,fj->fi", rt, xy[j] - xy))
    for k in FUTURE:
        j = np.minimum(idx + k, f - 1)
        d = heading[j] - heading
        out.append(np.stack([np.cos(d), np.sin(d)], -1))
    v = np.diff(xy, axis=0, prepend=xy[:1]) * fps
    if f > 1:
        v[0] = v[1]
    out.append(np.einsum("fij,fj->fi", rt, v))
    return np.concatenate(out, -1)


def pose_features(paws: np.ndarray, paws_prev: np.ndarray, root_xy: np.ndarray, heading: np.ndarray,
                  fps: float) -> np.ndarray:
    """Paw positions (F, 4, 3) (and at the previous frame) -> (F, 24) positions and velocities
    in the root frame (root on the floor, x = heading)."""
    r = yaw_matrix(-heading)                                               # (F, 3, 3)
    o = np.concatenate([root_xy, np.zeros_like(root_xy[:, :1])], -1)[:, None]
    p = np.einsum("fij,fkj->fki", r, paws - o)
    v = np.einsum("fij,fkj->fki", r, (paws - paws_prev) * fps)
    return np.concatenate([p.reshape(-1, 12), v.reshape(-1, 12)], -1)


class MotionDatabase:
    """Frames of the dog clips with their matching features and heading-free poses."""

    def __init__(self, clips: list[DogMotion], cfg: MatcherConfig | None = None):
        self.cfg = cfg or MatcherConfig()
        if not clips:
            raise ValueError("motion matching needs at least one dog clip")
        if self.cfg.mirror:
            clips = list(clips) + [mirror_motion(c) for c in clips]
        feats, rot6, z, con, valid, clip_end = [], [], [], [], [], []
        start = 0
        self.has_contacts = all(c.contacts is not None for c in clips)
        for c in clips:
            f = c.n_frames
            h = c.heading()
            root = c.positions[:, DOG.root]
            paws = c.positions[:, list(DOG.paws)]
            prev = np.concatenate([paws[:1], paws[:-1]])
            if f > 1:
                prev[0] = 2 * paws[0] - paws[1]
            tf = trajectory_features(root[:, :2], h, c.fps)                  # (F, 14)
            feats.append(np.concatenate([tf[:, :12], pose_features(paws, prev, root[:, :2], h, c.fps),
                                         tf[:, 12:]], -1))
            local = yaw_matrix(-h)[:, None] @ c.rotations                     # (F, J, 3, 3)
            rot6.append(matrix_to_6d(local).astype(np.float32))
            z.append(root[:, 2])
            con.append(c.contacts if self.has_contacts else np.zeros((f, 4)))
            v = np.zeros(f, dtype=bool)
            v[1:max(1, f - FUTURE[-1])] = True
            v &= ~elevated(paws[..., 2].min(-1))
            valid.append(v)
            clip_end.append(np.full(f, start + f - 1))
            start += f
        raw = np.concatenate(feats)                                            # (N, 38)
        self.valid = np.concatenate(valid)
        self.clip_end = np.concatenate(clip_end)
        if not self.valid.any():
            raise ValueError(f"motion matching needs a dog clip of more than {FUTURE[-1] + 1} frames")
        self.mean = raw[self.valid].mean(0)
        self.scale = np.empty(raw.shape[1])
        w = np.empty(raw.shape[1])
        a = 0
        for n, wg in zip(GROUPS.values(), self.cfg.weights):
            self.scale[a:a + n] = max(float(raw[self.valid, a:a + n].std(0).mean()), 1e-6)
            w[a:a + n] = wg
            a += n
        self.weight = w
        self.features = ((raw - self.mean) / self.scale * w).astype(np.float32)
        self.rot6d = np.concatenate(rot6)                                      # (N, J, 6)
        self.root_z = np.concatenate(z)
        self.contacts = np.concatenate(con)

    def normalise(self, q: np.ndarray) -> np.ndarray:
        return ((q - self.mean) / self.scale * self.weight).astype(np.float32)

    def search(self, q: np.ndarray, use_pose: bool = True) -> tuple[int, np.ndarray]:
        """Best valid frame for a normalised query (38,); returns it and all costs (N,)."""
        d = self.features - q
        if not use_pose:
            d[:, 12:36] = 0.0
        cost = np.einsum("nd,nd->n", d, d)
        cost[~self.valid] = np.inf
        return int(np.argmin(cost)), cost

    def pose(self, i: int) -> tuple[np.ndarray, float, np.ndarray]:
        """Heading-free global rotations (J, 3, 3), root height (m), contacts (4,)."""
        return sixd_to_matrix(self.rot6d[i].astype(np.float64)), float(self.root_z[i]), self.contacts[i]


def elevated(low_paw_z: np.ndarray) -> np.ndarray:
    """(F,) lowest paw height -> (F,) True inside runs of ELEVATED_FRAMES+ frames above ELEVATED_M."""
    up = np.concatenate([[False], low_paw_z > ELEVATED_M, [False]])
    edges = np.flatnonzero(np.diff(up.astype(np.int8)))
    out = np.zeros(low_paw_z.shape[0], dtype=bool)
    for a, b in zip(edges[::2], edges[1::2]):
        if b - a >= ELEVATED_FRAMES:
            out[a:b] = True
    return out


def mirror_motion(m: DogMotion) -> DogMotion:
    """Left/right mirror of a whole clip about the world x-z plane (t2f.features.mirror)."""
    con = m.contacts if m.contacts is not None else np.zeros((m.n_frames, 4))
    p, r, c = mirror(torch.from_numpy(m.positions), torch.from_numpy(m.rotations), torch.from_numpy(con))
    return DogMotion(p.numpy(), r.numpy(), m.fps, c.numpy() if m.contacts is not None else None)


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


class MotionMatcher:
    """``animate(human)`` -> DogMotion whose root follows the human path and heading."""

    def __init__(self, db: MotionDatabase):
        self.db, self.cfg = db, db.cfg

    @classmethod
    def from_dataset(cls, ds, split: str = "train", cfg: MatcherConfig | None = None) -> "MotionMatcher":
        return cls(MotionDatabase([ds.motion(ds.clip_names[i]) for i in ds.clip_indices(split)], cfg))

    def animate(self, human: HumanMotion) -> DogMotion:
        hf = human_features(human.positions)
        xy, head = hf.root_xy, hf.heading                                    # (T, 2), (T,)
        t_n = xy.shape[0]
        traj = trajectory_features(xy, head, human.fps)                      # (T, 14)
        db, cfg = self.db, self.cfg
        pos = np.empty((t_n, DOG.n_joints, 3))
        rot = np.empty((t_n, DOG.n_joints, 3, 3))
        con = np.empty((t_n, 4))
        cur, old, blend_t = -1, -1, cfg.blend_frames
        self.transitions = 0
        for t in range(t_n):
            if t == 0:   # no pose yet: match the trajectory alone
                cur = db.search(db.normalise(np.concatenate([traj[0, :12], np.zeros(24), traj[0, 12:]])),
                                use_pose=False)[0]
            else:
                nxt = min(cur + 1, int(db.clip_end[cur]))
                old = min(old + 1, int(db.clip_end[old])) if old >= 0 else -1
                blend_t += 1
                if t % cfg.search_every == 0 or not db.valid[nxt]:
                    # the query describes the frame just played (t - 1); a match i plays i + 1
                    pw = pos[:t, list(DOG.paws)]
                    pf = pose_features(pw[t - 1:t], pw[max(t - 2, 0):max(t - 1, 1)], xy[t - 1:t],
                                       head[t - 1:t], human.fps)[0]
                    q = np.concatenate([traj[t - 1, :12], pf, traj[t - 1, 12:]])
                    best, cost = db.search(db.normalise(q))
                    near = db.valid[nxt] and db.clip_end[best] == db.clip_end[cur] and abs(best - cur) <= 3
                    if not near and (not db.valid[nxt] or cost[cur] > cost[best] + cfg.margin):
                        old, nxt, blend_t = nxt, best + 1, 0
                        self.transitions += 1
                cur = nxt
            r_l, z, c = db.pose(cur)
            if old >= 0 and blend_t < cfg.blend_frames:
                w = _smoothstep((blend_t + 1) / (cfg.blend_frames + 1))
                r_o, z_o, c_o = db.pose(old)
                q4 = quat_slerp(matrix_to_quat(r_o), matrix_to_quat(r_l), np.full(DOG.n_joints, w))
                r_l, z, c = quat_to_matrix(q4), (1 - w) * z_o + w * z, (1 - w) * c_o + w * c
            else:
                old = -1
            g = yaw_matrix(head[t]) @ r_l                                    # (J, 3, 3) world
            root = np.array([xy[t, 0], xy[t, 1], z])
            _, p = dog_fk(global_to_local_rot(g[None], DOG.parents), root[None])
            pos[t], rot[t], con[t] = p[0], g, c
        return DogMotion(pos, rot, FPS, con if db.has_contacts else None)


__all__ = ["MatcherConfig", "MotionDatabase", "MotionMatcher", "elevated", "mirror_motion", "trajectory_features"]
