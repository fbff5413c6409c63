"""One readable training loop for either stage (nanoGPT-style: flat, EMA, plain-dict checkpoints).

Devices: CPU, or CUDA with bf16/fp16 autocast (the losses in fp32) and the fused AdamW.
Distributed: started by torchrun (WORLD_SIZE/RANK/LOCAL_RANK in the environment) it runs
DistributedDataParallel, gloo on CPU and NCCL on CUDA.  ``TrainConfig.batch`` is the global
batch: every random draw of a step (windows, mirroring, condition dropout, timesteps, noise) is
made for the global batch from the same seeded streams on every rank, and rank r builds and
trains on its own shard ``r*B : (r+1)*B`` of it.  So N processes see exactly the batches one
process would, and a checkpoint resumes on any number of processes (or devices) with the same
data stream.  Rank 0 alone validates and writes the checkpoint, the log and the history.
"""
from __future__ import annotations

import contextlib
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

from t2f.data.mann import DogDataset
from t2f.data.windows import WindowSampler
from t2f.diffusion import DiffusionSchedule
from t2f.features import Normalizer
from t2f.stages import STAGES, drop_groups, make_stage
from t2f.unet import MODEL_CONFIGS, TemporalUNet, UNetConfig, model_config, n_params

LOSS_WEIGHTS = {"recons": 1.0, "cond": 1.0, "fk": 0.5, "sliding": 0.5}

#: sizes chosen by measurement on the 2-core CPU (see the model card): the "small" config
DEFAULT_WIDTH = {k: v["width"] for k, v in MODEL_CONFIGS["small"].items()}
DEVICES = ("auto", "cpu", "cuda")
AMP = ("auto", "bf16", "fp16", "off")


@dataclass
class TrainConfig:
    stage: str
    steps: int = 20000
    batch: int = 64                     # the global batch: all ranks together
    lr: float = 3e-4
    warmup: int = 500
    weight_decay: float = 0.01
    model: str = "small"                # named size (t2f.unet.MODEL_CONFIGS): small | paper
    width: int = 0                      # 0 = the model config's
    mults: tuple[int, ...] = ()         # () = the model config's
    time_dim: int = 0                   # 0 = the model config's
    device: str = "auto"                # auto | cpu | cuda[:N]
    amp: str = "auto"                   # CUDA only: auto (bf16 where supported, else fp16) | bf16 | fp16 | off
    data: str | None = None             # the data folder (None: ../shared/data/mann)
    log_every: int = 50                 # history / log cadence (steps)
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
        named = model_config(self.model, self.stage)
        self.width = self.width or named["width"]
        self.mults = tuple(self.mults) or tuple(named["mults"])
        self.time_dim = self.time_dim or named["time_dim"]
        if not (self.device in ("auto", "cpu", "cuda") or self.device.startswith("cuda:")):
            raise ValueError(f"device must be one of {', '.join(DEVICES)}; got {self.device!r}")
        if self.amp not in AMP:
            raise ValueError(f"amp must be one of {', '.join(AMP)}; got {self.amp!r}")
        if self.log_every < 1:
            raise ValueError("log_every must be positive")

    def unet(self, stage) -> UNetConfig:
        return UNetConfig(x_ch=stage.x_ch, cond_ch=stage.cond_ch, width=self.width, mults=self.mults,
                          time_dim=self.time_dim)


class DeviceError(ValueError):
    """A device that is not there (``--device cuda`` without CUDA)."""


