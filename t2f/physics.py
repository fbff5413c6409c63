"""Physics-aware sampling: differentiable plausibility penalties on a stage-2 window.

The diffusion model learned what dog motion looks like, not what a dog's muscles can do: left
to itself it lets the dog hover (no paw near the floor for a second while the arms of the
human are up), skate on a planted paw or balance on nothing.  Real MANN dogs have no paw within
3 cm of the floor in at most 3.3 % of their frames, and then only in the air of a gallop or a
jump.  Each penalty below is a force a real dog cannot make, written on the window-frame
joint positions (metres, z up, floor at z = 0, 60 fps), batch first:

* ``slide``: a paw the model predicts in contact moves (a planted paw has no velocity);
* ``floor``: a paw below the floor (the floor pushes back, it does not let paws in);
* ``float``: the lowest paw is above ``floor_margin_m`` while the root is not in a ballistic
  arc (outside a jump, something must carry the dog's weight), plus paws predicted in contact
  that are above the floor;
* ``balance``: when the dog is slow (quasi-static) its centre of mass lies outside the support
  polygon of the paws in contact (it would topple);
* ``flight``: while no paw touches the floor the root accelerates other than with gravity
  (nothing can push it);
* ``target``: the root and front-paw heights the caller insists on (``Target``: a puppeteered
  paw, a begging dog's root).  Stage 1 is told them by inpainting, but stage 2 only takes
  them as a condition and, for a paw lifted alone, lets it back down (right-hand raise: a
  0.19 m paw target came out at 0.03 m); here they meet the other terms, so a lifted paw and
  three planted ones are asked for together.

Stage 2 is conditioned on stage 1's root path and re-predicts it at every step, so a root that
stage 1 put out of the hind legs' reach (e.g. 0.64-0.79 m while both human arms are up: the
whole dog lifted, hind paws 0.35 m up) cannot be brought down there.  ``RootReachGuide``
therefore caps stage 1's root at ``max_root_height_m`` (a straight hind leg), except where the
caller's inpainting asks for it higher (a jump arc): an elementwise step, no gradient needed.

``PhysicsGuide`` uses them as guidance in the DDIM sampler (t2f.diffusion): in the last
``1 - start_frac`` of the steps, one gradient step on the x0 estimate per step, sized so the
linearised penalty drops by ``step`` (a Polyak step: the weights set the balance between the
terms, not the step length), no extra network evaluation.  The steps use the same penalty
and its gradient written out in numpy (t2f.physics_np, 3x faster); the torch functions here
are the reference it is tested against.  The plain sampler of the paper is
``Generator(physics=False)``.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch

from t2f import physics_np as _np
from t2f.convention import FPS
from t2f.features import CONTACT_SLICE, JOINT_CH, N_JOINTS, STAGE1_ROOT_Z, Normalizer
from t2f.ground import G_M_S2
from t2f.rotations import sixd_to_matrix


@dataclass(frozen=True)
class PhysicsConfig:
    """Weights of the penalties (relative: the guidance step is normalised) and where they act."""
    slide_weight: float = 0.01           # (m/s)^2 of paws predicted in contact
    floor_weight: float = 10.0           # m^2 of paw depth below the floor
    float_weight: float = 30.0           # m^2 of lowest-paw height above the margin, off a jump
    contact_height_weight: float = 10.0  # m^2 of height above the margin of paws predicted in contact
    balance_weight: float = 3.0          # m^2 of centre of mass outside the support polygon, slow frames
    flight_weight: float = 1e-4         # (m/s^2)^2 of root acceleration other than gravity in the air
    target_weight: float = 30.0          # m^2 off the caller's hard height targets (a lifted paw, begging)
    step: float = 1.0                    # fraction of the linearised penalty removed per guided step
    final_iters: int = 3                 # gradient steps on the last x0 estimate (it is the output)
    backtracks: int = 4                  # a step that does not lower the penalty is halved this often
    start_frac: float = 0.8              # guidance acts on DDIM steps once this fraction is done
    target_start_frac: float = 0.5       # ... and this early in a window with hard targets (a paw
                                         # lift is a new pose of the leg, not a correction)
    max_delta: float = 1.0               # cap of one step's change per channel (normalised units)
    max_root_height_m: float = 0.50      # stage 1: hind paws reach the floor (walking root 0.47 m)
    root_step: float = 1.0               # stage 1: fraction of the excess height removed per step
    floor_margin_m: float = 0.02         # a paw this close to the floor carries weight
    trigger_m: float = 0.01              # a window is guided once a paw floats this far above the margin
    floor_trigger_m: float = 0.03        # ... or one is this deep below the floor
    contact_p: float = 0.5               # predicted contact above this: the paw is planted
    slow_speed_m_s: float = 0.3          # root speed below which the dog must be statically balanced
    ballistic_acc_m_s2: float = 0.8 * G_M_S2   # root falling at least this fast: a jump, flight allowed
    #: stage 2 is sampled again (fresh noise, at most this many times) while more than
    #: ``resample_float_frac`` of the new frames float off a jump; the best try is kept
    resample_tries: int = 0
    resample_float_frac: float = 0.1

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or v != v:
                raise ValueError(f"PhysicsConfig.{f.name} must be a number; got {v!r}")
            if v < 0:
                raise ValueError(f"PhysicsConfig.{f.name} must be >= 0; got {v}")
        if not 0.0 <= self.start_frac <= 1.0:
            raise ValueError(f"PhysicsConfig.start_frac must be within 0..1; got {self.start_frac}")
        if not 0.0 < self.step <= 1.0:
            raise ValueError(f"PhysicsConfig.step must be within (0, 1]; got {self.step}")
        if not 0.0 <= self.contact_p <= 1.0:
            raise ValueError(f"PhysicsConfig.contact_p must be within 0..1; got {self.contact_p}")
        for name in ("resample_tries", "final_iters", "backtracks"):
            if int(getattr(self, name)) != getattr(self, name):
                raise ValueError(f"PhysicsConfig.{name} must be an integer; got {getattr(self, name)}")


# the FK constants, from t2f.physics_np (which owns them: it cannot import this module)
_ANC = torch.as_tensor(_np.ANC, dtype=torch.float32)
_PARENT = torch.as_tensor(_np.PARENT)
_OFFSETS = torch.as_tensor(_np.OFFSETS, dtype=torch.float32)
_ROWS_USED = torch.as_tensor(_np.ROWS_USED, dtype=torch.float32)
_USED = torch.as_tensor(_np.USED)
_PARENT_USED = torch.as_tensor(_np.PARENT_USED)
_PARENT_SLOT = torch.as_tensor(_np.PARENT_SLOT)


def joint_positions(x: torch.Tensor, norm: Normalizer) -> tuple[torch.Tensor, torch.Tensor]:
    """Normalised stage-2 features (B, T, 247) -> FK joint positions (B, T, J, 3) and contacts
    (B, T, 4) in [0, 1].  Positions come from the root position and the global rotations with
    the fixed MANN bones, as the generator's output does (p_j = root + sum over j's chain of
    R_parent o_bone), in one matmul instead of a joint-by-joint loop."""
    d = norm.denorm(x)
    j = d[..., : N_JOINTS * JOINT_CH].unflatten(-1, (N_JOINTS, JOINT_CH))
    rot = sixd_to_matrix(j[..., 3:])                                     # (B, T, J, 3, 3)
    bone = (rot[..., _PARENT, :, :] @ _OFFSETS[:, :, None]).squeeze(-1)  # (B, T, J, 3)
    pos = j[..., :1, :3] + torch.einsum("je,btec->btjc", _ANC, bone)
    return pos, d[..., CONTACT_SLICE].clamp(0, 1)


def key_points(x: torch.Tensor, norm: Normalizer) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Normalised stage-2 features (B, T, 247) -> paw positions (B, T, 4, 3), root (B, T, 3) and
    centre of mass (B, T, 3), as :func:`joint_positions` but only the rows the penalties use
    (fewer, larger tensor ops: the guidance runs inside the sampler's time budget)."""
    mean, std = norm.mean.to(x), norm.std.to(x)
    j = (x[..., : N_JOINTS * JOINT_CH] * std[: N_JOINTS * JOINT_CH] + mean[: N_JOINTS * JOINT_CH]
         ).unflatten(-1, (N_JOINTS, JOINT_CH))
    rot = sixd_to_matrix(j[..., _PARENT_USED, 3:])                        # (B, T, P, 3, 3)
    bone = (rot[..., _PARENT_SLOT, :, :] @ _OFFSETS[_USED, :, None]).squeeze(-1)
    root = j[..., 0, :3]
    pts = root[..., None, :] + torch.einsum("re,btec->btrc", _ROWS_USED, bone)
    return pts[..., :4, :], root, pts[..., 4, :]


