"""t2f-train: train one diffusion stage on the MANN dog data, or any folder of BVHs on its skeleton.

usage: t2f-train --stage trajectory|fullbody [--steps N] [--batch B] [--resume]
                 [--model small|paper] [--device auto|cpu|cuda] [--amp auto|bf16|fp16|off]
                 [--out DIR] [--threads K] [--max-minutes M] [--data DIR]
       torchrun --nproc_per_node N -m t2f.cli.train --stage ... (DistributedDataParallel)

Writes DIR/<stage>.pt (a plain dict: model, ema, optimizer, config, unet, normalizer, step,
history), DIR/<stage>.history.json, DIR/<stage>.log (JSON lines) and DIR/<stage>_loss.png;
checkpoints every --ckpt-every steps and on Ctrl-C, so a stopped run resumes with --resume.

--batch is the global batch: under torchrun each of the N processes trains on its own shard of
B/N windows of every step's batch (gloo on CPU, NCCL on CUDA, one GPU per process), and rank 0
alone writes the files.  A checkpoint resumes on any number of processes and on any device.
--model: small (the shipped sizes, 1.3 M / 3.1 M parameters) or paper (CondMDI size, ~235 M).
--device auto picks CUDA when there is a GPU; on CUDA --amp auto trains in bf16 (fp16 with loss
scaling where bf16 is not supported) with the fused AdamW.
--data DIR: any folder of BVH clips on the MANN dog skeleton (60 fps); a clip on another
skeleton is refused with what differs.  Validation clips: DIR/validation.txt (one name a line),
else the MANN split, else the last clips by name (~10 % of the frames).
"""
from __future__ import annotations

import sys

from capture.cliutil import doc_parser, fail


def main(argv: list[str] | None = None) -> int:
    ap = doc_parser("t2f-train", __doc__)
    ap.add_argument("--stage", required=True, help="trajectory (stage 1) or fullbody (stage 2)")
    ap.add_argument("--steps", type=int, default=20000, help="optimiser steps (default 20000)")
    ap.add_argument("--batch", type=int, default=64,
                    help="global batch: windows per step over all processes (default 64)")
    ap.add_argument("--model", default="small", help="named size: small (default) or paper")
    ap.add_argument("--width", type=int, default=0, help="U-Net base width (0 = the --model's)")
    ap.add_argument("--device", default="auto", help="auto (default: cuda when available), cpu or cuda")
    ap.add_argument("--amp", default="auto", help="CUDA autocast: auto (default), bf16, fp16 or off")
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--resume", action="store_true", help="continue from DIR/<stage>.pt")
    ap.add_argument("--out", default="runs", help="output folder (default runs/)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads per process (default 1)")
    ap.add_argument("--max-minutes", type=float, default=0.0, help="stop (and save) after M minutes")
    ap.add_argument("--ckpt-every", type=int, default=1000)
    ap.add_argument("--val-every", type=int, default=500)
    ap.add_argument("--log-every", type=int, default=50, help="history / log line every N steps (default 50)")
    ap.add_argument("--val-windows", type=int, default=512, help="fixed validation windows (default 512)")
    ap.add_argument("--normalizer-windows", type=int, default=20000,
                    help="windows the normaliser is fitted on (default 20000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=None,
                    help="folder of BVH clips on the MANN dog skeleton (default ../shared/data/mann)")
    a = ap.parse_args(argv)

    from t2f.data.mann import load_dataset
    from t2f.plots import plot_loss_curve
    from t2f.train import TrainConfig, checkpoint_path, resolve_device, train
    try:
        cfg = TrainConfig(stage=a.stage, steps=a.steps, batch=a.batch, model=a.model, width=a.width, lr=a.lr,
                          out=a.out, threads=a.threads, max_minutes=a.max_minutes, device=a.device,
                          amp=a.amp, ckpt_every=a.ckpt_every, val_every=a.val_every, log_every=a.log_every,
                          val_windows=a.val_windows, normalizer_windows=a.normalizer_windows, seed=a.seed,
                          data=a.data)
        resolve_device(cfg.device)          # --device cuda without CUDA: a one-line error, before any work
        ds = load_dataset(a.data)
        if not ds.clip_indices("val"):
            raise ValueError(f"{a.data or 'the data folder'}: no validation clip (add clips, or name one in "
                             "DIR/validation.txt)")
        if not ds.clip_indices("train"):
            raise ValueError(f"{a.data or 'the data folder'}: every clip is a validation clip; none left to train on")
    except (ValueError, FileNotFoundError) as e:
        fail("t2f-train", str(e))
    try:
        res = train(cfg, ds, resume=a.resume)
    except KeyboardInterrupt:
        print("t2f-train: interrupted; checkpoint saved, continue with --resume", file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError) as e:      # a resume of another size, an indivisible batch
        fail("t2f-train", str(e))
    if res["rank"] != 0:
        return 0
    png = checkpoint_path(cfg).with_name(f"{cfg.stage}_loss.png")
    plot_loss_curve(res["history"], png, title=f"{cfg.stage} ({res['n_params']:,} params)")
    print(f"stage {cfg.stage}: {res['step']} steps, checkpoint {res['checkpoint']}, loss curve {png} "
          f"({res['world_size']} process(es), {res['device']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
