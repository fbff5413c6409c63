"""Human motion on the canonical skeleton (t2f.skeleton.HUMAN_JOINTS), from any source.

``HumanMotion.positions`` is (T, 19, 3) world positions in metres, Z up, 60 fps, floor at z=0.
Sources: BVH of any humanoid rig whose joints t2f.rigs can name by role (Bandai, CMU, iClone,
Mixamo, Unreal, Rokoko, Xsens, Rigify, SMPL names, ...), the SAMP npz layout of
``sit_chair/``, joint-position arrays (.npz with any joint names, HumanML3D-style .npy in SMPL
order) and (in capture/) BlazePose.  A rig's up axis is measured from the skeleton, and so is
its unit unless its family has a known one, because files rarely say either.  Only
*positions* are used downstream, so every source feeds the same path.
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from t2f.bvh import Bvh, BvhStream, open_bvh
from t2f.convention import (CMU_CGSPEED_UNIT, FPS, Y_UP_TO_Z_UP, in_place_start, resample_linear,
                             resample_linear_in_place, yup_to_zup_points)
from t2f.kinematics import fk_numpy
from t2f.rigs import RoleMap, resolve_roles, smpl_names
from t2f.skeleton import H, HEAD_TO_CROWN_M, HUMAN_JOINTS, HUMAN_UNITS
from t2f.transfer.features import facing_yaw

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
    """The rig family of a BVH (t2f.rigs.FAMILIES), from its joint names."""
    return _bvh_roles(bvh).family.name


def _bvh_roles(bvh: Bvh) -> RoleMap:
    ends = tuple(i for i, j in enumerate(bvh.joints) if j.is_end)
    return resolve_roles(bvh.names, "skeleton", ends)


def _starts_with_tpose(n_frames: int, first_step: float, unit: float) -> bool:
    """Some CMU clips start with a T-pose frame: drop frame 0 when it differs from frame 1 by
    more than 20 cm at some joint (``first_step``, file units: no real motion moves that far
    in one frame)."""
    return n_frames > 2 and first_step > 0.2 * (1 / unit)


def _toe_tip(bvh: Bvh | BvhStream, j: int) -> int:
    """The toe's tip: its End Site where it has one, or the end of a one-child chain below it
    (Mixamo: LeftToeBase -> LeftToe_End -> End Site); else the toe joint itself."""
    parents = bvh.parents
    kids = np.flatnonzero(parents == j)
    while len(kids) == 1:
        j = int(kids[0])
        kids = np.flatnonzero(parents == j)
    return j


#: frames of forward kinematics at a time: FK holds local and global (F, J, 3, 3) rotations,
#: 3.7 GB for 1 h of a 60-joint rig at 120 fps; only the joints kept by role outlive a block
FK_BLOCK_FRAMES = 1000


def load_bvh(path: str | os.PathLike, block_frames: int = FK_BLOCK_FRAMES) -> HumanMotion:
    """A BVH file onto the canonical skeleton (human_from_bvh), its rows read and its FK run
    ``block_frames`` at a time, so that loading needs little more memory than the result."""
    with open_bvh(path) as stream:
        return human_from_bvh(stream, str(path), block_frames)


def human_from_bvh(bvh: Bvh | BvhStream, source: str = "", block_frames: int = FK_BLOCK_FRAMES) -> HumanMotion:
    """Any humanoid BVH (t2f.rigs) onto the canonical skeleton: its joints by role, its up axis
    and, for a family without a known unit, its unit measured from the skeleton.  FK runs
    ``block_frames`` at a time; the result does not depend on it."""
    if bvh.n_frames == 0:
        for _ in bvh.blocks(block_frames):      # a stream's last checks (rows past 'Frames: 0')
            pass
        raise ValueError(f"{source or 'BVH'}: no motion ('Frames: 0'); a clip needs at least 2 frames")
    roles = _bvh_roles(bvh)
    conv = roles.family.name
    # the toe tip (End Site) where the file has one, else the toe joint
    src = {r: (_toe_tip(bvh, i) if r.endswith("_toe") else i) for r, i in roles.index.items()}
    # One buffer holds the clip and then its 60 fps result: the clip sits at its end and is
    # resampled into its front (a long clip has no room for both).
    start = in_place_start(bvh.n_frames, bvh.fps)
    buf = np.zeros((start + bvh.n_frames, len(HUMAN_JOINTS), 3))
    pos = buf[start:]                                      # (F, 19, 3) file units and axes
    head_rot, first_step = _track_roles(bvh, src, pos, block_frames)
    up = detect_up(pos[:, H["head"]], pos[:, [H["l_ankle"], H["r_ankle"]]], source)
    to_zup = _TO_ZUP[up]
    unit = choose_unit(to_zup(pos[:, [H[r] for r in _HEIGHT_ROLES]]), HUMAN_UNITS.get(conv),
                       roles.family.title, source)
    if _starts_with_tpose(bvh.n_frames, first_step, unit):
        start, pos, head_rot = start + 1, pos[1:], head_rot[1:]
    # The nose: the head joint plus the head's own "forward" axis.  Conventions disagree on
    # the rest orientation of head bones, so that axis is measured from the data: over the
    # first frames, the body's facing (from hips and shoulders) expressed in the head frame.
    fwd_local = _head_forward_local(pos, head_rot, _UP_VECTOR[up])
    pos[:, H["nose"]] = pos[:, H["head"]] + (head_rot @ fwd_local) * (NOSE_FORWARD_M / unit)
    del head_rot
    for a in range(0, pos.shape[0], block_frames):         # metres, Z up, in place
        pos[a:a + block_frames] = to_zup(pos[a:a + block_frames]) * unit
    _derive(pos, roles.missing)
    del pos
    n_out = resample_linear_in_place(buf, start, bvh.fps)
    if n_out < buf.shape[0]:
        # give back the frames past the result (most of them for a clip above 60 fps); numpy
        # refuses while a view of buf is alive, and then the result is copied instead
        try:
            buf.resize((n_out,) + buf.shape[1:])
        except ValueError:
            buf = buf[:n_out].copy()
    shift = ground(buf)
    return HumanMotion(buf, FPS, source, conv, shift)


def _track_roles(bvh: Bvh | BvhStream, src: dict[str, int], pos: np.ndarray, block_frames: int
                 ) -> tuple[np.ndarray, float]:
    """FK over the clip, a block at a time, keeping only what the canonical skeleton needs:
    the role joints' positions, written into ``pos`` (F, 19, 3) in canonical order (file units
    and axes; the nose and the roles the rig lacks are left as they are), and returned: the
    head's global rotation (F, 3, 3) for the nose, and the largest joint move from frame 0 to
    frame 1 (file units) for the T-pose check."""
    head_rot = np.empty((bvh.n_frames, 3, 3))
    chain, chain_parents = bvh.chains_to(src.values())     # FK of the joints the roles hang on
    at = {j: k for k, j in enumerate(chain)}
    slots, cols = [H[r] for r in src], [at[j] for j in src.values()]
    first_rows: list[np.ndarray] = []                        # the motion rows of frames 0 and 1
    done = 0
    for block in bvh.blocks(block_frames):
        g_rot, g_pos = fk_numpy(*block.local_transforms(chain), chain_parents)   # (B, K, 3, 3), (B, K, 3)
        b = g_pos.shape[0]
        pos[done:done + b, slots] = g_pos[:, cols]
        head_rot[done:done + b] = g_rot[:, at[src["head"]]]
        first_rows += list(block.motion[:2 - len(first_rows)].copy())
        done += b
    first_step = 0.0
    if len(first_rows) == 2:                                 # every joint, for the T-pose check
        g_pos = fk_numpy(*Bvh(bvh.joints, bvh.frame_time, np.stack(first_rows)).local_transforms(), bvh.parents)[1]
        first_step = float(np.linalg.norm(g_pos[0] - g_pos[1], axis=-1).max())
    return head_rot, first_step


def _head_forward_local(pos: np.ndarray, head_rot: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Head-local unit vector pointing where the body faces, from the first 30 frames of
    (T, 19, 3) positions and (T, 3, 3) head rotations (file axes: facing = (left - right) x up)."""
    n = min(30, pos.shape[0])
    lr = (pos[:n, H["l_hip"]] - pos[:n, H["r_hip"]]
          + pos[:n, H["l_shoulder"]] - pos[:n, H["r_shoulder"]])
    face = np.cross(lr, up)
    face /= np.maximum(np.linalg.norm(face, axis=-1, keepdims=True), 1e-9)
    local = np.einsum("tji,tj->ti", head_rot[:n], face)       # R^T face
    v = local.mean(0)
    return v / max(np.linalg.norm(v), 1e-9)


