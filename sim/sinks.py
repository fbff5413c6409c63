"""Outputs of the live pipeline, one small class each: BVH, preview video, rig, viewer, stats.

Contract: ``dog_frames(motion, first)`` for every generated chunk, ``camera_frame(t, img, pipe)``
for every camera frame once the dog has reached its moment, ``close(pipe)`` exactly once, also
on Ctrl-C or a crash (the pipeline calls it from a ``finally``), so nothing generated is lost.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from t2f.cli import write_json
from t2f.dogmotion import save_dog_bvh

PREVIEW_H = 360


class Sink:
    def dog_frames(self, motion, first: int) -> None:
        pass

    def camera_frame(self, t: float, image: np.ndarray, pipe) -> None:
        pass

    def close(self, pipe) -> None:
        pass


class BvhSink(Sink):
    """The whole dog motion as one BVH, written when the run ends (however it ends)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def close(self, pipe) -> None:
        m = pipe.stream.motion()
        if m.n_frames >= 2:
            save_dog_bvh(self.path, m)


class StatsSink(Sink):
    def __init__(self, path: str | Path, extra: dict):
        self.path, self.extra = Path(path), extra

    def close(self, pipe) -> None:
        from t2f.transfer.modes import mode_ranges
        d = {**pipe.stats.summary(), **self.extra, **pipe.reports, "modes": mode_ranges(pipe.stream.modes)}
        write_json(self.path, d)


class VideoSink(Sink):
    """Side-by-side preview: the camera with landmarks | the MuJoCo dog at the same moment.

    Rendering (software GL, ~30 ms a frame without multisampling) runs in its own thread, so it
    overlaps generation instead of adding to it.  From a file every frame is kept (the queue
    applies back-pressure); from a camera (``drop``) a frame the renderer has no room for is
    dropped and counted, so the preview never delays the dog."""

    QUEUE = 32

    def __init__(self, path: str | Path, fps: float, dog_width: int = 480, drop: bool = False):
        import queue
        import threading
        self.path, self.fps, self.dog_width, self.drop = Path(path), fps, dog_width, drop
        self.writer = None
        self.frames = self.dropped = 0
        self.q: queue.Queue = queue.Queue(maxsize=self.QUEUE)
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="preview-video", daemon=True)
        self._thread.start()
        self._ready.wait()
        if self._error is not None:          # GL unavailable: a set-up error, raised here
            raise self._error

    def camera_frame(self, t: float, image: np.ndarray, pipe) -> None:
        pos = pipe.dog_frame_at(t)
        if pos is None or not self._thread.is_alive():
            return
        item = (t, image, pos.copy(), pipe.stats.mode)
        if self.drop:
            import queue
            try:
                self.q.put_nowait(item)
            except queue.Full:
                self.dropped += 1
        else:
            import queue
            while self._thread.is_alive():       # the worker may have died on a GL error
                try:
                    self.q.put(item, timeout=0.5)
                    return
                except queue.Full:
                    continue

    def _work(self) -> None:
        from sim.render import DogRenderer
        try:       # the GL context belongs to the thread that creates it
            renderer = DogRenderer(width=self.dog_width, height=PREVIEW_H, msaa=0)
        except BaseException as e:
            self._error = e
            self._ready.set()
            return
        self._ready.set()
        try:
            while (item := self.q.get()) is not None:
                self._write(renderer, *item)
        except Exception as e:          # reported by close(); what was written is kept
            self._error = e
        finally:
            renderer.close()

    def _write(self, renderer, t: float, image: np.ndarray, pos: np.ndarray, mode: str) -> None:
        dog = cv2.cvtColor(renderer.render_positions(pos), cv2.COLOR_RGB2BGR)
        cam = cv2.resize(image, (int(round(image.shape[1] * PREVIEW_H / image.shape[0])), PREVIEW_H))
        frame = np.concatenate([cam, dog], axis=1)
        cv2.putText(frame, f"{t:5.2f} s  dog: {mode}", (cam.shape[1] + 8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    (255, 255, 255), 1, cv2.LINE_AA)
        if self.writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps,
                                          (frame.shape[1], frame.shape[0]))
        self.writer.write(frame)
        self.frames += 1

    def close(self, pipe) -> None:
        if self._thread.is_alive():
            self.q.put(None)             # everything queued is still written
            self._thread.join()
        if self.writer is not None:
            self.writer.release()
        pipe.reports["preview_frames"] = self.frames
        pipe.reports["preview_frames_dropped"] = self.dropped
        if self._error is not None:
            import sys
            print(f"t2f-live: the preview video stopped after {self.frames} frames "
                  f"({type(self._error).__name__}: {self._error}); {self.path} holds those", file=sys.stderr)


class RigSink(Sink):
    """Drive a servo rig with the newest dog pose (never blocks, never raises on the port)."""

    def __init__(self, rig: str, port: str | None, protocol: str | None):
        from drivers.output import RigOutput
        self.out = RigOutput(rig, port, protocol)

    def dog_frames(self, motion, first: int) -> None:
        self.out.push(motion)

    def close(self, pipe) -> None:
        self.out.close()
        pipe.reports["rig"] = self.out.stats().as_dict()


class ViewerSink(Sink):
    """mujoco.viewer.launch_passive, synced with every dog frame (needs a display)."""

    def __init__(self):
        import mujoco.viewer

        from sim.model import load_dog
        from sim.retarget import StreamingRetargeter
        self.dog = load_dog()
        self.data = mujoco.MjData(self.dog.model)
        self.retarget = StreamingRetargeter(self.dog)
        self.viewer = mujoco.viewer.launch_passive(self.dog.model, self.data)

    def dog_frames(self, motion, first: int) -> None:
        import mujoco
        for p in motion.positions:
            if not self.viewer.is_running():
                return
            self.data.qpos[:] = self.retarget.push(p)
            mujoco.mj_kinematics(self.dog.model, self.data)
            self.viewer.sync()

    def close(self, pipe) -> None:
        self.viewer.close()


def has_display() -> bool:
    import os
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
