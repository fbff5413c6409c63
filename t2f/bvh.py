"""BVH reading and writing.

Handles any channel count and order per joint, position channels on any joint (Bandai files
carry them on every joint, where they replace the OFFSET), End Sites, and any frame time.
Values are kept exactly as in the file (file units, file up-axis); conversion to the kit's
world convention happens in :mod:`t2f.convention`.

Malformed input raises :class:`BvhError`, whose message names the file and the line.
"""
from __future__ import annotations

import itertools
import math
import os
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from t2f.rotations import axis_angle_matrix, matrix_to_euler

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
VALID_CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS
#: MOTION rows parsed at a time: a clip's text is read in blocks, never whole (1 h at 120 fps
#: of a 60-joint rig is ~0.7 GB of text, which a whole read holds twice: the text and its lines)
READ_BLOCK_FRAMES = 1000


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


class _Hierarchy:
    """What a BVH's joints say, for a whole clip (Bvh) and a streamed one (BvhStream)."""
    joints: list[Joint]
    frame_time: float                 # seconds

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
    def n_channels(self) -> int:
        return sum(len(j.channels) for j in self.joints)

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

    def chains_to(self, targets: Iterable[int]) -> tuple[list[int], np.ndarray]:
        """The joints on the paths from the root to ``targets`` (joint indices), in file order,
        and their parents as positions in that list (-1 for the root): FK of only these gives
        the targets' transforms exactly as FK of the whole skeleton does, for less work."""
        parents, keep = self.parents, set()
        for j in targets:
            while j >= 0 and j not in keep:
                keep.add(int(j))
                j = parents[j]
        chain = sorted(keep)
        where = {j: k for k, j in enumerate(chain)}
        return chain, np.array([where.get(int(parents[j]), -1) for j in chain], dtype=np.int64)


