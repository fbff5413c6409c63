"""t2f-train: train one diffusion stage on the MANN dog data (CPU friendly).

usage: t2f-train --stage trajectory|fullbody [--steps N] [--batch B] [--resume]
                 [--out DIR] [--threads K] [--max-minutes M] [--data DIR]

Writes DIR/<stage>.pt (a plain dict: model, ema, optimizer, config, normalizer, step,
history), DIR/<stage>.history.json and DIR/<stage>_loss.png; checkpoints every
--ckpt-every steps and on Ctrl-C, so a stopped run resumes with --resume.
"""
from __future__ import annotations

import sys

from capture.cliutil import doc_parser, fail


def main(argv: list[str] | None = None) -> int:
    ap = doc_parser("t2f-train", __doc__)
    ap.add_argument("--stage", required=True, help="trajectory (stage 1) or fullbody (stage 2)")
    ap.add_argument("--steps", type=int, default=20000, help="optimiser steps (default 20000)")
    ap.add_argument("--batch", type=int, default=64, help="windows per step (default 64)")
    ap.add_argument("--width", type=int, default=0, help="U-Net base width (0 = stage default)")
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--resume", action="store_true", help="continue from DIR/<stage>.pt")
    ap.add_argument("--out", default="runs", help="output folder (default runs/)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--max-minutes", type=float, default=0.0, help="stop (and save) after M minutes")
    ap.add_argument("--ckpt-every", type=int, default=1000)
    ap.add_argument("--val-every", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=None, help="folder of MANN BVH clips (default ../shared/data/mann)")
    a = ap.parse_args(argv)

    from t2f.data.mann import load_dataset
    from t2f.plots import plot_loss_curve
    from t2f.train import TrainConfig, checkpoint_path, train
    try:
        cfg = TrainConfig(stage=a.stage, steps=a.steps, batch=a.batch, width=a.width, lr=a.lr,
                          out=a.out, threads=a.threads, max_minutes=a.max_minutes,
                          ckpt_every=a.ckpt_every, val_every=a.val_every, seed=a.seed)
        ds = load_dataset(a.data)
    except (ValueError, FileNotFoundError) as e:
        fail("t2f-train", str(e))
    try:
        res = train(cfg, ds, resume=a.resume)
    except KeyboardInterrupt:
        print("t2f-train: interrupted; checkpoint saved, continue with --resume", file=sys.stderr)
        return 130
    except FileNotFoundError as e:
        fail("t2f-train", str(e))
    png = checkpoint_path(cfg).with_name(f"{cfg.stage}_loss.png")
    plot_loss_curve(res["history"], png, title=f"{cfg.stage} ({res['n_params']:,} params)")
    print(f"stage {cfg.stage}: {res['step']} steps, checkpoint {res['checkpoint']}, loss curve {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
