"""The guidance's penalty and its gradient written out by hand, in numpy.

``t2f.physics.penalties`` on torch is the reference, and autograd gives its gradient. That is
exact, but slow for the guidance. A window is (B, 32, 5, 3) numbers, and every tensor op costs
its dispatch, not its arithmetic. A guided step (penalty and gradient, five backtracking
candidates, the joint positions moved with the rotations) took 6.2 ms on one thread. The
tennis session, replanned live (12-frame commits), takes 9.5 guided steps a window, so that
was 60 ms of a 210 ms window; here a step takes 2.2 ms.

The maths is the reference's, term by term (see t2f.physics for what each term means):
FK of the four paws and the centre of mass from the root and the 6D rotations (Gram-Schmidt
on the first two columns), then the penalties. The backward pass runs the same chain in
reverse. Contacts, the root speed that marks slow frames, and the paw heights that decide
which paws are on the floor or in the air only select: no gradient flows through them, as in
the reference (``.detach()`` there). Everything is float64; tests/test_physics.py checks the
loss and the gradient against torch autograd on real MANN windows, perturbed so every term acts.
"""
from __future__ import annotations

import numpy as np

from t2f.convention import FPS
from t2f.features import CONTACT_SLICE, JOINT_CH, N_JOINTS
from t2f.ground import G_M_S2
from t2f.skeleton import DOG


def _ancestors() -> np.ndarray:
    """(J, J) A[j, e] = 1 where joint e is j or one of j's ancestors (e's bone lies on j's chain)."""
    a = np.zeros((N_JOINTS, N_JOINTS))
    for j in range(N_JOINTS):
        e = j
        while e > 0:
            a[j, e] = 1.0
            e = int(DOG.parents[e])
    return a


ANC = _ancestors()
PARENT = np.array([max(int(p), 0) for p in DOG.parents])
OFFSETS = np.asarray(DOG.offsets, dtype=np.float64)
_BODY = np.array([not e for e in DOG.is_end], dtype=np.float64)          # joints that weigh
#: rows of the penalties' FK: the 4 paws and the centre of mass (the mean of the joints that
#: weigh), each a sum of bones; only the rotations of those bones' parents are needed
ROWS = np.concatenate([ANC[list(DOG.paws)], (_BODY @ ANC / _BODY.sum())[None]])   # (5, J)
USED = np.nonzero(np.abs(ROWS).sum(0) > 0)[0]                                     # bones used
ROWS_USED = ROWS[:, USED]                                                         # (5, E)
PARENT_USED = np.unique(PARENT[USED])                                             # (P,)
PARENT_SLOT = np.searchsorted(PARENT_USED, PARENT[USED])                          # (E,) into it

_OFF_USED = OFFSETS[USED]                                    # (E, 3) bones the penalties use
#: (P, E) 1 where bone e hangs from used parent p: gathers bone gradients to their rotation
_SCATTER = (np.arange(len(PARENT_USED))[:, None] == PARENT_SLOT[None]).astype(np.float64)
#: (3P, E) the bone gradients gathered to the rotation columns' (b1, b2, b3 of each parent)
_GATHER = np.concatenate([_SCATTER * _OFF_USED[:, k] for k in range(3)])
_EPS = 1e-8
_SOFT_MIN_M = 0.01                                           # t2f.physics._soft_min's temperature


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b on the last axis (np.cross moves axes about: 5x slower at this size)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _rows(m: np.ndarray, a: np.ndarray) -> np.ndarray:
    """m (R, E) applied over axis 2 of a (B, T, E, 3) -> (B, T, R, 3), as one matrix product."""
    b, t, e, c = a.shape
    return (m @ a.transpose(2, 0, 1, 3).reshape(e, -1)).reshape(-1, b, t, c).transpose(1, 2, 0, 3)


