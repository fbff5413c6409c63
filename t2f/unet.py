"""Temporal 1D U-Net in the CondMDI shape, shrunk for a 2-core CPU.

Residual blocks of Conv1d(k=5) -> GroupNorm(8) -> Mish (twice), a sinusoidal timestep embedding
through an MLP into every block as scale/shift, down/up-sampling by 2 with skip connections.
Conditions and their masks are concatenated to the noisy sample as input channels.  The
network predicts the clean sample x0.  It knows nothing of diffusion schedules or sampling.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn


@dataclass
class UNetConfig:
    x_ch: int                      # sample channels (output channels too)
    cond_ch: int                   # condition channels (the mask has as many)
    width: int = 96
    mults: tuple[int, ...] = (1, 2, 2)
    kernel: int = 5
    time_dim: int = 128

    def __post_init__(self):
        if self.width % 8:
            raise ValueError(f"width must be a multiple of 8 (GroupNorm(8)); got {self.width}")
        self.mults = tuple(self.mults)

    def to_dict(self) -> dict:
        return asdict(self)


#: named sizes, per stage (width, mults, time_dim); everything else as UNetConfig's defaults.
#: "small" is what the shipped checkpoints are (1.33 M / 3.13 M parameters, measured on the
#: 2-core CPU); "paper" is the CondMDI size the paper trained on a GPU (~235 M parameters:
#: 233 M stage 1, 235 M stage 2 in this block layout).
MODEL_CONFIGS: dict[str, dict[str, dict]] = {
    "small": {"trajectory": {"width": 64, "mults": (1, 2, 2), "time_dim": 128},
              "fullbody": {"width": 96, "mults": (1, 2, 2), "time_dim": 128}},
    "paper": {"trajectory": {"width": 512, "mults": (1, 2, 3, 4), "time_dim": 256},
              "fullbody": {"width": 512, "mults": (1, 2, 3, 4), "time_dim": 256}},
}


def model_config(name: str, stage: str) -> dict:
    """The named size ``name`` ("small" or "paper") of ``stage``: width, mults, time_dim."""
    if name not in MODEL_CONFIGS:
        raise ValueError(f"model must be one of {', '.join(MODEL_CONFIGS)}; got {name!r}")
    return dict(MODEL_CONFIGS[name][stage])


def config_name(unet: dict, stage: str) -> str:
    """The named size a checkpoint's ``unet`` dict is ("small", "paper"), or "custom"."""
    for name, per_stage in MODEL_CONFIGS.items():
        c = per_stage.get(stage)
        if c and all(tuple(unet.get(k, ())) == tuple(v) if k == "mults" else unet.get(k) == v for k, v in c.items()):
            return name
    return "custom"


def timestep_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal embedding of integer timesteps (B,) -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    a = t.float()[:, None] * freqs[None]
    return torch.cat([torch.sin(a), torch.cos(a)], dim=-1)


