"""Choosing the behaviour preset per moment: automatic (with hysteresis) or user-given ranges.

The paper leaves automatic switching as future work; this is ours.  Signals (all from
positions): pelvis height relative to the calibrated standing height, both feet off the floor,
a hand above the shoulders, horizontal pelvis speed.  Each behaviour has separate enter / exit
thresholds and a minimum dwell, so noise at a threshold does not flicker the mode.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from t2f.convention import FPS
from t2f.ground import G_M_S2
from t2f.transfer.features import HumanFeatures
from t2f.transfer.presets import parse_preset


@dataclass(frozen=True)
class AutoThresholds:
    lie_enter: float = 0.30        # pelvis / standing pelvis
    lie_exit: float = 0.40
    sit_enter: float = 0.72
    sit_exit: float = 0.80
    jump_feet_enter_m: float = 0.10  # both feet this far above the floor
    jump_rise_enter: float = 1.08    # or pelvis this far above standing (ratio)
    jump_feet_exit_m: float = 0.05   # both feet below this: landed.  A jump is recognised only
                                     # with both feet above it: the pelvis rising alone is standing
                                     # tall (out of a lunge, onto the toes, a person walking in)
    takeoff_rise: float = 1.02       # a jump took off after the last frame below this (and
                                     # feet below jump_feet_exit_m)
    jump_min_air_s: float = 0.2      # feet up this long (a running stride's flight is shorter)
    jump_min_rel_z: float = 0.95     # ... with the pelvis at least this high: feet swinging up
                                     # while the pelvis drops is sitting down (the sofa video)
    jump_enter_max_air_s: float = 0.6  # a jump is recognised this soon after take-off or not at
                                     # all: "airborne" for longer with no jump yet (held back
                                     # after sitting) is a tracking error, not a jump (sofa video,
                                     # 51 s: 1.1 s "in the air" while standing up at 5 fps)
    jump_hold_s: float = 1.0         # stay in jump this long after landing: the root-height map
                                     # brings the dog back down to walking height
    jump_max_s: float = 1.5          # airborne longer than this is not a jump: the person stands
                                     # on something (a bench, a bar) -> walk, until back down
    jump_ballistic_x: float = 2.5    # ... and a jump ends (-> walk, until back down) once the feet
                                     # stay up this many times longer than a ballistic flight of
                                     # their height so far, 2 sqrt(2 h / g): a real jump lands in
                                     # that time.  The real jumps of the tuning set (the BVH jumps,
                                     # both tennis serves, the dance) stay up 0.6-1.8 x it: the
                                     # tracker's feet settle slowly after a serve
    run_enter_m_s: float = 2.2
    run_exit_m_s: float = 1.8
    hand_enter_m: float = 0.05       # wrist above the shoulder line
    hand_exit_m: float = -0.05
    min_dwell_s: float = 0.3
    beg_enter_s: float = 0.5         # both hands up this long before the dog sits to beg: sitting
                                     # down takes a dog about that long, and arms swung up and
                                     # down faster (a dance, jumping jacks) would sit it up and
                                     # down on every swing (musepose_dance: a 0.2 s beg at 11.8 s)
    low_enter_s: float = 0.4         # pelvis low this long before sit / lie (a crouch before a
                                     # jump lasts ~0.3 s)
    seated_block_s: float = 2.0      # no jump this long after sitting: getting up from a seat
                                     # lifts the pelvis and swings the feet (seen at 5 fps)


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1 or len(x) < 2:
        return x
    k = np.ones(n) / n
    pad = np.pad(x, (n // 2, n - 1 - n // 2), mode="edge")
    return np.convolve(pad, k, mode="valid")


class AutoMode:
    """Stateful per-frame classifier (works offline over a clip and online frame by frame)."""

    def __init__(self, th: AutoThresholds = AutoThresholds(), fps: float = FPS):
        self.th, self.fps = th, fps
        self.mode, self.since, self.puppet, self.last_air = "walk", -10 ** 9, False, -10 ** 9
        self.beg = False
        self.hands_up_since: int | None = None
        self.air_since: int | None = None
        self.low_since: int | None = None
        self.last_seated = -10 ** 9
        self.elevated = False
        self.air_top = 0.0          # the feet's highest since this airborne stretch began (m)
        self.grounded = -1          # last frame on the floor at standing height
        #: set by update() on the frame a jump is recognised: the take-off frame (read and
        #: cleared by the caller, which may relabel the frames in between)
        self.took_off: int | None = None

    def update(self, i: int, rel_z: float, feet_up: float, hand_over: float, speed: float,
               both_hands_over: float = -np.inf) -> str:
        """The mode of frame i.  ``hand_over``: the higher wrist above the shoulder line (m);
        ``both_hands_over``: the lower one (both hands up, standing: the dog begs)."""
        th, t = self.th, i / self.fps
        dwell = (i - self.since) / self.fps >= th.min_dwell_s
        m = self.mode
        up = feet_up > th.jump_feet_enter_m or rel_z > th.jump_rise_enter
        down = feet_up < th.jump_feet_exit_m and rel_z < th.jump_rise_enter
        if up:
            self.last_air = i
            self.air_since = i if self.air_since is None else self.air_since
        elif down:
            self.air_since, self.elevated, self.air_top = None, False, 0.0
        if self.air_since is not None:
            self.air_top = max(self.air_top, feet_up)
        if feet_up < th.jump_feet_exit_m and rel_z < th.takeoff_rise:
            self.grounded = i
        air_s = 0.0 if self.air_since is None else (i - self.air_since + 1) / self.fps
        if rel_z < th.sit_enter:
            self.low_since = i if self.low_since is None else self.low_since
        else:
            self.low_since = None
        low_s = 0.0 if self.low_since is None else (i - self.low_since + 1) / self.fps
        if air_s > th.jump_max_s:
            self.elevated = True
        flight_s = 2 * np.sqrt(2 * max(self.air_top, 0.01) / G_M_S2)   # a ballistic jump's air time
        if m == "jump" and air_s > th.jump_ballistic_x * flight_s:
            self.elevated = True         # not ballistic: a tracking error (or standing on something)
        new = m
        if m == "jump":
            if self.elevated or (down and t - self.last_air / self.fps > th.jump_hold_s):
                new = "walk"
        elif up and feet_up > th.jump_feet_exit_m and not self.elevated and m in ("walk", "run") and \
                air_s <= th.jump_enter_max_air_s and (
                rel_z > th.jump_rise_enter or (air_s >= th.jump_min_air_s and rel_z >= th.jump_min_rel_z)) and (
                (i - self.last_seated) / self.fps > th.seated_block_s):
            new = "jump"
            self.took_off = self.grounded + 1
        elif m == "lie":
            if rel_z > th.lie_exit and dwell:
                new = "sit" if rel_z < th.sit_exit else "walk"
        elif m == "sit":
            if rel_z < th.lie_enter and dwell:
                new = "lie"
            elif rel_z > th.sit_exit and dwell:
                new = "walk"
        else:  # walk / run
            if rel_z < th.lie_enter and low_s >= th.low_enter_s:
                new = "lie"
            elif rel_z < th.sit_enter and low_s >= th.low_enter_s:
                new = "sit"
            elif m == "walk" and speed > th.run_enter_m_s:
                new = "run"
            elif m == "run" and speed < th.run_exit_m_s and dwell:
                new = "walk"
        if new in ("sit", "lie") or m in ("sit", "lie"):
            self.last_seated = i
        if new != m:
            self.mode, self.since = new, i
        if not self.puppet and hand_over > th.hand_enter_m:
            self.puppet = True
        elif self.puppet and hand_over < th.hand_exit_m:
            self.puppet = False
        if both_hands_over > th.hand_enter_m:
            self.hands_up_since = i if self.hands_up_since is None else self.hands_up_since
        else:
            self.hands_up_since = None
        held_s = 0.0 if self.hands_up_since is None else (i - self.hands_up_since + 1) / self.fps
        if not self.beg and held_s >= th.beg_enter_s:
            self.beg = True
        elif self.beg and both_hands_over < th.hand_exit_m:
            self.beg = False
        if self.beg and self.mode == "walk":
            return "beg"
        return self.mode + ("+puppeteer" if self.puppet else "")


def signals(f: HumanFeatures, fps: float = FPS) -> dict[str, np.ndarray]:
    v = np.gradient(f.root_xy, axis=0) * fps
    return {
        "rel_z": f.pelvis_z / max(f.standing_pelvis_z, 1e-3),
        "feet_up": f.foot_lift(),
        "hand_over": f.hand_z.max(axis=1) - f.shoulder_z,
        "both_hands_over": f.hand_z.min(axis=1) - f.shoulder_z,
        "speed": _smooth(np.linalg.norm(v, axis=-1), int(0.5 * fps)),
    }


def auto_modes(f: HumanFeatures, fps: float = FPS, th: AutoThresholds = AutoThresholds()) -> list[str]:
    s = signals(f, fps)
    am = AutoMode(th, fps)
    return [am.update(i, s["rel_z"][i], s["feet_up"][i], s["hand_over"][i], s["speed"][i], s["both_hands_over"][i])
            for i in range(f.n_frames)]


def parse_mode_spec(spec: str) -> tuple[str | None, list[tuple[float, float, str]]]:
    """'auto' | 'walk+look' | '0:5=walk,5:9=sit' -> (whole-clip mode or None for auto, ranges).
    Times in seconds; frames outside every range are chosen automatically."""
    spec = spec.strip()
    if not spec or spec == "auto":
        return None, []
    if "=" not in spec:
        parse_preset(spec)
        return spec, []
    ranges = []
    for part in spec.split(","):
        try:
            span, mode = part.split("=")
            a, b = (float(x) for x in span.split(":"))
        except ValueError:
            raise ValueError(f"mode range must look like START:END=MODE (seconds); got {part!r}") from None
        if b <= a:
            raise ValueError(f"mode range {part!r}: END must be after START")
        parse_preset(mode)
        ranges.append((a, b, mode))
    return None, ranges


def modes_for_clip(f: HumanFeatures, spec: str = "auto", fps: float = FPS) -> list[str]:
    whole, ranges = parse_mode_spec(spec)
    if whole is not None:
        return [whole] * f.n_frames
    modes = auto_modes(f, fps)
    for a, b, m in ranges:
        for i in range(max(0, int(a * fps)), min(f.n_frames, int(b * fps))):
            modes[i] = m
    return modes


def mode_ranges(modes: list[str], fps: float = FPS) -> list[dict]:
    """Run-length encode per-frame modes into [{'mode', 'start_s', 'end_s'}]."""
    out, start = [], 0
    for i in range(1, len(modes) + 1):
        if i == len(modes) or modes[i] != modes[start]:
            out.append({"mode": modes[start], "start_s": start / fps, "end_s": i / fps})
            start = i
    return out