def flight_allowed(root_z: torch.Tensor, cfg: PhysicsConfig, allow_m: torch.Tensor | None = None
                   ) -> torch.Tensor:
    """(B, T) stage-1 root heights -> (B, T) bool: frames where no paw need touch the floor:
    the root is out of the hind legs' reach where the caller asked for it (``allow_m`` above
    the reach, see RootReachGuide) or in a ballistic arc (falling with at least ``ballistic_acc_m_s2``,
    averaged over +-3 frames, so noise is no arc)."""
    a = torch.zeros_like(root_z)
    a[:, 1:-1] = (root_z[:, 2:] - 2 * root_z[:, 1:-1] + root_z[:, :-2]) * FPS * FPS
    a[:, 0], a[:, -1] = a[:, 1], a[:, -2]
    pad = torch.nn.functional.pad(a[:, None], (3, 3), mode="replicate")
    a = torch.nn.functional.avg_pool1d(pad, 7, 1)[:, 0]
    ok = a < -cfg.ballistic_acc_m_s2
    if allow_m is not None:
        ok |= (allow_m > cfg.max_root_height_m) & (root_z > cfg.max_root_height_m)
    return ok


class RootReachGuide:
    """Stage 1's guidance hook: lowers the root (channel 2) towards ``allow_m`` (B, T): the
    hind legs' reach, or the height the caller's inpainting imposes there if higher."""

    def __init__(self, cfg: PhysicsConfig, norm: Normalizer, allow_m: torch.Tensor):
        self.cfg = cfg
        # the reach in normalised units: a step is a compare and, rarely, a subtraction
        self._allow_n = (allow_m - float(norm.mean[STAGE1_ROOT_Z])) / float(norm.std[STAGE1_ROOT_Z])

    def __call__(self, x0_hat: torch.Tensor, done: float) -> torch.Tensor:
        c = STAGE1_ROOT_Z
        excess = x0_hat[..., c] - self._allow_n              # normalised
        if not bool((excess > 0).any()):
            return x0_hat
        out = x0_hat.clone()
        out[..., c] = x0_hat[..., c] - self.cfg.root_step * torch.relu(excess)
        return out