def resolve_device(name: str) -> torch.device:
    """auto -> cuda when available, else cpu; cuda without CUDA -> DeviceError."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cpu":
        return torch.device("cpu")
    if name == "cuda" or name.startswith("cuda:"):
        if not torch.cuda.is_available():
            why = "this torch is built without CUDA" if torch.version.cuda is None else "no CUDA GPU is visible"
            raise DeviceError(f"--device {name}: CUDA is not available ({why}, torch {torch.__version__}); "
                              "use --device cpu or auto")
        return torch.device(name)
    raise DeviceError(f"device must be one of {', '.join(DEVICES)}; got {name!r}")


def amp_dtype(amp: str, device: torch.device) -> torch.dtype | None:
    """The autocast dtype: None on CPU or with amp "off"; on CUDA bf16 where supported ("auto")."""
    if device.type != "cuda" or amp == "off":
        return None
    if amp == "auto":
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
    return {"bf16": torch.bfloat16, "fp16": torch.float16}[amp]


@dataclass
class Dist:
    """Where this process stands in a torchrun job (rank 0 of 1 without one)."""
    rank: int = 0
    world: int = 1
    local_rank: int = 0
    owns_group: bool = False            # this module initialised the process group

    @property
    def main(self) -> bool:
        return self.rank == 0


def setup_distributed(device: str) -> tuple[Dist, torch.device]:
    """Join the torchrun job described by the environment (gloo on CPU, NCCL on CUDA, one
    GPU per local rank); a plain run is rank 0 of 1 and starts nothing."""
    dev = resolve_device(device)
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Dist(), dev
    import torch.distributed as dist
    rank, local = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
    if dev.type == "cuda":
        dev = torch.device("cuda", local)
        torch.cuda.set_device(dev)
    owns = False
    if not dist.is_initialized():
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo")
        owns = True
    return Dist(rank, world, local, owns), dev


def _cpu(o):
    """A checkpoint's tensors on the CPU (a checkpoint loads on any device; no-op on CPU)."""
    if isinstance(o, torch.Tensor):
        return o.detach().cpu()
    if isinstance(o, dict):
        return {k: _cpu(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return type(o)(_cpu(v) for v in o)
    return o


def _loss_stage(name: str, norm: Normalizer, device: torch.device):
    """The stage whose losses run on ``device`` (its normaliser and bone offsets moved there)."""
    st = make_stage(name, Normalizer(norm.mean.to(device), norm.std.to(device)))
    for attr in ("offsets",):
        if hasattr(st, attr):
            setattr(st, attr, getattr(st, attr).to(device))
    return st


def fit_normalizer(train: WindowSampler, n: int, seed: int) -> Normalizer:
    rng_state = train.rng
    train.rng = np.random.default_rng(seed + 1000)
    x = torch.cat([train.batch(min(2048, n - i)) for i in range(0, n, 2048)])
    train.rng = rng_state
    return Normalizer.fit(x)


def build_model(stage, width: int, mults, time_dim: int = 128) -> TemporalUNet:
    return TemporalUNet(UNetConfig(x_ch=stage.x_ch, cond_ch=stage.cond_ch, width=width, mults=mults,
                                   time_dim=time_dim))


def checkpoint_path(cfg: TrainConfig) -> Path:
    return Path(cfg.out) / f"{cfg.stage}.pt"


def train(cfg: TrainConfig, ds: DogDataset, resume: bool = False, progress: bool = True) -> dict:
    dist_info, dev = setup_distributed(cfg.device)
    try:
        return _train(cfg, ds, resume, progress, dist_info, dev)
    finally:
        if dist_info.owns_group:
            import torch.distributed as dist
            dist.destroy_process_group()


def _train(cfg: TrainConfig, ds: DogDataset, resume: bool, progress: bool, dd: Dist, dev: torch.device) -> dict:
    if cfg.batch % dd.world:
        raise ValueError(f"the global batch ({cfg.batch}) must be divisible by the {dd.world} processes")
    lo, hi = dd.rank * cfg.batch // dd.world, (dd.rank + 1) * cfg.batch // dd.world   # this rank's shard
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)      # CPU: the same stream on every device and rank
    train_s = WindowSampler(ds, "train", seed=cfg.seed, augment=True)
    val_s = WindowSampler(ds, "val", seed=cfg.seed, augment=False)
    ckpt_file = checkpoint_path(cfg)
    if dd.main:
        ckpt_file.parent.mkdir(parents=True, exist_ok=True)
    sched = DiffusionSchedule(1000)
    dtype = amp_dtype(cfg.amp, dev)
    autocast = (lambda: torch.autocast("cuda", dtype=dtype)) if dtype is not None else contextlib.nullcontext

    state = None
    if resume:
        if not ckpt_file.is_file():
            raise FileNotFoundError(f"{ckpt_file}: nothing to resume from")
        state = torch.load(ckpt_file, map_location="cpu", weights_only=False)
        norm = Normalizer.from_state(state["normalizer"])
    else:
        norm = fit_normalizer(train_s, cfg.normalizer_windows, cfg.seed)
    stage = make_stage(cfg.stage, norm)                 # conditions, on the CPU
    lstage = stage if dev.type == "cpu" else _loss_stage(cfg.stage, norm, dev)
    model = TemporalUNet(cfg.unet(stage))
    if state is not None and state["unet"] != model.cfg.to_dict():
        raise ValueError(f"{ckpt_file} is a {state['unet']} U-Net; --model/--width ask for {model.cfg.to_dict()}")
    ema = copy.deepcopy(model).requires_grad_(False)
    step, history, wall0 = 0, {"step": [], "train": [], "val": [], "val_step": []}, 0.0
    if state is not None:
        model.load_state_dict(state["model"])
        ema.load_state_dict(state["ema"])
        step, history, wall0 = state["step"], state["history"], state.get("wall_s", 0.0)
        gen.set_state(state["rng"])
        train_s.rng = np.random.default_rng(cfg.seed + step)
    model.to(dev)
    ema.to(dev)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay,
                            **({"fused": True} if dev.type == "cuda" else {}))
    scaler = torch.amp.GradScaler("cuda") if dtype == torch.float16 else None
    if state is not None:
        opt.load_state_dict(state["optimizer"])         # moved onto the parameters' device
        if scaler is not None and state.get("grad_scaler"):
            scaler.load_state_dict(state["grad_scaler"])
    net = model
    if dd.world > 1:
        from torch.nn.parallel import DistributedDataParallel
        net = DistributedDataParallel(model, device_ids=[dev.index] if dev.type == "cuda" else None)

    if dd.main:
        val_x = stage.sample_from_full(norm.norm(val_s.fixed(cfg.val_windows)))
        val_gen = torch.Generator().manual_seed(1234)
        val_t = sched.sample_t(val_x.shape[0], val_gen)
        val_noise = torch.randn(val_x.shape, generator=val_gen)
        val_cond, val_mask = stage.make_cond(val_x, drop=False)
        val_xt = sched.q_sample(val_x, val_t, val_noise)
        val_x, val_t, val_cond, val_mask, val_xt = (v.to(dev) for v in (val_x, val_t, val_cond, val_mask, val_xt))

    def elapsed() -> float:
        """Seconds since the start; rank 0's clock on every rank under a wall-clock budget, so
        that all ranks use the same learning rate and stop at the same step."""
        e = time.perf_counter() - t_start
        if dd.world > 1 and cfg.max_minutes:
            import torch.distributed as dist
            v = torch.tensor([e], dtype=torch.float64, device=dev)
            dist.broadcast(v, 0)
            e = float(v.item())
        return e

    def lr_at(s: int, el: float) -> float:
        """Linear warm-up, then cosine decay to 10 %.  With a wall-clock budget the decay
        follows whichever runs out first, steps or minutes, so a CPU run that cannot reach
        ``steps`` in time still ends on a low learning rate."""
        if s < cfg.warmup:
            return cfg.lr * (s + 1) / cfg.warmup
        p = (s - cfg.warmup) / max(1, cfg.steps - cfg.warmup)
        if cfg.max_minutes:
            p = max(p, el / (cfg.max_minutes * 60))
        return cfg.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(1.0, p))))

    @torch.no_grad()
    def validate() -> float:
        ema.eval()
        with autocast():
            out = ema(val_xt, val_t, val_cond, val_mask)
        ls = lstage.losses(out.float(), val_x, val_cond, val_mask)
        return float(sum(LOSS_WEIGHTS[k] * v for k, v in ls.items()))

    log_file = ckpt_file.with_suffix(".log")

    def log(rec: dict) -> None:
        with open(log_file, "a") as f:
            f.write(json.dumps(rec) + "\n")

    def save(final: bool = False) -> None:
        if not dd.main:
            return
        ckpt = _cpu({
            "model": model.state_dict(), "ema": ema.state_dict(), "optimizer": opt.state_dict(),
            "config": asdict(cfg), "unet": model.cfg.to_dict(), "normalizer": norm.state(),
            "step": step, "history": history, "rng": gen.get_state(),
            "wall_s": wall0 + (time.perf_counter() - t_start), "n_params": n_params(model),
            "val_clips": ds.validation_names(), "final": final,
        })
        ckpt["run"] = {"world_size": dd.world, "device": str(dev), "amp": str(dtype).replace("torch.", "") if dtype else "fp32",
                       "per_rank_batch": hi - lo}
        if scaler is not None:
            ckpt["grad_scaler"] = scaler.state_dict()
        tmp = ckpt_file.with_name(ckpt_file.name + ".part")
        torch.save(ckpt, tmp)
        os.replace(tmp, ckpt_file)
        (ckpt_file.with_suffix(".history.json")).write_text(json.dumps(history))

    t_start = time.perf_counter()
    if dd.main:
        log({"event": "start", "step": step, "stage": cfg.stage, "model": cfg.model, "unet": model.cfg.to_dict(),
             "n_params": n_params(model), "world_size": dd.world, "device": str(dev),
             "amp": str(dtype) if dtype else "fp32", "global_batch": cfg.batch, "resume": bool(resume)})
    bar = tqdm(total=cfg.steps, initial=step, desc=f"train {cfg.stage}", unit="step",
               disable=not (progress and dd.main))
    run_loss, interval = None, []
    try:
        while step < cfg.steps:
            el = elapsed() if cfg.max_minutes else 0.0
            if cfg.max_minutes and el > cfg.max_minutes * 60:
                if dd.main:
                    print(f"t2f-train: wall-clock budget of {cfg.max_minutes} min reached at step {step}")
                break
            lr = lr_at(step, el)
            for gparam in opt.param_groups:
                gparam["lr"] = lr
            # every draw for the global batch, in the order one process makes them; this rank
            # keeps its shard lo:hi (one process: all of it, the same draws as ever)
            x0 = stage.sample_from_full(norm.norm(train_s.batch_part(cfg.batch, lo, hi)))
            cond, mask = stage.make_cond(x0, drop=False)
            keep = torch.ones(cfg.batch, 1, stage.cond_ch)
            drop_groups(keep, stage.groups, stage.dropout, gen)
            mask *= keep[lo:hi]
            t = sched.sample_t(cfg.batch, gen)[lo:hi]
            x_t = sched.q_sample(x0, t, torch.randn((cfg.batch, *x0.shape[1:]), generator=gen)[lo:hi])
            x0, cond, mask, t, x_t = (v.to(dev, non_blocking=True) for v in (x0, cond, mask, t, x_t))
            with autocast():
                out = net(x_t, t, cond, mask)
            ls = lstage.losses(out.float(), x0, cond, mask)
            loss = sum(LOSS_WEIGHTS[k] * v for k, v in ls.items())
            opt.zero_grad(set_to_none=True)
            if scaler is None:
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
                opt.step()
            else:
                scaler.scale(loss).backward()
                scaler.unscale_(opt)
                torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
                scaler.step(opt)
                scaler.update()
            with torch.no_grad():
                d = min(cfg.ema, (1 + step) / (10 + step))
                for pe, pm in zip(ema.parameters(), model.parameters()):
                    pe.lerp_(pm, 1 - d)
            step += 1
            lt = loss.detach()
            if dd.world > 1:                    # the global batch's loss: the ranks' mean
                import torch.distributed as dist
                dist.all_reduce(lt)
                lt = lt / dd.world
            lv = lt.item()
            if not math.isfinite(lv):
                raise FloatingPointError(f"loss became {lv} at step {step}")
            run_loss = lv if run_loss is None else 0.98 * run_loss + 0.02 * lv
            interval.append(lv)
            if step % cfg.log_every == 0:
                history["step"].append(step)
                history["train"].append(run_loss)
            val = None
            if dd.main and (step % cfg.val_every == 0 or step == cfg.steps):
                val = validate()
                history["val_step"].append(step)
                history["val"].append(val)
            if dd.main and (step % cfg.log_every == 0 or val is not None):
                rec = {"step": step, "loss": float(np.mean(interval)), "smoothed": run_loss, "lr": lr,
                       "wall_s": wall0 + time.perf_counter() - t_start}
                if val is not None:
                    rec["val"] = val
                log(rec)
                interval = []
            bar.update(1)
            bar.set_postfix(loss=f"{run_loss:.4f}", val=f"{history['val'][-1]:.4f}" if history["val"] else "-")
            if step % cfg.ckpt_every == 0:
                save()
    finally:
        bar.close()
        save(final=step >= cfg.steps)
    return {"step": step, "history": history, "n_params": n_params(model), "checkpoint": str(ckpt_file),
            "rank": dd.rank, "world_size": dd.world, "device": str(dev)}