# ------------------------------------------------------------------ up axis, unit, derived roles
_TO_ZUP = {"y": yup_to_zup_points, "z": lambda p: p}
_UP_VECTOR = {"y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}
#: the roles whose heights give the performer's height (head over the lowest of the feet)
_HEIGHT_ROLES = ("head", "l_ankle", "r_ankle")
#: units a rig may be in (metres per file unit); a family without a known unit is read in the
#: one that makes the performer closest to 1.7 m tall
UNITS_M = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "CMU unit (1/0.45 inch)": CMU_CGSPEED_UNIT}
_AXES = ("+X", "+Y", "+Z", "-X", "-Y", "-Z")


def detect_up(head: np.ndarray, ankles: np.ndarray, source: str = "") -> str:
    """'y' or 'z': the file axis from the feet (T, 2, 3) to the head (T, 3), over the clip
    (a person is upright most of a clip).  Refuses a skeleton standing along another axis."""
    v = np.median(head - ankles.mean(axis=1), axis=0)
    size = float(np.abs(v).max())
    if not np.isfinite(size) or size <= 0:
        raise ValueError(f"{source or 'clip'}: the head and the feet are at the same place: not a body")
    k = int(np.argmax(np.abs(v))) + (3 if v[np.argmax(np.abs(v))] < 0 else 0)
    if _AXES[k] not in ("+Y", "+Z"):
        raise ValueError(f"{source or 'clip'}: the body stands along {_AXES[k]}; the up axis must be +Y or +Z")
    return "y" if _AXES[k] == "+Y" else "z"


