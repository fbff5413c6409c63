"""The dog so far, on disk while t2f-live runs: a sidecar a killed run can be recovered from.

Why: the live BVH is written when the run ends, because smoothing and paw pinning
(t2f.transfer.stream.postprocess) work on the whole motion and a BVH header states its frame
count.  A run killed with SIGKILL (or a power cut of the process) never gets there, so every
generated chunk is also appended here, flushed as it comes; ``recover`` turns the file into the
BVH the run would have written (the same post-processing, from the first generated frame).

Format: a sequence of ``.npy`` records (numpy's own, one after the other in one file).  The first
is the header, JSON as uint8 (``MAGIC``, the frame rate, the post-processing); each next one is
a chunk, float32 (n, 1 + J*3 + J*9 + 4): the frame index, then positions (metres, Z up), global
rotations and paw contacts per frame.  Appending never rewrites what is there, so a kill leaves
at most a torn last record, which ``read`` drops.  ~160 KB per second of dog.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from t2f.convention import FPS
from t2f.dogmotion import DogMotion, save_dog_bvh
from t2f.skeleton import DOG

MAGIC = "t2f-live dog sidecar"
VERSION = 1
SUFFIX = ".partial"
_J = len(DOG.names)
_WIDTH = 1 + _J * 3 + _J * 9 + 4


class SidecarError(ValueError):
    """The file is not a sidecar t2f-live wrote, or holds no frame."""


def sidecar_path(bvh: str | Path) -> Path:
    """Where the sidecar of the BVH ``bvh`` goes: ``OUT.bvh.partial`` beside it."""
    p = Path(bvh)
    return p.with_name(p.name + SUFFIX)


class SidecarWriter:
    """Append-only writer: ``open(info)``, ``append(first_frame, motion)`` per chunk, ``close()``."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._f = None
        self.frames = 0

    def open(self, info: dict) -> "SidecarWriter":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = self.path.open("wb")
        head = {"format": MAGIC, "version": VERSION, "fps": FPS, **info}
        np.save(self._f, np.frombuffer(json.dumps(head).encode(), dtype=np.uint8))
        self._f.flush()
        return self

    def append(self, first_frame: int, motion: DogMotion) -> None:
        n = motion.n_frames
        con = motion.contacts if motion.contacts is not None else np.zeros((n, 4))
        rec = np.concatenate([np.arange(first_frame, first_frame + n, dtype=np.float64)[:, None],
                              motion.positions.reshape(n, -1), motion.rotations.reshape(n, -1), con], axis=1)
        np.save(self._f, rec.astype(np.float32))
        self._f.flush()          # in the OS's hands: survives the process being killed
        self.frames += n

    def close(self, remove: bool = False) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
        if remove:
            self.path.unlink(missing_ok=True)


def read(path: str | Path) -> tuple[dict, DogMotion]:
    """(header, the dog motion in the sidecar) -- raw, before post-processing.  A torn last
    record (the run was killed while writing it) is dropped."""
    p = Path(path)
    if not p.is_file():
        raise SidecarError(f"{p}: no such file")
    with p.open("rb") as f:
        try:
            head = json.loads(np.load(f, allow_pickle=False).tobytes())
        except (ValueError, EOFError, OSError, UnicodeDecodeError) as e:
            raise SidecarError(f"{p}: not a t2f-live sidecar ({type(e).__name__})") from None
        if not isinstance(head, dict) or head.get("format") != MAGIC:
            raise SidecarError(f"{p}: not a t2f-live sidecar (no {MAGIC!r} header)")
        if head.get("version") != VERSION:
            raise SidecarError(f"{p}: sidecar version {head.get('version')}; this kit reads {VERSION}")
        frames: dict[int, np.ndarray] = {}
        while True:
            try:
                rec = np.load(f, allow_pickle=False)
            except (ValueError, EOFError, OSError):
                break            # the end, or a record torn by the kill
            if rec.ndim != 2 or rec.shape[1] != _WIDTH:
                break
            for row in rec:
                frames[int(row[0])] = row[1:]
    if len(frames) < 2:
        raise SidecarError(f"{p}: holds {len(frames)} dog frame(s); a BVH needs 2 (the run was killed "
                           "before its first window)")
    idx = sorted(frames)
    data = np.stack([frames[i] for i in idx]).astype(np.float64)
    pos = data[:, : _J * 3].reshape(-1, _J, 3)
    rot = data[:, _J * 3: _J * 12].reshape(-1, _J, 3, 3)
    return head, DogMotion(pos, rot, float(head.get("fps", FPS)), data[:, _J * 12:])


def recover(path: str | Path, bvh: str | Path) -> DogMotion:
    """Write the BVH of the sidecar ``path`` to ``bvh``, post-processed as the run was told
    (smoothing, paw pinning); returns the motion written."""
    from t2f.transfer.stream import postprocess
    head, raw = read(path)
    m = postprocess(raw, bool(head.get("smooth", True)), bool(head.get("footlock", True)))
    save_dog_bvh(bvh, m)
    return m
