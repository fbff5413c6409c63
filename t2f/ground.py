"""Whole-dog floor contact: every stretch off the floor is a ballistic flight or it is put down.

The generator's paws are pinned one by one (t2f.footlock), but nothing there looks at the
whole dog: a begging dog whose hind paws hover 10 cm up, or a jump whose root keeps climbing
after the last paw has left the floor, needs a force no paw can give.  The physics report
(t2f-sim) shows it as residual root force, and the floating check as frames with no paw down.

This pass, on the finished motion (after smoothing, before and after paw pinning), looks at
each stretch in which no paw is within FLIGHT_M of the floor:

* **ballistic** when it is no longer than a body thrown up by its rise can stay up
  (2 sqrt(2 H / g) + SLACK_S), or when it is a jump (rise >= JUMP_RISE_M, <= MAX_FLIGHT_S):
  the centre of mass then follows that throw exactly, a parabola at
  g = 9.81 m/s² from the last frame with a paw down to the first one after, at constant
  horizontal velocity, so the flight asks for no force at all;
* **hovering** otherwise: the whole dog is lowered until its lowest paw rests on the floor
  (LAND_M above its stance height, PAW_STANCE_M),
  faded in and out over the neighbouring frames so nothing jumps.

Both move the whole body rigidly (the pose is the network's); the paw pinning that follows
plants the paws that are now on the floor and folds a leg whose paw is through it, and a last
pass lifts the body out of the floor where a leg could not.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from t2f.dogmotion import DogMotion, concat_motions
from t2f.skeleton import DOG

G_M_S2 = 9.81
#: a paw End Site within this height of the floor supports the dog (also the floating check's,
#: t2f.evaluation.floating)
FLIGHT_M = 0.03
#: each paw End Site's height when it stands on the floor (front left, front right, hind
#: left, hind right): the median over MANN's stance frames, the figure the simulator's
#: retarget calls its floor (sim/mann_reference.json, mann_paw_stance_m; a test keeps them
#: equal).  A paw End Site lower than this asks the simulated paw to go through the floor.
PAW_STANCE_M = np.array([0.01941, 0.02239, 0.01009, 0.00324])
#: a lowered dog's lowest paw comes to rest this far above its stance height
LAND_M = 0.005
#: a paw may sink this far below its stance height before the body is lifted (a median:
#: real stance frames are below it half the time, by up to 0.6 cm in MANN's median window)
SINK_M = 0.005
#: slack on a flight's ballistic duration: the frames a paw takes to pass the FLIGHT_M band
SLACK_S = 0.05
#: a stretch whose root rises this much is a jump, thrown even when it stays up a little longer
#: than its rise allows (the throw then peaks higher): lowering it would undo the jump
JUMP_RISE_M = 0.1
#: ... up to this long (MANN's longest stretch off the floor, flat ground: 1.1 s)
MAX_FLIGHT_S = 1.0
#: frames over which a lowering fades in and out
FADE_FRAMES = 6
#: a flight lower than a jump is a gait's suspension only this fast (root, horizontal): in
#: MANN (46 clips) the 7 throws slower than 1 m/s last 1-5 frames and rise under 1 cm, while
#: 146 come from trots and gallops at 1-9 m/s.  A slow dog with no paw down that is not
#: jumping (one lifting a paw, shifting its weight) hovers, and is put down
SUSPENSION_MIN_M_S = 1.0


@dataclass
class Flight:
    """Frames [start, stop) with no paw down; ``rise_m`` the root's peak above take-off."""
    start: int
    stop: int
    rise_m: float
    ballistic: bool


