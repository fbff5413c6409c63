"""Dog motion on the MANN skeleton in the kit's convention, and its BVH boundary.

``DogMotion`` holds world positions (F, J, 3) metres and global rotations (F, J, 3, 3) of all
27 nodes (End Sites included: their rotation is their parent's), Z up, 60 fps, and optional
paw contacts (F, 4).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from t2f.bvh import Bvh, Joint, format_row, hierarchy_lines, read_bvh, write_bvh
from t2f.convention import CM, FPS, resample_linear, resample_rotations, yup_to_zup_points, \
    yup_to_zup_rot, zup_to_yup_points, zup_to_yup_rot
from t2f.kinematics import fk_numpy, global_to_local_rot
from t2f.skeleton import DOG

#: channel layout the kit writes for the MANN skeleton (as in the MANN files)
_ROOT_CHANNELS = ["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"]
_JOINT_CHANNELS = ["Zrotation", "Xrotation", "Yrotation"]


@dataclass
class DogMotion:
    positions: np.ndarray          # (F, J, 3) metres, world, Z up
    rotations: np.ndarray          # (F, J, 3, 3) global
    fps: float = FPS
    contacts: np.ndarray | None = None   # (F, 4) in [0, 1], order DOG.paws

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    def heading(self) -> np.ndarray:
        """(F,) yaw of the dog's forward direction (radians, about +Z)."""
        return root_heading(self.rotations[:, DOG.root])

    def slice(self, a: int, b: int) -> "DogMotion":
        c = None if self.contacts is None else self.contacts[a:b]
        return DogMotion(self.positions[a:b], self.rotations[a:b], self.fps, c)


def concat_motions(parts: list[DogMotion]) -> DogMotion | None:
    """The pieces of one motion, in order, as one (None when there are no frames); contacts
    are kept when every piece has them."""
    parts = [p for p in parts if p is not None and p.n_frames]
    if not parts:
        return None
    if len(parts) == 1:
        return parts[0]
    con = None if any(p.contacts is None for p in parts) else np.concatenate([p.contacts for p in parts])
    return DogMotion(np.concatenate([p.positions for p in parts]), np.concatenate([p.rotations for p in parts]),
                     parts[0].fps, con)


def root_heading(root_rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) root rotation -> (...,) heading yaw in radians."""
    fwd = root_rot @ DOG.root_forward_local
    return np.arctan2(fwd[..., 1], fwd[..., 0])


def dog_from_bvh(bvh: Bvh) -> DogMotion:
    """Convert a parsed MANN BVH (cm, Y up) to a DogMotion (m, Z up, 60 fps)."""
    missing = [n for n in DOG.names if n not in bvh.names]
    if missing:
        raise ValueError(f"not a MANN dog BVH: missing joints {', '.join(missing[:5])}")
    order = [bvh.index(n) for n in DOG.names]
    rot, trans = bvh.local_transforms()
    rot, trans = rot[:, order], trans[:, order]
    parents = DOG.parents
    g_rot, g_pos = fk_numpy(rot, trans, parents)
    g_pos = yup_to_zup_points(g_pos) * CM
    g_rot = yup_to_zup_rot(g_rot)
    if abs(bvh.fps - FPS) > 1e-3:
        f = g_pos.shape[0]
        g_pos = resample_linear(g_pos.reshape(f, -1), bvh.fps).reshape(-1, DOG.n_joints, 3)
        g_rot = resample_rotations(g_rot, bvh.fps)
    return DogMotion(g_pos, g_rot, FPS)


def load_dog_bvh(path: str | os.PathLike) -> DogMotion:
    return dog_from_bvh(read_bvh(path))


def dog_to_bvh(motion: DogMotion) -> Bvh:
    """Build a MANN-skeleton BVH (cm, Y up, like the dataset) from world root positions and
    global rotations; bone offsets are the MANN rest offsets, so limb lengths are exact."""
    g_rot = zup_to_yup_rot(motion.rotations)
    local = global_to_local_rot(g_rot, DOG.parents)
    root_pos = zup_to_yup_points(motion.positions[:, DOG.root]) / CM
    joints = []
    for i, n in enumerate(DOG.names):
        p = int(DOG.parents[i])
        if DOG.is_end[i]:
            joints.append(Joint(n, p, DOG.offsets_file[i].copy(), [], True))
        else:
            joints.append(Joint(n, p, DOG.offsets_file[i].copy(),
                                list(_ROOT_CHANNELS if p < 0 else _JOINT_CHANNELS)))
    f = motion.n_frames
    trans = np.tile(DOG.offsets_file[None], (f, 1, 1))
    trans[:, DOG.root] = root_pos
    b = Bvh(joints=joints, frame_time=1.0 / motion.fps, motion=np.zeros((f, 0)))
    b.set_local_transforms(local, trans)
    return b


def save_dog_bvh(path: str | os.PathLike, motion: DogMotion) -> None:
    write_bvh(path, dog_to_bvh(motion))


class DogBvhWriter:
    """A dog BVH written as the motion comes, frame block by frame block, in constant memory.
    The header's frame count is rewritten in place after every block (it is padded for that),
    so the file on disk is a BVH of the frames so far at any moment: a run that is killed
    still leaves one that opens.  The rows are those save_dog_bvh writes."""

    #: the 'Frames:' line is padded to this width, so its count can grow in place
    _FRAMES_WIDTH = 24

    def __init__(self, path: str | os.PathLike, fps: float = FPS):
        self.path = Path(path)
        self.fps = fps
        self.n_frames = 0
        self._f = None
        self._count_at = 0

    def open(self) -> "DogBvhWriter":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "wb")
        head = dog_to_bvh(DogMotion(np.zeros((0, DOG.n_joints, 3)), np.zeros((0, DOG.n_joints, 3, 3)), self.fps))
        self._f.write(("\n".join(hierarchy_lines(head) + ["MOTION"]) + "\n").encode())
        self._count_at = self._f.tell()
        self._f.write((self._count_line() + f"\nFrame Time: {1.0 / self.fps:.8f}\n").encode())
        self._f.flush()
        return self

    def _count_line(self) -> str:
        return f"Frames: {self.n_frames}".ljust(self._FRAMES_WIDTH)

    def write(self, motion: DogMotion) -> None:
        """The next frames."""
        if not motion.n_frames:
            return
        rows = dog_to_bvh(motion).motion
        self._f.write("".join(format_row(r) + "\n" for r in rows).encode())
        self.n_frames += motion.n_frames
        self._f.flush()
        end = self._f.tell()
        self._f.seek(self._count_at)
        self._f.write(self._count_line().encode())
        self._f.seek(end)
        self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self) -> "DogBvhWriter":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()


def dog_fk(local_rot_zup: np.ndarray, root_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """FK on the MANN skeleton in the kit convention: local rotations (F, J, 3, 3), root (F, 3)."""
    trans = np.broadcast_to(DOG.offsets, local_rot_zup.shape[:-2] + (3,)).copy()
    return fk_numpy(local_rot_zup, trans, DOG.parents, root_pos)
