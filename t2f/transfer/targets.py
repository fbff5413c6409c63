"""Inpainting targets: small objects with one contract, ``(x0_hat | None) -> (values, mask)``.

They work on the *denormalised* stage-1 sample in the window frame (whose origin is on the
floor, so heights are world heights): channels Hips (0-8), left front paw End Site (9-17),
right front paw End Site (18-26), each [p(3), r6d(6)].  A target whose values never look at
the estimate says so (``static``): the generator then composes a window's targets once per
set of targets still imposed, not on every DDIM step.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch

from t2f.features import STAGE1_CH, STAGE1_PAW_Z, STAGE1_ROOT_Z, WINDOW
from t2f.transfer.presets import PAW_STANCE_M

ROOT_Z = STAGE1_ROOT_Z
PAW_Z = STAGE1_PAW_Z                          # left, right front paw heights


def _empty():
    return torch.zeros(1, WINDOW, STAGE1_CH), torch.zeros(1, WINDOW, STAGE1_CH)


@dataclass
class RootHeight:
    """Impose the root height on the frames where ``active``."""
    z: np.ndarray          # (32,) metres
    active: np.ndarray     # (32,) bool
    stage: str = "trajectory"
    tau: float | None = None   # None: the generator's tau
    guide: bool = False        # stage 2's physics guidance holds it too (t2f.physics.Target)
    static: ClassVar[bool] = True

    def __call__(self, x0_hat):
        v, m = _empty()
        v[0, :, ROOT_Z] = torch.as_tensor(self.z, dtype=torch.float32)
        m[0, :, ROOT_Z] = torch.as_tensor(self.active, dtype=torch.float32)
        return v, m


@dataclass
class JumpPropagation:
    """The paper's jump fix: where the imposed root height exceeds m_q + eps, also impose the
    other stage-1 joints' heights shifted by the same offset, z_e = z^_e + (z_root - z^_root),
    using the current x0 estimate (nothing before the first estimate exists)."""
    z_root: np.ndarray     # (32,)
    active: np.ndarray     # (32,) bool: root above m_q + eps
    stage: str = "trajectory"
    tau: float | None = None
    static: ClassVar[bool] = False

    def __call__(self, x0_hat):
        v, m = _empty()
        if x0_hat is None or not self.active.any():
            return v, m
        zr = torch.as_tensor(self.z_root, dtype=torch.float32)
        act = torch.as_tensor(self.active, dtype=torch.float32)
        shift = zr - x0_hat[0, :, ROOT_Z]
        for c in PAW_Z:
            v[0, :, c] = x0_hat[0, :, c] + shift
            m[0, :, c] = act
        return v, m


@dataclass
class PawHeight:
    """Impose front-paw heights (puppeteering) where active; per paw (left, right).
    Its own tau (default from the preset): with the shared 0.8 our CPU-trained stage 1 puts a
    single raised paw back on the floor in the last steps (measured: 0.03 m instead of 0.28 m
    on the right-hand raise clip), so the puppeteer keeps imposing for every step."""
    z: np.ndarray          # (32, 2) metres
    active: np.ndarray     # (32, 2) bool
    stage: str = "trajectory"
    tau: float | None = None
    guide: bool = True     # stage 2's physics guidance holds them too (t2f.physics.Target)
    #: (32,) frames on which both hind paws stand (at ``stance_m``) meanwhile
    hind_planted: np.ndarray | None = None
    stance_m: float = PAW_STANCE_M
    static: ClassVar[bool] = True

    def hind(self) -> tuple[np.ndarray, np.ndarray]:
        """Hind-paw heights (32, 2) and mask (32, 2) for stage 2's guidance."""
        on = np.zeros((WINDOW, 2)) if self.hind_planted is None else np.repeat(
            np.asarray(self.hind_planted, dtype=float)[:, None], 2, axis=1)
        return np.full((WINDOW, 2), self.stance_m), on

    def __call__(self, x0_hat):
        v, m = _empty()
        for k, c in enumerate(PAW_Z):
            v[0, :, c] = torch.as_tensor(self.z[:, k], dtype=torch.float32)
            m[0, :, c] = torch.as_tensor(self.active[:, k], dtype=torch.float32)
        return v, m
