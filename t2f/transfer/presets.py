"""Behaviour presets: small named objects that say how a human signal drives the dog.

Defaults are the paper's Table 1.  Heights of the human are taken *relative to the performer's
calibrated standing pelvis height* m_h (Table 1's m_h = 0.92 m is the fallback), so a tall or a
short performer, or BlazePose's fixed-size skeleton, sit and jump alike:
    z_q = (M_q - m_q) / (M_h - m_h) * (z_h - m_h) + m_q,   M_h = m_h + dM_h.
"""
from __future__ import annotations

import functools

from dataclasses import dataclass, field, replace

# Table 1 of the paper
M_Q_WALK = 0.47          # dog walking root height (m)
M_H_WALK = 0.92          # human walking pelvis height (m)
JUMP_M_Q, JUMP_M_H = 1.24, 1.32
SIT_LIE_M_Q, SIT_LIE_M_H = 0.05, 0.46
PUPPET_S, PUPPET_B = 0.77, -0.68

#: dog sitting root height: the median root height of the MANN sitting clips (D1_005 0.17,
#: D1_045 0.18 m); Table 1's 0.05 m is the lowest pose, i.e. lying
DOG_SIT_ROOT_M = 0.17
#: human pelvis seated on the ground (cross-legged / kneeling): ~0.15 m
HUMAN_GROUND_SIT_M = 0.15
#: jump propagation threshold epsilon above m_q (m)
JUMP_EPS_M = 0.05
#: locomotion scale for running, measured: the MANN training frames faster than 2.2 m/s (canter
#: / gallop, 2 % of the data) have a median root speed of 2.96 m/s; the human run clips
#: (Bandai, CMU) run at a median 3.02-3.72 m/s (3.37 m/s together): 2.96 / 3.37 = 0.88, so the
#: dog canters where the human runs (with walk's 0.8 a 3.4 m/s run would ask for 2.7 m/s)
RUN_GAMMA = 0.9
#: a detected jump's root rise above walking height stays within MANN's: its seven jumps rise
#: 0.12-0.48 m.  Table 1's map gives a 0.14 m hop (CMU 131_03) 0.27 m and a 0.4 m jump 0.77 m,
#: which would fly 0.8 s; the root is held on its arc (t2f.transfer.heights), so the dog
#: rises as high as asked
JUMP_MIN_RISE_M = 0.3
JUMP_MAX_RISE_M = 0.5
#: the dog's jump arc, rise(t) = H - g/2 (t - t_peak)^2 (m/s^2): ballistic, so the flight time
#: is the one its apex allows (2 sqrt(2 H / g): 0.64 s for 0.5 m).  MANN's root climbs 0.40-0.48 m
#: in 0.33-0.37 s (D1_057_KAN01_001, D1_ex04_KAN02_003), a fit of g ~ 7, but that includes the
#: push-off on the paws; in the air nothing but gravity acts
JUMP_ARC_G = 9.81
#: a front paw lifted while the other three stand: MANN's reach at most ~0.19 m (99th
#: percentile over the 5,779 frames with one front paw up and three paws planted, root above
#: 0.3 m); Table 1's map, made for rearing, asks a standing dog for 0.5 m and lifts it whole
STAND_PAW_MAX_M = 0.19
#: begging, both hands up: MANN's dogs with both front paws up sit (1,783 frames: root median
#: 0.074 m, paws median 0.33 / 0.39 m, 90th percentile 0.61 / 0.67 m); rearing on the hind
#: legs with the root up is rare there (109 frames, never over 0.5 s)
BEG_ROOT_M = 0.075
BEG_PAW_MAX_M = 0.6
#: a planted front paw's End Site height (MANN stance: 0.019 / 0.022 m, sim/mann_reference.json)
PAW_STANCE_M = 0.02
#: a front paw is pinned while the other is lifted only when the human stands about this still
#: (m/s): a walking performer's raised arm must not make the dog hop on three legs
PAW_PIN_MAX_SPEED_M_S = 0.3


@dataclass(frozen=True)
class HeightMap:
    """Root-height inpainting: Table 1's linear map between walking and the extreme pose."""
    m_q: float
    big_m_q: float
    d_big_m_h: float         # M_h - m_h (Table 1: M_h - 0.92)
    #: imposed through both stages (stage 1's sample and stage 2's guidance), not only by
    #: inpainting: begging, where stage 2 left to itself keeps the dog standing
    held: bool = False

    @property
    def upright(self) -> bool:
        """A map that never asks for a root below walking height (walk, run, jump)."""
        return self.big_m_q >= self.m_q >= M_Q_WALK

    @property
    def slope(self) -> float:
        return (self.big_m_q - self.m_q) / self.d_big_m_h

    def dog_height(self, z_h, m_h: float):
        return self.slope * (z_h - m_h) + self.m_q


@dataclass(frozen=True)
class PawMap:
    """Front-paw heights from hand heights, z_e = s * z_h + b (Table 1), within what a dog in
    that pose does: standing (``one_paw``) the higher hand's paw alone lifts, at most
    ``max_lift_m``, and the other front paw stays planted; begging both follow the hands."""
    s: float = PUPPET_S
    b: float = PUPPET_B
    min_lift_m: float = 0.06     # below this the paw is left to the model (it is on the floor)
    tau: float = 1.0             # impose during every step (see t2f.transfer.targets.PawHeight)
    max_lift_m: float = STAND_PAW_MAX_M
    one_paw: bool = True

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_lift_m < self.max_lift_m:
            raise ValueError(f"PawMap needs 0 <= min_lift_m < max_lift_m; got {self.min_lift_m}, {self.max_lift_m}")