def _stature_at(head_over_feet: float, unit: float) -> float:
    return head_over_feet * unit + 0.2           # + head joint to crown (HEAD_TO_CROWN_M)


def choose_unit(zup: np.ndarray, declared: float | None, rig: str, source: str = "") -> float:
    """Metres per file unit from Z-up joints (T, 3, 3: head, ankles) in file units.  The
    family's ``declared`` unit when it makes an adult (STATURE_LIMITS_M); else the unit of
    UNITS_M that does (STATURE_TYPICAL_M), with a warning when it overrides the declared one;
    else the declared or the closest, for check_human to refuse."""
    floor = np.percentile(np.minimum(zup[:, 1, 2], zup[:, 2, 2]), 5)
    h = float(np.percentile(zup[:, 0, 2], 90) - floor)
    if declared is not None and STATURE_LIMITS_M[0] <= _stature_at(h, declared) <= STATURE_LIMITS_M[1]:
        return declared
    fits = {n: u for n, u in UNITS_M.items() if STATURE_TYPICAL_M[0] <= _stature_at(h, u) <= STATURE_TYPICAL_M[1]}
    if not fits:
        return declared if declared is not None else min(
            UNITS_M.values(), key=lambda u: abs(np.log(max(_stature_at(h, u), 1e-9) / 1.7)))
    name = min(fits, key=lambda n: abs(np.log(_stature_at(h, fits[n]) / 1.7)))
    if declared is not None:
        print(f"warning: {source}: in the {rig} unit ({declared:g} m) the performer would be "
              f"{_stature_at(h, declared):.3g} m tall; read in {name} instead ({_stature_at(h, fits[name]):.2f} m)",
              file=sys.stderr)
    return fits[name]


def _facing(pos: np.ndarray) -> np.ndarray:
    """(T, 19, 3) -> (T, 3) horizontal unit vectors where the body faces (t2f.transfer.features)."""
    yaw = facing_yaw(pos)
    return np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)


#: a derived toe: this far in front of the ankle and this far below it (metres)
TOE_FORWARD_M, TOE_BELOW_ANKLE_M = 0.12, 0.05


def _derive(pos: np.ndarray, missing: tuple[str, ...]) -> np.ndarray:
    """Fill the DERIVABLE roles a rig lacks, in metres Z up: the neck between the shoulders,
    the spine half way from pelvis to neck, a toe in front of (where the body faces) and below
    its ankle."""
    if "neck" in missing:
        pos[:, H["neck"]] = 0.5 * (pos[:, H["l_shoulder"]] + pos[:, H["r_shoulder"]])
    if "spine" in missing:
        pos[:, H["spine"]] = 0.5 * (pos[:, H["pelvis"]] + pos[:, H["neck"]])
    toes = [s for s in "lr" if f"{s}_toe" in missing]
    if toes:
        fwd = _facing(pos)
        for s in toes:
            toe = pos[:, H[f"{s}_ankle"]] + TOE_FORWARD_M * fwd
            toe[:, 2] = pos[:, H[f"{s}_ankle"], 2] - TOE_BELOW_ANKLE_M
            pos[:, H[f"{s}_toe"]] = toe
    return pos


