"""Whole-dog "floating": stretches in which no paw is near the floor, from positions alone.

A dog on flat ground always has a paw on (or within a few cm of) the floor, except in the
flight phase of a gallop or a jump.  Real MANN dogs on flat ground float in at most 3.3 % of
a clip's frames and at most 1.1 s in a row (REAL_MAX_FRACTION, REAL_MAX_LONGEST_S); a
generated clip well above that hovers.  No simulator: the paws are the End Sites DOG.paws of
a DogMotion (metres, Z up, the floor at z = 0).
"""
from __future__ import annotations

import numpy as np

from t2f.ground import FLIGHT_M, G_M_S2, runs
from t2f.skeleton import DOG

#: a paw End Site within this height of the floor counts as supporting the dog
FLOAT_THRESHOLD_M = FLIGHT_M
#: the most the real MANN clips (flat ground) float: fraction of a clip, longest stretch (s)
REAL_MAX_FRACTION = 0.033
REAL_MAX_LONGEST_S = 1.1
#: the issue's bar for generated clips: at most this share of frames off the floor outside a
#: ballistic flight
MAX_FRACTION = 0.05
#: slack on a flight's ballistic duration (s): take-off and landing frames, a paw End Site
#: leaving the 3 cm band a frame before the root starts to rise
BALLISTIC_SLACK_S = 0.1


def floating(motion, threshold_m: float = FLOAT_THRESHOLD_M) -> dict:
    """Floating figures of one clip.

    motion: anything with ``positions`` (F, 27, 3) metres, Z up, and ``fps`` (a DogMotion).
    Returns ``fraction`` (of frames where every paw is higher than ``threshold_m``),
    ``longest_s`` (the longest such run of consecutive frames, seconds) and
    ``paws_median_height_m`` (median height of each paw, order DOG.paws: front left, front
    right, hind left, hind right).  A clip without frames gives zeros."""
    paws = np.asarray(motion.positions)[:, list(DOG.paws), 2]               # (F, 4)
    f = paws.shape[0]
    if f == 0:
        return {"fraction": 0.0, "longest_s": 0.0, "paws_median_height_m": [0.0] * len(DOG.paws)}
    off = np.min(paws, axis=1) > threshold_m                                 # (F,) no paw down
    longest = max((b - a for a, b in runs(off)), default=0)
    return {"fraction": float(off.mean()), "longest_s": float(longest / float(motion.fps)),
            "paws_median_height_m": [float(v) for v in np.median(paws, axis=0)]}


def airborne(motion, threshold_m: float = FLOAT_THRESHOLD_M) -> dict:
    """Each stretch with no paw within ``threshold_m`` of the floor, judged against ballistics:
    a body that leaves the floor and rises H (root height above its height at take-off) can
    stay up for at most 2 sqrt(2 H / g) (+ BALLISTIC_SLACK_S).  Longer is hovering, which no
    real dog does.  Returns ``stretches`` [{start_s, seconds, rise_m, ballistic_s, ok}],
    ``hover_fraction`` (frames in stretches that are not ballistic, over all frames) and
    ``ok`` (hover_fraction <= MAX_FRACTION and no stretch over its ballistic time)."""
    pos = np.asarray(motion.positions)
    paws = pos[:, list(DOG.paws), 2]
    root = pos[:, DOG.root, 2]
    fps = float(motion.fps)
    off = paws.min(axis=1) > threshold_m if len(paws) else np.zeros(0, bool)
    out, hover = [], 0
    for a, b in runs(off):
        rise = float(root[a:b].max() - root[max(a - 1, 0)])
        allowed = 2 * np.sqrt(2 * max(rise, 0.0) / G_M_S2) + BALLISTIC_SLACK_S
        ok = (b - a) / fps <= allowed
        hover += 0 if ok else b - a
        out.append({"start_s": a / fps, "seconds": (b - a) / fps, "rise_m": rise, "ballistic_s": float(allowed),
                    "ok": bool(ok)})
    frac = hover / max(len(off), 1)
    return {"stretches": out, "hover_fraction": float(frac),
            "ok": bool(frac <= MAX_FRACTION and all(r["ok"] for r in out))}
