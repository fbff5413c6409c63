"""Human -> dog transfer as a stream: push human frames as they arrive, receive dog frames as
each 32-frame window completes.  Offline retargeting is the same stream fed a whole clip, so
the two cannot disagree.

Mapping (the paper's "Human to Quadruped Motion Transfer"):
* root path: the human pelvis displacement, turned into the dog's initial heading and scaled
  by the current preset's gamma, integrated frame by frame (so a gamma change does not jump);
  each window's target is that path's point and heading at the window's last frame, given to
  stage 1 in the window frame (the generator converts);
* head: human head yaw / pitch on top of the dog's neutral head orientation (the fixed
  retargeting offset, ``default_poses.npz: head_offset``, see ``t2f-data poses``);
* root height (sit / lie / jump) and front-paw heights (puppeteer) by inpainting
  (t2f.transfer.heights).
Latency: a whole window needs human frames up to its last frame, i.e. 0.5 s of future +
compute.  Live, a receding horizon (``ReplanConfig``) plans each window on the human frames
there are, extrapolated past the newest, commits only its first frames and plans again: the dog
then follows ``commit_frames`` behind instead of a window.
"""
from __future__ import annotations

import copy
import functools
import time
from dataclasses import dataclass

import numpy as np

from t2f.convention import FPS
from t2f.dogmotion import DogMotion, root_heading
from t2f.features import CONTEXT, WINDOW
from t2f.generator import Generator, WindowRequest
from t2f.metrics import SlidingMeter
from t2f.rollout import POSES_FILE, Rollout, default_pose
from t2f.rotations import axis_angle_matrix, yaw_matrix
from t2f.rows import GrowingRows
from t2f.skeleton import DOG
from t2f.transfer.features import human_features
from t2f.transfer.heights import inpaint_targets
from t2f.transfer.modes import AutoMode, parse_mode_spec, signals
from t2f.transfer.post import PostStream, postprocess  # noqa: F401  (postprocess: re-exported)
from t2f.transfer.presets import Mode, Preset, forced, parse_preset
from t2f.transfer.reach import capped_target, travel_heading

#: the human features of a window are computed over this much of the latest input (s)
HISTORY_S = 120.0
#: nor to turn more than this per window (31 frames): in MANN, an upright dog turns at most
#: 53 / 91 deg per window (95th / 99th percentile) while a standing dog that lies down turns
#: its hips by 100-186 deg (90th-99th), so stage 1 reads a larger turn as "lie down" (CMU
#: 131_03: a -93 deg hop turn on the spot took the walking dog's root from 0.46 to 0.12 m)
MAX_TURN_PER_WINDOW_DEG = 60.0
#: nobody in view for this long (s) and the dog idles (a detection dropout of a few frames
#: keeps the mode; the person who walked out is not puppeteering any more)
ABSENT_IDLE_S = 0.5
#: the head's pitch on top of its neutral orientation stays within what MANN dogs do: the
#: head (Head -> Head_End) points 80 deg down to 69 deg up (1st-99th percentile, median 2 deg)
HEAD_PITCH_RANGE_RAD = (np.radians(-80.0 - 2.0), np.radians(69.0 - 2.0))
#: while every preset of a window is upright (walk, run, jump) and the dog stands, stage 1 is
#: resampled when its root falls below this (t2f.generator.WindowRequest.min_root_z): the 5th
#: percentile of MANN's root height while moving at 0.3-9 m/s is 0.39-0.41 m
STANDING_FLOOR_M = 0.36
#: the new frames of a window (after its CONTEXT frames): what a whole-window commit keeps
NEW_FRAMES = WINDOW - CONTEXT
#: t2f-live's commit (frames at 60 fps): 12 frames = 0.2 s between plans, 5 windows a second
LIVE_COMMIT_FRAMES = 12
#: a replanned window's first new frames cross-fade from the previous plan to the new one over
#: this many frames (t2f.rollout.Rollout).  Over `human` (commit 12): paw acceleration 3.97 ->
#: 3.08 m/s^2 median (2.4x -> 1.9x ground truth), FID 11.53 -> 11.56; over 12 frames FID rose
#: to 14.63
CROSSFADE_FRAMES = 6