#: a toe joint (ball of the foot) stands about 3 cm above the floor; a clip whose lower toe's
#: 5th-percentile height is outside FLOOR_BAND_M is shifted so that it is TOE_CLEARANCE_M
#: (some CMU iClone retargets float ~1 m below the floor, or 7 cm above it)
TOE_CLEARANCE_M = 0.03
FLOOR_BAND_M = (0.0, 0.05)


def ground(pos: np.ndarray) -> float:
    """Shift (T, 19, 3) positions, in place (a long clip has no room for a copy), so the floor
    is at z = 0 when it is clearly elsewhere.  Returns the vertical shift applied (metres)."""
    toe = np.minimum(pos[:, H["l_toe"], 2], pos[:, H["r_toe"], 2])
    low = float(np.percentile(toe, 5))
    if FLOOR_BAND_M[0] <= low <= FLOOR_BAND_M[1]:
        return 0.0
    shift = TOE_CLEARANCE_M - low
    pos[..., 2] += shift
    return shift


#: the keys of a SAMP-layout npz (``up``, 'z' or 'y', is optional: measured)
SAMP_NPZ_KEYS = ("names", "pos", "rot", "rest_rot", "fps")
#: keys that may hold (T, J, 3) joint positions, and their names / frame rate / up axis
POSITION_KEYS = ("pos", "positions", "joints", "joint_positions", "new_joints", "keypoints3d")
NAME_KEYS = ("names", "joint_names")
FPS_KEYS = ("fps", "mocap_framerate", "frame_rate", "framerate")
#: HumanML3D's joint arrays (``new_joints/*.npy``) are 20 fps, metres, Y up, SMPL order
HUMANML3D_FPS = 20.0
_LAYOUTS = (f"SAMP layout ({', '.join(SAMP_NPZ_KEYS)}) or joint positions "
            f"({'|'.join(POSITION_KEYS)}: (T, J, 3), optional {'|'.join(NAME_KEYS)}, {'|'.join(FPS_KEYS)}, up)")


def load_npz(path: str | os.PathLike) -> HumanMotion:
    """A human npz: the SAMP layout of ``sit_chair/`` (world positions and rotations), or any
    joint-position array with or without names (unnamed: SMPL order, t2f.rigs.SMPL_SIZES), in
    either up axis, m / cm / mm.  AMASS parameter files are refused with what to do instead."""
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: not a readable npz ({e})") from None
    if not hasattr(z, "files"):
        raise ValueError(f"{path}: holds one array, not an npz archive; save it as .npy")
    with z:
        keys = z.files
        try:
            arrays = {k: z[k] for k in keys}
        except (OSError, ValueError) as e:
            raise ValueError(f"{path}: not a readable npz ({e})") from None
    up = str(arrays["up"]) if "up" in arrays else None
    if up not in (None, "y", "z"):
        raise ValueError(f"{path}: up must be 'z' or 'y'; got {up!r}")
    fps_key = next((k for k in FPS_KEYS if k in arrays), None)
    fps = float(arrays[fps_key]) if fps_key else None
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"{path}: fps must be a positive number; got {fps}")
    if all(k in arrays for k in SAMP_NPZ_KEYS):
        names = [str(n) for n in arrays["names"]]
        roles = resolve_roles(names, f"skeleton in {path}")
        if roles.family.name == "samp":
            return _samp(path, names, roles, arrays, fps, up)
    pos_key = next((k for k in POSITION_KEYS if k in arrays), None)
    if pos_key is None:
        if "poses" in arrays and "trans" in arrays:
            raise ValueError(f"{path}: AMASS SMPL parameters (poses, trans, betas), not joint positions: "
                             "they need the SMPL body model; convert them to joints (HumanML3D's "
                             "new_joints .npy) and give that")
        raise ValueError(f"{path}: no human motion: has {', '.join(keys) or 'nothing'}; want {_LAYOUTS}")
    name_key = next((k for k in NAME_KEYS if k in arrays), None)
    names = [str(n) for n in arrays[name_key]] if name_key else None
    if fps is None:
        print(f"warning: {path}: no frame rate ({'/'.join(FPS_KEYS)}); read at {HUMANML3D_FPS:g} fps "
              "like HumanML3D", file=sys.stderr)
    return human_from_positions(arrays[pos_key], names, fps or HUMANML3D_FPS, str(path), up)


