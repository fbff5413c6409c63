"""BVH reading and writing.

Handles any channel count and order per joint, position channels on any joint (Bandai files
carry them on every joint, where they replace the OFFSET), End Sites, and any frame time.
Values are kept exactly as in the file (file units, file up-axis); conversion to the kit's
world convention happens in :mod:`t2f.convention`.

Malformed input raises :class:`BvhError`, whose message names the file and the line.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from t2f.rotations import axis_angle_matrix, matrix_to_euler

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
VALID_CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS


class BvhError(ValueError):
    """A malformed BVH file; the message is ``path:line: what is wrong``."""

    def __init__(self, path: str | os.PathLike, line: int | None, message: str):
        where = f"{path}:{line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {message}")
        self.path, self.line = str(path), line


@dataclass
class Joint:
    name: str
    parent: int                       # -1 for the root
    offset: np.ndarray                # (3,) file units
    channels: list[str] = field(default_factory=list)
    is_end: bool = False              # an End Site: no channels


@dataclass
class Bvh:
    """A parsed BVH: joints in file order (End Sites included, named ``<parent>_End``) and the
    raw motion block (frames, channels) in file order."""
    joints: list[Joint]
    frame_time: float                 # seconds
    motion: np.ndarray                # (F, C) float64

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def parents(self) -> np.ndarray:
        return np.array([j.parent for j in self.joints], dtype=np.int64)

    @property
    def offsets(self) -> np.ndarray:
        return np.stack([j.offset for j in self.joints])

    @property
    def n_frames(self) -> int:
        return self.motion.shape[0]

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint named {name!r}; joints: {', '.join(self.names)}") from None

    def channel_slices(self) -> list[slice]:
        out, c = [], 0
        for j in self.joints:
            out.append(slice(c, c + len(j.channels)))
            c += len(j.channels)
        return out

    def local_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Local rotations (F, J, 3, 3) and translations (F, J, 3) in file units.

        A joint's translation is its OFFSET unless it has position channels, which replace it
        (that is how Bandai and most tools read per-joint positions)."""
        f, n = self.n_frames, len(self.joints)
        rot = np.tile(np.eye(3), (f, n, 1, 1))
        trans = np.tile(self.offsets[None], (f, 1, 1)).astype(np.float64)
        for ji, (j, sl) in enumerate(zip(self.joints, self.channel_slices())):
            if not j.channels:
                continue
            vals = self.motion[:, sl]
            rot_idx = [i for i, c in enumerate(j.channels) if c in ROTATION_CHANNELS]
            pos_idx = [i for i, c in enumerate(j.channels) if c in POSITION_CHANNELS]
            if pos_idx:
                for i in pos_idx:
                    trans[:, ji, POSITION_CHANNELS.index(j.channels[i])] = vals[:, i]
            if rot_idx:
                r = np.tile(np.eye(3), (f, 1, 1))
                for i in rot_idx:
                    r = r @ axis_angle_matrix(j.channels[i][0], np.deg2rad(vals[:, i]))
                rot[:, ji] = r
        return rot, trans

    def set_local_transforms(self, rot: np.ndarray, trans: np.ndarray) -> None:
        """Write local rotations (F, J, 3, 3) / translations (F, J, 3) back into ``motion``
        using each joint's own channel order."""
        f = rot.shape[0]
        cols = []
        for ji, j in enumerate(self.joints):
            if not j.channels:
                continue
            rot_ch = [c for c in j.channels if c in ROTATION_CHANNELS]
            order = "".join(c[0] for c in rot_ch)
            eul = matrix_to_euler(rot[:, ji], order) if len(rot_ch) == 3 else None
            if rot_ch and len(rot_ch) != 3:
                raise ValueError(f"joint {j.name}: writing needs 0 or 3 rotation channels, has {len(rot_ch)}")
            vals = np.zeros((f, len(j.channels)))
            for i, c in enumerate(j.channels):
                if c in POSITION_CHANNELS:
                    vals[:, i] = trans[:, ji, POSITION_CHANNELS.index(c)]
                else:
                    vals[:, i] = eul[:, rot_ch.index(c)]
            cols.append(vals)
        self.motion = np.concatenate(cols, axis=1) if cols else np.zeros((f, 0))


