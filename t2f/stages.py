"""The two stages: their condition layouts, condition dropout and losses.

Stage 1 (trajectory, Phi_Y): Hips + both front-paw End Sites, position + 6D rotation.
    cond = [context frames (27, frames 0-1) | target root xy (2, last frame) |
            target heading cos/sin (2, last frame)]
Stage 2 (full body, Phi_X): all 27 nodes + 4 paw contacts.
    cond = [stage-1 trajectories (27, every frame) | head rotation 6D (6, every frame) |
            context frames (247, frames 0-1)]
Each condition group is dropped independently in training; the mask is a model input.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from t2f.features import (CONTACT_SLICE, CONTEXT, FULL_CH, HEAD_ROT_IN_FULL, JOINT_CH, N_JOINTS,
                          STAGE1_CH, STAGE1_IN_FULL, Normalizer)
from t2f.kinematics import positions_from_global_rot
from t2f.rotations import sixd_to_matrix
from t2f.skeleton import DOG

FK_SCALE_M = 0.05        # L_FK on positions divided by 5 cm
SLIDE_SCALE_M = 0.01     # L_sliding on paw displacement per frame divided by 1 cm


@dataclass
class Groups:
    """Named slices of a stage's condition vector."""
    slices: dict[str, slice]

    @property
    def n(self) -> int:
        return max(s.stop for s in self.slices.values())


def _mse(a: torch.Tensor, b: torch.Tensor, w: torch.Tensor | None = None) -> torch.Tensor:
    d = (a - b) ** 2
    if w is None:
        return d.mean()
    return (d * w).sum() / w.sum().clamp_min(1.0)


def drop_groups(mask: torch.Tensor, groups: Groups, dropout: dict[str, float], gen: torch.Generator | None) -> None:
    """Condition dropout, in place: each group of ``mask`` (B, T, C) is zeroed for a random
    share ``dropout[name]`` of the batch, independently per group, so the model learns to work
    with any subset of its conditions (and classifier-free style without any)."""
    b = mask.shape[0]
    for name, p in dropout.items():
        keep = (torch.rand(b, generator=gen) >= p).float().view(b, 1, 1)
        mask[..., groups.slices[name]] *= keep


class TrajectoryStage:
    name = "trajectory"
    x_ch = STAGE1_CH
    groups = Groups({"context": slice(0, STAGE1_CH), "target_xy": slice(STAGE1_CH, STAGE1_CH + 2),
                     "target_heading": slice(STAGE1_CH + 2, STAGE1_CH + 4)})
    cond_ch = STAGE1_CH + 4
    dropout = {"context": 0.1, "target_xy": 0.15, "target_heading": 0.15}

    def __init__(self, full_norm: Normalizer):
        self.full_norm = full_norm
        self.norm = full_norm.subset(STAGE1_IN_FULL)

    def sample_from_full(self, full_n: torch.Tensor) -> torch.Tensor:
        return full_n[..., STAGE1_IN_FULL]

    def make_cond(self, x0: torch.Tensor, drop: bool, gen: torch.Generator | None = None):
        """Conditions from a normalised ground-truth sample x0 (B, T, 27)."""
        b, t, _ = x0.shape
        g = self.groups.slices
        cond = torch.zeros(b, t, self.cond_ch)
        mask = torch.zeros_like(cond)
        cond[:, :CONTEXT, g["context"]] = x0[:, :CONTEXT]
        mask[:, :CONTEXT, g["context"]] = 1
        cond[:, -1, g["target_xy"]] = x0[:, -1, 0:2]
        mask[:, -1, g["target_xy"]] = 1
        cond[:, -1, g["target_heading"]] = heading_cs(self.norm.denorm(x0)[:, -1, 3:9])
        mask[:, -1, g["target_heading"]] = 1
        if drop:
            drop_groups(mask, self.groups, self.dropout, gen)
        return cond, mask

    def losses(self, x0_hat, x0, cond, mask, contacts=None) -> dict[str, torch.Tensor]:
        g = self.groups.slices
        recons = _mse(x0_hat, x0)
        l_ctx = _mse(x0_hat, cond[..., g["context"]], mask[..., g["context"]])
        l_xy = _mse(x0_hat[..., 0:2], cond[..., g["target_xy"]], mask[..., g["target_xy"]])
        hs = heading_cs(self.norm.denorm(x0_hat)[..., 3:9])
        l_head = _mse(hs, cond[..., g["target_heading"]], mask[..., g["target_heading"]])
        return {"recons": recons, "cond": l_ctx + l_xy + l_head}


