"""Outputs of the live app, one small class each: BVH, preview video, rig, viewer, stats.

Each follows the contract of sim.live.contract: it is given values (the run's meta, dog
chunks, preview frames, the final result), never the pipeline, and ``close`` returns the
figures it adds to the stats.
"""
from __future__ import annotations

import queue
import sys
import threading
from pathlib import Path

import cv2
import numpy as np

from capture.cliutil import write_json
from sim.live.contract import DogChunk, LiveMeta, LiveResult, PreviewFrame, Sink
from t2f.dogmotion import save_dog_bvh
from t2f.transfer.modes import mode_ranges


class BvhSink(Sink):
    """The whole dog motion as one BVH, written when the run ends (however it ends)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def close(self, result: LiveResult) -> dict:
        if result.motion.n_frames >= 2:
            save_dog_bvh(self.path, result.motion)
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
    """Side-by-side preview: the camera with landmarks | the MuJoCo dog at the same instant.

    Rendering (software GL, ~30 ms a frame without multisampling) runs in its own thread, so it
    overlaps generation instead of adding to it.  From a file every frame is kept (the queue
    applies back-pressure); from a camera a frame the renderer has no room for is dropped and
    counted, so the preview never delays the dog."""

    QUEUE = 32
    #: preview height in pixels (the camera image is scaled to it: capture.run.human_samples)
    HEIGHT = 360

    def __init__(self, path: str | Path, dog_width: int = 480):
        self.path, self.dog_width = Path(path), dog_width
        self.fps, self.drop = 30.0, False
        self.writer = None
        self.frames = self.dropped = 0
        self.q: queue.Queue = queue.Queue(maxsize=self.QUEUE)
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="preview-video", daemon=True)

    def open(self, meta: LiveMeta) -> None:
        self.fps, self.drop = meta.fps, meta.is_camera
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
        try:       # the GL context belongs to the thread that creates it
            renderer = DogRenderer(width=self.dog_width, height=self.HEIGHT, msaa=0)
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

    def _write(self, renderer, f: PreviewFrame) -> None:
        dog = cv2.cvtColor(renderer.render_positions(f.dog_positions), cv2.COLOR_RGB2BGR)
        h, cam = self.HEIGHT, f.image
        if cam.shape[0] != h:          # human_samples draws it at this height already
            cam = cv2.resize(cam, (int(round(cam.shape[1] * h / cam.shape[0])), h))
        out = np.concatenate([cam, dog], axis=1)
        cv2.putText(out, f"{f.t_s:5.2f} s  dog: {f.mode}", (cam.shape[1] + 8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    (255, 255, 255), 1, cv2.LINE_AA)
        if self.writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps,
                                          (out.shape[1], out.shape[0]))
        self.writer.write(out)
        self.frames += 1

    def close(self, result: LiveResult) -> dict:
        if self._thread.is_alive():
            self.q.put(None)             # everything queued is still written
            self._thread.join()
        if self.writer is not None:
            self.writer.release()
        if self._error is not None:
            print(f"t2f-live: the preview video stopped after {self.frames} frames "
                  f"({type(self._error).__name__}: {self._error}); {self.path} holds those", file=sys.stderr)
        return {"preview_frames": self.frames, "preview_frames_dropped": self.dropped}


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
    """mujoco.viewer.launch_passive, synced with every dog frame (needs a display)."""

    def open(self, meta: LiveMeta) -> None:
        import mujoco
        import mujoco.viewer

        from sim.model import load_dog
        from sim.retarget import StreamingRetargeter
        self.dog_model = load_dog()
        self.data = mujoco.MjData(self.dog_model.model)
        self.retarget = StreamingRetargeter(self.dog_model)
        self.viewer = mujoco.viewer.launch_passive(self.dog_model.model, self.data)

    def dog(self, chunk: DogChunk) -> None:
        import mujoco
        for p in chunk.motion.positions:
            if not self.viewer.is_running():
                return
            self.data.qpos[:] = self.retarget.push(p)
            mujoco.mj_kinematics(self.dog_model.model, self.data)
            self.viewer.sync()

    def close(self, result: LiveResult) -> dict:
        self.viewer.close()
        return {}