def read_bvh(path: str | os.PathLike) -> Bvh:
    """Parse a BVH file. Raises BvhError (with file and line) for malformed input,
    FileNotFoundError for a missing file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such BVH file")
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as e:
        raise BvhError(path, None, f"cannot read: {e}") from None
    lines = text.splitlines()
    p = _Parser(path, lines)
    return p.parse()


class _Parser:
    def __init__(self, path: Path, lines: list[str]):
        self.path, self.lines = path, lines
        self.tokens: list[tuple[str, int]] = []
        self.motion_line = None
        for ln, line in enumerate(lines, start=1):
            if line.strip().upper() == "MOTION" or line.strip().startswith("MOTION"):
                self.motion_line = ln
                break
            self.tokens.extend((tok, ln) for tok in line.split())
        self.pos = 0

    def err(self, line, msg):
        return BvhError(self.path, line, msg)

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.tokens):
            last = self.tokens[-1][1] if self.tokens else 1
            raise self.err(last, f"unexpected end of HIERARCHY, expected {what}")
        tok = self.tokens[self.pos]
        self.pos += 1
        return tok

    def expect(self, word: str) -> int:
        tok, ln = self.next(repr(word))
        if tok != word:
            raise self.err(ln, f"expected {word!r}, found {tok!r}")
        return ln

    def floats(self, n: int, what: str) -> np.ndarray:
        vals = []
        for _ in range(n):
            tok, ln = self.next(what)
            try:
                vals.append(float(tok))
            except ValueError:
                raise self.err(ln, f"{what}: {tok!r} is not a number") from None
            if not math.isfinite(vals[-1]):
                raise self.err(ln, f"{what}: {tok!r} is not a finite number")
        return np.array(vals)

    def parse(self) -> Bvh:
        if not self.tokens:
            raise self.err(1, "empty file or no HIERARCHY")
        self.expect("HIERARCHY")
        tok, ln = self.next("ROOT")
        if tok != "ROOT":
            raise self.err(ln, f"expected ROOT, found {tok!r}")
        joints: list[Joint] = []
        self.joint(joints, parent=-1)
        if self.pos != len(self.tokens):
            tok, ln = self.tokens[self.pos]
            raise self.err(ln, f"unexpected {tok!r} after the root joint (only one ROOT is supported)")
        if self.motion_line is None:
            raise self.err(len(self.lines), "no MOTION block")
        frame_time, motion = self.motion(joints)
        return Bvh(joints=joints, frame_time=frame_time, motion=motion)

    def joint(self, joints: list[Joint], parent: int) -> None:
        name, ln = self.next("joint name")
        idx = len(joints)
        j = Joint(name=name, parent=parent, offset=np.zeros(3))
        joints.append(j)
        self.expect("{")
        while True:
            tok, ln = self.next("OFFSET, CHANNELS, JOINT, End Site or }")
            if tok == "OFFSET":
                j.offset = self.floats(3, "OFFSET")
            elif tok == "CHANNELS":
                ntok, nln = self.next("channel count")
                try:
                    n = int(ntok)
                except ValueError:
                    raise self.err(nln, f"channel count {ntok!r} is not an integer") from None
                for _ in range(n):
                    c, cln = self.next("channel name")
                    if c not in VALID_CHANNELS:
                        raise self.err(cln, f"unknown channel {c!r}; valid: {', '.join(VALID_CHANNELS)}")
                    j.channels.append(c)
            elif tok == "JOINT":
                self.joint(joints, parent=idx)
            elif tok == "End":
                self.expect("Site")
                self.expect("{")
                self.expect("OFFSET")
                off = self.floats(3, "End Site OFFSET")
                self.expect("}")
                joints.append(Joint(name=f"{name}_End", parent=idx, offset=off, is_end=True))
            elif tok == "}":
                return
            else:
                raise self.err(ln, f"unexpected {tok!r} in joint {name!r}")

    def motion(self, joints: list[Joint]) -> tuple[float, np.ndarray]:
        n_ch = sum(len(j.channels) for j in joints)
        ln = self.motion_line + 1
        body = self.lines[self.motion_line:]

        def header(i: int, key: str) -> str:
            if i >= len(body):
                raise self.err(self.motion_line + i, f"truncated MOTION block: missing '{key}'")
            line = body[i].strip()
            if not line.lower().startswith(key.lower()):
                raise self.err(self.motion_line + i + 1, f"expected '{key}', found {line[:40]!r}")
            return line[len(key):].strip()

        try:
            n_frames = int(header(0, "Frames:"))
        except ValueError:
            raise self.err(ln, "'Frames:' is not an integer") from None
        try:
            frame_time = float(header(1, "Frame Time:"))
        except ValueError:
            raise self.err(ln + 1, "'Frame Time:' is not a number") from None
        if n_frames < 0:
            raise self.err(ln, f"'Frames:' must not be negative, got {n_frames}")
        if not math.isfinite(frame_time) or frame_time <= 0:
            raise self.err(ln + 1, f"Frame Time must be positive, got {frame_time}")
        rows = [r for r in body[2:]]
        # drop trailing blank lines only
        while rows and not rows[-1].strip():
            rows.pop()
        if len(rows) < n_frames:
            raise self.err(self.motion_line + 2 + len(rows),
                           f"truncated MOTION block: header says {n_frames} frames, found {len(rows)}")
        if len(rows) > n_frames:
            extra = sum(1 for r in rows[n_frames:] if r.strip())
            if extra:
                print(f"warning: {self.path}: 'Frames: {n_frames}' but the file holds {n_frames + extra} "
                      f"frames; reading the first {n_frames} (fix the header to use them all)",
                      file=sys.stderr)
        data = np.empty((n_frames, n_ch))
        for i in range(n_frames):
            parts = rows[i].split()
            if len(parts) != n_ch:
                raise self.err(self.motion_line + 3 + i,
                               f"frame {i} has {len(parts)} values, the hierarchy needs {n_ch}")
            try:
                data[i] = [float(v) for v in parts]
            except ValueError:
                bad = next(v for v in parts if not _is_float(v))
                raise self.err(self.motion_line + 3 + i, f"frame {i}: {bad!r} is not a number") from None
        if not np.all(np.isfinite(data)):
            raise self.err(self.motion_line + 3, "MOTION holds NaN or infinite values")
        return frame_time, data


def _is_float(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def write_bvh(path: str | os.PathLike, bvh: Bvh, precision: int = 6) -> None:
    """Write ``bvh`` to ``path`` (atomically: a temp file renamed into place)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    children: dict[int, list[int]] = {i: [] for i in range(len(bvh.joints))}
    for i, j in enumerate(bvh.joints):
        if j.parent >= 0:
            children[j.parent].append(i)
    out: list[str] = ["HIERARCHY"]

    def fmt(v):
        return " ".join(f"{x:.{precision}f}" for x in v)

    def emit(i: int, depth: int) -> None:
        j, pad = bvh.joints[i], "  " * depth
        if j.is_end:
            out.extend([f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {fmt(j.offset)}", f"{pad}}}"])
            return
        out.append(f"{pad}{'ROOT' if j.parent < 0 else 'JOINT'} {j.name}")
        out.append(f"{pad}{{")
        out.append(f"{pad}  OFFSET {fmt(j.offset)}")
        if j.channels:
            out.append(f"{pad}  CHANNELS {len(j.channels)} {' '.join(j.channels)}")
        for c in children[i]:
            emit(c, depth + 1)
        out.append(f"{pad}}}")

    emit(0, 0)
    out += ["MOTION", f"Frames: {bvh.n_frames}", f"Frame Time: {bvh.frame_time:.8f}"]
    out += [fmt(row) for row in bvh.motion]
    tmp = path.with_name(path.name + ".part")
    tmp.write_text("\n".join(out) + "\n")
    os.replace(tmp, path)
