"""FID between two sets of dog-motion windows, in the motion VAE's feature space.

Windows are cut from DogMotion clips (32 frames, sliding with a stride, 8 frames by default)
and canonicalised exactly like the training data (t2f.features.window_frame / to_window /
pack: the root on the floor at the window's first frame, x = heading); the features are the
VAE encoder's means.  FID = |mu_a - mu_b|^2 + tr(S_a + S_b - 2 (S_a S_b)^(1/2)) (Heusel et al.
2017), with scipy.linalg.sqrtm when scipy is installed, else an exact symmetric
eigen-decomposition: tr (S_a S_b)^(1/2) = sum sqrt(eig(S_a^(1/2) S_b S_a^(1/2))).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np
import torch

from t2f.dogmotion import DogMotion
from t2f.evaluation.vae import MOTION_CH, LoadedVAE
from t2f.features import WINDOW, pack, to_window, window_frame

DEFAULT_STRIDE = 8


def window_starts(n_frames: int, stride: int = DEFAULT_STRIDE) -> np.ndarray:
    """First frame of each window a clip of ``n_frames`` is cut into (none if shorter)."""
    return np.arange(0, n_frames - WINDOW + 1, stride)


def motion_windows(motion: DogMotion, stride: int = DEFAULT_STRIDE) -> torch.Tensor:
    """(F, J, ...) clip -> (N, 32, 243) float32 windows in their own window frame.  A clip
    shorter than a window gives none."""
    if stride < 1:
        raise ValueError(f"stride must be >= 1; got {stride}")
    if motion.n_frames < WINDOW:
        return torch.zeros(0, WINDOW, MOTION_CH)
    starts = window_starts(motion.n_frames, stride)
    idx = torch.from_numpy(starts[:, None] + np.arange(WINDOW)[None])       # (N, T)
    pos = torch.as_tensor(motion.positions, dtype=torch.float32)[idx]       # (N, T, J, 3)
    rot = torch.as_tensor(motion.rotations, dtype=torch.float32)[idx]       # (N, T, J, 3, 3)
    origin, yaw = window_frame(pos[:, 0, 0], rot[:, 0, 0])
    pos, rot = to_window(pos, rot, origin, yaw)
    return pack(pos, rot)


def clips_windows(motions: Iterable[DogMotion], stride: int = DEFAULT_STRIDE) -> torch.Tensor:
    ws = [motion_windows(m, stride) for m in motions]
    return torch.cat(ws) if ws else torch.zeros(0, WINDOW, MOTION_CH)


@dataclass
class Gaussian:
    mean: np.ndarray   # (D,)
    cov: np.ndarray    # (D, D)
    n: int

    @classmethod
    def fit(cls, feats: np.ndarray) -> "Gaussian":
        """feats (N, D), N >= 2."""
        feats = np.asarray(feats, dtype=np.float64)
        if feats.ndim != 2 or feats.shape[0] < 2:
            raise ValueError(f"need at least 2 feature vectors to fit a Gaussian; got shape {feats.shape}")
        return cls(feats.mean(0), np.cov(feats, rowvar=False), feats.shape[0])


def _trace_sqrt_product_eig(a: np.ndarray, b: np.ndarray) -> float:
    """tr (A B)^(1/2) for symmetric PSD A, B via eigen-decompositions (no scipy needed)."""
    w, v = np.linalg.eigh(a)
    ra = (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T                         # A^(1/2)
    m = ra @ b @ ra
    ev = np.linalg.eigvalsh(0.5 * (m + m.T))
    return float(np.sqrt(np.clip(ev, 0.0, None)).sum())


def _trace_sqrt_product_scipy(a: np.ndarray, b: np.ndarray) -> float:
    from scipy import linalg
    s = linalg.sqrtm(a @ b)
    if not np.isfinite(s).all():   # singular product: regularise slightly, as is customary
        eps = 1e-6 * np.eye(a.shape[0])
        s = linalg.sqrtm((a + eps) @ (b + eps))
    return float(np.real(np.trace(s)))


def frechet_distance(a: Gaussian, b: Gaussian, method: str = "auto") -> float:
    """Fréchet distance between two Gaussians.  method: auto (scipy if installed), scipy, eig."""
    if method not in ("auto", "scipy", "eig"):
        raise ValueError(f"method must be one of auto, scipy, eig; got {method!r}")
    if method == "auto":
        try:
            import scipy.linalg  # noqa: F401
            method = "scipy"
        except ImportError:
            method = "eig"
    tr = _trace_sqrt_product_scipy(a.cov, b.cov) if method == "scipy" else _trace_sqrt_product_eig(a.cov, b.cov)
    d = a.mean - b.mean
    return float(max(d @ d + np.trace(a.cov) + np.trace(b.cov) - 2.0 * tr, 0.0))


class FidScorer:
    """Scores sets of clips against a reference set with one VAE."""

    def __init__(self, vae: LoadedVAE, reference: Iterable[DogMotion], stride: int = DEFAULT_STRIDE):
        self.vae, self.stride = vae, stride
        self.ref_windows = clips_windows(reference, stride)
        self.ref = Gaussian.fit(vae.features(self.ref_windows))

    def features(self, motions: Iterable[DogMotion]) -> np.ndarray:
        return self.vae.features(clips_windows(motions, self.stride))

    def fid(self, motions: Iterable[DogMotion]) -> tuple[float, int]:
        """FID of the clips' windows against the reference, and the number of windows."""
        f = self.features(motions)
        return frechet_distance(Gaussian.fit(f), self.ref), int(f.shape[0])