@dataclass(frozen=True)
class ReplanConfig:
    """How much of each planned window is kept.  Every window is generated 32 frames long; only
    its first ``commit_frames`` new frames are committed, and the next window is planned from
    them on the newest human frames (a receding horizon).  Frames past the newest human frame
    are the newest pose moved on at the human's root velocity over the last ``velocity_s``.

    30 (the default) commits whole windows once their human frames are all in: the paper's
    sampler and offline retargeting.  Fewer: a window is planned as soon as ``commit_frames``
    new human frames are in, so the dog follows that much behind the person (12 frames: 0.2 s)
    at the cost of 30 / commit_frames windows for every 30 frames.  When the caller pushes
    several frames before generating (``push(..., generate=False)``: a live run that fell
    behind), a window commits every frame that is in, up to 30, so it catches up.

    ``crossfade_frames``: a replanned window's first new frames blend from what the previous
    plan had for them to the new plan.  Why: each plan is drawn from its own noise, so without
    it the paws jerk at every switch (5 a second), which the paw acceleration shows."""
    commit_frames: int = NEW_FRAMES
    velocity_s: float = 0.2
    crossfade_frames: int = CROSSFADE_FRAMES

    def __post_init__(self) -> None:
        if isinstance(self.commit_frames, bool) or int(self.commit_frames) != self.commit_frames \
                or not 1 <= self.commit_frames <= NEW_FRAMES:
            raise ValueError(f"commit_frames must be an integer in 1..{NEW_FRAMES} (frames at {FPS} fps); "
                             f"got {self.commit_frames!r}")
        if not (isinstance(self.velocity_s, (int, float)) and 1.0 / FPS <= self.velocity_s <= 2.0):
            raise ValueError(f"velocity_s must be within {1.0 / FPS:.3f}..2 s; got {self.velocity_s!r}")
        if isinstance(self.crossfade_frames, bool) or int(self.crossfade_frames) != self.crossfade_frames \
                or not 0 <= self.crossfade_frames <= NEW_FRAMES:
            raise ValueError(f"crossfade_frames must be an integer in 0..{NEW_FRAMES}; got {self.crossfade_frames!r}")

    @property
    def replanning(self) -> bool:
        return self.commit_frames < NEW_FRAMES


@dataclass(frozen=True)
class DogChunk:
    """Dog frames just generated, stamped with the source clock: frame k of the chunk is at
    ``t0_s + k / FPS`` seconds of the input's own timeline (a file's timestamps, a camera's
    capture times), so whoever shows or sends it never numbers frames itself."""
    motion: DogMotion
    first_frame: int                  # index of its first frame in the whole dog motion
    t0_s: float
    modes: tuple[Mode, ...]           # the mode of each of its frames

    @property
    def n_frames(self) -> int:
        return self.motion.n_frames

    @property
    def t_end_s(self) -> float:
        """Time of its last frame."""
        return self.t0_s + (self.n_frames - 1) / FPS


@functools.lru_cache(maxsize=64)
def preset_for(mode: str) -> Preset:
    """The preset of a per-frame mode; "idle" (nobody in view yet) behaves like walking."""
    return parse_preset("walk" if mode == "idle" else mode)


def head_offset() -> np.ndarray:
    with np.load(POSES_FILE) as z:
        return z["head_offset"].astype(np.float64)


class _Recent:
    """A list indexed by frame that keeps only its newest items (``trim``): the human frames
    the next windows still read.  ``len`` counts every item ever appended."""

    def __init__(self):
        self.items: list = []
        self.base = 0

    def __len__(self) -> int:
        return self.base + len(self.items)

    def append(self, x) -> None:
        self.items.append(x)

    def __getitem__(self, i: int):
        if i < 0:
            return self.items[i]
        if i < self.base:
            raise IndexError(f"frame {i} was let go (kept: {self.base}..)")
        return self.items[i - self.base]

    def truncate(self, n: int) -> None:
        del self.items[max(n - self.base, 0):]

    def trim(self, before: int) -> None:
        k = before - self.base
        if k > 0:
            del self.items[:k]
            self.base = before


