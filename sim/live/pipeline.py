"""The live pipeline: capture -> pose -> 3D human -> transfer -> sinks, one thread a stage.

Stages talk through bounded queues.  Policy per source: a live camera *drops* the oldest
waiting frame when pose estimation falls behind (the dog follows the newest pose; drops are
counted); a file or a recorded session *waits* (every frame is used, nothing is lost).  Memory
never grows: the preview keeps at most PREVIEW_BUFFER_S of camera frames while the dog, 0.5 s
behind by design, catches up.  A paced run (a camera, --realtime) hands the stream every frame
waiting in the queue before it plans again, so a receding horizon (t2f.transfer.stream.ReplanConfig)
that fell behind commits them in one window and catches up; a file run as fast as it goes
plans frame by frame, so its output never depends on timing.

One clock: every time here is the source's own (HumanSample.t_s).  The dog chunks carry their
start time on it (t2f.transfer.stream.DogChunk), so a camera image is paired with the dog
frame of the same instant and a latency is the wall time between a human frame being read and
the dog frame of its instant being generated.
"""
from __future__ import annotations

import bisect
import dataclasses
import math
import queue
import sys
import threading
import time
from array import array
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from capture.types import HumanSample
from sim.live.contract import DogChunk, LiveMeta, LiveResult, LiveStatus, PreviewFrame, Sink
from t2f.convention import FPS
from t2f.transfer.stream import TransferStream

PREVIEW_BUFFER_S = 2.0
#: frames between capture and transfer: a second of input (at least QUEUE_MIN_FRAMES).  A
#: window of generation takes longer than the frames between windows take to capture, so a
#: shorter queue filled up during each window, the capture thread waited on it, and then the
#: generation waited on the capture for the rest of the next window's frames: the two threads
#: took turns (2-core CPU, the tennis video, LiteRT pose: with 8 frames the main thread sat
#: idle 3.2 s of 13, realtime factor 0.88 / 0.94 against 0.99 / 0.97 with a second; streamed
#: over MJPEG with --video, 65 % / 77 % of the camera's frames were used against 98 % / 100 %).
#: A camera drops the oldest frame once it is full, so it also bounds the added latency.
QUEUE_S = 1.0
QUEUE_MIN_FRAMES = 8
#: the status line's medians are over this much of the latest input
STATUS_WINDOW_S = 1.0
_STOP = object()


