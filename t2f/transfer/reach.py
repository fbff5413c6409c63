"""How far one window may ask the dog to go: the speeds a real dog covers with planted paws.

A target beyond them (a human sprinting, a performer walking backwards, a tracking jump) is
pulled in, and the path catches up later.  Both caps come from the data, MANN's root speed
over 0.5 s (46 clips, 26.7 min; ``/tmp`` script in the closing note of issue 17):

* any direction: 1.23 m/s is its 95th percentile (2.08 m/s the 98th, 2.72 m/s the 99th):
  faster gaits are rare in the data, and the shipped generator's are not ones a dog could
  run.  Its residual root force in t2f-sim (the force no paw provides, body weights; MANN's
  own windows: 95 % below 0.23) on the two runs of ../shared/data/human, by the speed cap:
  2.8 m/s 0.84-1.05, 2.0 m/s 0.40-0.65, 1.6 m/s 0.30-0.37, 1.2 m/s 0.08.  So a sprint
  becomes a brisk trot;
* backwards (against the dog's heading): a dog backs up slowly, faster than 0.3 m/s in 0.4 %
  of MANN's time.  A human walking backwards at 1 m/s made the dog moonwalk, paws sliding
  0.89 m/s (human_check walk-back clips);
* sideways (across the dog's facing): a dog goes where it faces.  MANN's lateral root speed
  (over 0.5 s, across the heading it ends with) is above 0.4 m/s in 5.2 % of its time, and
  a dog asked to crab faster slides its paws.  Nothing is lost by turning, so a sideways
  target is not pulled in: :func:`travel_heading` turns the heading asked for towards the
  travel until it is crossed at 0.4 m/s.  A dog backing up is not turned (it keeps facing a
  performer walking backwards); its target is pulled in to cross at 0.4 m/s instead.
"""
from __future__ import annotations

import numpy as np

MAX_SPEED_M_S = 1.25
MAX_BACKWARD_M_S = 0.3
MAX_SIDEWAYS_M_S = 0.4


def capped_target(cur_xy: np.ndarray, tgt_xy: np.ndarray, heading_rad: float, seconds: float) -> np.ndarray:
    """``tgt_xy`` pulled in so that going there from ``cur_xy`` in ``seconds`` keeps within
    MAX_SPEED_M_S, and within MAX_BACKWARD_M_S against ``heading_rad`` (the dog's facing).
    Backing up, the dog also crosses its facing at no more than MAX_SIDEWAYS_M_S: a dog that
    lags a fast performer walking backwards has its target metres behind, and each sway of
    the performer's hips swung that target from side to side across its facing (median
    0.59 m/s, up to 1.17, on a public Bandai walk-back played at twice its pace, 0.84 m/s),
    which it crabbed after."""
    cur, d = np.asarray(cur_xy, float), np.asarray(tgt_xy, float) - np.asarray(cur_xy, float)
    fwd = np.array([np.cos(heading_rad), np.sin(heading_rad)])
    along = float(d @ fwd)
    back = MAX_BACKWARD_M_S * seconds
    if along < -back:
        d = d - (along + back) * fwd
    if along < 0:
        left = np.array([-fwd[1], fwd[0]])
        side, most = float(d @ left), MAX_SIDEWAYS_M_S * seconds
        if abs(side) > most:
            d = d - (side - np.sign(side) * most) * left
    reach = MAX_SPEED_M_S * seconds
    n = float(np.linalg.norm(d))
    if n > reach:
        d = d * (reach / n)
    return cur + d


#: travel this far behind the side is backing up (capped_target slows it), not a side-step:
#: the turn fades out between square to the heading and this angle
BACKING_FROM_RAD = np.radians(120.0)


def travel_heading(cur_xy: np.ndarray, tgt_xy: np.ndarray, heading_rad: float, seconds: float) -> float:
    """``heading_rad`` (the heading asked for at ``tgt_xy``) turned towards the travel from
    ``cur_xy``, just enough that going there in ``seconds`` crosses it at MAX_SIDEWAYS_M_S.
    Travel that crosses it slower (along it, or slow) leaves it as it is, and so does backing
    up (travel BACKING_FROM_RAD or more off the heading): a dog that lags a performer walking
    backwards would otherwise turn about at every sway of the performer's hips.  Between
    square to the heading and that angle the turn fades out, so the heading never jumps."""
    d = np.asarray(tgt_xy, float) - np.asarray(cur_xy, float)
    speed = float(np.linalg.norm(d)) / seconds
    travel = float(np.arctan2(d[1], d[0]))
    phi = (travel - heading_rad + np.pi) % (2 * np.pi) - np.pi        # travel, seen from the heading
    if speed * abs(np.sin(phi)) <= MAX_SIDEWAYS_M_S or abs(phi) >= BACKING_FROM_RAD:
        return float(heading_rad)
    most = float(np.arcsin(MAX_SIDEWAYS_M_S / speed))                # the largest angle off travel
    turn = abs(phi) - most
    if abs(phi) > np.pi / 2:
        turn *= (BACKING_FROM_RAD - abs(phi)) / (BACKING_FROM_RAD - np.pi / 2)
    return float(heading_rad + np.sign(phi) * turn)