def runs(off: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True in a (F,) bool array."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], off.astype(np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def flights(positions: np.ndarray, fps: float) -> list[Flight]:
    """The stretches of positions (F, 27, 3) with no paw End Site within FLIGHT_M of z = 0."""
    low = positions[:, list(DOG.paws), 2].min(axis=1)
    root = positions[:, DOG.root]
    out = []
    for a, b in runs(low > FLIGHT_M):
        take_off = root[max(a - 1, 0), 2]
        rise = float(root[a:b, 2].max() - take_off)
        allowed = 2.0 * np.sqrt(2.0 * max(rise, 0.0) / G_M_S2) + SLACK_S
        # a flight that starts or ends with the clip cannot be judged from its ends: put down
        inside = a > 0 and b < len(low)
        seconds = (b - a) / fps
        if rise >= JUMP_RISE_M:
            throw = seconds <= max(allowed, MAX_FLIGHT_S)
        else:
            speed = float(np.linalg.norm(root[min(b, len(low) - 1), :2] - root[max(a - 1, 0), :2])) * fps / (b - a + 1)
            throw = seconds <= allowed and speed >= SUSPENSION_MIN_M_S
        out.append(Flight(a, b, rise, bool(inside and throw)))
    return out


_BODY = np.array([not e for e in DOG.is_end])


def centre_of_mass(positions: np.ndarray) -> np.ndarray:
    """(F, 3) the mean of the joints that weigh (End Sites excluded), as t2f.physics: in the
    air it is the centre of mass, not the root, that gravity alone moves (a dog that tucks
    its legs moves its root but not its centre of mass)."""
    return positions[:, _BODY].mean(axis=1)


def clearance(positions: np.ndarray) -> np.ndarray:
    """(F,) how far the lowest paw End Site is above its stance height (< 0: through the floor)."""
    return (positions[:, list(DOG.paws), 2] - PAW_STANCE_M).min(axis=1)


def _parabola(root: np.ndarray, a: int, b: int, fps: float) -> np.ndarray:
    """(b - a, 3) positions of a point at frames a..b-1 thrown from frame a-1 to land at frame b."""
    t0, t1 = (a - 1) / fps, b / fps
    t = np.arange(a, b) / fps
    u = ((t - t0) / (t1 - t0))[:, None]
    out = root[a - 1] + u * (root[b] - root[a - 1])
    out[:, 2] += 0.5 * G_M_S2 * (t - t0) * (t1 - t)
    return out


def ground(motion: DogMotion, lift: bool = True) -> DogMotion:
    """The motion with each flight made ballistic and each hover put down (see the module);
    with ``lift``, a body whose paws end up through the floor is lifted out of it (the paw
    pinning, t2f.footlock, folds the legs instead where it can: run it in between)."""
    if motion.n_frames < 3:
        return motion
    return _ground(motion, lift)


def _ground(motion: DogMotion, lift: bool) -> DogMotion:
    pos = motion.positions.copy()
    fps, n = float(motion.fps), motion.n_frames
    fl = flights(pos, fps)
    # 1. hovering: lower the body to rest its lowest paw at LAND_M, faded over FADE_FRAMES
    drop = np.zeros(n)
    low = clearance(pos)
    for f in fl:
        if not f.ballistic:
            drop[f.start:f.stop] = np.maximum(low[f.start:f.stop] - LAND_M, 0.0)
    if drop.any():
        drop = _fade(drop, FADE_FRAMES)
        pos[..., 2] -= drop[:, None]
    # 2. ballistic flights: the root on its throw, the body carried with it
    # (flights do not overlap and a throw moves only its own frames, never another one's ends)
    com = centre_of_mass(pos)
    for f in fl:
        if f.ballistic:
            shift = _parabola(com, f.start, f.stop, fps) - com[f.start:f.stop]
            pos[f.start:f.stop] += shift[:, None, :]
    # 3. nothing below the floor: a body lowered or thrown lower than its paws allow is lifted
    if lift:
        under = np.minimum(clearance(pos) + SINK_M, 0.0)
        pos[..., 2] -= under[:, None]
    contacts = None if motion.contacts is None else motion.contacts.copy()
    return DogMotion(pos, motion.rotations.copy(), motion.fps, contacts)


def _fade(drop: np.ndarray, frames: int) -> np.ndarray:
    """``drop`` spread so that each frame is at least a cosine fade of its neighbours' drops
    (a running max with a taper): the body goes down before a hover and comes back after."""
    out = drop.copy()
    w = 0.5 * (1 + np.cos(np.pi * np.arange(1, frames + 1) / (frames + 1)))
    for k, wk in enumerate(w, start=1):
        out[k:] = np.maximum(out[k:], wk * drop[:-k])
        out[:-k] = np.maximum(out[:-k], wk * drop[k:])
    return out


#: a stream is cut where the dog has a paw down for this many frames on each side: no flight
#: and no lowering's fade reaches across, so the pieces are grounded as the whole clip would be
QUIET_FRAMES = FADE_FRAMES + 1
#: ... or, with no such place (a dog off the floor this long: hovering), here anyway
MAX_HELD_S = 30.0


class GroundStream:
    """ground() over a motion that arrives in pieces, in constant memory.  Frames are held
    until a quiet cut (QUIET_FRAMES paw-down frames on each side), then grounded up to it,
    which gives what ground() gives on the whole clip: a flight is judged on its own ends."""

    def __init__(self, lift: bool = True):
        self.lift = lift
        self._held: list[DogMotion] = []
        self._n_held = 0
        self.n_in = 0

    def push(self, m: DogMotion) -> DogMotion | None:
        self._held.append(m)
        self._n_held += m.n_frames
        self.n_in += m.n_frames
        if self._n_held < 2 * QUIET_FRAMES:
            return None
        cur = concat_motions(self._held)
        down = cur.positions[:, list(DOG.paws), 2].min(axis=1) <= FLIGHT_M
        # cut e is quiet when frames [e - Q, e + Q) all have a paw down
        q = QUIET_FRAMES
        ok = np.convolve(down.astype(np.int32), np.ones(2 * q, dtype=np.int32), "valid") == 2 * q
        cuts = np.flatnonzero(ok) + q                     # ok[i]: frames [i, i + 2q) down
        cuts = cuts[cuts >= q]
        if len(cuts):
            e = int(cuts[-1])
        elif cur.n_frames >= MAX_HELD_S * cur.fps:
            e = cur.n_frames - q
        else:
            self._held = [cur]
            return None
        rest = cur.slice(e, cur.n_frames)
        self._held, self._n_held = ([rest] if rest.n_frames else []), rest.n_frames
        return _ground(cur.slice(0, e), self.lift)

    def flush(self) -> DogMotion | None:
        if not self._held:
            return None
        cur = concat_motions(self._held)
        self._held, self._n_held = [], 0
        # a whole clip shorter than 3 frames is left as it is (ground())
        return cur if self.n_in < 3 else _ground(cur, self.lift)

