"""Recorded capture sessions: an append-only JSON Lines file, one capture result per line.

Line 1 is a header (format, version, source, intrinsics, estimator); every further line is one
frame, written and flushed as soon as it is known, so a killed process leaves a readable file:
a truncated last line is skipped on reading.  Floats are rounded to `DECIMALS` places (px,
metres, seconds) and NaN is written as null.

Frame line keys: i (frame index), t (s), size ([w, h] px), present, presence, roi
([cx, cy, side px, rotation rad] or null), lm (33 x [x px, y px, z px, visibility] or null),
world (33 x [x, y, z] metres, hip-centred, camera-aligned, or null), depth (33 metres or null),
K (intrinsics, only where they differ from the header's).
"""
from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import IO, Any, Iterator

import numpy as np

from capture.types import BLAZEPOSE_LANDMARKS, N_LANDMARKS, CaptureResult, Intrinsics, PoseResult, Roi

FORMAT = "two2four-capture-session"
VERSION = 1
DECIMALS = 4


class SessionError(ValueError):
    """A session file is missing, not a session, or damaged before its last line."""


# -- encoding -----------------------------------------------------------------------------------
def _num(x: float) -> float | None:
    x = float(x)
    return None if not math.isfinite(x) else round(x, DECIMALS)


def _arr(a: np.ndarray | None) -> list | None:
    if a is None or not np.any(np.isfinite(a)):
        return None
    return [[_num(v) for v in row] for row in np.asarray(a, float).reshape(len(a), -1)]


def _from(v: list | None, shape: tuple[int, ...]) -> np.ndarray:
    if v is None:
        return np.full(shape, np.nan)
    return np.array(v, dtype=np.float64).reshape(shape)  # None -> nan through float dtype


def encode_result(r: CaptureResult, header_intrinsics: Intrinsics | None = None) -> dict[str, Any]:
    p = r.pose
    has_lm = bool(np.any(np.isfinite(p.landmarks_px)))
    d: dict[str, Any] = {
        "i": int(r.index), "t": _num(r.t_s), "size": [int(r.image_size[0]), int(r.image_size[1])],
        "present": bool(p.present), "presence": _num(p.presence),
        "roi": None if p.roi is None else [_num(v) for v in p.roi.to_list()],
        "lm": _arr(np.hstack([p.landmarks_px, p.visibility[:, None]])) if has_lm else None,
        "world": _arr(p.world_m) if has_lm else None,
        "depth": None if r.depth_m is None else [_num(v) for v in r.depth_m],
    }
    if r.intrinsics is not None and r.intrinsics != header_intrinsics:
        d["K"] = r.intrinsics.to_dict()
    return d


def decode_result(d: dict[str, Any], header_intrinsics: Intrinsics | None = None) -> CaptureResult:
    lm = _from(d.get("lm"), (N_LANDMARKS, 4))
    pose = PoseResult(
        present=bool(d["present"]), presence=float(d.get("presence") or 0.0),
        landmarks_px=lm[:, :3], world_m=_from(d.get("world"), (N_LANDMARKS, 3)),
        visibility=np.nan_to_num(lm[:, 3], nan=0.0),
        roi=None if d.get("roi") is None else Roi.from_list(d["roi"]),
    )
    k = Intrinsics.from_dict(d["K"]) if d.get("K") else header_intrinsics
    depth = None if d.get("depth") is None else _from(d["depth"], (N_LANDMARKS,))
    return CaptureResult(int(d["i"]), float(d["t"]), (int(d["size"][0]), int(d["size"][1])), pose, k, depth)


