"""The live view in Rerun (``t2f-live --rerun``, ``--rerun-save S.rrd``): the camera image with
its 2D landmarks, the 3D person, the dog's skeleton, its mode and the timings, all on the
source's timeline (entity paths: t2f.rerun_log).

Why a thread and two queues: logging must never slow the dog.  Dog chunks and status rows are
small and always logged (they go first); camera images are the expensive part (JPEG encoding,
~2-5 ms each), so they wait in a bounded queue.  Paced (a camera, --realtime) a full queue
drops the oldest image (counted: ``rerun_camera_frames_dropped``); from a file as fast as it
goes the queue applies back-pressure, so a recording of a file run holds every frame.
"""
from __future__ import annotations

import sys
import threading
from collections import deque
from pathlib import Path

import cv2
import numpy as np

from sim.live.contract import DogChunk, LiveMeta, LiveResult, LiveStatus, PreviewFrame, Sink


class RerunSink(Sink):
    """``save``: write an .rrd; ``view``: spawn a viewer (or serve the stream without a
    display).  ``jpeg_quality`` of the logged camera images (1..100)."""

    QUEUE = 16

    def __init__(self, save: str | Path | None = None, view: bool = False, jpeg_quality: int = 75):
        if save is None and not view:
            raise ValueError("RerunSink needs save=PATH, view=True or both")
        if not 1 <= jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be in 1..100; got {jpeg_quality}")
        self.save, self.view, self.quality = save, view, int(jpeg_quality)
        self.rec = None
        self.drop = False
        self._small: deque = deque()                 # ("dog", DogChunk) / ("status", LiveStatus)
        self._images: deque = deque()                # PreviewFrame
        self._cond = threading.Condition()
        self._closing = False
        self._error: BaseException | None = None
        self.camera_frames = self.camera_dropped = self.dog_frames = self.status_rows = 0
        self._thread = threading.Thread(target=self._work, name="rerun", daemon=True)

    def open(self, meta: LiveMeta) -> None:
        from t2f.rerun_log import open_recording
        self.drop = meta.paced
        self.rec = open_recording("t2f-live", self.save, self.view, camera=True)
        self._thread.start()

    # ---- given by the pipeline (its threads): queue only ------------------------------------
    def dog(self, chunk: DogChunk) -> None:
        self._put_small(("dog", chunk))

    def status(self, status: LiveStatus) -> None:
        self._put_small(("status", status))

    def _put_small(self, item) -> None:
        with self._cond:
            self._small.append(item)
            self._cond.notify()

    def preview(self, frame: PreviewFrame) -> None:
        with self._cond:
            if self.drop:
                if len(self._images) >= self.QUEUE:
                    self._images.popleft()
                    self.camera_dropped += 1
            else:
                self._cond.wait_for(lambda: len(self._images) < self.QUEUE or not self._thread.is_alive(),
                                    timeout=5.0)
            self._images.append(frame)
            self._cond.notify()

    # ---- the logging thread ------------------------------------------------------------------
    def _work(self) -> None:
        from sim.live.sinks import background_thread
        background_thread()
        try:
            while True:
                with self._cond:
                    self._cond.wait_for(lambda: self._small or self._images or self._closing)
                    small = list(self._small)
                    self._small.clear()
                    image = self._images.popleft() if self._images and not small else None
                    if not small and image is None and self._closing:
                        return
                    self._cond.notify_all()           # room in the image queue
                for kind, item in small:
                    self._log_dog(item) if kind == "dog" else self._log_status(item)
                if image is not None:
                    self._log_image(image)
        except Exception as e:          # reported by close(); what was logged is kept
            self._error = e

    def _log_dog(self, chunk: DogChunk) -> None:
        from t2f.rerun_log import send_dog
        send_dog(self.rec, chunk.motion.positions, chunk.t0_s, chunk.modes)
        self.dog_frames += chunk.n_frames

    def _log_status(self, s: LiveStatus) -> None:
        import rerun as rr

        from t2f.rerun_log import TIMELINE, TIMING
        self.rec.set_time(TIMELINE, duration=s.t_s)
        self.rec.log(f"{TIMING}/pose_ms", rr.Scalars(s.pose_ms))
        if s.gen_ms is not None:
            self.rec.log(f"{TIMING}/gen_ms", rr.Scalars(s.gen_ms))
        if s.latency_s is not None:
            self.rec.log(f"{TIMING}/latency_s", rr.Scalars(s.latency_s))
        self.status_rows += 1

    def _log_image(self, f: PreviewFrame) -> None:
        import rerun as rr

        from t2f.rerun_log import CAMERA, LANDMARKS, TIMELINE, log_human_frame
        self.rec.set_time(TIMELINE, duration=f.t_s)
        ok, jpg = cv2.imencode(".jpg", f.image, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        if ok:
            self.rec.log(CAMERA, rr.EncodedImage(contents=jpg.tobytes(), media_type="image/jpeg"))
        if f.landmarks_px is not None and np.isfinite(f.landmarks_px).all():
            self.rec.log(LANDMARKS, rr.Points2D(f.landmarks_px, colors=[(255, 220, 0)], radii=2.0))
        else:
            self.rec.log(LANDMARKS, rr.Clear(recursive=False))
        log_human_frame(self.rec, f.human)
        self.camera_frames += 1

    def close(self, result: LiveResult) -> dict:
        from t2f.rerun_log import close_recording
        if self._thread.is_alive():
            with self._cond:
                self._closing = True
                self._cond.notify_all()
            self._thread.join()
        if self.rec is not None:
            close_recording(self.rec)
        if self._error is not None:
            print(f"t2f-live: the Rerun log stopped after {self.camera_frames} camera frames "
                  f"({type(self._error).__name__}: {self._error})", file=sys.stderr)
        return {"rerun_camera_frames": self.camera_frames, "rerun_camera_frames_dropped": self.camera_dropped,
                "rerun_dog_frames": self.dog_frames, "rerun_status_rows": self.status_rows}
