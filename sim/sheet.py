"""Contact sheets: one PNG per clip, N MuJoCo frames spread over it, to look at a behaviour.

Why: a number in a report ("paw error 1.2 cm") does not show that a dog sits, lies or floats;
a video has to be played.  A sheet is seen in one glance and diffed in review (issue 17: "look
at them yourself before you call a behaviour done"), so ``make sheets`` writes one per
behaviour to docs/img.

Layout: one column per time, evenly spaced over the clip (or over ``start_s``..``end_s``); the
top row sees the dog from its side, an optional second row from the front.  The camera keeps a
fixed azimuth relative to the dog's (smoothed) heading, a fixed distance and a low elevation,
so tiles compare and the gap between paws and floor is visible; shadows are on, because a
shadow touching its paw is the quickest contact cue.  Each tile is captioned with its time,
the mode (when the generator's metrics JSON is given) and the lowest front / hind paw's
clearance above the floor, measured on the rendered MuJoCo pose; a clearance above
``FLOAT_CM`` (no paw of the pair near the floor) is printed red: that is a floating dog.
"""
from __future__ import annotations

import sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import cv2
import mujoco
import numpy as np
from PIL import Image

from sim.model import DogModel, load_dog
from sim.render import DogRenderer, FollowCamera
from t2f.dogmotion import DogMotion
from t2f.skeleton import DOG

#: a paw pair whose lowest paw is higher than this (cm) above the floor is flagged red
FLOAT_CM = 5.0
#: relative azimuths (degrees; MuJoCo's azimuth is the viewing direction, 0 = along the nose)
SIDE_DEG, FRONT_DEG = 90.0, 180.0
TITLE_PX = 20
_LEFT = [DOG.index(n) for n in ("LeftUpLeg", "LeftArm")]
_RIGHT = [DOG.index(n) for n in ("RightUpLeg", "RightArm")]
_CAPTION_PX = 16


@dataclass
class Sheet:
    """What ``write_sheet`` wrote: the PNG, its tile grid, the tile times (s) and paw
    clearances (N, 4) cm (DOG.paws order: left/right front, left/right hind)."""
    path: Path
    tile_width: int
    tile_height: int
    columns: int
    rows: int
    times_s: np.ndarray
    paw_clearance_cm: np.ndarray
    modes: list[str | None]

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the PNG in pixels."""
        return self.columns * self.tile_width, TITLE_PX + self.rows * self.tile_height


def load_modes(path: str | os.PathLike) -> list[dict]:
    """The ``modes`` list ({mode, start_s, end_s}) of a ``t2f-retarget --json`` metrics file."""
    try:
        modes = json.loads(Path(path).read_text()).get("modes")
    except (OSError, json.JSONDecodeError, AttributeError) as e:
        raise ValueError(f"cannot read modes from {path}: {e}") from e
    if not isinstance(modes, list):
        raise ValueError(f"{path} has no 'modes' list (write it with t2f-retarget --json)")
    return modes


def mode_at(modes: list[dict] | None, t: float) -> str | None:
    for r in modes or ():
        if float(r["start_s"]) <= t < float(r["end_s"]) + 1e-6:
            return str(r["mode"])
    return None


def _paw_clearance_cm(dog: DogModel, data: mujoco.MjData, qpos: np.ndarray) -> np.ndarray:
    """(4,) distance (cm) of each paw's lowest collision geom above the floor (< 0: inside)."""
    data.qpos[:] = qpos
    mujoco.mj_kinematics(dog.model, data)
    return np.array([min(mujoco.mj_geomDistance(dog.model, data, int(g), dog.floor, 2.0, None)
                         for g in geoms) for geoms in dog.paw_geoms]) * 100.0


def _smoothed_heading(motion: DogMotion, f: int, half_window_s: float = 0.5) -> float:
    """Heading (radians) square to the dog's left-right axis (its left hip and shoulder minus
    its right ones), a circular mean over +-half_window_s.  The root's forward axis would not
    do: it pitches up when the dog sits or rears, and its yaw swings the camera round."""
    w = int(half_window_s * motion.fps)
    p = motion.positions[max(0, f - w): f + w + 1]
    left = p[:, _LEFT].sum(axis=1) - p[:, _RIGHT].sum(axis=1)
    h = np.arctan2(-left[:, 0], left[:, 1])            # forward = left turned by -90 degrees
    return float(np.arctan2(np.sin(h).mean(), np.cos(h).mean()))


