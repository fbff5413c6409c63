"""Diffusion schedule, DDIM sampler and inpainting, shared by both stages.

The schedule holds no model: ``sample`` takes any ``denoise(x_t, t) -> x0`` callable.
The networks predict the clean sample x0 directly (as in MDM / CondMDI).
"""
from __future__ import annotations

import math
from typing import Callable, Protocol

import torch

Denoiser = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
#: guidance hook: (x0_hat, fraction of steps done) -> corrected x0_hat (see t2f.physics)
Guide = Callable[[torch.Tensor, float], torch.Tensor]


class InpaintTarget(Protocol):
    """Returns (z, mask) in the sample's (normalised) space given the current x0 estimate
    (None before the first step) and the fraction of sampling steps done (0 at the first
    step).  mask is 1 where z is imposed at this step, 0 elsewhere."""

    def __call__(self, x0_hat: torch.Tensor | None, done: float) -> tuple[torch.Tensor, torch.Tensor]: ...


class DiffusionSchedule:
    def __init__(self, n_train_steps: int = 1000, schedule: str = "cosine"):
        if schedule not in ("cosine", "linear"):
            raise ValueError(f"schedule must be one of cosine, linear; got {schedule!r}")
        self.n_train_steps, self.schedule = n_train_steps, schedule
        if schedule == "cosine":  # Nichol & Dhariwal 2021, as MDM uses
            s = 0.008
            f = lambda t: math.cos((t / n_train_steps + s) / (1 + s) * math.pi / 2) ** 2  # noqa: E731
            betas = [min(1 - f(i + 1) / f(i), 0.999) for i in range(n_train_steps)]
            betas = torch.tensor(betas, dtype=torch.float64)
        else:
            betas = torch.linspace(1e-4, 0.02, n_train_steps, dtype=torch.float64)
        self.betas = betas
        self.alpha_bar = torch.cumprod(1.0 - betas, dim=0)        # (N,) float64

    # ---- training ---------------------------------------------------------------------
    def sample_t(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        return torch.randint(0, self.n_train_steps, (n,), generator=generator)

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(ab_t) x0 + sqrt(1 - ab_t) eps.  t (B,) integer steps."""
        ab = self.alpha_bar.to(x0.device)[t].float().view(-1, *([1] * (x0.dim() - 1)))
        return ab.sqrt() * x0 + (1 - ab).sqrt() * noise

    # ---- sampling ---------------------------------------------------------------------
    def ddim_timesteps(self, n_steps: int) -> list[int]:
        """Evenly spaced descending timesteps, first = N-1, e.g. 999, 959, ... for 25 steps."""
        if not 1 <= n_steps <= self.n_train_steps:
            raise ValueError(f"steps must be in 1..{self.n_train_steps}; got {n_steps}")
        step = self.n_train_steps / n_steps
        return [int(round(self.n_train_steps - 1 - i * step)) for i in range(n_steps)]

    def step(self, x0_hat: torch.Tensor, t: int, t_prev: int, x_t: torch.Tensor) -> torch.Tensor:
        """One deterministic DDIM step (eta = 0) from t to t_prev (-1 = the clean sample)."""
        ab_t = float(self.alpha_bar[t])
        ab_p = float(self.alpha_bar[t_prev]) if t_prev >= 0 else 1.0
        eps = (x_t - math.sqrt(ab_t) * x0_hat) / math.sqrt(1.0 - ab_t)
        return math.sqrt(ab_p) * x0_hat + math.sqrt(1.0 - ab_p) * eps

    def sample(self, denoise: Denoiser, shape: tuple[int, ...], n_steps: int = 25,
               generator: torch.Generator | None = None, inpaint: InpaintTarget | None = None,
               tau: float = 0.8, guide: Guide | None = None) -> torch.Tensor:
        """DDIM sampling; returns x0.

        Inpainting (the paper's equation): while the step index is in the first ``tau``
        fraction of the steps (t >= tau), the masked features of x_t are replaced by
        sqrt(ab_t) z + sqrt(1 - ab_t) eps with fresh noise eps; afterwards they are left to the
        model (equivalently sqrt(ab_t) x0_hat|z + sqrt(1 - ab_t) eps, which DDIM already does).
        ``inpaint`` receives the fraction of steps done, so a target may carry its own tau;
        ``tau`` here is the default cut-off applied on top (1.0 leaves it to the targets).

        ``guide`` (x0-space guidance) corrects each x0 estimate before the DDIM step; the
        noise direction stays the network's (eps from its own x0), so the whole correction is
        carried into x_{t-1} and, at the last step, into the output.  None: the plain sampler."""
        x = torch.randn(shape, generator=generator)
        ts = self.ddim_timesteps(n_steps)
        x0_hat = None
        for i, t in enumerate(ts):
            done = i / n_steps
            if inpaint is not None and done < tau:
                z, m = inpaint(x0_hat, done)
                x = impose(x, z, m, float(self.alpha_bar[t]), torch.randn(shape, generator=generator))
            tt = torch.full((shape[0],), t, dtype=torch.long)
            x0_hat = denoise(x, tt)
            t_prev = ts[i + 1] if i + 1 < len(ts) else -1
            if guide is None:
                x = self.step(x0_hat, t, t_prev, x)
                continue
            guided = guide(x0_hat, done)
            ab_t = float(self.alpha_bar[t])
            ab_p = float(self.alpha_bar[t_prev]) if t_prev >= 0 else 1.0
            eps = (x - math.sqrt(ab_t) * x0_hat) / math.sqrt(1.0 - ab_t)
            x0_hat = guided
            x = math.sqrt(ab_p) * guided + math.sqrt(1.0 - ab_p) * eps
        return x


def impose(x_t: torch.Tensor, z: torch.Tensor, mask: torch.Tensor, alpha_bar_t: float,
           noise: torch.Tensor) -> torch.Tensor:
    """x_t with the masked entries replaced by a sample of q(x_t | z)."""
    noisy_z = math.sqrt(alpha_bar_t) * z + math.sqrt(1.0 - alpha_bar_t) * noise
    return torch.where(mask > 0, noisy_z, x_t)
