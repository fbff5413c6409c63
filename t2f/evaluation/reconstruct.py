"""Reconstruction check: drive the generator with conditions taken from real dog clips.

Each window gets the ground truth's root xy and heading at its last frame (the sparse goal of
stage 1) and the ground-truth head orientation for every frame (stage 2); the rollout is
autoregressive from the clip's first 2 frames.  The conditions must be obeyed and the motion
must stay natural: we report target errors and foot sliding beside the ground truth's.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from t2f.convention import FPS
from t2f.dogmotion import DogMotion
from t2f.features import CONTEXT, WINDOW
from t2f.generator import Generator, WindowRequest
from t2f.metrics import foot_sliding, is_finite, window_target_errors
from t2f.rollout import run
from t2f.skeleton import DOG
from t2f.transfer.stream import postprocess


@dataclass
class GroundTruthDriver:
    gt: DogMotion
    n_frames: int

    def request(self, k: int, start: int, context: DogMotion) -> WindowRequest | None:
        last = start + WINDOW - 1
        if last >= min(self.n_frames, self.gt.n_frames):
            return None
        return WindowRequest(
            context_pos=context.positions, context_rot=context.rotations,
            context_contacts=context.contacts,
            target_xy=self.gt.positions[last, DOG.root, :2],
            target_heading=float(self.gt.heading()[last]),
            head_rot=self.gt.rotations[start:start + WINDOW, DOG.head])


def reconstruct_clip(gen: Generator, gt: DogMotion, seconds: float = 10.0, seed: int = 0,
                     footlock: bool = True, smooth: bool = True) -> tuple[DogMotion, dict]:
    """Roll out ``seconds`` of the clip; metrics of the post-processed output (as the kit
    ships it unless told otherwise), with the raw model output's foot sliding beside them."""
    n = min(gt.n_frames, int(round(seconds * FPS)) + CONTEXT)
    raw = run(gen, GroundTruthDriver(gt, n), gt.slice(0, CONTEXT), seed=seed)
    out = postprocess(raw, smooth, footlock)
    f = out.n_frames
    lasts = np.arange(WINDOW - 1, f, WINDOW - CONTEXT)
    lasts = lasts[lasts < f]
    d, h = window_target_errors(out, gt.positions[lasts, DOG.root, :2], gt.heading()[lasts], lasts)
    ref = gt.slice(0, f)
    return out, {
        "frames": int(f), "seconds": f / FPS, "finite": is_finite(out),
        "root_error_cm": (100 * d).tolist(), "heading_error_deg": h.tolist(),
        "root_error_cm_median": float(np.median(100 * d)),
        "heading_error_deg_median": float(np.median(h)),
        "foot_sliding_m_s": foot_sliding(out), "gt_foot_sliding_m_s": foot_sliding(ref),
        "foot_sliding_raw_m_s": foot_sliding(raw), "postprocess": {"smooth": smooth, "footlock": footlock},
    }