class FullBodyStage:
    name = "fullbody"
    x_ch = FULL_CH
    groups = Groups({"trajectory": slice(0, STAGE1_CH), "head": slice(STAGE1_CH, STAGE1_CH + 6),
                     "context": slice(STAGE1_CH + 6, STAGE1_CH + 6 + FULL_CH)})
    cond_ch = STAGE1_CH + 6 + FULL_CH
    dropout = {"trajectory": 0.1, "head": 0.3, "context": 0.1}

    def __init__(self, full_norm: Normalizer):
        self.norm = full_norm
        self.offsets = torch.tensor(DOG.offsets, dtype=torch.float32)

    def sample_from_full(self, full_n: torch.Tensor) -> torch.Tensor:
        return full_n

    def make_cond(self, x0: torch.Tensor, drop: bool, gen: torch.Generator | None = None):
        b, t, _ = x0.shape
        g = self.groups.slices
        cond = torch.zeros(b, t, self.cond_ch)
        mask = torch.zeros_like(cond)
        cond[..., g["trajectory"]] = x0[..., STAGE1_IN_FULL]
        mask[..., g["trajectory"]] = 1
        cond[..., g["head"]] = x0[..., HEAD_ROT_IN_FULL]
        mask[..., g["head"]] = 1
        cond[:, :CONTEXT, g["context"]] = x0[:, :CONTEXT]
        mask[:, :CONTEXT, g["context"]] = 1
        if drop:
            drop_groups(mask, self.groups, self.dropout, gen)
        return cond, mask

    def losses(self, x0_hat, x0, cond, mask, contacts=None) -> dict[str, torch.Tensor]:
        g = self.groups.slices
        recons = _mse(x0_hat, x0)
        l_cond = (_mse(x0_hat[..., STAGE1_IN_FULL], cond[..., g["trajectory"]], mask[..., g["trajectory"]])
                  + _mse(x0_hat[..., HEAD_ROT_IN_FULL], cond[..., g["head"]], mask[..., g["head"]])
                  + _mse(x0_hat, cond[..., g["context"]], mask[..., g["context"]]))
        d_hat, d_gt = self.norm.denorm(x0_hat), self.norm.denorm(x0)
        j_hat = d_hat[..., : N_JOINTS * JOINT_CH].unflatten(-1, (N_JOINTS, JOINT_CH))
        j_gt = d_gt[..., : N_JOINTS * JOINT_CH].unflatten(-1, (N_JOINTS, JOINT_CH))
        # L_FK: positions from the predicted global rotations with fixed MANN bone lengths
        fk = positions_from_global_rot(sixd_to_matrix(j_hat[..., 3:]), self.offsets, DOG.parents,
                                       j_hat[..., 0, :3])
        l_fk = _mse(fk / FK_SCALE_M, j_gt[..., :3] / FK_SCALE_M)
        # L_sliding: paw displacement between frames where the ground truth is in contact
        paws = j_hat[..., list(DOG.paws), :3]                              # (B, T, 4, 3)
        vel = (paws[:, 1:] - paws[:, :-1]) / SLIDE_SCALE_M
        c = d_gt[..., CONTACT_SLICE].clamp(0, 1)
        c = (c[:, 1:] * c[:, :-1]).unsqueeze(-1)                           # (B, T-1, 4, 1)
        l_slide = (vel ** 2 * c).sum() / (c.sum() * 3).clamp_min(1.0)
        return {"recons": recons, "cond": l_cond, "fk": l_fk, "sliding": l_slide}


def heading_cs(root6d: torch.Tensor) -> torch.Tensor:
    """Root 6D rotation (..., 6: the first two columns) -> unit (cos, sin) of the forward
    heading, DOG.root_forward_local turned into the world (third column = first x second)."""
    f = [float(v) for v in DOG.root_forward_local]
    c0, c1 = root6d[..., 0:3], root6d[..., 3:6]
    fwd = f[0] * c0 + f[1] * c1
    if f[2] != 0:
        fwd = fwd + f[2] * torch.linalg.cross(c0, c1)
    fwd = fwd[..., :2]
    return fwd / fwd.norm(dim=-1, keepdim=True).clamp_min(1e-6)


STAGES = {"trajectory": TrajectoryStage, "fullbody": FullBodyStage}


def make_stage(name: str, full_norm: Normalizer):
    if name not in STAGES:
        raise ValueError(f"stage must be one of {', '.join(STAGES)}; got {name!r}")
    return STAGES[name](full_norm)