@dataclass
class Stats:
    frames: int = 0
    person_frames: int = 0
    dropped_frames: int = 0
    dog_frames: int = 0
    # one number per frame or window over the whole run: compact arrays (8 bytes each, where a
    # list of floats takes 32), so an hour adds a few MB
    pose_ms: array = field(default_factory=lambda: array("d"))
    gen_ms: array = field(default_factory=lambda: array("d"))
    latency_s: array = field(default_factory=lambda: array("d"))
    t_first_wall: float | None = None
    t_last_wall: float = 0.0
    t_first_s: float | None = None          # source clock of the first and the last sample
    t_last_s: float = 0.0
    # the dog's output: sums of (source time, wall time) of every chunk's last frame, relative
    # to the first chunk's, for realtime_factor's line fit (constant memory over an hour)
    out_first: tuple[float, float] | None = None
    out_n: int = 0
    out_sums: list = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])   # x, y, xx, xy

    @property
    def media_s(self) -> float:
        """Duration of the input on its own clock: first to last sample, plus one frame."""
        if self.t_first_s is None:
            return 0.0
        span = self.t_last_s - self.t_first_s
        return span * self.frames / (self.frames - 1) if self.frames > 1 else 0.0

    def output(self, wall: float, t_s: float) -> None:
        """A dog chunk ending at source time ``t_s`` was generated at ``wall``."""
        if self.out_first is None:
            self.out_first = (t_s, wall)
        x, y = t_s - self.out_first[0], wall - self.out_first[1]
        self.out_n += 1
        for k, v in enumerate((x, y, x * x, x * y)):
            self.out_sums[k] += v

    @property
    def wall_s(self) -> float:
        """Wall time from reading the first frame to the end of the run."""
        first = self.t_last_wall if self.t_first_wall is None else self.t_first_wall
        return max(self.t_last_wall - first, 1e-9)

    @property
    def realtime_factor(self) -> float | None:
        """Seconds of dog generated per wall second (>= 1 keeps up): the inverse slope of the
        line fitted to when each dog chunk was generated (wall) against the source time of its
        last frame.  Why not media / wall: a live run's wall time goes on after its input ends,
        for the last window's latency, so a run paced like a camera that never fell behind read
        0.98 on a 10 s clip (the tennis video: 10.44 s of input, 10.65 s of wall) and could never
        read 1; and a rate between the first and the last chunk alone moves with those two
        chunks' latencies.  A dog that falls behind has a latency that grows with time: a slope
        above 1.  With under 3 chunks, or under half a second of them: media / wall."""
        n, (sx, sy, sxx, sxy) = self.out_n, self.out_sums
        var = n * sxx - sx * sx
        if n >= 3 and var > 0 and sx / n > 0.25:
            slope = (n * sxy - sx * sy) / var
            if slope > 0:
                return 1.0 / slope
        return self.media_s / self.wall_s if self.frames else None

    def summary(self) -> dict:
        def p(x, q):
            return float(np.percentile(x, q)) if len(x) else None
        media = self.media_s
        return {
            "frames": self.frames, "dog_frames": self.dog_frames, "seconds": media,
            "wall_s": self.wall_s, "realtime_factor": self.realtime_factor if self.frames else None,
            "input_fps": self.frames / media if media > 0 else None,
            "latency_s_p50": p(self.latency_s, 50), "latency_s_p95": p(self.latency_s, 95),
            "pose_ms_p50": p(self.pose_ms, 50), "pose_ms_p95": p(self.pose_ms, 95),
            "gen_ms_p50": p(self.gen_ms, 50), "gen_ms_p95": p(self.gen_ms, 95),
            # the share of the run the generation thread spent generating: near 1, this CPU has
            # no time left for it (paced, windows then commit more frames each, and lag)
            "gen_busy_fraction": min(sum(self.gen_ms) / 1000.0 / self.wall_s, 1.0) if self.gen_ms else None,
            "dropped_frames": self.dropped_frames,
            "person_fraction": self.person_frames / max(self.frames, 1),
        }