# -------------------------------------------------------------------------------------------
# The content floor: how far real dog motion of the same content is from the reference.
# The reference (MANN validation windows) is two thirds dogs at rest (root slower than
# 0.3 m/s, most of them sitting or lying), so a set of walks scores a high FID however real
# its walks are.  Real MANN training windows drawn to the scored set's own mix of root speed
# and root height give the FID that content alone costs: what a perfectly natural generator
# would score on those inputs.

#: window root speed (m/s, start to end) and mean root height (m) bins of the content mix
FLOOR_SPEED_EDGES_M_S = (0.15, 0.3, 0.6, 1.0, 1.5, 2.0, 3.0)
FLOOR_HEIGHT_EDGES_M = (0.25, 0.38, 0.42, 0.44, 0.46, 0.48)


def window_content(motion: DogMotion, stride: int = DEFAULT_STRIDE) -> np.ndarray:
    """(N,) content bin of each window motion_windows cuts: root speed x root height."""
    starts = window_starts(motion.n_frames, stride)
    root = motion.positions[:, 0]
    speed = np.linalg.norm(root[starts + WINDOW - 1, :2] - root[starts, :2], axis=-1) * motion.fps / (WINDOW - 1)
    z = np.cumsum(np.r_[0.0, root[:, 2]])
    height = (z[starts + WINDOW] - z[starts]) / WINDOW
    return np.digitize(speed, FLOOR_SPEED_EDGES_M_S) * 100 + np.digitize(height, FLOOR_HEIGHT_EDGES_M)


class ContentFloor:
    """Real windows (MANN training clips) encoded once, to be drawn to any set's content mix:
    ``of(motions)`` is the FID of real windows drawn, with replacement, to the mix of
    ``motions``' windows (a bin no real window has takes its speed bin's).  ``features`` also
    give the real clips' own FID against the reference (the GT row), with no second pass."""

    def __init__(self, scorer: FidScorer, real: Iterable[DogMotion]):
        real = list(real)
        self.scorer = scorer
        self.features = scorer.features(real)
        self.bins = np.concatenate([window_content(m, scorer.stride) for m in real])

    def of(self, motions: Iterable[DogMotion], repeats: int = 5, seed: int = 0) -> dict:
        """The median FID over ``repeats`` draws, the draws, and the share of windows that
        found their own bin."""
        mk = np.concatenate([window_content(m, self.scorer.stride) for m in motions])
        if len(mk) < 2:
            raise ValueError(f"{len(mk)} window: the content floor needs at least 2")
        rng = np.random.default_rng(seed)
        pools, own = [], 0
        for k in np.unique(mk):
            pool = np.flatnonzero(self.bins == k)
            n = int(np.sum(mk == k))
            if len(pool):
                own += n
            else:
                pool = np.flatnonzero(self.bins // 100 == k // 100)
            pools.append((pool if len(pool) else np.arange(len(self.bins)), n))
        draws = []
        for _ in range(repeats):
            idx = np.concatenate([rng.choice(p, n, replace=True) for p, n in pools])
            draws.append(frechet_distance(Gaussian.fit(self.features[idx]), self.scorer.ref))
        return {"fid": float(np.median(draws)), "draws": draws, "own_bin_fraction": own / len(mk),
                "windows": int(len(mk))}
