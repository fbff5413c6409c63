"""What every command of the kit shares: --help from the docstring, one-line errors, atomic
JSON, saved figures, "is there a screen?".

It lives in capture because capture is the kit's bottom layer (capture -> t2f -> sim /
drivers): every command, capture's own included, can import it without an upward arrow.
Nothing here knows about humans or dogs.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import NoReturn


def fail(prog: str, message: str, code: int = 2) -> NoReturn:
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


def write_json(path: str | os.PathLike, obj) -> None:
    """Write ``obj`` as indented JSON, creating the folder; atomically (a reader never sees
    half a file, an interrupted run leaves the previous one)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".part")
    tmp.write_text(json.dumps(obj, indent=2, default=float) + "\n")
    tmp.replace(p)


def save_figure(fig, path: str | os.PathLike, dpi: float | None = None, tight: bool = True) -> Path:
    """Lay out, write (creating the folder) and close a matplotlib figure; returns the path.
    Closing matters: a long evaluation draws dozens of figures."""
    import matplotlib.pyplot as plt
    p = Path(path)
    if tight:
        fig.tight_layout()
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, **({} if dpi is None else {"dpi": dpi}))
    plt.close(fig)
    return p


def has_display() -> bool:
    """A window can be opened (X11 or Wayland): without one a GLFW start kills the process."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


# ------------------------------------------------------------------ argparse type= validators
# Each is for ``type=``: argparse turns its ArgumentTypeError into "PROG: error: argument --X:
# MESSAGE" and exit 2, before any work starts.

def int_in(lo: int, hi: int):
    """An integer in lo..hi."""
    def parse(s: str) -> int:
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer in {lo}..{hi}; got {s!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be in {lo}..{hi}; got {s}")
        return v
    parse.__name__ = "integer"
    return parse


def float_in(lo: float, hi: float, lo_open: bool = False):
    """A finite number in [lo, hi] (or (lo, hi] with lo_open)."""
    rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"

    def parse(s: str) -> float:
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number in {rng}; got {s!r}") from None
        if not math.isfinite(v) or v > hi or v < lo or (lo_open and v == lo):
            raise argparse.ArgumentTypeError(f"must be a number in {rng}; got {s}")
        return v
    parse.__name__ = "number"
    return parse


def output_file(s: str) -> str:
    """A file to write: not an existing folder, and its folder (if it exists) is a folder.
    Checked here, not after a long run that would then fail on the write."""
    p = Path(s)
    if s.endswith(("/", os.sep)) or p.is_dir():
        raise argparse.ArgumentTypeError(f"{s} is a directory; give a file path")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise argparse.ArgumentTypeError(f"{s}: {parent} is not a directory")
            if not os.access(parent, os.W_OK):
                raise argparse.ArgumentTypeError(f"{s}: cannot write into {parent}")
            break
    return s


def output_path(s: str) -> Path:
    """output_file, as a Path."""
    return Path(output_file(s))