@dataclass
class Bvh(_Hierarchy):
    """A parsed BVH: joints in file order (End Sites included, named ``<parent>_End``) and the
    raw motion block (frames, channels) in file order."""
    joints: list[Joint]
    frame_time: float                 # seconds
    motion: np.ndarray                # (F, C) float64

    @property
    def n_frames(self) -> int:
        return self.motion.shape[0]

    def blocks(self, n_frames: int) -> Iterator[Bvh]:
        """The clip in consecutive pieces of at most ``n_frames`` (views of ``motion``), for
        work whose memory grows with the frames it holds (FK: (F, J, 3, 3))."""
        for a in range(0, self.n_frames, n_frames):
            yield Bvh(self.joints, self.frame_time, self.motion[a:a + n_frames])

    def local_transforms(self, joints: list[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Local rotations (F, J, 3, 3) and translations (F, J, 3) in file units, of every
        joint or of ``joints`` (indices, in that order).

        A joint's translation is its OFFSET unless it has position channels, which replace it
        (that is how Bandai and most tools read per-joint positions)."""
        joints = list(range(len(self.joints))) if joints is None else joints
        f, n, slices = self.n_frames, len(joints), self.channel_slices()
        rot = np.tile(np.eye(3), (f, n, 1, 1))
        trans = np.tile(self.offsets[joints][None], (f, 1, 1)).astype(np.float64)
        for ji, (j, sl) in enumerate((self.joints[i], slices[i]) for i in joints):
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


class BvhStream(_Hierarchy):
    """An open BVH file whose hierarchy and MOTION header are read and whose rows are read
    by ``blocks()``, once, so that a long clip is never held as text or as a whole (F, C)
    array (see open_bvh).  A context manager; closes itself when its rows are read."""

    def __init__(self, joints: list[Joint], frame_time: float, n_frames: int, path: Path,
                 parser: _Parser, file: TextIO):
        self.joints, self.frame_time, self.n_frames, self.path = joints, frame_time, n_frames, path
        self._parser, self._file, self._read = parser, file, False

    def blocks(self, n_frames: int) -> Iterator[Bvh]:
        """The clip in consecutive pieces of at most ``n_frames``, parsed as they are asked
        for; malformed rows raise BvhError as read_bvh does (a NaN or a truncated file once
        the whole file is read)."""
        if self._read:
            raise ValueError(f"{self.path}: the rows of a BvhStream can be read once; open it again")
        self._read = True
        try:
            for motion in self._parser.rows(self.n_frames, self.n_channels, n_frames):
                yield Bvh(self.joints, self.frame_time, motion)
        finally:
            self.close()

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> BvhStream:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_bvh(path: str | os.PathLike) -> Bvh:
    """Parse a BVH file. Raises BvhError (with file and line) for malformed input,
    FileNotFoundError for a missing file."""
    with open_bvh(path) as stream:
        motion = np.empty((stream.n_frames, stream.n_channels))      # (F, C)
        done = 0
        for block in stream.blocks(READ_BLOCK_FRAMES):
            motion[done:done + block.n_frames] = block.motion
            done += block.n_frames
    return Bvh(joints=stream.joints, frame_time=stream.frame_time, motion=motion)


def open_bvh(path: str | os.PathLike) -> BvhStream:
    """Read a BVH file's HIERARCHY and MOTION header; its rows are read by ``blocks()``.
    Raises what read_bvh raises; the file stays open until the rows are read or ``close()``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such BVH file")
    try:
        f = open(path, encoding="utf-8", errors="replace")
    except OSError as e:
        raise BvhError(path, None, f"cannot read: {e}") from None
    try:
        p = _Parser(path, _lines(path, f))
        joints, frame_time, n_frames = p.parse()
        n_ch = sum(len(j.channels) for j in joints)
        if n_frames * max(2 * n_ch, 1) > path.stat().st_size + 1:
            # no room for that many rows of n_ch numbers: say so before arrays are made that size
            p.check_rest(n_frames, 0, -1)
    except BaseException:
        f.close()
        raise
    return BvhStream(joints, frame_time, n_frames, path, p, f)


def _lines(path: Path, f: TextIO) -> Iterator[str]:
    """The file's lines cut as ``str.splitlines`` cuts them (form feeds and U+2028 included),
    so that line numbers in messages are the same whether a file is read whole or streamed."""
    try:
        for physical in f:
            yield from physical.splitlines()
    except OSError as e:
        raise BvhError(path, None, f"cannot read: {e}") from None


class _Parser:
    """The HIERARCHY and the MOTION header from an iterator of lines; then the rows, a block
    at a time (``rows``), so that a long clip's text is never held whole."""

    def __init__(self, path: Path, lines: Iterator[str]):
        self.path, self.lines = path, lines
        self.tokens: list[tuple[str, int]] = []
        self.motion_line = None
        self.n_lines = 0                  # lines read so far
        for line in lines:
            self.n_lines += 1
            if line.strip().upper() == "MOTION" or line.strip().startswith("MOTION"):
                self.motion_line = self.n_lines
                break
            self.tokens.extend((tok, self.n_lines) for tok in line.split())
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

    def parse(self) -> tuple[list[Joint], float, int]:
        """The joints, the frame time (s) and the frame count the header declares."""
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
            raise self.err(self.n_lines, "no MOTION block")
        frame_time, n_frames = self.motion_header()
        return joints, frame_time, n_frames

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

    def motion_header(self) -> tuple[float, int]:
        ln = self.motion_line + 1

        def header(i: int, key: str) -> str:
            line = next(self.lines, None)
            if line is None:
                raise self.err(self.motion_line + i, f"truncated MOTION block: missing '{key}'")
            line = line.strip()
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
        return frame_time, n_frames

    def rows(self, n_frames: int, n_ch: int, block_frames: int) -> Iterator[np.ndarray]:
        """The MOTION rows, ``block_frames`` at a time as (n, n_ch) float64 arrays, with the
        checks of a whole read: a truncated block or a bad row raises once the rest of the
        file is counted (a truncated file is reported as truncated, whatever its rows hold),
        extra rows warn, and NaN raises once every row is checked (no block is given after
        it)."""
        first_line = self.motion_line + 3            # the line of row 0
        done, last_text, finite = 0, -1, True        # last_text: the last row with any text
        while done < n_frames:
            want = min(block_frames, n_frames - done)
            chunk = list(itertools.islice(self.lines, want))
            data = _parse_fast(chunk, n_ch)
            if data is not None:
                last_text = done + len(chunk) - 1    # a row of n_ch > 0 numbers has text
                bad = None
            else:
                data, bad = self.parse_slow(chunk, n_ch, done)
                texts = [k for k, r in enumerate(chunk) if r.strip()]
                last_text = done + texts[-1] if texts else last_text
            done += len(chunk)
            if bad is not None or len(chunk) < want:
                self.check_rest(n_frames, done, last_text)   # raises for a short (truncated) file
                raise bad
            if finite and not np.all(np.isfinite(data)):
                finite = False
            if finite:
                yield data
        self.check_rest(n_frames, done, last_text)
        if not finite:
            raise self.err(first_line, "MOTION holds NaN or infinite values")

    def parse_slow(self, chunk: list[str], n_ch: int, first: int) -> tuple[np.ndarray, BvhError | None]:
        """Row by row: the block's values, or the error of its first bad row (frame ``first``
        is the block's first row)."""
        data = np.empty((len(chunk), n_ch))
        for k, row in enumerate(chunk):
            i, parts = first + k, row.split()
            if len(parts) != n_ch:
                return data, self.err(self.motion_line + 3 + i,
                                      f"frame {i} has {len(parts)} values, the hierarchy needs {n_ch}")
            try:
                data[k] = [float(v) for v in parts]
            except ValueError:
                bad = next(v for v in parts if not _is_float(v))
                return data, self.err(self.motion_line + 3 + i, f"frame {i}: {bad!r} is not a number")
        return data, None

    def check_rest(self, n_frames: int, done: int, last_text: int) -> None:
        """Read the lines after row ``done - 1``: raise when fewer than ``n_frames`` rows hold
        text up to the last one (trailing blank lines do not count), warn when text follows
        the declared frames."""
        extra = 0
        for k, row in enumerate(self.lines, start=done):
            if row.strip():
                last_text = k
                extra += k >= n_frames
        n_rows = last_text + 1
        if n_rows < n_frames:
            raise self.err(self.motion_line + 2 + n_rows,
                           f"truncated MOTION block: header says {n_frames} frames, found {n_rows}")
        if extra:
            print(f"warning: {self.path}: 'Frames: {n_frames}' but the file holds {n_frames + extra} "
                  f"frames; reading the first {n_frames} (fix the header to use them all)",
                  file=sys.stderr)


def _parse_fast(chunk: list[str], n_ch: int) -> np.ndarray | None:
    """Rows of exactly ``n_ch`` numbers each, parsed in C (np.loadtxt, ~2.5x faster than
    float() per value); None for anything else (a blank or short row, a word, a number
    float() reads and loadtxt does not) to be parsed row by row for its exact message."""
    if n_ch == 0 or not chunk or not chunk[0].strip():      # loadtxt warns on blank input
        return None
    try:
        data = np.loadtxt(chunk, dtype=np.float64, comments=None, ndmin=2)
    except ValueError:
        return None
    return data if data.shape == (len(chunk), n_ch) else None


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
    out = hierarchy_lines(bvh, precision)
    out += ["MOTION", f"Frames: {bvh.n_frames}", f"Frame Time: {bvh.frame_time:.8f}"]
    out += [format_row(row, precision) for row in bvh.motion]
    tmp = path.with_name(path.name + ".part")
    tmp.write_text("\n".join(out) + "\n")
    os.replace(tmp, path)


def hierarchy_lines(bvh: Bvh, precision: int = 6) -> list[str]:
    """The HIERARCHY block of ``bvh`` as write_bvh writes it (for writers that stream frames)."""
    children: dict[int, list[int]] = {i: [] for i in range(len(bvh.joints))}
    for i, j in enumerate(bvh.joints):
        if j.parent >= 0:
            children[j.parent].append(i)
    out: list[str] = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        j, pad = bvh.joints[i], "  " * depth
        if j.is_end:
            out.extend([f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {format_row(j.offset, precision)}", f"{pad}}}"])
            return
        out.append(f"{pad}{'ROOT' if j.parent < 0 else 'JOINT'} {j.name}")
        out.append(f"{pad}{{")
        out.append(f"{pad}  OFFSET {format_row(j.offset, precision)}")
        if j.channels:
            out.append(f"{pad}  CHANNELS {len(j.channels)} {' '.join(j.channels)}")
        for c in children[i]:
            emit(c, depth + 1)
        out.append(f"{pad}}}")

    emit(0, 0)
    return out


def format_row(v, precision: int = 6) -> str:
    """One line of numbers as write_bvh writes them."""
    return " ".join(f"{x:.{precision}f}" for x in v)
