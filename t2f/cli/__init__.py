"""Command-line entry points, one module per verb, and what they share."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


def fail(prog: str, message: str, code: int = 2) -> "NoReturn":  # noqa: F821
    """Print a one-line error for a user mistake and exit (no traceback)."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    raise SystemExit(code)


def doc_parser(prog: str, doc: str, add_to=None, **kw) -> argparse.ArgumentParser:
    """An argument parser whose --help is the module docstring: its first paragraph as the
    description, the rest (usage notes, examples) as the epilog.  ``add_to``: a subparsers
    object to add the parser to (``prog`` is then the sub-command's name)."""
    parts = doc.split("\n\n")
    args = dict(description=parts[0], epilog="\n\n".join(parts[1:]),
                formatter_class=argparse.RawDescriptionHelpFormatter, **kw)
    if add_to is not None:
        return add_to.add_parser(prog, **args)
    return argparse.ArgumentParser(prog=prog, **args)


def add_generator_args(p: argparse.ArgumentParser, threads: int = 2) -> None:
    """--checkpoints, --steps, --seed, --threads: how a command runs the generator."""
    p.add_argument("--checkpoints", default=None, help="folder with trajectory.pt and fullbody.pt")
    p.add_argument("--steps", type=int, default=25, help="DDIM steps (default 25)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=threads, help=f"torch threads (default {threads})")


def write_json(path: str | os.PathLike, obj) -> None:
    """Write ``obj`` as indented JSON, creating the folder; atomically (a reader never sees
    half a file, an interrupted run leaves the previous one)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".part")
    tmp.write_text(json.dumps(obj, indent=2, default=float) + "\n")
    tmp.replace(p)
