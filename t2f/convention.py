"""The kit's one world convention: metres, Z up, right-handed, 60 fps.

Everything inside the kit uses it; files are converted here, at the boundary.
"""
from __future__ import annotations

import numpy as np

from t2f.rotations import matrix_to_quat, quat_slerp, quat_to_matrix

FPS = 60.0

#: file units -> metres
CM = 0.01
CMU_CGSPEED_UNIT = 0.0564444  # cgspeed's CMU BVH: (1/0.45) inch

#: Y-up -> Z-up, right-handed: (x, y, z) -> (x, -z, y).  det = +1.
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def yup_to_zup_points(p: np.ndarray) -> np.ndarray:
    """(..., 3) points/vectors from a Y-up frame to Z-up."""
    return p @ Y_UP_TO_Z_UP.T


def zup_to_yup_points(p: np.ndarray) -> np.ndarray:
    return p @ Y_UP_TO_Z_UP


def yup_to_zup_rot(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations (as change of basis) from Y-up to Z-up: C R C^T."""
    return Y_UP_TO_Z_UP @ r @ Y_UP_TO_Z_UP.T


def zup_to_yup_rot(r: np.ndarray) -> np.ndarray:
    return Y_UP_TO_Z_UP.T @ r @ Y_UP_TO_Z_UP


def resample_times(n_frames: int, fps_in: float, fps_out: float = FPS) -> np.ndarray:
    """Sample times (in input frames, fractional) for resampling n_frames at fps_in to fps_out."""
    duration = (n_frames - 1) / fps_in
    n_out = int(np.floor(duration * fps_out + 1e-3)) + 1   # tolerate 0.0333333-style frame times
    return np.arange(n_out) * (fps_in / fps_out)


#: output frames blended at a time by the resamplers: a whole-clip blend makes four
#: temporaries the size of the result (x[i0], x[i1] and both weighted)
RESAMPLE_BLOCK_FRAMES = 1024


def needs_resampling(fps_in: float, fps_out: float = FPS) -> bool:
    """Whether a clip at fps_in must be resampled to play at fps_out (else it is used as is)."""
    return abs(fps_in - fps_out) >= 1e-6


def _blend(x: np.ndarray, first: int, n_frames: int, t: np.ndarray) -> np.ndarray:
    """The clip x[first:first + n_frames] linearly interpolated at (fractional) frames t."""
    i0 = np.clip(np.floor(t).astype(int), 0, n_frames - 1)
    i1 = np.clip(i0 + 1, 0, n_frames - 1)
    w = (t - i0).reshape((-1,) + (1,) * (x.ndim - 1))
    return (1.0 - w) * x[first + i0] + w * x[first + i1]


def resample_linear(x: np.ndarray, fps_in: float, fps_out: float = FPS) -> np.ndarray:
    """Linear resampling along axis 0 (positions, heights, any float channels); a new array."""
    if not needs_resampling(fps_in, fps_out):
        return x.copy()
    t = resample_times(x.shape[0], fps_in, fps_out)
    out = np.empty((len(t),) + x.shape[1:], dtype=np.result_type(x.dtype, np.float64))
    for a in range(0, len(t), RESAMPLE_BLOCK_FRAMES):
        tb = t[a:a + RESAMPLE_BLOCK_FRAMES]
        out[a:a + len(tb)] = _blend(x, 0, x.shape[0], tb)
    return out


def in_place_start(n_frames: int, fps_in: float, fps_out: float = FPS) -> int:
    """The frames of room resample_linear_in_place needs before a clip of n_frames in its
    buffer: the most that an output frame runs ahead of the first input frame it reads (0
    when the clip is not resampled or is resampled to fewer frames).  A buffer of that many
    frames plus the clip's then has room for the result too."""
    t = resample_times(n_frames, fps_in, fps_out)
    ahead = np.arange(len(t)) - np.clip(np.floor(t), 0, max(n_frames - 1, 0))
    return int(max(ahead.max(initial=0), 0))


def resample_linear_in_place(buf: np.ndarray, start: int, fps_in: float, fps_out: float = FPS) -> int:
    """Resample the clip buf[start:] (float frames along axis 0) into buf[:n] and return n,
    writing front to back so that a long clip needs no second array (at least
    ``in_place_start`` frames before the clip, else frames would be overwritten unread).
    Gives the values resample_linear gives."""
    n_in = buf.shape[0] - start
    if start < in_place_start(n_in, fps_in, fps_out):
        raise ValueError(f"resampling in place needs the clip at frame {in_place_start(n_in, fps_in, fps_out)} "
                         f"of its buffer or later; it is at {start}")
    if not needs_resampling(fps_in, fps_out):               # as it is, moved to the front
        for a in range(0, n_in if start else 0, RESAMPLE_BLOCK_FRAMES):
            b = min(a + RESAMPLE_BLOCK_FRAMES, n_in)
            buf[a:b] = buf[start + a:start + b]
        return n_in
    t = resample_times(n_in, fps_in, fps_out)
    for a in range(0, len(t), RESAMPLE_BLOCK_FRAMES):
        tb = t[a:a + RESAMPLE_BLOCK_FRAMES]
        buf[a:a + len(tb)] = _blend(buf, start, n_in, tb)     # read whole before written
    return len(t)


def resample_rotations(r: np.ndarray, fps_in: float, fps_out: float = FPS) -> np.ndarray:
    """Slerp resampling of rotation matrices (F, ..., 3, 3) along axis 0."""
    if not needs_resampling(fps_in, fps_out):
        return r.copy()
    t = resample_times(r.shape[0], fps_in, fps_out)
    i0 = np.clip(np.floor(t).astype(int), 0, r.shape[0] - 1)
    i1 = np.clip(i0 + 1, 0, r.shape[0] - 1)
    q = matrix_to_quat(r)
    w = (t - i0).reshape((-1,) + (1,) * (q.ndim - 2))
    return quat_to_matrix(quat_slerp(q[i0], q[i1], np.broadcast_to(w, q[i0].shape[:-1])))