def load_npy(path: str | os.PathLike) -> HumanMotion:
    """A joint-position array (T, J, 3), or (T, 3J), in SMPL order: HumanML3D's ``new_joints``
    (22 joints, 20 fps, metres, Y up) and the like."""
    try:
        a = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: not a readable .npy ({e})") from None
    if not isinstance(a, np.ndarray):
        raise ValueError(f"{path}: an npz archive named .npy; rename it .npz")
    if a.ndim == 2 and a.shape[1] == 263:
        raise ValueError(f"{path}: HumanML3D features (T, 263: new_joint_vecs), not joint positions; "
                         "give the matching new_joints/*.npy (T, 22, 3)")
    if a.ndim == 2 and a.shape[1] % 3 == 0:
        a = a.reshape(a.shape[0], -1, 3)
    return human_from_positions(a, None, HUMANML3D_FPS, str(path), None)


def human_from_positions(p: np.ndarray, names: list[str] | None, fps: float, source: str,
                         up: str | None = None) -> HumanMotion:
    """Joint positions (T, J, 3) of any rig (named, or unnamed in SMPL order) onto the
    canonical skeleton: roles by t2f.rigs, the up axis (unless given) and the unit measured,
    the nose in front of the head where the body faces, derived roles filled, floor at 0."""
    p = np.asarray(p)
    if p.ndim != 3 or p.shape[2] != 3 or not np.issubdtype(p.dtype, np.number):
        raise ValueError(f"{source}: joint positions must be a (T, J, 3) number array; got {p.dtype} {p.shape}")
    p = p.astype(np.float64)
    if names is None:
        names = smpl_names(p.shape[1])
        if names is None:
            raise ValueError(f"{source}: {p.shape[1]} unnamed joints; unnamed arrays are read in SMPL order "
                             "(22, 24, 52 or 55 joints): add the joint names ('names')")
    if len(names) != p.shape[1]:
        raise ValueError(f"{source}: {len(names)} joint names for {p.shape[1]} joints")
    if p.shape[0] < 2:
        raise ValueError(f"{source}: clip too short ({p.shape[0]} frames; needs at least 2)")
    if not np.all(np.isfinite(p)):
        bad = int((~np.isfinite(p)).any(axis=(1, 2)).sum())
        raise ValueError(f"{source}: {bad} of {p.shape[0]} frames hold NaN or infinite joint positions")
    roles = resolve_roles(names, f"skeleton in {source}")
    src = roles.index
    up = up or detect_up(p[:, src["head"]], p[:, [src["l_ankle"], src["r_ankle"]]], source)
    zup = _TO_ZUP[up](p)
    unit = choose_unit(zup[:, [src[r] for r in _HEIGHT_ROLES]], None, roles.family.title, source)
    pos = np.zeros((p.shape[0], len(HUMAN_JOINTS), 3))
    for role, i in src.items():
        pos[:, H[role]] = zup[:, i] * unit
    pos = _derive(pos, roles.missing)
    pos[:, H["nose"]] = pos[:, H["head"]] + NOSE_FORWARD_M * _facing(pos)
    pos = resample_linear(pos, fps)
    shift = ground(pos)
    return HumanMotion(pos, FPS, source, roles.family.name, shift)


