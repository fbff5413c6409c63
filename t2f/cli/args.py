"""Arguments shared by the commands that run the generator, and their validators.

The generic validators (int_in, float_in, output_file, output_path) live in capture.cliutil so
that every command can use them; they are re-exported here."""
from __future__ import annotations

import argparse
import math

from capture.cliutil import float_in, int_in, output_file, output_path

__all__ = ["add_generator_args", "add_runtime_arg", "float_in", "gamma_arg", "int_in", "mode_arg", "output_file", "output_path",
           "seed_arg", "steps_arg", "tau_arg", "threads_arg"]


def add_generator_args(p: argparse.ArgumentParser, threads: int = 1) -> None:
    """--checkpoints, --steps, --seed, --threads, --no-physics: how a command runs the generator."""
    p.add_argument("--checkpoints", default=None, help="folder with trajectory.pt and fullbody.pt")
    p.add_argument("--steps", type=steps_arg, default=25, help=f"DDIM steps, {STEPS_RANGE[0]}..{STEPS_RANGE[1]} (default 25)")
    p.add_argument("--seed", type=seed_arg, default=0, help=f"random seed, 0..{SEED_RANGE[1]}")
    p.add_argument("--threads", type=threads_arg, default=threads, help=f"torch threads (default {threads})")
    p.add_argument("--no-physics", action="store_true",
                   help="the paper's plain sampler, without physics guidance (t2f.physics)")


def add_runtime_arg(p: argparse.ArgumentParser) -> None:
    """--runtime torch|onnx: where the generator's networks run (t2f.runtime).  The default
    (None) is the fastest installed; ``t2f.runtime.resolve_runtime`` says when it fell back."""
    from t2f.runtime import RUNTIMES
    p.add_argument("--runtime", default=None, choices=RUNTIMES,
                   help="generator networks on ONNX Runtime (~1.5x faster on a CPU) or torch eager (the "
                        "reference); default: onnx when onnxruntime is installed, else torch (with a note). "
                        "Outputs agree to ~1e-5")


# ------------------------------------------------------------------ argparse type= validators
# Each returns a function for ``type=``: argparse turns its ArgumentTypeError into
# "PROG: error: argument --X: MESSAGE" and exit 2, before any work starts.

#: the valid ranges, named in the messages
STEPS_RANGE = (1, 1000)           # DDIM steps: the schedule has 1000 training steps
THREADS_RANGE = (1, 256)
SEED_RANGE = (0, 2 ** 32 - 1)     # numpy's and torch's seeds; the rollout adds the window index
GAMMA_RANGE = (0.0, 5.0)          # locomotion scale: the presets use 0.2..1.5, speed is capped
TAU_RANGE = (0.0, 1.0)


steps_arg = int_in(*STEPS_RANGE)
threads_arg = int_in(*THREADS_RANGE)
seed_arg = int_in(*SEED_RANGE)
gamma_arg = float_in(*GAMMA_RANGE, lo_open=True)
tau_arg = float_in(*TAU_RANGE)


def mode_arg(s: str) -> str:
    """A --mode spec (t2f.transfer.modes.parse_mode_spec) whose time ranges are finite, not
    negative and do not overlap."""
    from t2f.transfer.modes import parse_mode_spec
    try:
        _, ranges = parse_mode_spec(s)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    for a, b, m in ranges:
        if not (math.isfinite(a) and math.isfinite(b)) or a < 0:
            raise argparse.ArgumentTypeError(f"mode range {a:g}:{b:g}={m}: times must be finite seconds >= 0")
    ordered = sorted(ranges)
    for (a0, b0, m0), (a1, b1, m1) in zip(ordered, ordered[1:]):
        if a1 < b0 - 1e-9:
            raise argparse.ArgumentTypeError(
                f"mode ranges {a0:g}:{b0:g}={m0} and {a1:g}:{b1:g}={m1} overlap; "
                "each moment may have one mode")
    return s
