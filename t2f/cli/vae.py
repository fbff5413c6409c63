"""Train the motion VAE whose encoder is the FID feature extractor (t2f.evaluation.vae).

usage: python -m t2f.cli.vae [--out t2f/checkpoints/motion_vae.pt] [--steps N]
                             [--batch B] [--seed S] [--threads T] [--data DIR]

examples:
  python -m t2f.cli.vae --out t2f/checkpoints/motion_vae.pt          # the shipped one (seed 0)
  python -m t2f.cli.vae --steps 200 --out /tmp/vae.pt                 # a quick check
"""
from __future__ import annotations

import sys
from pathlib import Path

import torch

from capture.cliutil import doc_parser, fail
from t2f.evaluation.vae import DEFAULT_PATH, TrainConfig, VAEConfig, train


def main(argv: list[str] | None = None) -> int:
    ap = doc_parser("python -m t2f.cli.vae", __doc__)
    d = TrainConfig()
    ap.add_argument("--out", default=str(DEFAULT_PATH), help="checkpoint to write")
    ap.add_argument("--steps", type=int, default=d.steps)
    ap.add_argument("--batch", type=int, default=d.batch)
    ap.add_argument("--lr", type=float, default=d.lr)
    ap.add_argument("--latent", type=int, default=VAEConfig.latent)
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--data", default=None, help="MANN BVH folder (default ../shared/data/mann)")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    try:
        ck = train(Path(a.out), TrainConfig(a.steps, a.batch, a.lr, a.seed), VAEConfig(latent=a.latent), a.data)
    except (FileNotFoundError, ValueError) as e:
        fail("python -m t2f.cli.vae", str(e))
    v = ck["val"]
    print(f"wrote {a.out}: step {ck['step']}, {ck['train_seconds']:.0f} s; validation reconstruction "
          f"mse {v['mse_normalised']:.4f} (normalised), joint position error {v['joint_position_error_cm']:.2f} cm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