class PathTrack:
    """The dog's target xy per frame, (F, 2), in one growing array (t2f.rows)."""

    def __init__(self):
        self._rows = GrowingRows(2)

    def __len__(self) -> int:
        return len(self._rows)

    def append(self, xy: np.ndarray) -> None:
        self._rows.grow(1)[0] = xy

    def __getitem__(self, i):
        if isinstance(i, slice):
            return self._rows.view[i]
        n = len(self._rows)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(i)
        return self._rows.view[i]

    def truncate(self, n: int) -> None:
        self._rows.truncate(n)


class TransferStream:
    """Human frames in (``push``), dog frames out: the raw chunks of each window as they are
    planned (``DogChunk``, for a live view) and, with ``streaming=True``, the post-processed
    frames once final (``take_post``) while everything older is let go, so memory stays the
    same over an hour.  Without it the whole motion is kept (``motion()``)."""

    def __init__(self, gen: Generator, mode: str = "auto", gamma: float | None = None,
                 seed: int = 0, start: str = "stand", look: bool | None = None, footlock: bool = True,
                 smooth: bool = True, replan: ReplanConfig | None = None, streaming: bool = False):
        self.gen, self.seed, self.footlock, self.smooth = gen, seed, footlock, smooth
        self.replan = replan or ReplanConfig()
        self.streaming = streaming
        self.post = PostStream(smooth, footlock) if streaming else None
        self._post_out: list[DogMotion] = []
        self._fed = 0                                # frames handed to self.post
        self.raw_sliding = SlidingMeter()            # the raw model output's, as it goes
        self.whole, self.ranges = parse_mode_spec(mode)
        self.gamma_override, self.look_override = gamma, look
        self.ro = Rollout(gen, default_pose(start), seed,
                          crossfade=self.replan.crossfade_frames if self.replan.replanning else 0)
        self.h = _Recent()                           # human frames at FPS (None = no person)
        self.modes: list[Mode] = []
        self.auto = AutoMode(fps=FPS)
        self.path = PathTrack()                      # dog target xy per frame
        self.dheading: float | None = None           # dog heading - human heading
        self.dog0_xy = self.ro.context().positions[-1, DOG.root, :2].copy()
        self.dog0_heading = float(root_heading(self.ro.context().rotations[-1, DOG.root]))
        self.offset = head_offset()
        self._last_t: float | None = None
        self._first_t = 0.0
        self._last_pos: np.ndarray | None = None
        self.window_ms: list[float] = []
        self._buf = np.empty((0, 19, 3))             # see _human_array
        self._n_filled, self._first, self._scanned = 0, None, 0
        self._first_pose: np.ndarray | None = None   # the first person seen
        self._bbase = 0                              # frame of self._buf[0]
        self._modes_seen: dict[str, Mode] = {}       # one Mode object per spelling
        self._o = 0                                  # first human frame of the current features
        self.n_human_frames = 0
        self._absent = 0                             # frames in a row with nobody in view

    # ---- input ----------------------------------------------------------------------------
    def push(self, pos: np.ndarray | None, t: float, generate: bool = True) -> list[DogChunk]:
        """One human frame (19, 3) world metres Z up, or None when nobody is in view, at time
        ``t`` seconds of the source's clock (any rate: resampled to FPS).  Returns the dog frames
        completed (none with ``generate=False``: :meth:`generate` does it later, for all the
        frames pushed meanwhile)."""
        if self._last_t is None:
            self.h.append(None if pos is None else np.asarray(pos, dtype=np.float64))
            self._first_t = t
            self._last_t, self._last_pos = t, pos
        else:
            n_new = int(np.floor((t - self._t0()) * FPS + 1e-6)) + 1 - len(self.h)
            for k in range(1, n_new + 1):
                tk = self._t0() + (len(self.h)) / FPS
                if pos is None or self._last_pos is None:
                    self.h.append(None if pos is None else np.asarray(pos, dtype=np.float64))
                else:
                    w = (tk - self._last_t) / max(t - self._last_t, 1e-9)
                    self.h.append((1 - w) * np.asarray(self._last_pos) + w * np.asarray(pos))
            self._last_t, self._last_pos = t, pos
        self.n_human_frames = len(self.h)
        return self._generate_ready() if generate else []

    def generate(self) -> list[DogChunk]:
        """The dog frames the human frames pushed so far complete."""
        return self._generate_ready()

    def _t0(self) -> float:
        return self._first_t

    def time_of(self, frame: int) -> float:
        """Source-clock time (s) of dog / human frame ``frame`` (frame 0 = the first input)."""
        return self._first_t + frame / FPS

    def flush(self) -> list[DogChunk]:
        """Finish: hold the last human frame to complete the final window."""
        out = []
        n_real = len(self.h)
        if self.replan.replanning:       # the last plan is extrapolated already
            while self.ro.n_frames < n_real:
                out.append(self._window(min(n_real - self.ro.n_frames, NEW_FRAMES)))
            return out
        while self.ro.n_frames < n_real:
            self.h.append(self.h[-1] if self.h else None)
            out += self._generate_ready()
        self.h.truncate(n_real)
        self._n_filled = min(self._n_filled, n_real)      # the held frames are gone again
        self._scanned = min(self._scanned, n_real)
        return out

    def _finish_post(self) -> None:
        """Every frame generated, up to the human's length, through the post-processing."""
        if self.streaming:
            self._feed(min(max(self.n_human_frames, CONTEXT), self.ro.n_frames))
            m = self.post.flush()
            if m is not None:
                self._post_out.append(m)

    def take_post(self) -> list[DogMotion]:
        """(streaming) The post-processed frames that became final since the last call, in order."""
        out, self._post_out = self._post_out, []
        return out

    def finish(self) -> list[DogMotion]:
        """(streaming) After flush(), or when stopped early: the rest of the post-processed
        frames.  The motion ends at the frames generated so far."""
        self._finish_post()
        return self.take_post()

    def _feed(self, upto: int) -> None:
        if upto > self._fed:
            raw = self.ro.frames(self._fed, upto)
            self.raw_sliding.push(raw.positions[:, list(DOG.paws)])
            m = self.post.push(raw)
            if m is not None:
                self._post_out.append(m)
            self._fed = upto
            self.ro.forget(self._fed)

    def motion(self, post: bool = True) -> DogMotion:
        """Everything generated so far, trimmed to the human's length, post-processed as the
        stream was told (``post=False``: the raw model output)."""
        if self.streaming:
            raise RuntimeError("a streaming TransferStream keeps no motion: use take_post()")
        m = self.ro.motion()
        n = max(self.n_human_frames, CONTEXT)
        return postprocess(m.slice(0, min(n, m.n_frames)), self.smooth and post, self.footlock and post)

    # ---- windows ---------------------------------------------------------------------------
    def _generate_ready(self) -> list[DogChunk]:
        out = []
        # whole windows (commit 30): once all 30 new frames' human frames are in
        while len(self.h) - self.ro.n_frames >= self.replan.commit_frames:
            out.append(self._window(min(len(self.h) - self.ro.n_frames, NEW_FRAMES)))
        return out

    def _window(self, keep: int) -> DogChunk:
        """Plan the next window, commit its first ``keep`` new frames.  Whatever was decided
        for the frames after them (modes, path: from extrapolated human frames) is undone, so
        the next plan decides them again on real ones."""
        first = self.ro.n_frames
        req, snap = self._request(first - CONTEXT, first + keep)
        t0 = time.perf_counter()
        new = self.ro.step(req, keep=keep)
        self.window_ms.append(1000 * (time.perf_counter() - t0))
        chunk = DogChunk(new, first, self.time_of(first), tuple(self.modes[first:first + keep]))
        end = first + keep
        if len(self.modes) > end or len(self.path) > end:
            del self.modes[end:]
            self.path.truncate(end)
            self.auto, self._absent = snap
        if self.streaming:
            # the last CONTEXT frames change again when the next window blends into them
            self._feed(min(self.ro.n_frames - CONTEXT, max(self.n_human_frames, CONTEXT)))
        # the human frames no window reads again
        self.h.trim(min(self._n_filled, len(self.modes), self._o) - 1)
        return chunk

    def _human_array(self, n: int, o: int) -> np.ndarray | None:
        """Human frames [o, n) with gaps (no person) filled by the last seen pose (before the
        first person: that person's first pose); frames past the newest are extrapolated
        (:meth:`_extrapolate`).  Kept in a buffer filled once per real frame, which lets go of
        the frames before ``o`` (no later window reads them), so a long session costs neither
        more per window nor more memory."""
        real = min(n, len(self.h))
        while self._first is None and self._scanned < real:
            if self.h[self._scanned] is not None:
                self._first, self._first_pose = self._scanned, self.h[self._scanned]
            self._scanned += 1
        if self._first is None:
            return None
        if n - self._bbase > self._buf.shape[0]:
            keep = max(min(o, self._n_filled - 1), self._bbase) - self._bbase   # frames before o go
            filled = self._n_filled - self._bbase
            size = max(n - self._bbase - keep, 2 * (filled - keep), 1024)
            grown = np.empty((size, 19, 3))
            grown[:filled - keep] = self._buf[keep:filled]
            self._buf, self._bbase = grown, self._bbase + keep
        b = self._bbase
        for i in range(self._n_filled, real):
            p = self.h[i]
            if p is not None:
                self._buf[i - b] = p
            else:
                self._buf[i - b] = self._first_pose if i <= self._first else self._buf[i - 1 - b]
        self._n_filled = max(self._n_filled, real)
        if n > real:
            self._buf[real - b:n - b] = self._extrapolate(real, n - real)
        return self._buf[o - b:n - b]

    def _extrapolate(self, real: int, n: int) -> np.ndarray:
        """(n, 19, 3) the newest pose (frame ``real - 1``) moved on at the body's mean horizontal
        velocity over the last ``velocity_s``: a walking person walks on, a still one stays."""
        b = self._bbase
        last = self._buf[real - 1 - b]
        k = min(int(round(self.replan.velocity_s * FPS)), real - 1 - max(self._first or 0, b))
        v = (last[:, :2] - self._buf[real - 1 - k - b, :, :2]).mean(0) / k if k > 0 else np.zeros(2)
        out = np.repeat(last[None], n, axis=0)
        out[..., :2] += np.arange(1, n + 1)[:, None, None] * v
        return out

    def _update_modes(self, feats, upto: int) -> None:
        sig = signals(feats, FPS)
        o = self._o
        for i in range(len(self.modes), upto):
            m = self.auto.update(i, sig["rel_z"][i - o], sig["feet_up"][i - o], sig["hand_over"][i - o],
                                 sig["speed"][i - o], sig["both_hands_over"][i - o])
            if self.whole is not None:
                m = self.whole
            m = self._range_mode(i) or m
            if self.h[min(i, len(self.h) - 1)] is None:   # nobody in view (extrapolated: as the newest):
                # a moment keeps the mode, longer is idle
                self._absent += 1
                gone = self._absent >= ABSENT_IDLE_S * FPS
                m = "idle" if gone else (self.modes[-1] if self.modes else "walk")
            else:
                self._absent = 0
            self.modes.append(self._mode(m))
            if self.auto.took_off is not None and self.whole is None:
                # a jump is recognised some frames after take-off: frames since then that are
                # not generated yet jump too, so the dog leaves the floor with the human
                for j in range(max(self.auto.took_off, self.ro.n_frames), i):
                    if self.modes[j].is_gait and self._range_mode(j) is None:
                        self.modes[j] = self._mode(self.modes[j].with_base("jump"))
                self.auto.took_off = None

    def _mode(self, m: str) -> Mode:
        """The one Mode object of this spelling (an hour has 216,000 frames of a few modes)."""
        return self._modes_seen.setdefault(m, Mode(m))

    def _preset(self, i: int) -> Preset:
        """Frame i's preset; as forced (presets.forced) where the user chose the mode (--mode
        MODE or a START:END=MODE range)."""
        p = preset_for(self.modes[i])
        return forced(p) if self.whole is not None or self._range_mode(i) is not None else p

    def _range_mode(self, i: int) -> str | None:
        """The mode the user gave for frame i (--mode START:END=MODE; the last range wins)."""
        hit = [rm for a, b, rm in self.ranges if a * FPS <= i < b * FPS]
        return hit[-1] if hit else None

    def _update_path(self, feats, upto: int) -> None:
        o = self._o
        if self.dheading is None:
            self.dheading = self.dog0_heading - float(feats.heading[self._first - o])
        r = yaw_matrix(self.dheading)[:2, :2]
        for i in range(len(self.path), upto):
            if not self.path:
                self.path.append(self.dog0_xy.copy())
                continue
            g = self.gamma_override or self._preset(i).gamma
            d = feats.root_xy[i - o] - feats.root_xy[i - 1 - o]
            self.path.append(self.path[-1] + g * (r @ d))

    def _request(self, s: int, commit_end: int) -> tuple[WindowRequest, tuple]:
        """The request of the window starting at frame s, and the mode classifier's state after
        frame ``commit_end - 1`` (the last frame it commits: see _window)."""
        ctx = self.ro.context()
        last = s + WINDOW - 1
        o = max(0, s + WINDOW - int(HISTORY_S * FPS))
        human = self._human_array(s + WINDOW, o)
        if human is None:  # nobody seen yet: stay put, look ahead
            snap = (copy.copy(self.auto), self._absent)
            while len(self.modes) < s + WINDOW:
                self.modes.append(self._mode("idle"))
            return WindowRequest(ctx.positions, ctx.rotations, ctx.contacts,
                                 target_xy=ctx.positions[-1, DOG.root, :2],
                                 target_heading=float(root_heading(ctx.rotations[-1, DOG.root]))), snap
        # features (and their calibration: standing height, neutral head pitch, floor level)
        # over the last HISTORY_S only, so a long live session costs the same per window
        self._o = o
        feats = human_features(human)
        s_o, last_o = s - self._o, last - self._o       # the window in feats' frames
        self._update_modes(feats, commit_end)
        snap = (copy.copy(self.auto), self._absent)
        self._update_modes(feats, s + WINDOW)
        self._update_path(feats, s + WINDOW)
        cur = ctx.positions[-1, DOG.root, :2]
        tgt = self.path[last]
        cur_h = float(root_heading(ctx.rotations[-1, DOG.root]))
        tgt = capped_target(cur, tgt, cur_h, (WINDOW - 1) / FPS)
        presets = [self._preset(i) for i in range(s, s + WINDOW)]
        heading = travel_heading(cur, tgt, float(feats.heading[last_o] + self.dheading), (WINDOW - 1) / FPS)
        turn = (heading - cur_h + np.pi) % (2 * np.pi) - np.pi
        cap = np.radians(MAX_TURN_PER_WINDOW_DEG)
        if abs(turn) > cap:
            heading = cur_h + float(np.clip(turn, -cap, cap))
        req = WindowRequest(ctx.positions, ctx.rotations, ctx.contacts, target_xy=tgt,
                            target_heading=heading)
        upright = all(p.root_height is not None and p.root_height.upright for p in presets[CONTEXT:])
        if upright and ctx.positions[-1, DOG.root, 2] >= STANDING_FLOOR_M:
            req.min_root_z = STANDING_FLOOR_M
            req.min_root_frames = commit_end - s - CONTEXT      # the frames this window keeps
        look = presets[-1].look if self.look_override is None else self.look_override
        if look:
            yaw = feats.head_yaw[s_o:s_o + WINDOW] + self.dheading
            pitch = np.clip(feats.head_pitch[s_o:s_o + WINDOW], *HEAD_PITCH_RANGE_RAD)
            req.head_rot = yaw_matrix(yaw) @ axis_angle_matrix("Y", -pitch) @ self.offset
        req.inpaint = inpaint_targets(feats, presets, s - self._o, float(ctx.positions[-1, DOG.root, 2]),
                                      lambda i: preset_for(self.modes[i + self._o]).propagate_jump)
        return req, snap