@dataclass(frozen=True)
class Preset:
    name: str
    gamma: float | None = None
    root_height: HeightMap | None = None
    propagate_jump: bool = False
    puppeteer: PawMap | None = None
    look: bool | None = None
    #: which human signal a root-height map reads: the pelvis height
    tags: tuple[str, ...] = field(default_factory=tuple)

    def __add__(self, other: "Preset") -> "Preset":
        """Combine: fields set in ``other`` override (walk + puppeteer + look)."""
        kw = {f: getattr(other, f) for f in ("gamma", "root_height", "puppeteer", "look")
              if getattr(other, f) is not None}
        if self.puppeteer is not None:       # beg+puppeteer: begging keeps its own paw map
            kw.pop("puppeteer", None)
        out = replace(self, name=f"{self.name}+{other.name}", **kw)
        return replace(out, propagate_jump=self.propagate_jump or other.propagate_jump)


#: standing: walking / running humans keep the dog on its feet.  Without a height target the
#: model, free in the absence of a condition, sometimes lies down while the human stands (MANN
#: is 40 % sitting and lying); imposed for the first tau of the steps only, so the gait's own
#: bobbing is restored by the last steps.
STAND = HeightMap(M_Q_WALK, M_Q_WALK, -1.0)
WALK = Preset("walk", gamma=0.8, root_height=STAND, look=True)
RUN = Preset("run", gamma=RUN_GAMMA, root_height=STAND, look=True)
JUMP = Preset("jump", gamma=1.5, root_height=HeightMap(M_Q_WALK, JUMP_M_Q, JUMP_M_H - M_H_WALK),
              propagate_jump=True, look=True)
SIT = Preset("sit", gamma=0.8, root_height=HeightMap(M_Q_WALK, DOG_SIT_ROOT_M, SIT_LIE_M_H - M_H_WALK), look=True)
LIE = Preset("lie", gamma=0.8, root_height=HeightMap(M_Q_WALK, SIT_LIE_M_Q, HUMAN_GROUND_SIT_M - M_H_WALK), look=True)
PUPPETEER = Preset("puppeteer", puppeteer=PawMap())
#: both hands up: the dog sits and begs, front paws following the hands; it barely travels
BEG = Preset("beg", gamma=0.2, root_height=HeightMap(BEG_ROOT_M, BEG_ROOT_M, 1.0, held=True),
             puppeteer=PawMap(max_lift_m=BEG_PAW_MAX_M, one_paw=False), look=True)
LOOK = Preset("look", look=True)
NO_LOOK = Preset("nolook", look=False)

PRESETS = {p.name: p for p in (WALK, RUN, JUMP, SIT, LIE, BEG, PUPPETEER, LOOK, NO_LOOK)}
LOCOMOTION = ("walk", "run", "jump", "sit", "lie", "beg")
#: the gaits: a take-off turns them into a jump, and they set the dog's walking height
GAITS = ("walk", "run")


class Mode(str):
    """A per-frame mode, spelt as users type it (``walk``, ``jump+puppeteer``, ``idle``): a base
    behaviour, then modifiers joined by ``+``.  A str, so it prints, compares and goes into
    JSON unchanged; its parts are read here and nowhere else."""
    __slots__ = ()

    @property
    def base(self) -> str:
        """The behaviour: one of LOCOMOTION, a lone modifier, or "idle" (nobody in view yet)."""
        return self.split("+", 1)[0]

    @property
    def modifiers(self) -> tuple[str, ...]:
        return tuple(self.split("+")[1:])

    @property
    def is_gait(self) -> bool:
        return self.base in GAITS

    def has(self, modifier: str) -> bool:
        return modifier in self.modifiers

    def with_base(self, base: str) -> "Mode":
        """The same modifiers on another behaviour (walk+puppeteer -> jump+puppeteer)."""
        return Mode("+".join((base, *self.modifiers)))


@functools.lru_cache(maxsize=64)
def forced(p: Preset) -> Preset:
    """``p`` as the user forces it (--mode sit, --mode 2:5=lie): a pose the human is not in.
    The automatic modes read sitting and lying from the performer's pelvis, so the dog's
    height follows the human down; forced, the dog takes the preset's pose whatever the
    human does (a sit on a walking clip sits), held through both stages as begging is, and
    in place: a sitting or lying dog does not travel (it still turns with the human)."""
    h = p.root_height
    if h is None or h.upright:
        return p
    return replace(p, gamma=0.0, root_height=HeightMap(h.big_m_q, h.big_m_q, 1.0, held=True))


def parse_preset(spec: str) -> Preset:
    """'walk', 'walk+puppeteer+look', 'sit+nolook' -> a combined Preset."""
    parts = [p.strip() for p in spec.split("+") if p.strip()]
    if not parts:
        raise ValueError("empty mode")
    bad = [p for p in parts if p not in PRESETS]
    if bad:
        raise ValueError(f"mode must be one of {', '.join(PRESETS)} (combine with +) or auto; got {bad[0]!r}")
    out = PRESETS[parts[0]]
    if out.gamma is None:        # a modifier alone rides on walking
        out = WALK + out
    for p in parts[1:]:
        out = out + PRESETS[p]
    return out
