"""Height targets of a window: root height (stand, sit, lie, jump) and front paws (puppeteer).

From the human features and the per-frame presets of one 32-frame window to the inpainting
targets of stage 1 (t2f.transfer.targets).  Frame indices are those of the features; the
caller says which earlier frames were jumps (a jump started in an earlier window).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from t2f.convention import FPS
from t2f.features import CONTEXT, WINDOW
from t2f.transfer import targets
from t2f.transfer.features import HumanFeatures
from t2f.transfer.presets import (JUMP_ARC_G, JUMP_EPS_M, JUMP_MAX_RISE_M, JUMP_MIN_RISE_M, M_Q_WALK, PAW_PIN_MAX_SPEED_M_S,
                                  PAW_STANCE_M, STAND, Preset)

ROOT_Z_RANGE_M = (0.04, 1.3)
#: ground return: see inpaint_targets
GROUND_RETURN_ABOVE_M = 0.6
#: a jump arc needs the human to have risen this much (pelvis or both feet; the automatic
#: mode enters a jump at 8 % pelvis rise or 0.10 m feet)
JUMP_ARC_HUMAN_RISE_M = 0.08


def jump_arc(feats: HumanFeatures, s: int, hm: list, jumping: np.ndarray,
             was_jump: Callable[[int], bool]) -> np.ndarray:
    """(32,) the root rise above walking height for the window's jump frames: a ballistic arc
    (JUMP_ARC_G) from the human's take-off whose apex is Table 1's map of the human's peak rise
    seen so far, within JUMP_MIN_RISE_M..JUMP_MAX_RISE_M.
    A human hop is far shorter than a dog's jump (0.2 s vs ~0.7 s in MANN); asked to follow
    the hop's own profile the model barely leaves the floor (CMU 131_03: 0.16 m).  One arc
    per run of jump frames, at the highest rise seen; none unless the human rose at least
    JUMP_ARC_HUMAN_RISE_M.  ``was_jump(i)``: whether feature frame i (before s) was a jump."""
    arc = np.zeros(WINDOW)
    k = 0
    while k < WINDOW:
        if not jumping[k]:
            k += 1
            continue
        b = k
        while b < WINDOW and jumping[b]:
            b += 1
        a = s + k          # take-off: the jump's first frame, generated or not
        while a > 0 and was_jump(a - 1):
            a -= 1
        seen = feats.jump_rise(slice(a, s + b))        # what is known of this jump so far
        if seen.max() < JUMP_ARC_HUMAN_RISE_M:    # e.g. --mode jump while the human walks
            k = b
            continue
        height = float(np.clip(hm[k].slope * float(seen.max()), JUMP_MIN_RISE_M, JUMP_MAX_RISE_M))
        half = np.sqrt(2 * height / JUMP_ARC_G) * FPS          # frames from take-off to peak
        peak = a + half         # ballistic from the take-off: up and down in 2 sqrt(2 H / g)
        t = (np.arange(s + k, s + b) - peak) / FPS
        arc[k:b] = np.maximum(height - 0.5 * JUMP_ARC_G * t ** 2, 0.0)
        k = b
    return arc


def inpaint_targets(feats: HumanFeatures, presets: list[Preset], s: int, ctx_root_z: float,
                    was_jump: Callable[[int], bool]) -> list:
    """The stage-1 inpainting targets of the window starting at feature frame s, whose
    per-frame presets are ``presets`` (32) and whose context root is ``ctx_root_z`` high."""
    sl = slice(s, s + WINDOW)
    out = []
    new = np.zeros(WINDOW, dtype=bool)
    new[CONTEXT:] = True                      # the context frames are conditioned already
    hm = [p.root_height for p in presets]
    act = np.array([h is not None for h in hm]) & new
    if act.any():
        m_h = feats.standing_pelvis_z
        zh = feats.pelvis_z[sl].copy()
        jumping = np.array([p.propagate_jump for p in presets])
        zh[jumping] = m_h + feats.jump_rise(sl)[jumping]      # in a jump: pelvis or feet
        z = np.array([h.dog_height(v, m_h) if h is not None else 0.0 for h, v in zip(hm, zh)])
        grounded = np.zeros(WINDOW, dtype=bool)
        if jumping.any():
            # ballistic: the arc alone (its apex is the map of the human's peak rise), not the
            # human's own profile scaled up, which would keep the dog up as long as the human
            # but 1.9x as high, and no real dog flies like that
            arc = jump_arc(feats, s, hm, jumping, was_jump)
            z[jumping] = M_Q_WALK + arc[jumping]
            # before take-off and after landing the jump stands on its four paws (stage 1 likes
            # to rear after a jump: 002_04's front paws stayed 0.4-0.57 m up for a second)
            grounded = act & jumping & (arc <= 0)
        z = np.clip(z, *ROOT_Z_RANGE_M)
        # ground return: MANN holds a minute of a dog standing on a raised platform (clip
        # D1_ex03_KAN02_006, root at 1.0-1.2 m), and the shipped stage 1 was trained on it, so
        # after a jump it likes to stay up (002_04 without this: still 0.72-0.86 m high at the
        # end, with it 0.44-0.46 m; a stage 1 trained without that stretch comes down by
        # itself, see the model card); while the dog is that high and only the standing height
        # is asked for, it is imposed through every step until the dog is back down
        back = ctx_root_z > GROUND_RETURN_ABOVE_M and all(h is STAND for h in hm if h is not None)
        out.append(targets.RootHeight(z, act, tau=1.0 if back else None))
        beg = act & np.array([h is not None and h.held for h in hm])
        # held, through stage 2 too: begging sits however stage 2 would like it (see PawMap),
        # and a jump flies for the time its apex allows, no longer (stage 1 alone keeps the
        # dog up for a second after landing: 002_04 floated 1.2 s for a 0.47 m rise)
        hold = beg | (act & jumping)
        if hold.any():
            out.append(targets.RootHeight(z, hold, tau=1.0, guide=True))
        if back:   # as for jumps, the root alone is too weak: move the front paws with it
            out.append(targets.JumpPropagation(z, act, tau=1.0))
        jump = act & jumping & (z > M_Q_WALK + JUMP_EPS_M)
        if jump.any():
            out.append(targets.JumpPropagation(z, jump))   # the generator's tau, as the paper
        if grounded.any():
            out.append(targets.PawHeight(np.full((WINDOW, 2), PAW_STANCE_M), np.repeat(grounded[:, None], 2, 1),
                                         tau=1.0, hind_planted=grounded))
    pm = [p.puppeteer if n else None for p, n in zip(presets, new)]
    if any(p is not None for p in pm):
        speed = np.linalg.norm(np.gradient(feats.root_xy[sl], axis=0), axis=-1) * FPS
        still = speed < PAW_PIN_MAX_SPEED_M_S
        z, on = paw_targets(feats.hand_height()[sl], pm, still)
        if on.any():
            tau = next(p for p in pm if p is not None).tau
            # a paw in the air while the performer stands: the hind paws carry the dog
            out.append(targets.PawHeight(z, on, tau=tau, hind_planted=on.any(axis=1) & still))
    return out


def paw_targets(hand_h: np.ndarray, maps: list, still: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Front-paw height targets (32, 2) and where they are imposed (32, 2 bool), left / right,
    from the hands' heights above the feet (32, 2) and each frame's PawMap (None: no
    puppeteering).  Standing (``one_paw``): the higher hand's paw alone, at most the map's
    ``max_lift_m``, and while the performer stands ``still`` the other front paw is held on
    the floor, so the dog stands on three paws and shifts its weight instead of lifting
    itself whole; begging: both paws follow the hands."""
    z = np.zeros((len(maps), 2))
    on = np.zeros((len(maps), 2), dtype=bool)
    for k, pmap in enumerate(maps):
        if pmap is None:
            continue
        zp = pmap.s * hand_h[k] + pmap.b
        if not (zp > pmap.min_lift_m).any():
            continue
        if pmap.one_paw:
            hi = int(np.argmax(zp))
            z[k, hi], on[k, hi] = min(zp[hi], pmap.max_lift_m), True
            if still[k]:
                z[k, 1 - hi], on[k, 1 - hi] = PAW_STANCE_M, True
        else:
            z[k] = np.clip(zp, PAW_STANCE_M, pmap.max_lift_m)
            on[k] = True
    return z, on
