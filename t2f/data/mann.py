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

from t2f.bvh import Bvh, read_bvh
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
    #: validation clip names; None: the MANN split (t2f/splits/mann_validation.txt)
    validation: list[str] | None = None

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

    def validation_names(self) -> list[str]:
        return list(self.validation) if self.validation is not None else validation_clips()

    def clip_indices(self, split: str) -> list[int]:
        """Indices of clips in 'train', 'val' or 'all'."""
        val = set(self.validation_names())
        if split == "all":
            return list(range(len(self.clip_names)))
        if split not in ("train", "val"):
            raise ValueError(f"split must be one of train, val, all; got {split!r}")
        want_val = split == "val"
        # an excerpt ("<clip>_excerpt") belongs to its clip's split
        return [i for i, n in enumerate(self.clip_names)
                if any(n == v or n.startswith(v + "_") for v in val) == want_val]


class SkeletonError(ValueError):
    """A BVH that is not on the MANN dog skeleton; the message says what differs."""


#: a rest offset may differ from MANN's by this much (cm, file units) and still count as MANN
OFFSET_TOL_CM = 0.5


def skeleton_differences(bvh: Bvh) -> list[str]:
    """What differs between ``bvh``'s skeleton and the MANN dog's (empty: it matches):
    node count, missing / unexpected joint names, parents (hierarchy), rest offsets."""
    names, parents, offsets = bvh.names, bvh.parents, bvh.offsets
    want = set(DOG.names)
    out = []
    if len(names) != DOG.n_joints:
        out.append(f"{len(names)} nodes, MANN has {DOG.n_joints} (21 joints + 6 End Sites)")
    missing = [n for n in DOG.names if n not in names]
    extra = [n for n in names if n not in want]
    if missing:
        out.append(f"missing {len(missing)} MANN joint(s): " + _few(missing))
    if extra:
        out.append(f"{len(extra)} joint(s) MANN does not have: " + _few(extra))
    wrong_parent, wrong_offset = [], []
    for j, n in enumerate(DOG.names):
        if n not in names:
            continue
        i = names.index(n)
        p_file = names[parents[i]] if parents[i] >= 0 else None
        p_dog = DOG.names[DOG.parents[j]] if DOG.parents[j] >= 0 else None
        if p_file != p_dog:
            wrong_parent.append(f"{n} (parent {p_file or 'none'}, MANN: {p_dog or 'none'})")
        elif p_dog is not None:
            d = float(np.abs(offsets[i] - DOG.offsets_file[j]).max())
            if d > OFFSET_TOL_CM:
                wrong_offset.append(f"{n} ({d:.1f} cm)")
    if wrong_parent:
        out.append("different hierarchy: " + _few(wrong_parent))
    if wrong_offset:
        out.append(f"rest offsets differ by more than {OFFSET_TOL_CM} cm (other bone lengths): "
                   + _few(wrong_offset))
    return out


def _few(items: list[str], n: int = 6) -> str:
    return ", ".join(items[:n]) + (f" and {len(items) - n} more" if len(items) > n else "")


def check_skeleton(bvh: Bvh, path: str | os.PathLike) -> None:
    """Raise SkeletonError naming what differs when ``bvh`` is not on the MANN dog skeleton."""
    diffs = skeleton_differences(bvh)
    if diffs:
        raise SkeletonError(f"{path}: not the MANN dog skeleton (training data must be on it: "
                            f"Hips, Spine, Spine1, Neck, Head, ...): " + "; ".join(diffs))


def process_clip(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Parse, despike, convert and label one MANN clip.

    Returns positions (F, J, 3), global rotations (F, J, 3, 3), contacts (F, 4) and the
    number of spike frames fixed."""
    bvh = read_bvh(path)
    check_skeleton(bvh, path)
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


#: a folder's own validation split: clip names (file stems), one a line, # comments
FOLDER_SPLIT = "validation.txt"


def choose_validation(data_dir: Path, names: list[str], lens) -> list[str] | None:
    """The validation clips of a data folder: DIR/validation.txt when there is one; the MANN
    split (None) when any clip is a MANN validation clip or an excerpt of one; otherwise the
    last clips by name until ~10 % of the frames (never every clip)."""
    f = data_dir / FOLDER_SPLIT
    if f.is_file():
        want = [ln.split("#", 1)[0].strip() for ln in f.read_text().splitlines()]
        return [w for w in want if w]
    mann = validation_clips()
    if any(n == v or n.startswith(v + "_") for n in names for v in mann):
        return None
    by_name = sorted(zip(names, (int(k) for k in lens)), reverse=True)
    total, out, held = sum(k for _, k in by_name), [], 0
    for n, k in by_name[: len(by_name) - 1]:       # at least one clip stays for training
        if held >= 0.1 * total:
            break
        out.append(n)
        held += k
    return sorted(out)


def load_dataset(data_dir: str | os.PathLike | None = None, use_cache: bool = True,
                 progress: bool = True) -> DogDataset:
    """Load the processed dataset, building (and caching) it when needed.  Every clip must be on
    the MANN dog skeleton (SkeletonError says what differs otherwise)."""
    data_dir = Path(data_dir) if data_dir is not None else default_data_dir()
    ds = _load(data_dir, use_cache, progress)
    ds.validation = choose_validation(data_dir, ds.clip_names, ds.clip_len)
    return ds


def _load(data_dir: Path, use_cache: bool, progress: bool) -> DogDataset:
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
    check_skeleton(read_bvh(files[0]), files[0])   # a folder on another skeleton: one line, before the bar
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
