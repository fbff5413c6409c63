"""Numbers and pictures of a capture run: stats dict, root/hand height plot."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from capture.cliutil import save_figure
from capture.human3d import HJ, HumanTrack


def _r(x: float, nd: int = 3) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), nd)


def present_runs(t_s: np.ndarray, present: np.ndarray) -> list[list[float]]:
    """[[start_s, end_s], ...] of the stretches with a person."""
    runs, start = [], None
    for t, p in zip(t_s, present):
        if p and start is None:
            start = t
        if not p and start is not None:
            runs.append([_r(start), _r(prev)])
            start = None
        prev = t
    if start is not None:
        runs.append([_r(start), _r(t_s[-1])])
    return runs


def hand_heights(track: HumanTrack) -> tuple[np.ndarray, np.ndarray]:
    """(T,) the higher wrist's height above the floor, and above its own shoulder (m)."""
    p = track.positions
    left = p[:, HJ["l_wrist"], 2] - p[:, HJ["l_shoulder"], 2]
    right = p[:, HJ["r_wrist"], 2] - p[:, HJ["r_shoulder"], 2]
    return np.fmax(p[:, HJ["l_wrist"], 2], p[:, HJ["r_wrist"], 2]), np.fmax(left, right)


def summarize(track: HumanTrack, pose_ms: list[float]) -> dict:
    """JSON-able summary of a clip's capture."""
    pres = track.present
    root = track.root_height_m[pres]
    hand, over = hand_heights(track)
    over = over[pres]
    ms = np.array([m for m in pose_ms if m > 0])
    d = {
        "frames": int(len(pres)),
        "duration_s": _r(track.t_s[-1] - track.t_s[0]) if len(pres) else 0.0,
        "person_fraction": _r(pres.mean()) if len(pres) else 0.0,
        "person_runs_s": present_runs(track.t_s, pres),
        "pose_ms_p50": _r(np.median(ms), 1) if ms.size else None,
        "pose_ms_p95": _r(np.percentile(ms, 95), 1) if ms.size else None,
        "camera_pitch_deg": _r(math.degrees(track.camera_pitch_rad), 1),
    }
    if root.size:
        med = float(np.median(root))
        d["root_height_m"] = {"p5": _r(np.percentile(root, 5)), "p50": _r(med),
                              "p95": _r(np.percentile(root, 95)), "max": _r(root.max())}
        d["root_rise_above_median_m"] = _r(root.max() - med)
        d["clearance_max_m"] = _r(np.nanmax(track.clearance_m[pres]))
        d["wrist_above_shoulder_fraction"] = _r(float(np.mean(over > 0)))
        d["wrist_above_shoulder_max_m"] = _r(float(np.nanmax(over)))
    return d


def save_small_png(image_bgr: np.ndarray, path: str | Path, height: int = 360, colours: int = 128) -> None:
    """A frame as a small PNG for docs: scaled to `height` px, palette of `colours`."""
    import cv2
    from PIL import Image

    k = height / image_bgr.shape[0]
    small = cv2.resize(image_bgr, (round(image_bgr.shape[1] * k), height), interpolation=cv2.INTER_AREA)
    rgb = Image.fromarray(cv2.cvtColor(small, cv2.COLOR_BGR2RGB))
    rgb.quantize(colors=colours, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)


def plot_track(track: HumanTrack, path: str | Path, title: str = "") -> None:
    """Root height, both wrist heights and presence over time (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = track.positions
    fig, ax = plt.subplots(figsize=(8, 3.2), dpi=100)
    t = track.t_s
    ax.fill_between(t, 0, 1, where=~track.present, transform=ax.get_xaxis_transform(), color="0.9",
                    step="mid", label="no person")
    ax.plot(t, track.root_height_m, color="k", lw=1.6, label="root (pelvis) height")
    ax.plot(t, p[:, HJ["l_wrist"], 2], color="tab:blue", lw=1, label="left wrist")
    ax.plot(t, p[:, HJ["r_wrist"], 2], color="tab:orange", lw=1, label="right wrist")
    ax.plot(t, np.fmax(p[:, HJ["l_shoulder"], 2], p[:, HJ["r_shoulder"], 2]), color="0.5", lw=0.8, ls="--",
            label="shoulder")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("height above floor (m)")
    ax.set_title(title or "capture")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower left", ncol=5)
    save_figure(fig, path)
