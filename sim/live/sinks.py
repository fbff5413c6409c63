"""Outputs of the live app, one small class each: BVH, preview video, rig, viewer, stats (the
Rerun view is sim.live.rerun_sink).

Each follows the contract of sim.live.contract: it is given values (the run's meta, dog
chunks, preview frames, the final result), never the pipeline, and ``close`` returns the
figures it adds to the stats.
"""
from __future__ import annotations

import os
import queue
import sys
import threading
import time
from collections import deque
from pathlib import Path

import cv2
import numpy as np

from capture.cliutil import write_json
from sim.live.contract import DogChunk, LiveMeta, LiveResult, LiveStatus, PreviewFrame, Sink
from t2f.dogmotion import DogBvhWriter, DogMotion
from t2f.transfer.modes import mode_ranges

#: the nice value of a sink's own thread (Linux: per thread): previews yield the cores to pose
#: and generation, so a busy machine slows the preview, never the dog
BACKGROUND_NICE = 10


def background_thread() -> None:
    """Lower the calling thread's CPU priority (threads it starts inherit it: llvmpipe's
    renderers); a no-op where threads have no priority of their own."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), BACKGROUND_NICE)
    except (AttributeError, OSError):
        pass


class BvhSink(Sink):
    """The dog motion as one BVH, written as it becomes final (t2f.dogmotion.DogBvhWriter: a
    valid BVH of the frames so far at any moment, in constant memory over an hour).  Every raw
    chunk also goes to the sidecar ``OUT.bvh.partial`` (sim.live.sidecar, flushed per chunk),
    so a killed run also leaves what `t2f-live --recover OUT.bvh.partial --bvh OUT.bvh` turns
    into the BVH up to the last generated frame; a run that ends removes it.  ``post``: the
    stream's post-processing (smooth, footlock), which recovery applies too.  A run with fewer
    than 2 frames leaves no BVH."""

    def __init__(self, path: str | Path, post: dict | None = None):
        from sim.live.sidecar import SidecarWriter, sidecar_path
        self.path = Path(path)
        self.sidecar = SidecarWriter(sidecar_path(self.path))
        self.post = dict(post or {"smooth": True, "footlock": True})
        self.writer = None

    def open(self, meta: LiveMeta) -> None:
        self.sidecar.open({"source": meta.source, "bvh": str(self.path), **self.post})

    def dog(self, chunk: DogChunk) -> None:
        self.sidecar.append(chunk.first_frame, chunk.motion)

    def motion(self, motion: DogMotion) -> None:
        if self.writer is None:          # not at open(): a run that never starts writes nothing
            self.writer = DogBvhWriter(self.path).open()
        self.writer.write(motion)

    def close(self, result: LiveResult) -> dict:
        if self.writer is not None:
            self.writer.close()
            if self.writer.n_frames < 2:
                self.path.unlink(missing_ok=True)
        self.sidecar.close(remove=True)
        return {}


class StatsSink(Sink):
    """The run's figures as JSON: the pipeline's, ``extra`` (the command's settings), every
    report of the sinks closed before it (put it last) and the modes over time."""

    def __init__(self, path: str | Path, extra: dict):
        self.path, self.extra = Path(path), extra

    def close(self, result: LiveResult) -> dict:
        write_json(self.path, {**result.stats, **self.extra, **result.reports,
                               "modes": mode_ranges(list(result.modes))})
        return {}


class VideoSink(Sink):
    """Side-by-side preview: the camera with landmarks | the MuJoCo dog at the same instant, as
    H.264 in a fragmented mp4 (sim.h264: browsers play it; a killed run leaves a playable file).

    Every camera frame is written; the dog is rendered at most ``dog_fps`` times a second of
    source time and held in between.  Why: software GL costs ~20 ms a dog frame (480x360, the
    skin's 34,000 triangles and the floor: sim.render.FLOOR_RENDER_GRID_M), which at 30 fps
    would take most of a core from pose and generation.  The dog's motion itself (the BVH, the
    rig) is never decimated.  Rendering and encoding run in their own thread, so they overlap
    generation.  From a file as fast as it goes every frame is kept (the queue applies
    back-pressure).  Paced (a camera, --realtime) the preview never delays the dog: while more
    than ``BEHIND`` frames wait, the dog image is held instead of rendered (at least every
    ``MAX_HOLD_S`` of source time it is rendered anyway; counted: ``preview_dog_held``), so the
    camera side keeps every frame, and a frame it has no room for at all is dropped and counted.  Why: the render thread runs on
    what pose and generation leave, and on the tennis video with --realtime it had 33 ms of
    wall a frame for 33 ms of input, so the generation thread waited 1.6 s of the 10.4 s for
    room in its queue (up to 0.3 s at a time): the dog's latency."""

    QUEUE = 32
    #: preview height in pixels (the camera image is scaled to it: capture.run.human_samples)
    HEIGHT = 360
    #: dog renders per second of source time (10: the dog moves on screen, at ~1/5 of a core)
    DOG_FPS = 10.0
    #: paced: frames waiting above which the dog image is held, not rendered ...
    BEHIND = 4
    #: ... but never for longer than this (s of source time)
    MAX_HOLD_S = 0.5

    def __init__(self, path: str | Path, dog_width: int = 480, dog_fps: float = DOG_FPS):
        if not dog_fps > 0:
            raise ValueError(f"dog_fps must be > 0; got {dog_fps}")
        self.path, self.dog_width, self.dog_fps = Path(path), dog_width, float(dog_fps)
        self.fps, self.drop = 30.0, False
        self.writer = None
        self.frames = self.dropped = self.dog_renders = self.dog_held = 0
        self._dog_img: np.ndarray | None = None
        self._dog_t = -np.inf
        self.q: queue.Queue = queue.Queue(maxsize=self.QUEUE)
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="preview-video", daemon=True)

    def open(self, meta: LiveMeta) -> None:
        from sim.h264 import H264Writer
        self.fps, self.drop = meta.fps, meta.paced
        os.environ.setdefault("LP_NUM_THREADS", "1")     # software GL: one thread, like every role
        self.writer = H264Writer(self.path, self.fps)
        self._thread.start()
        self._ready.wait()
        if self._error is not None:          # GL unavailable: a set-up error, raised here
            raise self._error

    def preview(self, frame: PreviewFrame) -> None:
        if not self._thread.is_alive():
            return
        if self.drop:
            try:
                self.q.put_nowait(frame)
            except queue.Full:
                self.dropped += 1
            return
        while self._thread.is_alive():       # the worker may have died on a GL error
            try:
                self.q.put(frame, timeout=0.5)
                return
            except queue.Full:
                continue

    def _work(self) -> None:
        from sim.render import DogRenderer
        from t2f.rollout import default_pose
        background_thread()
        try:       # the GL context belongs to the thread that creates it
            renderer = DogRenderer(width=self.dog_width, height=self.HEIGHT, msaa=0)
            # software GL compiles its shaders on the first draw (866 ms in one run with both
            # cores busy, the next frames 30-41 ms), which in the run's first second took the
            # CPU from pose and generation (windows 2-4 of the tennis video at 166-216 ms against
            # ~100, and the dog 0.4 s behind by 2 s); before the run it costs nothing (the
            # source is not read until the sinks are open)
            renderer.render_positions(default_pose("stand").positions[-1])
        except BaseException as e:
            self._error = e
            self._ready.set()
            return
        self._ready.set()
        try:
            while (frame := self.q.get()) is not None:
                self._write(renderer, frame)
        except Exception as e:          # reported by close(); what was written is kept
            self._error = e
        finally:
            renderer.close()

    def _dog(self, renderer, f: PreviewFrame) -> np.ndarray:
        # half a camera frame of slack, so 30 fps input renders every 3rd frame at 10 dog fps
        since = f.t_s - self._dog_t
        if self._dog_img is not None and since < 1.0 / self.dog_fps - 0.5 / self.fps:
            return self._dog_img
        if self._dog_img is not None and self.drop and self.q.qsize() > self.BEHIND and since < self.MAX_HOLD_S:
            self.dog_held += 1           # behind the camera: the frames first, the dog later
        else:
            self._dog_img = cv2.cvtColor(renderer.render_positions(f.dog_positions), cv2.COLOR_RGB2BGR)
            self._dog_t = f.t_s
            self.dog_renders += 1
        return self._dog_img

    def _write(self, renderer, f: PreviewFrame) -> None:
        dog = self._dog(renderer, f)
        h, cam = self.HEIGHT, f.image
        if cam.shape[0] != h:          # human_samples draws it at this height already
            cam = cv2.resize(cam, (int(round(cam.shape[1] * h / cam.shape[0])), h))
        out = np.concatenate([cam, dog], axis=1)
        cv2.putText(out, f"{f.t_s:5.2f} s  dog: {f.mode}", (cam.shape[1] + 8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    (255, 255, 255), 1, cv2.LINE_AA)
        self.writer.write(out, f.t_s)
        self.frames += 1

    def close(self, result: LiveResult) -> dict:
        if self._thread.is_alive():
            self.q.put(None)             # everything queued is still written
            self._thread.join()
        if self.writer is not None:
            self.writer.close()
        if self._error is not None:
            print(f"t2f-live: the preview video stopped after {self.frames} frames "
                  f"({type(self._error).__name__}: {self._error}); {self.path} holds those", file=sys.stderr)
        return {"preview_frames": self.frames, "preview_frames_dropped": self.dropped,
                "preview_dog_renders": self.dog_renders, "preview_dog_held": self.dog_held}


class RigSink(Sink):
    """Drive a servo rig with the newest dog pose (never blocks, never raises on the port)."""

    def __init__(self, rig: str, port: str | None, protocol: str | None):
        from drivers.output import RigOutput
        self.out = RigOutput(rig, port, protocol)

    def dog(self, chunk: DogChunk) -> None:
        self.out.push(chunk.motion)

    def close(self, result: LiveResult) -> dict:
        self.out.close()
        return {"rig": self.out.stats.as_dict()}


class ViewerSink(Sink):
    """The MuJoCo viewer (needs a display): the dog framed by a tracking camera, panels hidden,
    the mode and the timings as an overlay (sim.viewer).

    Dog chunks arrive in bursts (32 frames every ~0.5 s); a thread of its own plays them at
    60 fps on the wall clock, retargeting each frame as it shows it, so neither the retarget
    (~5 ms a frame) nor the viewer's sync ever runs in the generation thread.  When it falls
    more than ``MAX_BEHIND_S`` behind it skips to the newest frames (counted)."""

    MAX_BEHIND_S = 0.5

    def __init__(self):
        self._frames: deque = deque()
        self._cond = threading.Condition()
        self._closing = False
        self.shown = self.skipped = 0
        self._text: list[tuple[str, str]] = []

    def open(self, meta: LiveMeta) -> None:
        import mujoco

        from sim.model import load_dog
        from sim.retarget import StreamingRetargeter
        from sim.viewer import open_viewer
        self.dog_model = load_dog()
        self.data = mujoco.MjData(self.dog_model.model)
        self.retarget = StreamingRetargeter(self.dog_model)
        self.window = open_viewer(self.dog_model, self.data)
        self.viewer = self.window.handle
        self._thread = threading.Thread(target=self._play, name="viewer", daemon=True)
        self._thread.start()
        self._texts = threading.Thread(target=self._overlay, name="viewer-text", daemon=True)
        self._texts.start()

    def dog(self, chunk: DogChunk) -> None:
        with self._cond:
            self._frames.extend(chunk.motion.positions)
            self._cond.notify()

    def status(self, status: LiveStatus) -> None:
        def ms(x, unit="ms", k=1.0):
            return "-" if x is None else f"{x * k:.0f} {unit}"
        self._text = [("mode", str(status.mode or "-")), ("pose", ms(status.pose_ms)), ("generation", ms(status.gen_ms)),
                      ("latency", "-" if status.latency_s is None else f"{status.latency_s:.2f} s"),
                      ("input", "-" if status.input_fps is None else f"{status.input_fps:.1f} fps")]

    def _overlay(self) -> None:
        """The text, at most 4 times a second from a thread of its own: ``set_texts`` waits for
        the viewer to draw a frame (~0.5 s on software GL)."""
        from sim.viewer import overlay
        background_thread()
        shown = None
        while not self._closing and self.viewer.is_running():
            if self._text != shown:
                shown = self._text
                overlay(self.viewer, shown)
            time.sleep(0.25)

    def _play(self) -> None:
        import mujoco

        from t2f.convention import FPS
        background_thread()
        wall = None
        while self.viewer.is_running():
            with self._cond:
                self._cond.wait_for(lambda: self._frames or self._closing, timeout=0.2)
                if self._closing:        # the run is over: the window closes with it
                    return
                if not self._frames:
                    wall = None
                    continue
                behind = len(self._frames) - int(self.MAX_BEHIND_S * FPS)
                for _ in range(max(behind, 0)):
                    self._frames.popleft()
                    self.skipped += 1
                p = self._frames.popleft()
            q = self.retarget.push(p)
            with self.viewer.lock():
                self.data.qpos[:] = q
                mujoco.mj_kinematics(self.dog_model.model, self.data)
            self.viewer.sync()
            self.shown += 1
            wall = time.perf_counter() if wall is None else wall + 1.0 / FPS
            delay = wall - time.perf_counter()
            if delay > 0:
                time.sleep(delay)

    def close(self, result: LiveResult) -> dict:
        with self._cond:
            self._closing = True
            self._cond.notify()
        self._thread.join()
        self._texts.join()
        self.window.close()
        return {"viewer_frames": self.shown, "viewer_frames_skipped": self.skipped}


class SourceCountsSink(Sink):
    """A live camera's own counts (frames it sent, used, dropped as stale) in the stats: the
    pipeline only sees the frames the camera handed on.  ``counts``: called at close."""

    def __init__(self, counts):
        self.counts = counts

    def close(self, result: LiveResult) -> dict:
        return dict(self.counts())
