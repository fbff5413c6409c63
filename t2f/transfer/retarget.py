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
from t2f.metrics import SlidingMeter, foot_sliding, heading_error_deg, is_finite
from t2f.rows import GrowingRows
from t2f.skeleton import DOG
from t2f.transfer.modes import mode_ranges
from t2f.transfer.presets import Mode
from t2f.transfer.stream import TransferStream


class DogTrack:
    """What the metrics and the plot read of a dog motion, per frame (the root, its heading,
    the paws' heights), gathered piece by piece: 8 numbers a frame where the motion has 324."""

    def __init__(self, capacity_frames: int = 1024):
        self._rows = GrowingRows(8, capacity_frames)
        self.finite = True

    @property
    def n_frames(self) -> int:
        return len(self._rows)

    def push(self, m: DogMotion) -> None:
        row = self._rows.grow(m.n_frames)
        row[:, :3] = m.positions[:, DOG.root]
        row[:, 3] = root_heading(m.rotations[:, DOG.root])
        row[:, 4:] = m.positions[:, list(DOG.paws), 2]
        self.finite &= is_finite(m)

    @property
    def root(self) -> np.ndarray:
        """(F, 3) root positions (m)."""
        return self._rows.view[:, :3]

    @property
    def heading(self) -> np.ndarray:
        """(F,) root heading (rad)."""
        return self._rows.view[:, 3]

    @property
    def paw_z(self) -> np.ndarray:
        """(F, 4) paw End Site heights (m), DOG.paws order."""
        return self._rows.view[:, 4:]


@dataclass
class RetargetResult:
    dog: DogMotion | None          # None when the motion was streamed out (keep=False)
    stream: TransferStream
    metrics: dict
    track: DogTrack


def retarget(gen: Generator, human: HumanMotion, mode: str = "auto", gamma: float | None = None,
             seed: int = 0, progress: bool = False, on_window=None, footlock: bool = True,
             smooth: bool = True, start: str = "stand", keep: bool = True, on_post=None) -> RetargetResult:
    """Retarget a whole clip (60 fps) from a default ``start`` pose (stand / sit, taken from
    MANN).  ``on_window(dog_frames)`` sees every completed window, raw.  ``on_post(dog_frames)``
    sees the post-processed motion in order, each frame once.  ``keep=False`` streams it: the
    post-processing runs as the windows come (t2f.transfer.post.PostStream, the same result)
    and nothing older than it needs is kept, so an hour costs the memory of a minute; the
    result then has no ``dog``.  Stopped by Ctrl-C, ``on_post`` still gets the frames
    generated so far before the KeyboardInterrupt goes on."""
    st = TransferStream(gen, mode=mode, gamma=gamma, seed=seed, footlock=footlock, smooth=smooth, start=start,
                        streaming=not keep)
    track = DogTrack(human.n_frames + 1)
    sliding = SlidingMeter(FPS)

    def take(parts) -> None:
        for m in parts:
            track.push(m)
            sliding.push(m.positions[:, list(DOG.paws)])
            if on_post:
                on_post(m)

    t0 = time.perf_counter()
    n = human.n_frames
    bar = tqdm(total=n, desc="retarget", unit="frame", disable=not progress)
    try:
        for i in range(n):
            for w in st.push(human.positions[i], i / FPS):
                if on_window:
                    on_window(w.motion)
            if not keep:
                take(st.take_post())
            bar.update(1)
        for w in st.flush():
            if on_window:
                on_window(w.motion)
    except KeyboardInterrupt:
        if not keep:
            take(st.finish())
        raise
    finally:
        bar.close()
    if keep:
        dog = st.motion()
        take([dog])
        raw_sliding = foot_sliding(st.motion(post=False))
    else:
        take(st.finish())
        dog, raw_sliding = None, st.raw_sliding.value
    wall = time.perf_counter() - t0
    res = RetargetResult(dog, st, metrics(track, sliding.value, st, human, wall), track)
    res.metrics["postprocess"] = {"smooth": smooth, "footlock": footlock}
    res.metrics["foot_sliding_raw_m_s"] = raw_sliding
    return res


def metrics(track: DogTrack, sliding_m_s: float, st: TransferStream, human: HumanMotion, wall: float) -> dict:
    f = track.n_frames
    lasts = np.arange(WINDOW - 1, f, NEW_FRAMES)
    root = track.root
    path = st.path[:f] if len(st.path) else np.repeat(root[:1, :2], f, 0)
    have = lasts[lasts < len(path)]
    d = np.linalg.norm(root[have, :2] - path[have], axis=-1) if len(have) else np.zeros(0)
    hh = None
    if st.dheading is not None:
        from t2f.transfer.features import facing_yaw
        hh = facing_yaw(human.positions)[: f] + st.dheading
    herr = heading_error_deg(track.heading[have], hh[have]) if hh is not None and len(have) else np.zeros(0)
    paws = track.paw_z[:, :2]
    return {
        "frames": int(f), "seconds": f / FPS, "wall_s": wall,
        "realtime_factor": (f / FPS) / max(wall, 1e-9),
        "window_ms_p50": float(np.median(st.window_ms)) if st.window_ms else None,
        "path_error_m": float(d.mean()) if len(d) else 0.0,
        "heading_error_deg": float(herr.mean()) if len(herr) else 0.0,
        "foot_sliding_m_s": sliding_m_s,
        "modes": mode_ranges(st.modes[:f]),
        "root_height_max_m": float(root[:, 2].max()),
        "root_height_walk_m": _walking_height(root[:, 2], st.modes[:f]),
        "front_paw_height_max_m": float(paws.max()),
        "dog_travel_m": float(np.linalg.norm(root[-1, :2] - root[0, :2])),
        "target_travel_m": float(np.linalg.norm(path[-1] - path[0])) if len(path) else 0.0,
        "final_heading_error_deg": float(herr[-1]) if len(herr) else 0.0,
        "final_target_distance_m": float(np.linalg.norm(root[-1, :2] - path[min(f, len(path)) - 1])) if len(path) else 0.0,
        "finite": bool(track.finite),
    }


def _walking_height(z: np.ndarray, modes: list[str]) -> float:
    """Median root height over the frames in walk / run mode (the whole clip if none)."""
    sel = [v for v, m in zip(z, modes) if Mode(m).is_gait or Mode(m).base == "idle"]
    return float(np.median(sel if sel else z))


def plot_retarget(res: RetargetResult, human: HumanMotion, path: str | Path, title: str = "") -> None:
    from t2f.plots import plt
    tr, st = res.track, res.stream
    f = tr.n_frames
    t = np.arange(f) / FPS
    fig = plt.figure(figsize=(11, 6.5), dpi=90)
    ax0 = fig.add_subplot(2, 2, (1, 3))
    if len(st.path):
        p = st.path[:f]
        ax0.plot(p[:, 0], p[:, 1], "k--", lw=1.2, label="human root path (gamma-scaled, dog frame)")
    ax0.plot(tr.root[:, 0], tr.root[:, 1], lw=2, label="dog root")
    ax0.plot(*tr.root[0, :2], "go", label="start")
    ax0.plot(*tr.root[-1, :2], "rs", label="end")
    ax0.set_aspect("equal", adjustable="datalim")
    ax0.set_title("top view (m)")
    ax0.legend(fontsize=7, loc="best")
    ax1 = fig.add_subplot(2, 2, 2)
    ax1.plot(t, tr.root[:, 2], label="dog root height")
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
    paws = tr.paw_z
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
