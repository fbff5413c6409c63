"""Arguments shared by the commands that run the generator."""
from __future__ import annotations

import argparse


def add_generator_args(p: argparse.ArgumentParser, threads: int = 2) -> None:
    """--checkpoints, --steps, --seed, --threads, --no-physics: how a command runs the generator."""
    p.add_argument("--checkpoints", default=None, help="folder with trajectory.pt and fullbody.pt")
    p.add_argument("--steps", type=int, default=25, help="DDIM steps (default 25)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=threads, help=f"torch threads (default {threads})")
    p.add_argument("--no-physics", action="store_true",
                   help="the paper's plain sampler, without physics guidance (t2f.physics)")
