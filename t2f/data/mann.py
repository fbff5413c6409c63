"""The processed MANN dataset, cached on disk.

Each clip is parsed, despiked, converted to the kit convention (m, Z up, 60 fps) and labelled
with paw contacts.  The result (all clips concatenated) is cached as one ``.npz`` keyed by a
hash of the input files and of ``CODE_VERSION`` + the cleaning thresholds, so it rebuilds by
itself when either changes.
"""
from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from t2f.bvh import read_bvh
from t2f.convention import CM, FPS, yup_to_zup_points, yup_to_zup_rot
from t2f.data import SHARED_DIR, clean
from t2f.kinematics import fk_numpy
from t2f.rotations import matrix_to_6d
from t2f.skeleton import DOG

CODE_VERSION = "mann-v1"
SPLIT_FILE = Path(__file__).resolve().parents[1] / "splits" / "mann_validation.txt"
EXCLUDE_FILE = SPLIT_FILE.with_name("mann_exclude.txt")


def default_data_dir() -> Path:
    env = os.environ.get("T2F_MANN_DIR")
    if env:
        return Path(env)
    return SHARED_DIR / "data" / "mann"


def cache_dir() -> Path:
    env = os.environ.get("T2F_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "two2four"


def validation_clips() -> list[str]:
    names = []
    for line in SPLIT_FILE.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            names.append(line)
    return names


def excluded_ranges() -> list[tuple[str, float, float]]:
    """(clip, start_s, end_s) stretches never used as training windows (EXCLUDE_FILE)."""
    out = []
    for line in EXCLUDE_FILE.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, a, b = line.split()
            out.append((name, float(a), float(b)))
    return out


@dataclass
class DogDataset:
    """All clips concatenated along frames."""
    clip_names: list[str]
    clip_start: np.ndarray      # (C,) first frame of each clip
    clip_len: np.ndarray        # (C,)
    positions: np.ndarray       # (N, J, 3) float32, metres, world, Z up
    rot6d: np.ndarray           # (N, J, 6) float32, global rotations
    contacts: np.ndarray        # (N, 4) float32
    spikes_removed: np.ndarray  # (C,) spike frames fixed per clip
    build_seconds: float = 0.0
    cache_path: Path | None = None

    @property
    def n_frames(self) -> int:
        return int(self.clip_len.sum())

    def clip(self, name: str) -> slice:
        i = self.clip_names.index(name)
        s = int(self.clip_start[i])
        return slice(s, s + int(self.clip_len[i]))

    def motion(self, name: str):
        """One processed clip as a DogMotion (world, Z up, 60 fps, with contacts)."""
        from t2f.dogmotion import DogMotion
        from t2f.rotations import sixd_to_matrix
        sl = self.clip(name)
        return DogMotion(self.positions[sl].astype(np.float64),
                         sixd_to_matrix(self.rot6d[sl].astype(np.float64)), FPS,
                         self.contacts[sl].astype(np.float64))

    def clip_indices(self, split: str) -> list[int]:
        """Indices of clips in 'train', 'val' or 'all'."""
        val = set(validation_clips())
        if split == "all":
            return list(range(len(self.clip_names)))
        if split not in ("train", "val"):
            raise ValueError(f"split must be one of train, val, all; got {split!r}")
        want_val = split == "val"
        # an excerpt ("<clip>_excerpt") belongs to its clip's split
        return [i for i, n in enumerate(self.clip_names)
                if any(n == v or n.startswith(v + "_") for v in val) == want_val]


def process_clip(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Parse, despike, convert and label one MANN clip.

    Returns positions (F, J, 3), global rotations (F, J, 3, 3), contacts (F, 4) and the
    number of spike frames fixed."""
    bvh = read_bvh(path)
    if abs(bvh.fps - FPS) > 1e-3:
        raise ValueError(f"{path}: MANN clips are 60 fps, this one is {bvh.fps:.2f}")
    order = [bvh.index(n) for n in DOG.names]
    rot, trans = bvh.local_transforms()
    rot, trans = rot[:, order], trans[:, order]
    spikes = clean.find_spikes(rot, trans[:, 0] * CM)
    n_fixed = 0
    for _ in range(3):  # a fixed spike can reveal a neighbouring one
        if len(spikes) == 0:
            break
        n_fixed += len(spikes)
        rot, trans[:, 0] = clean.despike(rot, trans[:, 0], spikes)
        spikes = clean.find_spikes(rot, trans[:, 0] * CM)
    g_rot, g_pos = fk_numpy(rot, trans, DOG.parents)
    g_pos = yup_to_zup_points(g_pos) * CM
    g_rot = yup_to_zup_rot(g_rot)
    contacts = clean.paw_contacts(g_pos[:, list(DOG.paws)], FPS)
    return g_pos, g_rot, contacts, n_fixed


def _inputs_hash(files: list[Path]) -> str:
    h = hashlib.sha256()
    h.update(CODE_VERSION.encode())
    h.update(repr((clean.SPIKE_MIN_TURN_DEG, clean.SPIKE_ROOT_M, clean.SPIKE_RETURN_RATIO, clean.CONTACT_HEIGHT_M,
                   clean.CONTACT_SPEED_M_S, DOG.names)).encode())
    for f in files:
        h.update(f.name.encode())
        h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()[:16]


def load_dataset(data_dir: str | os.PathLike | None = None, use_cache: bool = True,
                 progress: bool = True) -> DogDataset:
    """Load the processed dataset, building (and caching) it when needed."""
    data_dir = Path(data_dir) if data_dir is not None else default_data_dir()
    if not data_dir.is_dir():
        raise FileNotFoundError(f"{data_dir}: no such data folder (expected the MANN BVH clips)")
    files = sorted(data_dir.glob("*.bvh"))
    if not files:
        raise FileNotFoundError(f"{data_dir}: no .bvh files")
    key = _inputs_hash(files)
    cpath = cache_dir() / f"mann_{key}.npz"
    if use_cache and cpath.is_file():
        try:
            return _from_npz(cpath)
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache rebuilds
    t0 = time.perf_counter()
    poss, rots, cons, lens, fixed = [], [], [], [], []
    for f in tqdm(files, desc="processing MANN clips", unit="clip", disable=not progress):
        p, r, c, n = process_clip(f)
        poss.append(p.astype(np.float32))
        rots.append(matrix_to_6d(r).astype(np.float32))
        cons.append(c)
        lens.append(p.shape[0])
        fixed.append(n)
    lens = np.array(lens)
    ds = DogDataset(
        clip_names=[f.stem for f in files], clip_start=np.concatenate([[0], np.cumsum(lens)[:-1]]),
        clip_len=lens, positions=np.concatenate(poss), rot6d=np.concatenate(rots),
        contacts=np.concatenate(cons), spikes_removed=np.array(fixed),
        build_seconds=time.perf_counter() - t0, cache_path=cpath)
    if use_cache:
        cpath.parent.mkdir(parents=True, exist_ok=True)
        tmp = cpath.with_name(cpath.stem + ".part.npz")
        np.savez(tmp, clip_names=np.array(ds.clip_names), clip_start=ds.clip_start,
                 clip_len=ds.clip_len, positions=ds.positions, rot6d=ds.rot6d,
                 contacts=ds.contacts, spikes_removed=ds.spikes_removed,
                 build_seconds=ds.build_seconds)
        os.replace(tmp, cpath)
    return ds


def _from_npz(path: Path) -> DogDataset:
    with np.load(path) as z:
        return DogDataset(
            clip_names=[str(s) for s in z["clip_names"]], clip_start=z["clip_start"],
            clip_len=z["clip_len"], positions=z["positions"], rot6d=z["rot6d"],
            contacts=z["contacts"], spikes_removed=z["spikes_removed"],
            build_seconds=float(z["build_seconds"]), cache_path=path)
