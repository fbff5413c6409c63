"""Offline retargeting of a human clip, with its metrics and plot."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from capture.cliutil import save_figure
from t2f.convention import FPS
from t2f.dogmotion import DogMotion, root_heading
from t2f.features import NEW_FRAMES, WINDOW
from t2f.generator import Generator
from t2f.human import HumanMotion
from t2f.metrics import foot_sliding, heading_error_deg, is_finite
from t2f.skeleton import DOG
from t2f.transfer.modes import mode_ranges
from t2f.transfer.presets import Mode
from t2f.transfer.stream import TransferStream


@dataclass
class RetargetResult:
    dog: DogMotion
    stream: TransferStream
    metrics: dict


def retarget(gen: Generator, human: HumanMotion, mode: str = "auto", gamma: float | None = None,
             seed: int = 0, progress: bool = False, on_window=None, footlock: bool = True,
             smooth: bool = True, start: str = "stand") -> RetargetResult:
    """Retarget a whole clip (60 fps) from a default ``start`` pose (stand / sit, taken from
    MANN).  ``on_window(dog_frames)`` sees every completed window (used to write partial
    output as it goes)."""
    st = TransferStream(gen, mode=mode, gamma=gamma, seed=seed, footlock=footlock, smooth=smooth, start=start)
    t0 = time.perf_counter()
    n = human.n_frames
    bar = tqdm(total=n, desc="retarget", unit="frame", disable=not progress)
    for i in range(n):
        for w in st.push(human.positions[i], i / FPS):
            if on_window:
                on_window(w.motion)
        bar.update(1)
    for w in st.flush():
        if on_window:
            on_window(w.motion)
    bar.close()
    dog = st.motion()
    wall = time.perf_counter() - t0
    res = RetargetResult(dog, st, metrics(dog, st, human, wall))
    res.metrics["postprocess"] = {"smooth": smooth, "footlock": footlock}
    res.metrics["foot_sliding_raw_m_s"] = foot_sliding(st.motion(post=False))
    return res


def metrics(dog: DogMotion, st: TransferStream, human: HumanMotion, wall: float) -> dict:
    f = dog.n_frames
    lasts = np.arange(WINDOW - 1, f, NEW_FRAMES)
    path = np.array(st.path[:f]) if st.path else np.repeat(dog.positions[:1, DOG.root, :2], f, 0)
    have = lasts[lasts < len(path)]
    root = dog.positions[:, DOG.root]
    d = np.linalg.norm(root[have, :2] - path[have], axis=-1) if len(have) else np.zeros(0)
    hh = None
    if st.dheading is not None:
        from t2f.transfer.features import facing_yaw
        hh = facing_yaw(human.positions)[: f] + st.dheading
    herr = heading_error_deg(root_heading(dog.rotations[have, DOG.root]), hh[have]) if hh is not None and len(have) else np.zeros(0)
    paws = dog.positions[:, [DOG.paws[0], DOG.paws[1]], 2]
    return {
        "frames": int(f), "seconds": f / FPS, "wall_s": wall,
        "realtime_factor": (f / FPS) / max(wall, 1e-9),
        "window_ms_p50": float(np.median(st.window_ms)) if st.window_ms else None,
        "path_error_m": float(d.mean()) if len(d) else 0.0,
        "heading_error_deg": float(herr.mean()) if len(herr) else 0.0,
        "foot_sliding_m_s": foot_sliding(dog),
        "modes": mode_ranges(st.modes[:f]),
        "root_height_max_m": float(root[:, 2].max()),
        "root_height_walk_m": _walking_height(root[:, 2], st.modes[:f]),
        "front_paw_height_max_m": float(paws.max()),
        "dog_travel_m": float(np.linalg.norm(root[-1, :2] - root[0, :2])),
        "target_travel_m": float(np.linalg.norm(path[-1] - path[0])) if len(path) else 0.0,
        "final_heading_error_deg": float(herr[-1]) if len(herr) else 0.0,
        "final_target_distance_m": float(np.linalg.norm(root[-1, :2] - path[min(f, len(path)) - 1])) if len(path) else 0.0,
        "finite": is_finite(dog),
    }


def _walking_height(z: np.ndarray, modes: list[str]) -> float:
    """Median root height over the frames in walk / run mode (the whole clip if none)."""
    sel = [v for v, m in zip(z, modes) if Mode(m).is_gait or Mode(m).base == "idle"]
    return float(np.median(sel if sel else z))


def plot_retarget(res: RetargetResult, human: HumanMotion, path: str | Path, title: str = "") -> None:
    from t2f.plots import plt
    dog, st = res.dog, res.stream
    f = dog.n_frames
    t = np.arange(f) / FPS
    fig = plt.figure(figsize=(11, 6.5), dpi=90)
    ax0 = fig.add_subplot(2, 2, (1, 3))
    if st.path:
        p = np.array(st.path[:f])
        ax0.plot(p[:, 0], p[:, 1], "k--", lw=1.2, label="human root path (gamma-scaled, dog frame)")
    ax0.plot(dog.positions[:, DOG.root, 0], dog.positions[:, DOG.root, 1], lw=2, label="dog root")
    ax0.plot(*dog.positions[0, DOG.root, :2], "go", label="start")
    ax0.plot(*dog.positions[-1, DOG.root, :2], "rs", label="end")
    ax0.set_aspect("equal", adjustable="datalim")
    ax0.set_title("top view (m)")
    ax0.legend(fontsize=7, loc="best")
    ax1 = fig.add_subplot(2, 2, 2)
    ax1.plot(t, dog.positions[:, DOG.root, 2], label="dog root height")
    ax1.plot(t, human.positions[:f, 0, 2], label="human pelvis height", alpha=0.7)
    colors = {"walk": "#dddddd", "run": "#ffd27f", "jump": "#ff9f9f", "sit": "#9fd3ff", "lie": "#b9f2b9",
              "idle": "#f0f0f0"}
    for r in mode_ranges(st.modes[:f]):
        mode = Mode(r["mode"])
        base = mode.base
        ax1.axvspan(r["start_s"], r["end_s"], color=colors.get(base, "#eeeeee"), alpha=0.5, lw=0)
        if mode.has("puppeteer"):
            ax1.axvspan(r["start_s"], r["end_s"], ymin=0.9, ymax=1.0, color="purple", alpha=0.5, lw=0)
    ax1.set_ylabel("height (m)")
    ax1.set_title("heights; bands = mode (grey walk, orange run, red jump, blue sit, green lie; purple: puppeteer)",
                  fontsize=7)
    ax1.legend(fontsize=7)
    ax2 = fig.add_subplot(2, 2, 4, sharex=ax1)
    names = ("front L", "front R", "hind L", "hind R")
    paws = dog.positions[:, list(DOG.paws), 2]
    from t2f.metrics import SLIDING_CONTACT_M
    for k in range(4):
        c = paws[:, k] < SLIDING_CONTACT_M
        ax2.fill_between(t, k + 0.1, k + 0.9, where=c, step="mid", color=f"C{k}")
    ax2.set_yticks([0.5, 1.5, 2.5, 3.5], names)
    ax2.set_xlabel("time (s)")
    ax2.set_title(f"paw contacts (paw below {100 * SLIDING_CONTACT_M:.1f} cm)", fontsize=8)
    m = res.metrics
    fig.suptitle(f"{title}  path err {m['path_error_m']:.2f} m, heading err {m['heading_error_deg']:.1f} deg, "
                 f"sliding {m['foot_sliding_m_s']:.3f} m/s", fontsize=10)
    save_figure(fig, path)