def _soft_min(z: torch.Tensor, temp_m: float = 0.01) -> torch.Tensor:
    return -temp_m * torch.logsumexp(-z / temp_m, dim=-1)


def _outside_support(c: torch.Tensor, paws: torch.Tensor, on: torch.Tensor) -> torch.Tensor:
    """Squared distance (B, T) of points c (B, T, 2) outside the support of the paws (B, T, 4, 2)
    that are ``on`` (B, T, 4 bool); 0 where fewer than 3 are on.  The support polygon is taken
    as the box of those paws in the window frame (x = the dog's heading at the window start):
    for a dog standing or walking slowly the paws form a near-rectangle along its heading, and
    a box is a handful of tensor ops where the convex hull is dozens."""
    big = 1e3 * (~on).float()
    lo = (paws + big[..., None]).amin(-2)
    hi = (paws - big[..., None]).amax(-2)
    out = (torch.relu(lo - c) + torch.relu(c - hi)).square().sum(-1)
    return out * (on.sum(-1) >= 3)


@dataclass(frozen=True)
class Target:
    """Heights (B, T, 5) of [root, the 4 paws in DOG.paws order] in metres, imposed where
    ``mask`` (B, T, 5) is 1: a lifted paw, and the paws that must stay planted meanwhile."""
    z_m: torch.Tensor
    mask: torch.Tensor

    def error(self, paws: torch.Tensor, root: torch.Tensor) -> torch.Tensor:
        """(B, T, 5) masked height error of the root and the paws."""
        got = torch.cat([root[..., 2:3], paws[..., 2]], -1)
        return (got - self.z_m) * self.mask


