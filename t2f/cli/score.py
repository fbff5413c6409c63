"""What the scoring commands share (t2f.cli.fid, t2f.cli.plausibility): finding the dog BVHs
of files and folders, loading them with a one-line verdict on a bad one, small formatting.

``fid`` scores clips against the MANN validation reference in-process (t2f.evaluation);
``plausibility`` runs every clip through ``t2f-sim`` as a subprocess.  Both add the whole-dog
floating figures straight from the BVH positions (t2f.evaluation.floating).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from capture.cliutil import fail

PROG = "t2f-eval"


def collect_bvhs(items: list[str]) -> list[tuple[str, Path, bool]]:
    """(name, path, explicit) for every BVH: files as named, folders searched recursively
    (name relative to the folder).  A missing path or a folder without BVH fails."""
    out: list[tuple[str, Path, bool]] = []
    for it in items:
        p = Path(it)
        if p.is_dir():
            found = sorted(q for q in p.rglob("*") if q.suffix.lower() == ".bvh" and q.is_file())
            if not found:
                fail(PROG, f"{p}: no .bvh files in this folder")
            out += [(str(q.relative_to(p)), q, False) for q in found]
        elif p.is_file():
            out.append((str(p), p, True))
        else:
            fail(PROG, f"{p}: no such file or folder")
    return out


def load_clip(path: Path):
    """A DogMotion, or ValueError with a one-line message naming the file."""
    from t2f.dogmotion import load_dog_bvh
    try:
        m = load_dog_bvh(path)
    except Exception as e:  # noqa: BLE001  (any broken file is one line, never a traceback)
        msg = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise ValueError(msg if str(path) in msg else f"{path}: {msg}") from None
    if m.n_frames == 0 or not np.isfinite(m.positions).all():
        raise ValueError(f"{path}: no frames or non-finite positions")
    return m


def warn(sub: str, msg: str) -> None:
    print(f"{PROG} {sub}: warning: {msg}", file=sys.stderr)


def write_text(path: str | os.PathLike, text: str) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)


def fmt_num(v, spec: str = ".3f", none: str = "-") -> str:
    return none if v is None else format(v, spec)


# --------------------------------------------------------------------------- fid
