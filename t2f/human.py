"""Human motion on the canonical skeleton (t2f.skeleton.HUMAN_JOINTS), from any source.

``HumanMotion.positions`` is (T, 19, 3) world positions in metres, Z up, 60 fps, floor at z=0.
Sources: BVH in the Bandai, CMU cgspeed, CMU 3ds-Max-named and iClone CC_Base conventions
(detected from joint names), the SAMP npz layout of ``sit_chair/``, and (in capture/) BlazePose.
Only *positions* are used downstream, so every source feeds the same path.
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from t2f.bvh import Bvh, read_bvh
from t2f.convention import FPS, Y_UP_TO_Z_UP, resample_linear, yup_to_zup_points
from t2f.kinematics import fk_numpy
from t2f.skeleton import H, HEAD_TO_CROWN_M, HUMAN_JOINTS, HUMAN_NAME_MAPS, HUMAN_SIGNATURES, HUMAN_UNITS

#: the synthesised nose sits this far in front of the head joint (metres)
NOSE_FORWARD_M = 0.10


@dataclass
class HumanMotion:
    positions: np.ndarray     # (T, 19, 3) metres, Z up
    fps: float = FPS
    source: str = ""
    convention: str = ""
    floor_shift_m: float = 0.0   # applied at load to put the floor at z = 0

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    def joint(self, name: str) -> np.ndarray:
        return self.positions[:, H[name]]

    def stature_m(self) -> float:
        """Standing height (metres): the head joint's 90th-percentile height over the frames
        where both feet are on the floor (toes below 12 cm), plus the convention's head-joint
        to crown distance (HEAD_TO_CROWN_M)."""
        head = self.joint("head")[:, 2]
        on_floor = np.maximum(self.joint("l_toe")[:, 2], self.joint("r_toe")[:, 2]) < 0.12
        sel = head[on_floor] if on_floor.sum() >= 10 else head
        return float(np.percentile(sel, 90) + HEAD_TO_CROWN_M.get(self.convention, 0.2))

    def min_toe_height_m(self) -> float:
        return float(min(self.joint("l_toe")[:, 2].min(), self.joint("r_toe")[:, 2].min()))


def detect_convention(bvh: Bvh) -> str:
    names = set(bvh.names)
    for conv, sig in HUMAN_SIGNATURES:
        if sig in names:
            return conv
    raise ValueError("unknown human skeleton: none of the Bandai, CMU or iClone joint names found "
                     f"(joints: {', '.join(bvh.names[:6])}, ...)")


def _drop_tpose(rot: np.ndarray, trans: np.ndarray, pos: np.ndarray, conv: str):
    """Some CMU clips start with a T-pose frame: drop frame 0 when it differs from frame 1 by
    more than 20 cm at some joint (no real motion moves that far in one frame)."""
    if pos.shape[0] > 2 and np.linalg.norm(pos[0] - pos[1], axis=-1).max() > 0.2 * (1 / HUMAN_UNITS[conv]):
        return rot[1:], trans[1:], pos[1:]
    return rot, trans, pos


def human_from_bvh(bvh: Bvh, source: str = "") -> HumanMotion:
    if bvh.n_frames == 0:
        raise ValueError(f"{source or 'BVH'}: no motion ('Frames: 0'); a clip needs at least 2 frames")
    conv = detect_convention(bvh)
    nmap = HUMAN_NAME_MAPS[conv]
    missing = [f for f in nmap.values() if f not in bvh.names]
    if missing:
        raise ValueError(f"{conv} skeleton without joints {', '.join(missing)}")
    rot, trans = bvh.local_transforms()
    g_rot, g_pos = fk_numpy(rot, trans, bvh.parents)
    rot, trans, g_pos = _drop_tpose(rot, trans, g_pos, conv)
    g_rot = g_rot[-g_pos.shape[0]:]
    # the toe tip (End Site) where the file has one, else the toe joint
    idx = [bvh.index(nmap[n] + "_End") if n.endswith("_toe") and nmap[n] + "_End" in bvh.names
           else bvh.index(nmap[n]) for n in HUMAN_JOINTS if n != "nose"]
    head = bvh.index(nmap["head"])
    # The nose: the head joint plus the head's own "forward" axis.  Conventions disagree on
    # the rest orientation of head bones, so that axis is measured from the data: over the
    # first frames, the body's facing (from hips and shoulders) expressed in the head frame.
    unit = HUMAN_UNITS[conv]
    fwd_local = _head_forward_local(g_pos, g_rot[:, head], bvh, nmap)
    nose = g_pos[:, head] + (g_rot[:, head] @ fwd_local) * (NOSE_FORWARD_M / unit)
    pos = np.empty((g_pos.shape[0], len(HUMAN_JOINTS), 3))
    k = 0
    for i, n in enumerate(HUMAN_JOINTS):
        if n == "nose":
            pos[:, i] = nose
        else:
            pos[:, i] = g_pos[:, idx[k]]
            k += 1
    pos = yup_to_zup_points(pos) * unit
    pos = resample_linear(pos, bvh.fps)
    pos, shift = ground(pos)
    return HumanMotion(pos, FPS, source, conv, shift)


def _head_forward_local(g_pos, head_rot, bvh: Bvh, nmap) -> np.ndarray:
    """Head-local unit vector pointing where the body faces, from the first 30 frames (file
    axes, Y up: facing = (left - right) x up)."""
    n = min(30, g_pos.shape[0])
    lr = (g_pos[:n, bvh.index(nmap["l_hip"])] - g_pos[:n, bvh.index(nmap["r_hip"])]
          + g_pos[:n, bvh.index(nmap["l_shoulder"])] - g_pos[:n, bvh.index(nmap["r_shoulder"])])
    face = np.cross(lr, np.array([0.0, 1.0, 0.0]))
    face /= np.maximum(np.linalg.norm(face, axis=-1, keepdims=True), 1e-9)
    local = np.einsum("tji,tj->ti", head_rot[:n], face)       # R^T face
    v = local.mean(0)
    return v / max(np.linalg.norm(v), 1e-9)


#: a toe joint (ball of the foot) stands about 3 cm above the floor; a clip whose lower toe's
#: 5th-percentile height is outside FLOOR_BAND_M is shifted so that it is TOE_CLEARANCE_M
#: (some CMU iClone retargets float ~1 m below the floor, or 7 cm above it)
TOE_CLEARANCE_M = 0.03
FLOOR_BAND_M = (0.0, 0.05)


def ground(pos: np.ndarray) -> tuple[np.ndarray, float]:
    """Shift (T, 19, 3) positions so the floor is at z = 0 when it is clearly elsewhere.
    Returns the positions and the vertical shift applied (metres)."""
    toe = np.minimum(pos[:, H["l_toe"], 2], pos[:, H["r_toe"], 2])
    low = float(np.percentile(toe, 5))
    if FLOOR_BAND_M[0] <= low <= FLOOR_BAND_M[1]:
        return pos, 0.0
    shift = TOE_CLEARANCE_M - low
    out = pos.copy()
    out[..., 2] += shift
    return out, shift


def load_samp_npz(path: str | os.PathLike) -> HumanMotion:
    """The sit_chair npz: ``names``, ``pos`` (T, 15, 3) metres Z up, ``rot`` world rotations,
    ``rest_rot``, ``fps``.  Neck and toes are derived (shoulder midpoint; ankle moved 12 cm
    forward along the foot and down to the ankle's floor clearance)."""
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: not a readable npz ({e})") from None
    with z:
        missing = [k for k in SAMP_NPZ_KEYS if k not in z.files]
        if missing:
            raise ValueError(f"{path}: not a SAMP-layout human npz: missing {', '.join(missing)} "
                             f"(has {', '.join(z.files) or 'nothing'}; needs {', '.join(SAMP_NPZ_KEYS)})")
        names = [str(n) for n in z["names"]]
        p = z["pos"].astype(np.float64)
        rot = z["rot"].astype(np.float64)
        rest = z["rest_rot"].astype(np.float64)
        fps = float(z["fps"])
        up = str(z["up"]) if "up" in z.files else "z"
    t, j = p.shape[0], len(names)
    if p.ndim != 3 or p.shape[1:] != (j, 3) or rot.shape != (t, j, 3, 3) or rest.shape != (j, 3, 3):
        raise ValueError(f"{path}: array shapes do not fit {j} joints: pos {p.shape}, rot {rot.shape}, "
                         f"rest_rot {rest.shape} (want (T, J, 3), (T, J, 3, 3), (J, 3, 3))")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"{path}: fps must be a positive number; got {fps}")
    nmap = HUMAN_NAME_MAPS["samp"]
    absent = sorted({f for f in nmap.values() if f not in names})
    if absent:
        raise ValueError(f"{path}: joints {', '.join(absent)} not found (joints: {', '.join(names[:8])}"
                         f"{', ...' if len(names) > 8 else ''})")
    if up == "y":                 # to the kit's Z up: points C p, rotations C R C^T
        c = Y_UP_TO_Z_UP
        p, rot, rest = p @ c.T, c @ rot @ c.T, c @ rest @ c.T
    elif up != "z":
        raise ValueError(f"{path}: up must be 'z' or 'y'; got {up!r}")
    pos = np.empty((p.shape[0], len(HUMAN_JOINTS), 3))
    for n, f in nmap.items():
        pos[:, H[n]] = p[:, names.index(f)]
    pos[:, H["neck"]] = 0.5 * (pos[:, H["l_shoulder"]] + pos[:, H["r_shoulder"]])
    hi = names.index(nmap["head"])
    # facing of the rest pose: pelvis-frame +x (AMP humanoid faces +x), in the file's axes
    fwd_rest = np.array([1.0, 0.0, 0.0])      # C keeps x: the same in a converted Y-up file
    head_fwd = np.einsum("tij,j->ti", rot[:, hi] @ rest[hi].T, fwd_rest)
    pos[:, H["nose"]] = pos[:, H["head"]] + NOSE_FORWARD_M * head_fwd
    for side in ("l", "r"):
        fi = names.index(nmap[f"{side}_ankle"])
        foot_fwd = np.einsum("tij,j->ti", rot[:, fi] @ rest[fi].T, fwd_rest)
        foot_fwd[:, 2] = 0
        foot_fwd /= np.maximum(np.linalg.norm(foot_fwd, axis=-1, keepdims=True), 1e-6)
        toe = pos[:, H[f"{side}_ankle"]] + 0.12 * foot_fwd
        toe[:, 2] = pos[:, H[f"{side}_ankle"], 2] - 0.05
        pos[:, H[f"{side}_toe"]] = toe
    pos = resample_linear(pos, fps)
    return HumanMotion(pos, FPS, str(path), "samp")


