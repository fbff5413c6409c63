"""One readable training loop for either stage (nanoGPT-style: flat, EMA, plain-dict checkpoints)."""
from __future__ import annotations

import copy
import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from t2f.data.mann import DogDataset, validation_clips
from t2f.data.windows import WindowSampler
from t2f.diffusion import DiffusionSchedule
from t2f.features import Normalizer
from t2f.stages import STAGES, make_stage
from t2f.unet import TemporalUNet, UNetConfig, n_params

LOSS_WEIGHTS = {"recons": 1.0, "cond": 1.0, "fk": 0.5, "sliding": 0.5}

#: sizes chosen by measurement on the 2-core CPU (see the model card)
DEFAULT_WIDTH = {"trajectory": 64, "fullbody": 96}


@dataclass
class TrainConfig:
    stage: str
    steps: int = 20000
    batch: int = 64
    lr: float = 3e-4
    warmup: int = 500
    weight_decay: float = 0.01
    width: int = 0                      # 0 = DEFAULT_WIDTH[stage]
    mults: tuple[int, ...] = (1, 2, 2)
    ema: float = 0.999
    val_every: int = 500
    ckpt_every: int = 1000
    val_windows: int = 512
    seed: int = 0
    threads: int = 1
    out: str = "runs"
    max_minutes: float = 0.0            # 0 = no wall-clock limit
    normalizer_windows: int = 20000

    def __post_init__(self):
        if self.stage not in STAGES:
            raise ValueError(f"stage must be one of {', '.join(STAGES)}; got {self.stage!r}")
        if self.steps < 1 or self.batch < 1:
            raise ValueError("steps and batch must be positive")
        if self.width == 0:
            self.width = DEFAULT_WIDTH[self.stage]
        self.mults = tuple(self.mults)


def fit_normalizer(train: WindowSampler, n: int, seed: int) -> Normalizer:
    rng_state = train.rng
    train.rng = np.random.default_rng(seed + 1000)
    x = torch.cat([train.batch(min(2048, n - i)) for i in range(0, n, 2048)])
    train.rng = rng_state
    return Normalizer.fit(x)


def build_model(stage, width: int, mults) -> TemporalUNet:
    return TemporalUNet(UNetConfig(x_ch=stage.x_ch, cond_ch=stage.cond_ch, width=width, mults=mults))


def checkpoint_path(cfg: TrainConfig) -> Path:
    return Path(cfg.out) / f"{cfg.stage}.pt"


