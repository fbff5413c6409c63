"""Body geometry for the 3D human: the canonical joint table, BlazePose -> canonical joints,
camera <-> gravity frame, the camera pitch a standing body implies, and the pinhole fit of the
metric landmarks to the image (see capture.human3d for how they are used)."""
from __future__ import annotations

import math

import numpy as np

from capture.types import LM, Intrinsics

#: the kit's canonical human skeleton (same order as t2f.skeleton.HUMAN_JOINTS; capture/ sits
#: below t2f and may not import it, so the table is repeated here and checked by a test)
HUMAN_JOINTS = (
    "pelvis", "spine", "neck", "head", "nose",
    "l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_wrist", "r_wrist",
    "l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle", "l_toe", "r_toe",
)
HJ = {n: i for i, n in enumerate(HUMAN_JOINTS)}
#: canonical joint -> the BlazePose landmarks averaged for it ("spine" is derived)
JOINT_LANDMARKS = {
    "pelvis": ("left_hip", "right_hip"), "neck": ("left_shoulder", "right_shoulder"),
    "head": ("left_ear", "right_ear"), "nose": ("nose",),
    "l_shoulder": ("left_shoulder",), "r_shoulder": ("right_shoulder",),
    "l_elbow": ("left_elbow",), "r_elbow": ("right_elbow",), "l_wrist": ("left_wrist",), "r_wrist": ("right_wrist",),
    "l_hip": ("left_hip",), "r_hip": ("right_hip",), "l_knee": ("left_knee",), "r_knee": ("right_knee",),
    "l_ankle": ("left_ankle",), "r_ankle": ("right_ankle",), "l_toe": ("left_foot_index",), "r_toe": ("right_foot_index",),
}
SPINE_FRACTION = 0.5                         # spine joint: this far from pelvis to neck
FOOT_POINTS = tuple(LM[n] for n in ("left_ankle", "right_ankle", "left_heel", "right_heel",
                                    "left_foot_index", "right_foot_index"))
TORSO_POINTS = tuple(LM[n] for n in ("left_shoulder", "right_shoulder", "left_hip", "right_hip"))
# landmarks that fix the translation: face reference points and the body, not the fingers
FIT_POINTS = tuple([0, 7, 8] + list(range(11, 17)) + list(range(23, 33)))
SURFACE_TO_JOINT_M = 0.08                    # depth sees the skin; the torso joints lie behind it
LEG_POINTS = tuple(LM[n] for n in ("left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel",
                                   "right_heel", "left_foot_index", "right_foot_index"))
ANKLE_HEIGHT_M = 0.07                        # ankle joint above the sole, standing


def _mix(names: tuple[str, ...], p: np.ndarray) -> np.ndarray:
    return p[[LM[n] for n in names]].mean(axis=0)


def to_canonical(lm33: np.ndarray) -> np.ndarray:
    """(33, 3) BlazePose points -> (19, 3) canonical joints, same units and frame."""
    out = np.empty((len(HUMAN_JOINTS), 3))
    for name, src in JOINT_LANDMARKS.items():
        out[HJ[name]] = _mix(src, lm33)
    out[HJ["spine"]] = out[HJ["pelvis"]] + SPINE_FRACTION * (out[HJ["neck"]] - out[HJ["pelvis"]])
    return out


def camera_to_world(pitch_rad: float) -> np.ndarray:
    """(3, 3) rotation from camera axes (x right, y down, z forward) to the gravity frame
    (X right, Y forward horizontal, Z up) for a camera pitched down by `pitch_rad`."""
    c, s = math.cos(pitch_rad), math.sin(pitch_rad)
    upright = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    pitch = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])
    return pitch @ upright


def standing_pitch(world_m: np.ndarray) -> float | None:
    """Camera pitch (rad, + = looking down) implied by a standing body, or None when the body
    is not standing straight (bent knees, short ankle-shoulder span)."""
    sh, an = _mix(("left_shoulder", "right_shoulder"), world_m), _mix(("left_ankle", "right_ankle"), world_m)
    hip, kn = _mix(("left_hip", "right_hip"), world_m), _mix(("left_knee", "right_knee"), world_m)
    up = sh - an
    if np.linalg.norm(up) < 1.1:
        return None
    thigh, shin = kn - hip, an - kn
    if np.dot(thigh, shin) / (np.linalg.norm(thigh) * np.linalg.norm(shin) + 1e-9) < math.cos(math.radians(20)):
        return None
    return math.atan2(-up[2], -up[1])


def fit_translation(world_m: np.ndarray, image_px: np.ndarray, weights: np.ndarray, k: Intrinsics,
                    tz: float | None = None) -> np.ndarray:
    """(3,) camera-frame position of the world landmarks' origin (the hip centre) that best
    projects `world_m` (N, 3) onto `image_px` (N, 2+); with `tz` given, only x and y are solved."""
    ok = np.isfinite(world_m).all(axis=1) & np.isfinite(image_px[:, :2]).all(axis=1) & np.isfinite(weights)
    if not ok.all():            # a damaged landmark cannot take part in the fit
        world_m, image_px, weights = world_m[ok], image_px[ok], weights[ok]
    if len(world_m) < 2:
        raise ValueError("fit_translation: fewer than 2 finite landmarks")
    du, dv = image_px[:, 0] - k.cx, image_px[:, 1] - k.cy
    x, y, z = world_m[:, 0], world_m[:, 1], world_m[:, 2]
    w = np.sqrt(np.clip(weights, 1e-3, None))
    if tz is not None:   # fx (x + tx) = du (z + tz)  ->  tx = du (z + tz) / fx - x
        tx = np.average(du * (z + tz) / k.fx - x, weights=w ** 2)
        ty = np.average(dv * (z + tz) / k.fy - y, weights=w ** 2)
        return np.array([tx, ty, tz])
    n = len(world_m)
    a = np.zeros((2 * n, 3))
    b = np.zeros(2 * n)
    a[:n, 0], a[:n, 2], b[:n] = k.fx, -du, du * z - k.fx * x
    a[n:, 1], a[n:, 2], b[n:] = k.fy, -dv, dv * z - k.fy * y
    ww = np.concatenate([w, w])
    t, *_ = np.linalg.lstsq(a * ww[:, None], b * ww, rcond=None)
    return t


def body_yaw(positions: np.ndarray) -> np.ndarray:
    """Body heading (rad, same convention as head yaw) from the shoulder and hip lines."""
    across = (positions[..., HJ["l_shoulder"], :] - positions[..., HJ["r_shoulder"], :]
              + positions[..., HJ["l_hip"], :] - positions[..., HJ["r_hip"], :])
    # forward = (left - right) x up: facing +Y, the left side is at -X
    fwd = np.stack([across[..., 1], -across[..., 0]], axis=-1)
    return np.arctan2(-fwd[..., 0], fwd[..., 1])