# -- writing ------------------------------------------------------------------------------------
class SessionRecorder:
    """Writes a session file line by line; each line is flushed before `write` returns."""

    def __init__(self, path: str | Path, source_info: dict, intrinsics: Intrinsics | None,
                 estimator_info: dict | None = None) -> None:
        self.path = Path(path)
        self.intrinsics = intrinsics
        self.header = {
            "format": FORMAT, "version": VERSION,
            "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "source": source_info, "intrinsics": None if intrinsics is None else intrinsics.to_dict(),
            "estimator": estimator_info or {}, "landmarks": list(BLAZEPOSE_LANDMARKS), "decimals": DECIMALS,
        }
        self._f: IO[str] | None = None
        self.n_frames = 0

    def open(self) -> SessionRecorder:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = self.path.open("w", encoding="utf-8")
        except OSError as e:
            raise SessionError(f"cannot write session file {self.path}: {e.strerror or e}") from e
        self._line(self.header)
        return self

    def _line(self, obj: dict) -> None:
        assert self._f is not None, "SessionRecorder.open() first"
        self._f.write(json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n")
        self._f.flush()

    def write(self, result: CaptureResult) -> None:
        self._line(encode_result(result, self.intrinsics))
        self.n_frames += 1

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self) -> SessionRecorder:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- reading ------------------------------------------------------------------------------------
def _parse_header(line: str, path: Path) -> dict:
    try:
        header = json.loads(line)
    except json.JSONDecodeError as e:
        raise SessionError(f"{path} is not a capture session (bad header line)") from e
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise SessionError(f"{path} is not a capture session (header format is not {FORMAT!r})")
    if int(header.get("version", 0)) > VERSION:
        raise SessionError(f"{path} is session version {header['version']}; this kit reads up to {VERSION}")
    return header


class SessionReader:
    """Streams a session file: `header`, `intrinsics`, then `results()` one frame at a time."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise SessionError(f"session file not found: {self.path}")
        try:
            self._f: IO[str] = self.path.open("r", encoding="utf-8")
            first = self._f.readline()
        except (OSError, UnicodeDecodeError) as e:
            raise SessionError(f"cannot read session file {self.path}: {e}") from e
        if not first.endswith("\n"):
            raise SessionError(f"{self.path} is not a capture session (no complete header line)")
        self.header = _parse_header(first, self.path)
        k = self.header.get("intrinsics")
        self.intrinsics = Intrinsics.from_dict(k) if k else None
        self.truncated = False          # set when a partial last line was skipped
        #: frames whose pose was marked present but holds NaN / infinite landmarks: read as
        #: "no person" (the recorder never writes such a frame; another tool or damage did)
        self.bad_frames = 0

    def results(self) -> Iterator[CaptureResult]:
        lineno = 1
        pending = self._f.readline()
        while pending:
            lineno += 1
            nxt = self._f.readline()
            try:
                d = json.loads(pending)
                r = decode_result(d, self.intrinsics)
            except (json.JSONDecodeError, KeyError, TypeError, ValueError, IndexError) as e:
                if nxt == "" and not pending.endswith("\n"):
                    self.truncated = True          # a killed recorder: ignore the partial line
                    return
                raise SessionError(f"{self.path}: line {lineno} is damaged ({e})") from e
            if r.pose.present and not (np.all(np.isfinite(r.pose.landmarks_px[:, :2]))
                                       and np.all(np.isfinite(r.pose.world_m))):
                if not self.bad_frames:
                    print(f"warning: {self.path}: line {lineno}: a present pose with NaN landmarks; "
                          "such frames are read as no person in view", file=sys.stderr)
                self.bad_frames += 1
                r = dataclasses.replace(r, pose=dataclasses.replace(r.pose, present=False))
            yield r
            pending = nxt

    def close(self) -> None:
        self._f.close()


def read_session(path: str | Path) -> tuple[dict, list[CaptureResult]]:
    """The whole file: (header, results)."""
    reader = SessionReader(path)
    try:
        return reader.header, list(reader.results())
    finally:
        reader.close()


def pace(t_s: float, start_wall: float, t0_s: float) -> None:
    """Sleep until wall time start_wall + (t_s - t0_s): replay at the recorded speed."""
    delay = start_wall + (t_s - t0_s) - time.monotonic()
    if delay > 0:
        time.sleep(delay)
