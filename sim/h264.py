"""Preview videos that browsers play and that survive a killed run: H.264 in a fragmented mp4,
through PyAV (the libx264 inside its wheel).

Why fragmented: a plain mp4 keeps its index (the moov atom) for the end, so a run killed with
kill -9 leaves a file no player opens.  With ``empty_moov`` + a fragment per keyframe the
index is up front and every fragment describes itself; ``flush_packets`` hands each packet to
the OS as it is made.  A killed run loses at most the last ``gop_s`` of video.

Why these x264 settings: ``ultrafast`` + ``zerolatency`` on one thread costs a few ms a frame
at the preview's size, so the encoder never competes with pose estimation and generation for
the 2 cores; ``yuv420p`` is the pixel format every browser decodes.  Frames carry their own
time (``t_s``), so a camera run that dropped frames still plays at the right speed.
"""
from __future__ import annotations

import os
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

FRAGMENTED = "frag_keyframe+empty_moov+default_base_moof"
MS = Fraction(1, 1000)


class H264Writer:
    """``write(bgr, t_s)`` appends a (H, W, 3) uint8 BGR frame shown at ``t_s`` seconds (None:
    the next one at ``fps``); the size is fixed by the first frame (odd sizes are cropped by
    one pixel: H.264 4:2:0 needs even ones).  ``close()`` finishes the file."""

    def __init__(self, path: str | os.PathLike, fps: float, crf: int = 26, gop_s: float = 1.0,
                 preset: str = "ultrafast"):
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number; got {fps}")
        if not 0 <= crf <= 51:
            raise ValueError(f"crf must be in 0..51 (lower: better and bigger); got {crf}")
        self.path, self.fps, self.crf, self.gop = Path(path), float(fps), int(crf), max(1, round(gop_s * fps))
        self.preset = preset
        self.frames = 0
        self._container = self._stream = None
        self._size: tuple[int, int] | None = None
        self._last_pts = -1
        self._t0: float | None = None

    def _open(self, w: int, h: int) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._container = av.open(str(self.path), "w", format="mp4",
                                  options={"movflags": FRAGMENTED, "flush_packets": "1"})
        s = self._container.add_stream("libx264", rate=Fraction(self.fps).limit_denominator(1001))
        s.width, s.height, s.pix_fmt = w, h, "yuv420p"
        s.codec_context.time_base = MS
        s.options = {"preset": self.preset, "tune": "zerolatency", "crf": str(self.crf), "g": str(self.gop),
                     "threads": "1"}
        self._stream, self._size = s, (w, h)

    def write(self, bgr: np.ndarray, t_s: float | None = None) -> None:
        if self._size is None:
            self._open(bgr.shape[1] - bgr.shape[1] % 2, bgr.shape[0] - bgr.shape[0] % 2)
        w, h = self._size
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(bgr[:h, :w]), format="bgr24")
        if t_s is None:
            t_s = self.frames / self.fps
        self._t0 = t_s if self._t0 is None else self._t0
        pts = max(int(round((t_s - self._t0) * 1000)), self._last_pts + 1)    # strictly increasing
        frame.pts, frame.time_base, self._last_pts = pts, MS, pts
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        if self._container is None:
            return
        try:
            for packet in self._stream.encode():       # the encoder's last frames
                self._container.mux(packet)
        finally:
            self._container.close()
            self._container = None

    def __enter__(self) -> H264Writer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def probe(path: str | os.PathLike) -> dict:
    """Codec, tag, size and decodable frame count of a video file (PyAV), for tests and checks;
    a file cut short by a killed writer decodes up to its last complete fragment."""
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        info = {"codec": s.codec_context.name, "tag": s.codec_tag, "width": s.width, "height": s.height}
        n, last = 0, None
        try:
            for f in c.decode(s):
                n, last = n + 1, f.time
        except av.error.InvalidDataError:      # a half-written last fragment
            pass
    return {**info, "frames": n, "last_time_s": last}