def _bones(b1: np.ndarray, b2: np.ndarray, b3: np.ndarray, slot: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(B, T, E, 3) each bone, its parent's rotation (columns b1, b2, b3 at ``slot``) applied to
    its offset (E, 3)."""
    o = offsets
    return b1[:, :, slot] * o[:, 0:1] + b2[:, :, slot] * o[:, 1:2] + b3[:, :, slot] * o[:, 2:3]


def _gram_schmidt(a1: np.ndarray, a2: np.ndarray) -> tuple:
    """The 6D rotation's columns (b1, b2, b3), and what the backward pass needs."""
    n1 = np.maximum(np.sqrt((a1 * a1).sum(-1, keepdims=True)), _EPS)
    b1 = a1 / n1
    s = (b1 * a2).sum(-1, keepdims=True)
    u = a2 - s * b1
    n2 = np.maximum(np.sqrt((u * u).sum(-1, keepdims=True)), _EPS)
    b2 = u / n2
    return b1, b2, _cross(b1, b2), (a2, n1, s, n2)


def _gram_schmidt_grad(b1, b2, cache, g1, g2, g3) -> tuple[np.ndarray, np.ndarray]:
    """Gradients of (a1, a2) from those of the columns (b1, b2, b3)."""
    a2, n1, s, n2 = cache
    g1 = g1 + _cross(b2, g3)                 # b3 = b1 x b2
    g2 = g2 + _cross(g3, b1)
    gu = (g2 - b2 * (b2 * g2).sum(-1, keepdims=True)) / n2
    ga2 = gu - b1 * (b1 * gu).sum(-1, keepdims=True)
    g1 = g1 - s * gu - a2 * (b1 * gu).sum(-1, keepdims=True)
    ga1 = (g1 - b1 * (b1 * g1).sum(-1, keepdims=True)) / n1
    return ga1, ga2


class Penalty:
    """The weighted penalty (B,) of stage-2 windows and its gradient, for one window's guide:
    ``flight_ok`` (B0, T) and the optional target (``z_m``, ``mask``: (B0, T, 5)) are that
    window's; a call with B = k * B0 windows scores k stacked candidates of it."""

    def __init__(self, cfg, mean: np.ndarray, std: np.ndarray, flight_ok: np.ndarray,
                 target_z: np.ndarray | None = None, target_mask: np.ndarray | None = None):
        self.cfg = cfg
        n = N_JOINTS * JOINT_CH
        self.mean = np.asarray(mean, np.float64)[:n].reshape(N_JOINTS, JOINT_CH)
        self.std = np.asarray(std, np.float64)[:n].reshape(N_JOINTS, JOINT_CH)
        self.cmean = np.asarray(mean, np.float64)[CONTACT_SLICE]
        self.cstd = np.asarray(std, np.float64)[CONTACT_SLICE]
        self.flight_ok = np.asarray(flight_ok, bool)
        self.tz = None if target_z is None else np.asarray(target_z, np.float64)
        self.tmask = None if target_mask is None else np.asarray(target_mask, np.float64)

    def _tiled(self, a: np.ndarray | None, b: int) -> np.ndarray | None:
        return None if a is None else np.tile(a, (b // a.shape[0],) + (1,) * (a.ndim - 1))

    def __call__(self, x: np.ndarray, grad: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """x (B, T, 247) normalised -> (loss (B,), d loss / d x (B, T, 247) or None)."""
        cfg = self.cfg
        x = np.asarray(x, np.float64)
        b, t = x.shape[:2]
        j = x[..., : N_JOINTS * JOINT_CH].reshape(b, t, N_JOINTS, JOINT_CH) * self.std + self.mean
        rot6 = j[:, :, PARENT_USED, 3:]
        b1, b2, b3, gs = _gram_schmidt(rot6[..., :3], rot6[..., 3:])
        bone = _bones(b1, b2, b3, PARENT_SLOT, _OFF_USED)
        root = j[:, :, 0, :3]
        pts = root[:, :, None] + _rows(ROWS_USED, bone)
        paws, com = pts[:, :, :4], pts[:, :, 4]
        z = paws[..., 2]

        con = x[..., CONTACT_SLICE] * self.cstd + self.cmean
        planted = (con > cfg.contact_p).astype(np.float64)
        flight_ok = self._tiled(self.flight_ok, b)
        grounded = (~flight_ok).astype(np.float64)
        m = cfg.floor_margin_m

        v = (paws[:, 1:] - paws[:, :-1]) * FPS
        both = planted[:, 1:] * planted[:, :-1]
        slide = (both * (v * v).sum(-1)).sum((1, 2))
        below = np.maximum(-z, 0.0)
        floor = (below * below).sum((1, 2))
        e = -z / _SOFT_MIN_M
        emax = e.max(-1, keepdims=True)
        w = np.exp(e - emax)
        wsum = w.sum(-1, keepdims=True)
        low = -_SOFT_MIN_M * (np.log(wsum) + emax)[..., 0]
        soft = w / wsum                                          # d low / d z
        over = np.maximum(low - m, 0.0)
        flt = (grounded * over * over).sum(1)
        up = np.maximum(z - m, 0.0)
        hw = grounded[..., None] * planted
        high = (hw * up * up).sum((1, 2))
        speed = np.sqrt((((root[:, 1:, :2] - root[:, :-1, :2]) * FPS) ** 2).sum(-1))
        slow = np.concatenate([speed[:, :1], speed], 1) < cfg.slow_speed_m_s
        on = (planted > 0) & (z < m + 0.02)
        big = 1e3 * (~on)
        pxy, cxy = paws[..., :2], com[..., :2]
        lo_all, hi_all = pxy + big[..., None], pxy - big[..., None]
        i_lo, i_hi = lo_all.argmin(-2), hi_all.argmax(-2)               # (B, T, 2)
        lo = np.take_along_axis(lo_all, i_lo[:, :, None], -2)[:, :, 0]
        hi = np.take_along_axis(hi_all, i_hi[:, :, None], -2)[:, :, 0]
        r_lo, r_hi = np.maximum(lo - cxy, 0.0), np.maximum(cxy - hi, 0.0)
        bw = slow * (on.sum(-1) >= 3)
        balance = (bw * (r_lo * r_lo + r_hi * r_hi).sum(-1)).sum(1)
        k2 = (FPS / 3) ** 2
        acc = (root[:, 6:] - 2 * root[:, 3:-3] + root[:, :-6]) * k2
        acc[..., 2] += G_M_S2
        air = (flight_ok[:, 3:-3] & (z[:, 3:-3].min(-1) > m)).astype(np.float64)
        flight = (air * (acc * acc).sum(-1)).sum(1)
        tz, tmask = self._tiled(self.tz, b), self._tiled(self.tmask, b)
        if tz is None:
            err, tgt = None, np.zeros(b)
        else:
            err = (np.concatenate([root[..., 2:3], z], -1) - tz) * tmask
            tgt = (err * err).sum((1, 2))
        loss = (cfg.slide_weight * slide + cfg.floor_weight * floor + cfg.float_weight * flt
                + cfg.contact_height_weight * high + cfg.balance_weight * balance
                + cfg.flight_weight * flight + cfg.target_weight * tgt)
        if not grad:
            return loss, None

        # ---- backward: d loss / d (paws, com, root), then through FK and Gram-Schmidt
        gp = np.zeros_like(paws)
        gv = (2 * cfg.slide_weight * FPS) * both[..., None] * v
        gp[:, 1:] += gv
        gp[:, :-1] -= gv
        gz = -2 * cfg.floor_weight * below
        gz = gz + (2 * cfg.float_weight * grounded * over)[..., None] * soft
        gz = gz + 2 * cfg.contact_height_weight * hw * up
        groot = np.zeros_like(root)
        if err is not None:
            ge = 2 * cfg.target_weight * err * tmask
            groot[..., 2] += ge[..., 0]
            gz = gz + ge[..., 1:]
        gp[..., 2] += gz
        gbw = (2 * cfg.balance_weight) * bw[..., None]
        gcom = np.zeros_like(com)
        gcom[..., :2] = gbw * (r_hi - r_lo)
        glo, ghi = gbw * r_lo, -gbw * r_hi                              # (B, T, 2)
        axis = np.arange(2)
        bi, ti = np.meshgrid(np.arange(b), np.arange(t), indexing="ij")
        np.add.at(gp, (bi[..., None], ti[..., None], i_lo, axis), glo)
        np.add.at(gp, (bi[..., None], ti[..., None], i_hi, axis), ghi)
        ga = (2 * cfg.flight_weight * k2) * air[..., None] * acc
        groot[:, 6:] += ga
        groot[:, 3:-3] -= 2 * ga
        groot[:, :-6] += ga

        gpts = np.concatenate([gp, gcom[:, :, None]], 2)                # (B, T, 5, 3)
        groot += gpts.sum(2)
        gbone = _rows(ROWS_USED.T, gpts)                                    # (B, T, E, 3)
        g1, g2, g3 = np.split(_rows(_GATHER, gbone), 3, axis=2)         # (B, T, P, 3) each
        ga1, ga2 = _gram_schmidt_grad(b1, b2, gs, g1, g2, g3)
        gj = np.zeros((b, t, N_JOINTS, JOINT_CH))
        gj[:, :, 0, :3] = groot
        gj[:, :, PARENT_USED, 3:6] += ga1
        gj[:, :, PARENT_USED, 6:9] += ga2
        gx = np.zeros_like(x)
        gx[..., : N_JOINTS * JOINT_CH] = (gj * self.std).reshape(b, t, -1)
        return loss, gx

    def joint_positions(self, x: np.ndarray) -> np.ndarray:
        """Normalised stage-2 features (B, T, 247) -> FK joint positions (B, T, J, 3), as
        t2f.physics.joint_positions (the root, and every joint from the rotations and the bones)."""
        j = np.asarray(x, np.float64)[..., : N_JOINTS * JOINT_CH].reshape(*x.shape[:2], N_JOINTS, JOINT_CH) \
            * self.std + self.mean
        b1, b2, b3, _ = _gram_schmidt(j[..., 3:6], j[..., 6:9])
        return j[:, :, :1, :3] + _rows(ANC, _bones(b1, b2, b3, PARENT, OFFSETS))

