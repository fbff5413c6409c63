"""Random 32-frame training windows from the processed dataset, as full feature vectors."""
from __future__ import annotations

import numpy as np
import torch

from t2f.data.mann import FPS, DogDataset, excluded_ranges
from t2f.features import WINDOW, mirror, pack, to_window, window_frame
from t2f.rotations import sixd_to_matrix


class WindowSampler:
    """Samples windows of one split.  ``batch(n)`` returns full features (n, 32, 247) in the
    window frame of each window's first context frame, mirrored at random when ``augment``."""

    def __init__(self, ds: DogDataset, split: str, seed: int = 0, augment: bool = True,
                 exclude: list[tuple[str, float, float]] | None = None):
        """``exclude``: (clip, start_s, end_s) stretches no window may overlap (default for the
        train split: t2f/splits/mann_exclude.txt; none for validation)."""
        self.ds, self.augment = ds, augment
        if exclude is None:
            exclude = excluded_ranges() if split == "train" else []
        starts = []
        self.excluded_windows = 0
        for c in ds.clip_indices(split):
            s0, n = int(ds.clip_start[c]), int(ds.clip_len[c])
            if n < WINDOW:
                continue
            st = np.arange(n - WINDOW + 1)
            keep = np.ones(len(st), dtype=bool)
            for name, a, b in exclude:
                if name == ds.clip_names[c] or ds.clip_names[c].startswith(name + "_"):
                    fa, fb = int(round(a * FPS)), int(round(b * FPS))
                    keep &= (st + WINDOW <= fa) | (st >= fb)
            self.excluded_windows += int((~keep).sum())
            starts.append(s0 + st[keep])
        if not starts:
            raise ValueError(f"split {split!r} has no clip of {WINDOW}+ frames")
        self.starts = np.concatenate(starts)
        self.rng = np.random.default_rng(seed)
        self.pos = torch.from_numpy(ds.positions)
        self.rot6d = torch.from_numpy(ds.rot6d)
        self.contacts = torch.from_numpy(ds.contacts)

    def __len__(self) -> int:
        return len(self.starts)

    def windows(self, starts: np.ndarray, mirror_mask: np.ndarray | None = None) -> torch.Tensor:
        idx = torch.from_numpy(starts[:, None] + np.arange(WINDOW)[None])      # (B, T)
        pos = self.pos[idx]                                                    # (B, T, J, 3)
        rot = sixd_to_matrix(self.rot6d[idx])                                  # (B, T, J, 3, 3)
        con = self.contacts[idx]                                               # (B, T, 4)
        origin, yaw = window_frame(pos[:, 0, 0], rot[:, 0, 0])
        pos, rot = to_window(pos, rot, origin, yaw)
        if mirror_mask is not None and mirror_mask.any():
            m = torch.from_numpy(mirror_mask)
            mp, mr, mc = mirror(pos[m], rot[m], con[m])
            pos[m], rot[m], con[m] = mp, mr, mc
        return pack(pos, rot, con)

    def batch(self, n: int) -> torch.Tensor:
        return self.batch_part(n, 0, n)

    def batch_part(self, n: int, lo: int, hi: int) -> torch.Tensor:
        """Windows ``lo:hi`` of the batch of ``n`` that ``batch(n)`` draws (the same random
        draws, so the stream stays in step): a distributed rank builds only its own shard of
        the global batch, and the ranks' shards together are exactly one process's batch."""
        s = self.rng.choice(self.starts, size=n)
        mm = self.rng.random(n) < 0.5 if self.augment else None
        return self.windows(s[lo:hi], None if mm is None else mm[lo:hi])

    def fixed(self, n: int, seed: int = 123) -> torch.Tensor:
        """A deterministic set of n windows (for validation losses and statistics)."""
        rng = np.random.default_rng(seed)
        s = rng.choice(self.starts, size=min(n, len(self.starts)), replace=False)
        return self.windows(np.sort(s))