def penalties(paws: torch.Tensor, root: torch.Tensor, com: torch.Tensor, contacts: torch.Tensor,
              flight_ok: torch.Tensor, cfg: PhysicsConfig, target: Target | None = None) -> dict[str, torch.Tensor]:
    """Per-window penalties (B,) from the paw positions (B, T, 4, 3), root (B, T, 3) and centre
    of mass (B, T, 3) (see :func:`key_points`), predicted contacts (B, T, 4) and the frames
    where a ballistic flight is allowed (B, T).  Contacts and the flight mask select frames
    and paws only: no gradient flows into them."""
    z = paws[..., 2]
    c = contacts.detach()
    planted = (c > cfg.contact_p).float()
    v = (paws[:, 1:] - paws[:, :-1]) * FPS
    both = planted[:, 1:] * planted[:, :-1]
    slide = (both * v.square().sum(-1)).sum((1, 2))
    floor = torch.relu(-z).square().sum((1, 2))
    low = _soft_min(z)
    grounded = (~flight_ok).float()
    flt = (grounded * torch.relu(low - cfg.floor_margin_m).square()).sum(1)
    high = (grounded[..., None] * planted * torch.relu(z - cfg.floor_margin_m).square()).sum((1, 2))
    rd = root.detach()
    speed = ((rd[:, 1:, :2] - rd[:, :-1, :2]) * FPS).norm(dim=-1)
    slow = torch.cat([speed[:, :1], speed], 1) < cfg.slow_speed_m_s
    on = (planted > 0) & (z.detach() < cfg.floor_margin_m + 0.02)
    balance = (slow.float() * _outside_support(com[..., :2], paws[..., :2], on)).sum(1)
    # over +-3 frames: a 1 mm wobble of one frame is 3.6 m/s^2 at 60 fps, not a force
    acc = (root[:, 6:] - 2 * root[:, 3:-3] + root[:, :-6]) * (FPS / 3) ** 2
    acc = acc + torch.tensor([0.0, 0.0, G_M_S2])
    air = flight_ok[:, 3:-3] & (z.detach()[:, 3:-3].amin(-1) > cfg.floor_margin_m)
    flight = (air.float() * acc.square().sum(-1)).sum(1)
    tgt = torch.zeros_like(slide) if target is None else target.error(paws, root).square().sum((1, 2))
    return {"slide": slide, "floor": floor, "float": flt, "contact_height": high, "balance": balance,
            "flight": flight, "target": tgt}


def total(p: dict[str, torch.Tensor], cfg: PhysicsConfig) -> torch.Tensor:
    return (cfg.slide_weight * p["slide"] + cfg.floor_weight * p["floor"] + cfg.float_weight * p["float"]
            + cfg.contact_height_weight * p["contact_height"] + cfg.balance_weight * p["balance"]
            + cfg.flight_weight * p["flight"] + cfg.target_weight * p.get("target", 0.0))


def float_fraction(paws: torch.Tensor, flight_ok: torch.Tensor, cfg: PhysicsConfig) -> torch.Tensor:
    """(B,) fraction of frames with no paw (B, T, 4, 3) within ``floor_margin_m`` of the floor
    off a jump."""
    low = paws[..., 2].amin(-1)
    return ((low > cfg.floor_margin_m) & ~flight_ok).float().mean(1)