def _samp(path, names: list[str], roles: RoleMap, z: dict, fps: float | None, up: str | None) -> HumanMotion:
    """The sit_chair npz: ``names``, ``pos`` (T, 15, 3) metres, ``rot`` world rotations,
    ``rest_rot``, ``fps``.  Neck and toes are derived (shoulder midpoint; ankle moved 12 cm
    forward along the foot and down to the ankle's floor clearance)."""
    p = z["pos"].astype(np.float64)
    rot = z["rot"].astype(np.float64)
    rest = z["rest_rot"].astype(np.float64)
    t, j = p.shape[0], len(names)
    if p.ndim != 3 or p.shape[1:] != (j, 3) or rot.shape != (t, j, 3, 3) or rest.shape != (j, 3, 3):
        raise ValueError(f"{path}: array shapes do not fit {j} joints: pos {p.shape}, rot {rot.shape}, "
                         f"rest_rot {rest.shape} (want (T, J, 3), (T, J, 3, 3), (J, 3, 3))")
    if fps is None:
        raise ValueError(f"{path}: fps must be a positive number; got none")
    if not np.all(np.isfinite(p)):
        bad = int((~np.isfinite(p)).any(axis=(1, 2)).sum())
        raise ValueError(f"{path}: {bad} of {t} frames hold NaN or infinite joint positions")
    idx = roles.index
    up = up or detect_up(p[:, idx["head"]], p[:, [idx["l_ankle"], idx["r_ankle"]]], str(path))
    if up == "y":                 # to the kit's Z up: points C p, rotations C R C^T
        c = Y_UP_TO_Z_UP
        p, rot, rest = p @ c.T, c @ rot @ c.T, c @ rest @ c.T
    pos = np.empty((p.shape[0], len(HUMAN_JOINTS), 3))
    for n, i in idx.items():
        pos[:, H[n]] = p[:, i]
    pos[:, H["neck"]] = 0.5 * (pos[:, H["l_shoulder"]] + pos[:, H["r_shoulder"]])
    hi = idx["head"]
    # facing of the rest pose: pelvis-frame +x (AMP humanoid faces +x), in the file's axes
    fwd_rest = np.array([1.0, 0.0, 0.0])      # C keeps x: the same in a converted Y-up file
    head_fwd = np.einsum("tij,j->ti", rot[:, hi] @ rest[hi].T, fwd_rest)
    pos[:, H["nose"]] = pos[:, H["head"]] + NOSE_FORWARD_M * head_fwd
    for side in ("l", "r"):
        fi = idx[f"{side}_ankle"]
        foot_fwd = np.einsum("tij,j->ti", rot[:, fi] @ rest[fi].T, fwd_rest)
        foot_fwd[:, 2] = 0
        foot_fwd /= np.maximum(np.linalg.norm(foot_fwd, axis=-1, keepdims=True), 1e-6)
        toe = pos[:, H[f"{side}_ankle"]] + TOE_FORWARD_M * foot_fwd
        toe[:, 2] = pos[:, H[f"{side}_ankle"], 2] - TOE_BELOW_ANKLE_M
        pos[:, H[f"{side}_toe"]] = toe
    pos = resample_linear(pos, fps)
    return HumanMotion(pos, FPS, str(path), "samp")


#: a standing adult's height (the issue's 1.4-2.1 m) and the band beyond which a clip is refused
#: as the wrong unit (a child, a crouched or seated clip still fits 0.8-2.6 m)
STATURE_TYPICAL_M = (1.4, 2.1)
STATURE_LIMITS_M = (0.8, 2.6)
#: apparent / true size -> what usually causes it (a unit the file does not say)
_UNIT_GUESSES = {1000.0: "x1000: mm read as m?", 100.0: "x100: cm read as m, or scaled by 100?",
                 10.0: "x10: mm read as cm?", 2.54: "x2.54: inches read as cm?",
                 1 / 2.54: "x0.39: cm read as inches?", 0.1: "x0.1: cm read as mm?",
                 0.01: "x0.01: metres read as cm?"}


def check_human(h: HumanMotion, path: str | os.PathLike) -> HumanMotion:
    """Refuse a clip that cannot be a person: non-finite positions, a height outside
    STATURE_LIMITS_M (the wrong unit); warn outside STATURE_TYPICAL_M."""
    if h.n_frames < 2:
        raise ValueError(f"{path}: clip too short ({h.n_frames} frames; needs at least 2)")
    # min and max are NaN or infinite when any value is: no (T, 19, 3) mask of a long clip
    if not (np.isfinite(h.positions.min()) and np.isfinite(h.positions.max())):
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


#: what load_human reads, by file suffix
READERS = {".bvh": load_bvh, ".npz": load_npz, ".npy": load_npy}


def load_human(path: str | os.PathLike) -> HumanMotion:
    """Load a human clip (.bvh of any rig of t2f.rigs, .npz, .npy joint array) onto the
    canonical skeleton; refuse clips that cannot be a person (see check_human)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    read = READERS.get(path.suffix.lower())
    if read is None:
        raise ValueError(f"{path}: expected a human clip: {', '.join(READERS)}; got {path.suffix or 'no suffix'!r}")
    return check_human(read(path), path)
