"""Motion representation: windows in the root-on-ground frame, feature layout, normaliser.

A window is 32 frames at 60 fps; frames 0-1 are the context.  Every joint of every frame is
expressed in the frame of the root projected onto the ground at frame 0 (origin on the floor
under the Hips, x = the dog's forward heading, z up).  Per joint: position (3, metres) and
global rotation as 6D (6); the full-body vector adds 4 paw contacts:

    full   = [J=27 x (p3, r6)] + [4 contacts]      -> 247 channels
    stage1 = [3 joints (Hips, front paw End Sites) x (p3, r6)]  -> 27 channels
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from t2f.rotations import sixd_to_matrix, matrix_to_6d, yaw_matrix
from t2f.skeleton import DOG

WINDOW = 32
CONTEXT = 2
NEW_FRAMES = WINDOW - CONTEXT
JOINT_CH = 9
N_JOINTS = DOG.n_joints
N_CONTACTS = 4
FULL_CH = N_JOINTS * JOINT_CH + N_CONTACTS
STAGE1_JOINTS = DOG.stage1
STAGE1_CH = len(STAGE1_JOINTS) * JOINT_CH
CONTACT_SLICE = slice(N_JOINTS * JOINT_CH, FULL_CH)


def joint_channels(j: int) -> list[int]:
    return list(range(j * JOINT_CH, (j + 1) * JOINT_CH))


#: indices of the stage-1 channels inside the full vector
STAGE1_IN_FULL = np.array([c for j in STAGE1_JOINTS for c in joint_channels(j)])
#: stage-1 channels of the heights the transfer drives: the root's, the left and right front
#: paw End Sites' (each joint is [p(3), r6d(6)], z last of the position)
STAGE1_ROOT_Z = 2
STAGE1_PAW_Z = (JOINT_CH + 2, 2 * JOINT_CH + 2)
HEAD_ROT_IN_FULL = np.array(joint_channels(DOG.head)[3:])


def forward_yaw(rot: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) root rotation -> (...,) heading yaw of DOG.root_forward_local (MANN: the
    Hips' local -x), as t2f.dogmotion.root_heading."""
    fwd = rot @ torch.as_tensor(DOG.root_forward_local, dtype=rot.dtype)
    return torch.atan2(fwd[..., 1], fwd[..., 0])


def window_frame(root_pos0: torch.Tensor, root_rot0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Origin (B, 3) on the floor under the root and yaw (B,) of the window frame."""
    origin = root_pos0.clone()
    origin[..., 2] = 0.0
    return origin, forward_yaw(root_rot0)


def to_window(pos: torch.Tensor, rot: torch.Tensor, origin: torch.Tensor, yaw: torch.Tensor
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """World (B, T, J, 3) positions / (B, T, J, 3, 3) rotations -> window frame."""
    rt = yaw_matrix(-yaw)[:, None, None]                      # (B, 1, 1, 3, 3)
    p = (rt @ (pos - origin[:, None, None]).unsqueeze(-1)).squeeze(-1)
    return p, rt @ rot


def from_window(pos: torch.Tensor, rot: torch.Tensor, origin: torch.Tensor, yaw: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse of :func:`to_window`."""
    r = yaw_matrix(yaw)[:, None, None]
    return (r @ pos.unsqueeze(-1)).squeeze(-1) + origin[:, None, None], r @ rot


def pack(pos: torch.Tensor, rot: torch.Tensor, contacts: torch.Tensor | None = None) -> torch.Tensor:
    """(B, T, J, 3) + (B, T, J, 3, 3) [+ (B, T, 4)] -> (B, T, C) features."""
    f = torch.cat([pos, matrix_to_6d(rot)], dim=-1).flatten(-2)
    if contacts is not None:
        f = torch.cat([f, contacts], dim=-1)
    return f


def unpack(x: torch.Tensor, n_joints: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, T, C) -> positions (B, T, n, 3), rotations (B, T, n, 3, 3); contacts are ignored."""
    j = x[..., : n_joints * JOINT_CH].unflatten(-1, (n_joints, JOINT_CH))
    return j[..., :3], sixd_to_matrix(j[..., 3:])


# --------------------------------------------------------------------------------------------
# mirroring (left <-> right), used as data augmentation

_MIRROR = torch.diag(torch.tensor([1.0, -1.0, 1.0]))


def _mirror_perm() -> list[int]:
    perm = []
    for n in DOG.names:
        if n.startswith("Left"):
            perm.append(DOG.index("Right" + n[4:]))
        elif n.startswith("Right"):
            perm.append(DOG.index("Left" + n[5:]))
        else:
            perm.append(DOG.index(n))
    return perm


MIRROR_JOINTS = _mirror_perm()
MIRROR_PAWS = [1, 0, 3, 2]


def mirror(pos: torch.Tensor, rot: torch.Tensor, contacts: torch.Tensor):
    """Reflect a motion in the window frame's x-z plane (y -> -y) and swap left/right.
    Left and right MANN offsets are mirror images (to 1.5 mm), so R' = M R M keeps FK valid."""
    m = _MIRROR.to(pos)
    return ((pos * m.diagonal())[..., MIRROR_JOINTS, :], (m @ rot @ m)[..., MIRROR_JOINTS, :, :],
            contacts[..., MIRROR_PAWS])


# --------------------------------------------------------------------------------------------


@dataclass
class Normalizer:
    """Per joint, per channel mean / std (the paper: better for inpainting than one global
    factor).  Contacts map {0, 1} -> {-1, 1}."""
    mean: torch.Tensor   # (C,)
    std: torch.Tensor    # (C,)

    MIN_STD = 0.01

    @classmethod
    def fit(cls, x: torch.Tensor) -> "Normalizer":
        """x (N, T, C) full features."""
        flat = x.reshape(-1, x.shape[-1]).double()
        mean, std = flat.mean(0), flat.std(0).clamp_min(cls.MIN_STD)
        mean[CONTACT_SLICE], std[CONTACT_SLICE] = 0.5, 0.5
        return cls(mean.float(), std.float())

    def norm(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean.to(x)) / self.std.to(x)

    def denorm(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std.to(x) + self.mean.to(x)

    def subset(self, idx) -> "Normalizer":
        idx = torch.as_tensor(np.asarray(idx), dtype=torch.long)
        return Normalizer(self.mean[idx].clone(), self.std[idx].clone())

    def state(self) -> dict:
        return {"mean": self.mean.clone(), "std": self.std.clone()}

    @classmethod
    def from_state(cls, s: dict) -> "Normalizer":
        return cls(s["mean"].float(), s["std"].float())