class PhysicsGuide:
    """The sampler's guidance hook for stage 2 of one window: ``(x0_hat, done) -> x0_hat``.

    ``flight_ok`` (B, T) marks the frames where stage 1's root is in a ballistic arc.  Only
    the root position and the rotations drive the output (positions come from FK), so those
    get the gradient; the predicted joint positions are moved with the FK positions so the
    next network evaluation sees a consistent pose."""

    def __init__(self, cfg: PhysicsConfig, norm: Normalizer, flight_ok: torch.Tensor, n_steps: int,
                 target: Target | None = None):
        self.cfg, self.norm, self.flight_ok, self.target = cfg, norm, flight_ok, target
        self.last = (n_steps - 1) / n_steps          # ``done`` at the last DDIM step
        self.calls = 0
        self.active: bool | None = None              # decided on the first x0 in reach
        self._pen = None                             # the numpy penalty (see _penalty)

    def needed(self, x0_hat: torch.Tensor) -> bool:
        """Whether this window asks for a force no dog makes: a frame off a jump with no paw
        within ``floor_margin_m + trigger_m`` of the floor, or a paw ``floor_trigger_m`` below it.
        A window that does not (most walking) is left to the plain sampler: the guidance
        costs ~2 ms a step on one CPU thread, and planted-paw sliding is the paw pinning's
        job (t2f.footlock)."""
        paws, root, _ = key_points(x0_hat, self.norm)
        low = paws[..., 2].amin(-1)
        tr = self.cfg.trigger_m
        off = self.target is not None and bool((self.target.error(paws, root).abs() > self.cfg.floor_margin_m).any())
        return bool(off or ((low > self.cfg.floor_margin_m + tr) & ~self.flight_ok).any()
                    or (paws[..., 2] < -self.cfg.floor_trigger_m).any())

    def __call__(self, x0_hat: torch.Tensor, done: float) -> torch.Tensor:
        if done < (self.cfg.start_frac if self.target is None else self.cfg.target_start_frac):
            return x0_hat
        if self.active is None:
            self.active = self.needed(x0_hat)
        if not self.active:
            return x0_hat
        for _ in range(max(1, int(self.cfg.final_iters)) if done >= self.last else 1):
            x0_hat = self._step(x0_hat)
        return x0_hat

    def _penalty(self):
        """The numpy penalty of this window (t2f.physics_np), made on the first guided step."""
        if self._pen is None:
            tgt = self.target
            self._pen = _np.Penalty(self.cfg, self.norm.mean.numpy(), self.norm.std.numpy(), self.flight_ok.numpy(),
                                    None if tgt is None else tgt.z_m.numpy(), None if tgt is None else tgt.mask.numpy())
        return self._pen

    def _step(self, x0_hat: torch.Tensor) -> torch.Tensor:
        """One Polyak step, backtracked: FK is far from linear in the 6D rotations, and a full
        step can raise the penalty it was sized to remove (measured: 11 -> 35 on a paw lift), so
        the step is halved until the penalty drops, or none is taken.  The full step and its
        ``backtracks`` halvings are scored in one batch, and the largest that lowers the penalty
        is taken.  The penalty and its gradient are t2f.physics_np's (by hand, in numpy: 6.2 ->
        2.2 ms a step on one thread, where torch's per-op overhead was most of the cost); ``penalties``
        above is the same penalty on torch, the reference."""
        cfg, pen = self.cfg, self._penalty()
        x = x0_hat.detach().numpy().astype(np.float64)
        loss, g = pen(x)
        if not bool((loss > 0).any()):
            return x0_hat
        self.calls += 1
        alpha = cfg.step * loss / np.maximum((g * g).sum((1, 2)), 1e-12)
        delta = -alpha[:, None, None] * g
        big = np.abs(delta).max((1, 2), keepdims=True)      # scaled as a whole: the step stays smooth
        delta = delta * (cfg.max_delta / np.maximum(big, cfg.max_delta))
        k = int(cfg.backtracks) + 1
        halvings = 0.5 ** np.arange(k)
        cands = x[None] + halvings[:, None, None, None] * delta[None]           # (k, B, T, C)
        b = x.shape[0]
        better = (pen(cands.reshape(k * b, *x.shape[1:]), grad=False)[0].reshape(k, b) < loss).all(1)
        if not bool(better.any()):
            return x0_hat
        out = cands[int(better.argmax())]
        # keep the joint-position channels with the pose the rotations now give
        both = pen.joint_positions(np.concatenate([out, x]))
        dp = (both[:b] - both[b:]).reshape(b, x.shape[1], -1)
        out[..., _POS_IDX_NP] = out[..., _POS_IDX_NP] + dp[..., 3:] / pen.std.reshape(-1)[_POS_IDX_NP]
        return torch.from_numpy(out.astype(np.float32))


#: the joint-position channels but the root's (which the guidance steps itself)
_POS_IDX = torch.arange(N_JOINTS * JOINT_CH).unflatten(0, (N_JOINTS, JOINT_CH))[1:, :3].flatten()
_POS_IDX_NP = _POS_IDX.numpy()