def _caption(tile: np.ndarray, t: float, mode: str | None, clear_cm: np.ndarray) -> None:
    """Time and mode on a dark band at the top, paw clearances at the bottom (in place)."""
    h, w = tile.shape[:2]
    font, s = cv2.FONT_HERSHEY_SIMPLEX, 0.4
    tile[:_CAPTION_PX] = (tile[:_CAPTION_PX] * 0.35).astype(np.uint8)
    tile[h - _CAPTION_PX:] = (tile[h - _CAPTION_PX:] * 0.35).astype(np.uint8)
    cv2.putText(tile, f"{t:5.2f} s" + (f"  {mode}" if mode else ""), (4, 12), font, s,
                (255, 255, 255), 1, cv2.LINE_AA)
    x = 4
    for label, pair in (("front", clear_cm[:2]), ("hind", clear_cm[2:])):
        low = float(pair.min())
        low = 0.0 if abs(low) < 0.05 else low          # no "-0.0"
        color = (255, 90, 90) if low > FLOAT_CM else (150, 255, 150)
        text = f"{label} {low:4.1f} cm"
        cv2.putText(tile, text, (x, h - 4), font, s, color, 1, cv2.LINE_AA)
        x += cv2.getTextSize(text, font, s, 1)[0][0] + 12
    cv2.rectangle(tile, (0, 0), (w - 1, h - 1), (40, 40, 40), 1)


def write_sheet(path: str | os.PathLike, motion: DogMotion, *, frames: int = 8,
                start_s: float | None = None, end_s: float | None = None,
                modes: list[dict] | None = None, front: bool = False,
                qpos: np.ndarray | None = None, dog: DogModel | None = None,
                tile_width: int = 240, tile_height: int = 180, time_offset_s: float = 0.0,
                title: str = "", progress: Callable[[Iterable], Iterable] = iter) -> Sheet:
    """Render ``frames`` tiles of ``motion`` between ``start_s`` and ``end_s`` (seconds of the
    motion; default the whole clip) to the PNG ``path``.  ``qpos`` (F, nq): an already
    retargeted trajectory of the whole motion; without it only the span is retargeted
    (``sim.retarget``, default config).  ``time_offset_s`` is added to the printed times and
    to the look-up in ``modes`` (a slice of a longer clip)."""
    if not 1 <= frames <= 64:
        raise ValueError(f"--sheet-frames must be 1..64; got {frames}")
    n = motion.n_frames
    a = 0 if start_s is None else int(round(start_s * motion.fps))
    b = n - 1 if end_s is None else min(n - 1, int(round(end_s * motion.fps)))
    if not 0 <= a <= b < n:
        raise ValueError(f"sheet span {start_s}..{end_s} s is outside the clip "
                         f"(0..{(n - 1) / motion.fps:.2f} s)")
    dog = dog or load_dog()
    if qpos is None:                      # retarget the span only: sheets of long clips stay fast
        from sim.retarget import RetargetConfig, retarget
        qpos = np.zeros((n, dog.model.nq))
        qpos[a:b + 1] = retarget(motion.slice(a, b + 1), dog, RetargetConfig(),
                                 progress=progress).qpos
    picks = np.unique(np.linspace(a, b, frames).round().astype(int))
    views = (SIDE_DEG, FRONT_DEG) if front else (SIDE_DEG,)
    cam = FollowCamera(distance_m=2.2, elevation_deg=-6.0, height_m=0.25, smoothing=1.0,
                       follow_heading=False)
    data = mujoco.MjData(dog.model)
    times = picks / motion.fps + time_offset_s
    clear = np.array([_paw_clearance_cm(dog, data, qpos[f]) for f in picks])
    labels = [mode_at(modes, t) for t in times]
    W, H = tile_width, tile_height
    img = np.full((TITLE_PX + len(views) * H, len(picks) * W, 3), 255, np.uint8)
    with DogRenderer(dog, W, H, camera=cam, shadows_reflections=True) as r:
        for c, f in enumerate(picks):
            heading = np.degrees(_smoothed_heading(motion, f))
            for row, rel in enumerate(views):
                cam.azimuth_deg = heading + rel
                r.reset_camera()
                tile = r.render(qpos[f])
                _caption(tile, times[c], labels[c], clear[c])
                img[TITLE_PX + row * H: TITLE_PX + (row + 1) * H, c * W:(c + 1) * W] = tile
    head = (f"{title}  " if title else "") + (
        f"{times[0]:.2f}-{times[-1]:.2f} s, rows: side" + (" / front" if front else "")
        + f"; paw = lowest paw's clearance above the floor, red > {FLOAT_CM:.0f} cm")
    cv2.putText(img, head, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    # 128 colours (no dithering): a third of the bytes, no visible loss on these renders
    Image.fromarray(img).quantize(colors=128, dither=Image.Dither.NONE).save(out, optimize=True)
    return Sheet(out, W, H, len(picks), len(views), times, clear, labels)