def train(cfg: TrainConfig, ds: DogDataset, resume: bool = False, progress: bool = True) -> dict:
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    train_s = WindowSampler(ds, "train", seed=cfg.seed, augment=True)
    val_s = WindowSampler(ds, "val", seed=cfg.seed, augment=False)
    ckpt_file = checkpoint_path(cfg)
    ckpt_file.parent.mkdir(parents=True, exist_ok=True)
    sched = DiffusionSchedule(1000)

    state = None
    if resume:
        if not ckpt_file.is_file():
            raise FileNotFoundError(f"{ckpt_file}: nothing to resume from")
        state = torch.load(ckpt_file, map_location="cpu", weights_only=False)
        norm = Normalizer.from_state(state["normalizer"])
    else:
        norm = fit_normalizer(train_s, cfg.normalizer_windows, cfg.seed)
    stage = make_stage(cfg.stage, norm)
    model = build_model(stage, cfg.width, cfg.mults)
    ema = copy.deepcopy(model).requires_grad_(False)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    step, history, wall0 = 0, {"step": [], "train": [], "val": [], "val_step": []}, 0.0
    if state is not None:
        model.load_state_dict(state["model"])
        ema.load_state_dict(state["ema"])
        opt.load_state_dict(state["optimizer"])
        step, history, wall0 = state["step"], state["history"], state.get("wall_s", 0.0)
        gen.set_state(state["rng"])
        train_s.rng = np.random.default_rng(cfg.seed + step)

    val_x = stage.sample_from_full(norm.norm(val_s.fixed(cfg.val_windows)))
    val_gen = torch.Generator().manual_seed(1234)
    val_t = sched.sample_t(val_x.shape[0], val_gen)
    val_noise = torch.randn(val_x.shape, generator=val_gen)
    val_cond, val_mask = stage.make_cond(val_x, drop=False)

    def lr_at(s: int) -> float:
        """Linear warm-up, then cosine decay to 10 %.  With a wall-clock budget the decay
        follows whichever runs out first, steps or minutes, so a CPU run that cannot reach
        ``steps`` in time still ends on a low learning rate."""
        if s < cfg.warmup:
            return cfg.lr * (s + 1) / cfg.warmup
        p = (s - cfg.warmup) / max(1, cfg.steps - cfg.warmup)
        if cfg.max_minutes:
            p = max(p, (time.perf_counter() - t_start) / (cfg.max_minutes * 60))
        return cfg.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(1.0, p))))

    @torch.no_grad()
    def validate() -> float:
        ema.eval()
        x_t = sched.q_sample(val_x, val_t, val_noise)
        out = ema(x_t, val_t, val_cond, val_mask)
        ls = stage.losses(out, val_x, val_cond, val_mask)
        return float(sum(LOSS_WEIGHTS[k] * v for k, v in ls.items()))

    def save(final: bool = False) -> None:
        ckpt = {
            "model": model.state_dict(), "ema": ema.state_dict(), "optimizer": opt.state_dict(),
            "config": asdict(cfg), "unet": model.cfg.to_dict(), "normalizer": norm.state(),
            "step": step, "history": history, "rng": gen.get_state(),
            "wall_s": wall0 + (time.perf_counter() - t_start), "n_params": n_params(model),
            "val_clips": validation_clips(), "final": final,
        }
        tmp = ckpt_file.with_name(ckpt_file.name + ".part")
        torch.save(ckpt, tmp)
        os.replace(tmp, ckpt_file)
        (ckpt_file.with_suffix(".history.json")).write_text(json.dumps(history))

    t_start = time.perf_counter()
    bar = tqdm(total=cfg.steps, initial=step, desc=f"train {cfg.stage}", unit="step", disable=not progress)
    run_loss = None
    try:
        while step < cfg.steps:
            if cfg.max_minutes and (time.perf_counter() - t_start) > cfg.max_minutes * 60:
                print(f"t2f-train: wall-clock budget of {cfg.max_minutes} min reached at step {step}")
                break
            for gparam in opt.param_groups:
                gparam["lr"] = lr_at(step)
            x0 = stage.sample_from_full(norm.norm(train_s.batch(cfg.batch)))
            cond, mask = stage.make_cond(x0, drop=True, gen=gen)
            t = sched.sample_t(x0.shape[0], gen)
            x_t = sched.q_sample(x0, t, torch.randn(x0.shape, generator=gen))
            out = model(x_t, t, cond, mask)
            ls = stage.losses(out, x0, cond, mask)
            loss = sum(LOSS_WEIGHTS[k] * v for k, v in ls.items())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            with torch.no_grad():
                d = min(cfg.ema, (1 + step) / (10 + step))
                for pe, pm in zip(ema.parameters(), model.parameters()):
                    pe.lerp_(pm, 1 - d)
            step += 1
            lv = loss.detach().item()
            if not math.isfinite(lv):
                raise FloatingPointError(f"loss became {lv} at step {step}")
            run_loss = lv if run_loss is None else 0.98 * run_loss + 0.02 * lv
            if step % 50 == 0:
                history["step"].append(step)
                history["train"].append(run_loss)
            if step % cfg.val_every == 0 or step == cfg.steps:
                history["val_step"].append(step)
                history["val"].append(validate())
            bar.update(1)
            bar.set_postfix(loss=f"{run_loss:.4f}", val=f"{history['val'][-1]:.4f}" if history["val"] else "-")
            if step % cfg.ckpt_every == 0:
                save()
    finally:
        bar.close()
        save(final=step >= cfg.steps)
    return {"step": step, "history": history, "n_params": n_params(model), "checkpoint": str(ckpt_file)}
