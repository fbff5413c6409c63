"""A small motion VAE, trained on dog windows, whose encoder is the FID feature extractor.

Trained by ``python -m t2f.cli.vae [--out t2f/checkpoints/motion_vae.pt] [--steps N]
[--batch B] [--seed S] [--threads T] [--data DIR]``.

Input: 32-frame windows (60 fps, the generator's window length) of the training split,
canonicalised exactly like the generator's training data (t2f.features: every joint in the
frame of the root projected on the floor at the window's first frame, x = heading), with the
243 motion channels of the full feature vector: 27 joints x [position (3, metres), global
rotation 6D (6)].  The 4 contact labels are left out on purpose: they are labels, not motion,
and generated labels must not move the score.  Channels are normalised per channel with the
training windows' mean / std (t2f.features.Normalizer, stored in the checkpoint).  Training
windows are mirrored left/right at random (as for the generator).

Network: 1D convolutions over time, 243 x 32 -> 128 x 16 -> 128 x 8 -> Linear -> latent mean /
log-variance (64 dims) -> mirrored decoder.  Loss: mean squared error (normalised units) + a
small KL term (``beta`` x KL summed over the latent, divided by its size).  The checkpoint is a
plain dict (``model``, ``config``, ``normalizer``, ``val``, ``step``, ``seed``) of ~2.6 MB.
"""
from __future__ import annotations

import pickle
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from t2f.features import JOINT_CH, N_JOINTS, WINDOW, Normalizer

#: the motion channels of the full feature vector (contacts dropped)
MOTION_CH = N_JOINTS * JOINT_CH
DEFAULT_PATH = Path(__file__).resolve().parents[1] / "checkpoints" / "motion_vae.pt"


@dataclass
class VAEConfig:
    in_ch: int = MOTION_CH
    window: int = WINDOW
    width: int = 128
    latent: int = 64
    beta: float = 0.01

    def __post_init__(self):
        if self.window % 4:
            raise ValueError(f"window must be a multiple of 4 (two stride-2 stages); got {self.window}")
        if self.latent < 2 or self.width < 8:
            raise ValueError(f"latent >= 2 and width >= 8 needed; got {self.latent}, {self.width}")