#: the keys of a SAMP-layout npz (``up``, 'z' or 'y', is optional: 'z')
SAMP_NPZ_KEYS = ("names", "pos", "rot", "rest_rot", "fps")
#: a standing adult's height (the issue's 1.4-2.1 m) and the band beyond which a clip is refused
#: as the wrong unit (a child, a crouched or seated clip still fits 0.8-2.6 m)
STATURE_TYPICAL_M = (1.4, 2.1)
STATURE_LIMITS_M = (0.8, 2.6)
_UNIT_GUESSES = {100.0: "x100: mm read as cm?", 10.0: "x10: mm read as cm, or cm as m?",
                 2.54: "x2.54: cm read as inches?", 1 / 2.54: "inches read as cm?",
                 0.1: "x0.1", 0.01: "x0.01: metres read as cm?"}


def check_human(h: HumanMotion, path: str | os.PathLike) -> HumanMotion:
    """Refuse a clip that cannot be a person: non-finite positions, a height outside
    STATURE_LIMITS_M (the wrong unit); warn outside STATURE_TYPICAL_M."""
    if h.n_frames < 2:
        raise ValueError(f"{path}: clip too short ({h.n_frames} frames; needs at least 2)")
    if not np.all(np.isfinite(h.positions)):
        bad = int((~np.isfinite(h.positions)).any(axis=(1, 2)).sum())
        raise ValueError(f"{path}: {bad} of {h.n_frames} frames hold NaN or infinite joint positions")
    height = h.stature_m()
    lo, hi = STATURE_LIMITS_M
    if not lo <= height <= hi:
        ratio = height / 1.7
        guess = min(_UNIT_GUESSES, key=lambda f: abs(np.log(ratio / f)))
        hint = f"; the values look {_UNIT_GUESSES[guess]}" if abs(np.log(ratio / guess)) < 0.4 else ""
        raise ValueError(f"{path}: the performer is {height:.3g} m tall (a standing adult is "
                         f"{STATURE_TYPICAL_M[0]}-{STATURE_TYPICAL_M[1]} m): wrong unit{hint}")
    if not STATURE_TYPICAL_M[0] <= height <= STATURE_TYPICAL_M[1]:
        print(f"warning: {path}: the performer is {height:.2f} m tall (a standing adult is "
              f"{STATURE_TYPICAL_M[0]}-{STATURE_TYPICAL_M[1]} m); check the unit", file=sys.stderr)
    return h


def load_human(path: str | os.PathLike) -> HumanMotion:
    """Load a human clip (.bvh or SAMP-layout .npz) onto the canonical skeleton; refuse clips
    that cannot be a person (see check_human)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    if path.suffix.lower() == ".npz":
        return check_human(load_samp_npz(path), path)
    if path.suffix.lower() != ".bvh":
        raise ValueError(f"{path}: expected a .bvh or .npz human clip")
    return check_human(human_from_bvh(read_bvh(path), str(path)), path)