class ResBlock(nn.Module):
    def __init__(self, cin: int, cout: int, time_dim: int, k: int):
        super().__init__()
        self.conv1 = nn.Conv1d(cin, cout, k, padding=k // 2)
        self.norm1 = nn.GroupNorm(8, cout)
        self.conv2 = nn.Conv1d(cout, cout, k, padding=k // 2)
        self.norm2 = nn.GroupNorm(8, cout)
        self.act = nn.Mish()
        self.film = nn.Linear(time_dim, 2 * cout)
        self.skip = nn.Conv1d(cin, cout, 1) if cin != cout else nn.Identity()

    def film_of(self, temb: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(1 + scale, shift), each (B, cout, 1): what the timestep does to this block."""
        scale, shift = self.film(temb).unsqueeze(-1).chunk(2, dim=1)
        return 1 + scale, shift

    def forward(self, x: torch.Tensor, film: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:  # x (B, C, T)
        """``film``: this block's (1 + scale, shift), from :meth:`film_of`."""
        h = self.act(self.norm1(self.conv1(x)))
        scale1, shift = film
        h = h * scale1 + shift
        h = self.act(self.norm2(self.conv2(h)))
        return h + self.skip(x)


class TemporalUNet(nn.Module):
    def __init__(self, cfg: UNetConfig):
        super().__init__()
        self.cfg = cfg
        w, k = cfg.width, cfg.kernel
        self.time_mlp = nn.Sequential(nn.Linear(cfg.time_dim, cfg.time_dim * 2), nn.Mish(),
                                      nn.Linear(cfg.time_dim * 2, cfg.time_dim))
        chans = [w * m for m in cfg.mults]
        self.inp = nn.Conv1d(cfg.x_ch + 2 * cfg.cond_ch, w, k, padding=k // 2)
        self.down_blocks, self.downs = nn.ModuleList(), nn.ModuleList()
        c = w
        for i, co in enumerate(chans):
            self.down_blocks.append(ResBlock(c, co, cfg.time_dim, k))
            c = co
            if i < len(chans) - 1:
                self.downs.append(nn.Conv1d(c, c, 3, stride=2, padding=1))
        self.mid = ResBlock(c, c, cfg.time_dim, k)
        self.up_blocks, self.ups = nn.ModuleList(), nn.ModuleList()
        for i in reversed(range(len(chans) - 1)):
            self.ups.append(nn.ConvTranspose1d(c, c, 4, stride=2, padding=1))
            self.up_blocks.append(ResBlock(c + chans[i], chans[i], cfg.time_dim, k))
            c = chans[i]
        self.out = nn.Conv1d(c, cfg.x_ch, 1)

    def prepare(self, cond: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Inference helper: the input convolution is linear, so its condition part is the same
        at every sampling step.  Returns (x-part weight, condition features (B, width, T)) for
        ``forward(..., prepared=...)``: 25 steps then convolve only the sample's channels."""
        w = self.inp.weight
        wx = w[:, : self.cfg.x_ch].contiguous()
        wc = w[:, self.cfg.x_ch:].contiguous()
        c = torch.cat([cond * mask, mask], dim=-1).transpose(1, 2)
        return wx, nn.functional.conv1d(c, wc, self.inp.bias, padding=self.cfg.kernel // 2)

    def blocks(self) -> list[ResBlock]:
        """Every residual block, in the order of :meth:`films`."""
        return [*self.down_blocks, self.mid, *self.up_blocks]

    def films(self, t: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Inference helper: everything the timestep ``t`` (B,) does, one (1 + scale, shift) per
        block.  A sampler visits 25 fixed timesteps, so these can be computed once per step
        value and given to ``forward(..., films=...)`` (t2f.runtime's exported graphs do)."""
        temb = self.time_mlp(timestep_embedding(t, self.cfg.time_dim))
        return [b.film_of(temb) for b in self.blocks()]

    def forward(self, x_t: torch.Tensor, t: torch.Tensor | None, cond: torch.Tensor | None = None,
                mask: torch.Tensor | None = None, prepared: tuple | None = None,
                films: list | None = None) -> torch.Tensor:
        """x_t (B, T, x_ch), t (B,), cond/mask (B, T, cond_ch) -> x0 estimate (B, T, x_ch).
        T must be divisible by 2 ** (len(mults) - 1).  ``prepared`` (from :meth:`prepare`)
        replaces cond/mask, ``films`` (from :meth:`films`) replaces t."""
        fl = iter(films if films is not None else self.films(t))
        if prepared is None:
            h = self.inp(torch.cat([x_t, cond * mask, mask], dim=-1).transpose(1, 2))
        else:
            wx, cfeat = prepared
            h = nn.functional.conv1d(x_t.transpose(1, 2), wx, None, padding=self.cfg.kernel // 2) + cfeat
        skips = []
        for i, blk in enumerate(self.down_blocks):
            h = blk(h, next(fl))
            if i < len(self.downs):
                skips.append(h)
                h = self.downs[i](h)
        h = self.mid(h, next(fl))
        for up, blk in zip(self.ups, self.up_blocks):
            h = up(h)
            h = blk(torch.cat([h, skips.pop()], dim=1), next(fl))
        return self.out(h).transpose(1, 2)


def n_params(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())