class MotionVAE(nn.Module):
    def __init__(self, cfg: VAEConfig):
        super().__init__()
        self.cfg = cfg
        w, t4 = cfg.width, cfg.window // 4
        self.enc = nn.Sequential(
            nn.Conv1d(cfg.in_ch, w, 4, stride=2, padding=1), nn.Mish(),      # T -> T/2
            nn.Conv1d(w, w, 3, padding=1), nn.Mish(),
            nn.Conv1d(w, w, 4, stride=2, padding=1), nn.Mish(),              # T/2 -> T/4
            nn.Flatten(), nn.Linear(w * t4, 2 * cfg.latent))
        self.dec_in = nn.Linear(cfg.latent, w * t4)
        self.dec = nn.Sequential(
            nn.Mish(), nn.ConvTranspose1d(w, w, 4, stride=2, padding=1), nn.Mish(),
            nn.Conv1d(w, w, 3, padding=1), nn.Mish(),
            nn.ConvTranspose1d(w, w, 4, stride=2, padding=1), nn.Mish(),
            nn.Conv1d(w, cfg.in_ch, 3, padding=1))

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x (B, T, C) normalised -> mean, log-variance (B, latent)."""
        h = self.enc(x.transpose(1, 2))
        mu, logvar = h.chunk(2, dim=-1)
        return mu, logvar.clamp(-12.0, 8.0)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """z (B, latent) -> (B, T, C) normalised."""
        h = self.dec_in(z).unflatten(-1, (self.cfg.width, self.cfg.window // 4))
        return self.dec(h).transpose(1, 2)

    def forward(self, x: torch.Tensor, gen: torch.Generator | None = None):
        mu, logvar = self.encode(x)
        eps = torch.randn(mu.shape, generator=gen) if self.training else torch.zeros_like(mu)
        return self.decode(mu + eps * (0.5 * logvar).exp()), mu, logvar


def vae_loss(model: MotionVAE, x: torch.Tensor, gen: torch.Generator | None = None) -> tuple[torch.Tensor, dict]:
    rec, mu, logvar = model(x, gen)
    mse = (rec - x).pow(2).mean()
    kl = 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar).sum(-1).mean()
    return mse + model.cfg.beta * kl / model.cfg.latent, {"mse": float(mse.detach()), "kl": float(kl.detach())}


@dataclass
class LoadedVAE:
    model: MotionVAE
    norm: Normalizer
    info: dict

    @torch.inference_mode()
    def features(self, windows: torch.Tensor, batch: int = 512) -> np.ndarray:
        """Un-normalised motion windows (N, T, 243) -> encoder means (N, latent) float64."""
        out = [self.model.encode(self.norm.norm(windows[i:i + batch].float()))[0]
               for i in range(0, windows.shape[0], batch)]
        return torch.cat(out).double().numpy() if out else np.zeros((0, self.model.cfg.latent))


def load_vae(path: str | Path | None = None) -> LoadedVAE:
    path = Path(path) if path else DEFAULT_PATH
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no motion VAE checkpoint (train one with "
                                f"python -m t2f.cli.vae --out {path})")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=False)
        model = MotionVAE(VAEConfig(**ck["config"]))
        model.load_state_dict(ck["model"])
    except (pickle.UnpicklingError, EOFError, KeyError, RuntimeError, TypeError, ValueError) as e:
        raise ValueError(f"{path}: not a motion VAE checkpoint ({e})") from e
    model.eval().requires_grad_(False)
    return LoadedVAE(model, Normalizer.from_state(ck["normalizer"]), ck)


# ------------------------------------------------------------------------------------------
# training


@dataclass
class TrainConfig:
    steps: int = 2000
    batch: int = 64
    lr: float = 2e-3
    seed: int = 0
    val_windows: int = 1024
    norm_windows: int = 8192

    def __post_init__(self):
        if self.steps < 1 or self.batch < 2:
            raise ValueError(f"steps >= 1 and batch >= 2 needed; got {self.steps}, {self.batch}")


@torch.inference_mode()
def evaluate(model: MotionVAE, norm: Normalizer, x: torch.Tensor) -> dict:
    """Validation reconstruction error of un-normalised windows (N, T, 243), from the mean."""
    model.eval()
    rec = norm.denorm(model(norm.norm(x))[0])
    model.train()
    err_n = float((norm.norm(rec) - norm.norm(x)).pow(2).mean())
    pos = lambda t: t.unflatten(-1, (N_JOINTS, JOINT_CH))[..., :3]          # (N, T, J, 3)
    jpe = float((pos(rec) - pos(x)).norm(dim=-1).mean())
    return {"mse_normalised": err_n, "joint_position_error_cm": 100.0 * jpe}


def train(out: Path, tcfg: TrainConfig, vcfg: VAEConfig, data_dir: str | None = None) -> dict:
    from tqdm import tqdm

    from t2f.data.mann import load_dataset
    from t2f.data.windows import WindowSampler
    torch.manual_seed(tcfg.seed)
    ds = load_dataset(data_dir, progress=True)
    tr = WindowSampler(ds, "train", seed=tcfg.seed, augment=True)
    va = WindowSampler(ds, "val", seed=tcfg.seed, augment=False)
    norm = Normalizer.fit(tr.fixed(tcfg.norm_windows, seed=tcfg.seed)[..., :MOTION_CH])
    xval = va.fixed(tcfg.val_windows)[..., :MOTION_CH]
    model = MotionVAE(vcfg)
    opt = torch.optim.AdamW(model.parameters(), lr=tcfg.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, tcfg.lr, total_steps=tcfg.steps, pct_start=0.05)
    gen = torch.Generator().manual_seed(tcfg.seed)
    t0, run = time.perf_counter(), None
    bar = tqdm(range(1, tcfg.steps + 1), desc="train motion VAE", unit="step")
    step = 0
    try:
        for step in bar:
            loss, parts = vae_loss(model, norm.norm(tr.batch(tcfg.batch)[..., :MOTION_CH]), gen)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            sched.step()
            run = parts["mse"] if run is None else 0.98 * run + 0.02 * parts["mse"]
            bar.set_postfix(mse=f"{run:.4f}", kl=f"{parts['kl']:.1f}")
    except KeyboardInterrupt:
        print(f"interrupted at step {step}; saving what was trained", file=sys.stderr)
    val = evaluate(model, norm, xval)
    ck = {"model": model.state_dict(), "config": asdict(vcfg), "normalizer": norm.state(),
          "train": asdict(tcfg), "step": step, "seed": tcfg.seed, "val": val,
          "train_seconds": time.perf_counter() - t0, "train_mse_running": run,
          "features": "32-frame windows, 27 joints x [pos3, rot6d] in the window frame (243 ch)",
          "val_clips": [ds.clip_names[i] for i in ds.clip_indices("val")]}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".part")
    torch.save(ck, tmp)
    tmp.replace(out)
    return ck
