"""Interactive preview: ``mujoco.viewer.launch_passive`` playing a trajectory in real time.

The window frames the dog: a camera that tracks its torso (MuJoCo's tracking camera, from the
front-right and a little above, like the offscreen preview's ``FollowCamera``) and the side
panels hidden (Tab / Shift-Tab bring them back), so the dog is not half covered.
``overlay`` puts lines of text in the top-left corner (t2f-live: the mode and the timings).

Only with a display (``sim.has_display``): without one a GLFW start would kill the process,
so we refuse before trying and point at the offscreen video instead.
"""
from __future__ import annotations

import sim  # noqa: F401  (GL back end before mujoco)

import threading
import time

import mujoco
import numpy as np

from capture.cliutil import has_display
from sim.model import DogModel, load_dog
from sim.render import FollowCamera, RenderUnavailableError, coarse_floor
from t2f.convention import FPS

NO_DISPLAY = "no display (DISPLAY / WAYLAND_DISPLAY unset): use --video OUT.mp4 (or --rerun) instead"


class Window:
    """A passive viewer and the thread that draws it.  ``close()`` waits for that thread: the
    window is torn down there, and a process that exits meanwhile crashes in GLFW."""

    def __init__(self, handle, threads: list[threading.Thread]):
        self.handle, self._threads = handle, threads

    def close(self, timeout_s: float = 5.0) -> None:
        self.handle.close()
        for t in self._threads:
            t.join(timeout_s)

    def __enter__(self):
        return self.handle

    def __exit__(self, *exc) -> None:
        self.close()


def open_viewer(dog: DogModel, data: mujoco.MjData, show_ui: bool = False,
                camera: FollowCamera | None = None) -> Window:
    """A passive viewer on ``data`` with a camera tracking the dog's torso; panels hidden unless
    ``show_ui``.  Raises RenderUnavailableError without a display."""
    if not has_display():
        raise RenderUnavailableError(NO_DISPLAY)
    import mujoco.viewer
    coarse_floor(dog)                   # the viewer renders in software GL as often as not
    before = set(threading.enumerate())
    handle = mujoco.viewer.launch_passive(dog.model, data, show_left_ui=show_ui, show_right_ui=show_ui)
    window = Window(handle, [t for t in threading.enumerate() if t not in before])
    track(handle, dog, camera)
    return window


def track(viewer, dog: DogModel, camera: FollowCamera | None = None) -> None:
    """Point the viewer's camera at the dog's torso and keep it there (mjCAMERA_TRACKING
    follows the body's position; the user may still orbit and zoom)."""
    c = camera or FollowCamera()
    with viewer.lock():
        viewer.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        viewer.cam.trackbodyid = int(dog.torso)
        viewer.cam.distance = c.distance_m
        viewer.cam.azimuth = c.azimuth_deg
        viewer.cam.elevation = c.elevation_deg


def overlay(viewer, lines: list[tuple[str, str]]) -> None:
    """(label, value) lines in the top-left corner, replacing the previous ones."""
    viewer.set_texts([(mujoco.mjtFontScale.mjFONTSCALE_150, mujoco.mjtGridPos.mjGRID_TOPLEFT,
                       "\n".join(k for k, _ in lines), "\n".join(v for _, v in lines))])


def play(qpos: np.ndarray, fps: float = FPS, dog: DogModel | None = None,
         loop: bool = True, show_ui: bool = False) -> None:
    """Play a (F, nq) trajectory until the viewer window is closed (looping by default)."""
    if not has_display():
        raise RenderUnavailableError(NO_DISPLAY)
    dog = dog or load_dog()
    data = mujoco.MjData(dog.model)
    with open_viewer(dog, data, show_ui) as viewer:
        while viewer.is_running():
            t0 = time.perf_counter()
            for f in range(len(qpos)):
                if not viewer.is_running():
                    return
                with viewer.lock():
                    data.qpos[:] = qpos[f]
                    mujoco.mj_forward(dog.model, data)
                overlay(viewer, [("time", f"{f / fps:6.2f} s")])
                viewer.sync()
                delay = t0 + (f + 1) / fps - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            if not loop:
                return
