"""Pick MANN windows by behaviour (walk, trot, sit, lie, jump) from root speed / height stats.

The rules are plain thresholds on per-window statistics (metres, m/s, Z up) measured over the
46 MANN clips; ``pick_windows`` returns one window per behaviour, the best match by a score.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from t2f.convention import FPS
from t2f.dogmotion import DogMotion, load_dog_bvh
from t2f.skeleton import DOG

WINDOW_FRAMES = int(5 * FPS)        # 5 s
HOP_FRAMES = int(FPS)               # 1 s
#: a window whose four paws are all this high for most of it is on a platform, not the floor
_AIR_M, _ELEVATED_FRACTION = 0.08, 0.4


@dataclass(frozen=True)
class WindowStats:
    clip: str
    start: int
    stop: int
    speed_median: float             # root horizontal speed, m/s
    root_z_median: float            # m
    root_z_max: float
    nose_z_median: float            # Head_End height, m
    paws_air_fraction: float        # frames with all four paws above 8 cm

    @property
    def elevated(self) -> bool:
        return self.paws_air_fraction > _ELEVATED_FRACTION


def window_stats(motion: DogMotion, clip: str, start: int, stop: int) -> WindowStats:
    p = motion.positions[start:stop]
    speed = np.linalg.norm(np.diff(p[:, DOG.root, :2], axis=0), axis=1) * motion.fps
    air = p[:, list(DOG.paws), 2].min(axis=1) > _AIR_M
    return WindowStats(clip, start, stop, float(np.median(speed)), float(np.median(p[:, 0, 2])),
                       float(p[:, 0, 2].max()), float(np.median(p[:, DOG.index("Head_End"), 2])),
                       float(air.mean()))


def is_elevated(motion: DogMotion) -> bool:
    """The clip happens mostly above the floor (e.g. on a table)."""
    air = motion.positions[:, list(DOG.paws), 2].min(axis=1) > _AIR_M
    return bool(air.mean() > _ELEVATED_FRACTION)


#: behaviour -> (rule on a window, score: lower is better)
RULES = {
    "walk": (lambda w: w.root_z_median > 0.42 and 0.8 < w.speed_median < 1.3,
             lambda w: abs(w.speed_median - 1.0)),
    "trot": (lambda w: w.root_z_median > 0.40 and 1.8 < w.speed_median < 3.2,
             lambda w: abs(w.speed_median - 2.3)),
    "sit": (lambda w: w.speed_median < 0.05 and w.root_z_median < 0.13 and w.nose_z_median > 0.5,
            lambda w: -w.nose_z_median),
    "lie": (lambda w: w.speed_median < 0.05 and w.root_z_median < 0.13 and w.nose_z_median < 0.2,
            lambda w: w.nose_z_median),
    "jump": (lambda w: w.root_z_max > 0.7 and not w.elevated, lambda w: -w.root_z_max),
}
BEHAVIOURS = tuple(RULES)


def all_windows(data_dir: str | Path, frames: int = WINDOW_FRAMES, hop: int = HOP_FRAMES
                ) -> list[WindowStats]:
    """Sliding windows over every clip that happens on the floor (elevated clips left out)."""
    out = []
    for path in sorted(Path(data_dir).glob("*.bvh")):
        m = load_dog_bvh(path)
        if is_elevated(m):
            continue
        for a in range(0, m.n_frames - frames + 1, hop):
            out.append(window_stats(m, path.stem, a, a + frames))
    return out


def pick_windows(data_dir: str | Path, frames: int = WINDOW_FRAMES) -> dict[str, dict]:
    """behaviour -> window (clip, start, stop and the stats that chose it).  The jump window is
    re-centred on the highest root frame."""
    wins = all_windows(data_dir, frames)
    out = {}
    for name, (rule, score) in RULES.items():
        cands = [w for w in wins if rule(w)]
        if not cands:
            raise ValueError(f"no MANN window matches the {name!r} rule")
        best = min(cands, key=score)
        if name == "jump":
            m = load_dog_bvh(Path(data_dir) / f"{best.clip}.bvh")
            peak = int(np.argmax(m.positions[best.start:best.stop, 0, 2])) + best.start
            a = int(np.clip(peak - frames // 2, 0, m.n_frames - frames))
            best = window_stats(m, best.clip, a, a + frames)
        out[name] = asdict(best)
    return out