class Pipeline:
    """Wire HumanSamples to a TransferStream and a list of sinks.  ``open()`` opens the sinks (a
    sink that cannot start is a set-up error, raised there); ``run()`` blocks until the source
    ends or ``stop()`` is called (Ctrl-C), then closes every sink, however the run ended."""

    def __init__(self, samples: Iterator[HumanSample], stream: TransferStream, sinks: list[Sink],
                 meta: LiveMeta, status=None):
        self.samples, self.stream, self.sinks, self.meta = samples, stream, sinks, meta
        self.drop, self.realtime = meta.is_camera, meta.paced
        self.q_cap: queue.Queue = queue.Queue(maxsize=max(QUEUE_MIN_FRAMES, math.ceil(QUEUE_S * meta.fps)))
        self.stats = Stats()
        self.stop_event = threading.Event()
        self.status = status
        self.error: BaseException | None = None
        self.chunks: list[DogChunk] = []           # the latest (see _forget_chunks)
        self._chunk_t0: list[float] = []
        self.post_frames = 0                        # post-processed frames given to the sinks
        self._previews: deque = deque()            # (t_s, image) waiting for their dog frame
        self._walls: deque = deque()               # (t_s, wall) of samples whose dog frame is not out yet
        self._opened: list[Sink] = []

    def stop(self) -> None:
        self.stop_event.set()

    def open(self) -> None:
        for sink in self.sinks:
            try:
                sink.open(self.meta)
            except BaseException:
                self._opened = []        # a set-up error: nothing ran, so nothing is written
                raise
            self._opened.append(sink)

    # ---- stage 1: capture + pose + 3D human ------------------------------------------------
    def _capture(self) -> None:
        start = time.perf_counter()
        t0 = None
        try:
            for s in self.samples:
                if self.stop_event.is_set():
                    break
                if self.realtime:  # play a file as if it were a camera
                    t0 = s.t_s if t0 is None else t0
                    delay = (s.t_s - t0) - (time.perf_counter() - start)
                    if delay > 0:
                        time.sleep(delay)
                # the frame was taken before its pose was estimated
                item = (s, time.perf_counter() - s.pose_ms / 1000.0)
                if self.drop:
                    while True:
                        try:
                            self.q_cap.put_nowait(item)
                            break
                        except queue.Full:
                            try:
                                self.q_cap.get_nowait()
                                self.stats.dropped_frames += 1
                            except queue.Empty:
                                pass
                else:
                    while not self.stop_event.is_set():
                        try:
                            self.q_cap.put(item, timeout=0.2)
                            break
                        except queue.Full:
                            continue
        except BaseException as e:  # surfaced by run()
            self.error = e
        finally:
            close = getattr(self.samples, "close", None)
            if close is not None:       # a generator: its recording and source close now
                try:
                    close()
                except Exception as e:
                    self.error = self.error or e
            while True:                 # a stopped consumer reads no more: do not wait on it
                try:
                    self.q_cap.put(_STOP, timeout=0.1)
                    break
                except queue.Full:
                    if self.stop_event.is_set():
                        break

    # ---- stage 2: transfer ------------------------------------------------------------------
    def run(self) -> Stats:
        if not self._opened and self.sinks:
            self.open()
        th = threading.Thread(target=self._capture, name="capture", daemon=True)
        th.start()
        try:
            ended = False
            while not ended:
                item = self.q_cap.get()
                if item is _STOP:
                    break
                batch = [item]
                while self.realtime:    # fallen behind the clock: one plan for every frame waiting
                    try:                # (the stream commits them all at once, and catches up)
                        nxt = self.q_cap.get_nowait()
                    except queue.Empty:
                        break
                    if nxt is _STOP:
                        ended = True
                        break
                    batch.append(nxt)
                n_before = len(self.stream.window_ms)
                for s, wall in batch:
                    self._take(s, wall)
                    self.stream.push(s.positions, s.t_s, generate=False)
                for chunk in self.stream.generate():
                    self._emit(chunk)
                self._emit_motion(self.stream.take_post())
                self.stats.gen_ms.extend(self.stream.window_ms[n_before:])
                self._drain_previews(final=False)
                self._status()
                for s, _ in batch:
                    self._sink_status(s)
                if self.stop_event.is_set():
                    break
            if not self.stop_event.is_set():
                for chunk in self.stream.flush():
                    self._emit(chunk)
            self._drain_previews(final=True)
        finally:
            self.stop_event.set()
            self.stats.t_last_wall = time.perf_counter()
            th.join(timeout=5)
            try:                # however the run ended, the motion generated so far goes out
                self._emit_motion(self.stream.finish())
            except Exception as e:
                print(f"t2f-live: the last {self.stream.ro.n_frames - self.post_frames} dog frames were lost "
                      f"({type(e).__name__}: {e})", file=sys.stderr)
            self._close_sinks(self._result())
        if self.error is not None and not isinstance(self.error, KeyboardInterrupt):
            raise self.error
        return self.stats

    def _take(self, s: HumanSample, wall: float) -> None:
        st = self.stats
        if st.t_first_wall is None:
            st.t_first_wall, st.t_first_s = wall, s.t_s
        st.frames += 1
        st.person_frames += s.positions is not None
        st.pose_ms.append(s.pose_ms)
        st.t_last_s = s.t_s
        self._walls.append((s.t_s, wall))
        if s.image is not None:
            self._previews.append((s.t_s, s.image, s.positions, s.landmarks_px))

    def _emit_motion(self, parts) -> None:
        for m in parts:
            self.post_frames += m.n_frames
            for sink in self._opened:
                sink.motion(m)

    def _forget_chunks(self) -> None:
        """Let go of the chunks no preview can ask for again: those that end over
        PREVIEW_BUFFER_S before the oldest camera frame waiting (or the newest dog frame)."""
        t = self._previews[0][0] if self._previews else self.chunks[-1].t_end_s
        k = bisect.bisect_left(self._chunk_t0, t - PREVIEW_BUFFER_S) - 1
        if k > 0:
            del self.chunks[:k], self._chunk_t0[:k]

    def _emit(self, chunk: DogChunk) -> None:
        now = time.perf_counter()
        st = self.stats
        self.chunks.append(chunk)
        self._chunk_t0.append(chunk.t0_s)
        if len(self.chunks) > 64:
            self._forget_chunks()
        st.dog_frames += chunk.n_frames
        st.output(now, chunk.t_end_s)
        # latency of each dog frame: from the reading of the human frame of its instant
        half = 0.5 / FPS
        near = max(half, self._input_period())       # a human frame within this is "the same instant"
        for k in range(chunk.n_frames):
            t = chunk.t0_s + k / FPS
            while len(self._walls) > 1 and self._walls[1][0] <= t + half:
                self._walls.popleft()
            if self._walls and abs(self._walls[0][0] - t) <= near:
                st.latency_s.append(now - self._walls[0][1])
        for sink in self._opened:
            sink.dog(chunk)

    def _input_period(self) -> float:
        st = self.stats
        return (st.t_last_s - st.t_first_s) / (st.frames - 1) if st.frames > 1 else 1.0 / FPS

    def _drain_previews(self, final: bool) -> None:
        """Hand camera frames to the sinks once the dog frame of the same instant exists."""
        dog_t = self.chunks[-1].t_end_s if self.chunks else -np.inf
        while self._previews and (self._previews[0][0] <= dog_t or final
                                  or self._previews[-1][0] - self._previews[0][0] > PREVIEW_BUFFER_S):
            t, img, human, landmarks = self._previews.popleft()
            dog = self.dog_at(t)
            if dog is None:
                continue
            frame = PreviewFrame(t, img, *dog, human=human, landmarks_px=landmarks)
            for sink in self._opened:
                sink.preview(frame)

    def dog_at(self, t: float) -> tuple[np.ndarray, str] | None:
        """(27, 3) dog positions and the mode at source time t (the nearest generated frame),
        None before anything is generated."""
        if not self.chunks:
            return None
        k = max(bisect.bisect_right(self._chunk_t0, t + 0.5 / FPS) - 1, 0)
        c = self.chunks[k]
        i = int(np.clip(round((t - c.t0_s) * FPS), 0, c.n_frames - 1))
        return c.motion.positions[i], c.modes[i]

    def _result(self) -> LiveResult:
        return LiveResult(self.post_frames, tuple(self.stream.modes[:self.post_frames]), self.stats.summary())

    def _close_sinks(self, result: LiveResult) -> None:
        """Close every opened sink once, in order, each seeing the reports of those before it;
        one that fails is reported and the others still close (nothing else is lost)."""
        reports: dict = {}
        for sink in self._opened:
            try:
                reports.update(sink.close(dataclasses.replace(result, reports=dict(reports))) or {})
            except Exception as e:
                print(f"t2f-live: {type(sink).__name__} failed while closing: {type(e).__name__}: {e}",
                      file=sys.stderr)
        self._opened = []

    def _sink_status(self, s: HumanSample) -> None:
        """The latest figures, raw (plots and overlays draw their own curves)."""
        st = self.stats
        elapsed = time.perf_counter() - (st.t_first_wall or time.perf_counter())
        status = LiveStatus(s.t_s, s.pose_ms, st.gen_ms[-1] if st.gen_ms else None,
                            st.latency_s[-1] if st.latency_s else None,
                            st.frames / elapsed if elapsed > 0.05 else None,
                            self.chunks[-1].modes[-1] if self.chunks else None)
        for sink in self._opened:
            sink.status(status)

    def _status(self) -> None:
        if self.status is None:
            return
        st = self.stats
        n = max(1, int(round(STATUS_WINDOW_S / max(self._input_period(), 1e-3))))
        self.status(st, {
            "fps": f"{st.frames / max(time.perf_counter() - (st.t_first_wall or time.perf_counter()), 1e-3):.1f}",
            "pose": f"{np.median(st.pose_ms[-n:]):.0f}ms" if st.pose_ms else "-",
            "gen": f"{np.median(st.gen_ms[-5:]):.0f}ms" if st.gen_ms else "-",
            "lat": f"{np.median(st.latency_s[-int(FPS * STATUS_WINDOW_S):]):.2f}s" if st.latency_s else "-",
            "mode": self.chunks[-1].modes[-1] if self.chunks else "-",
        })
