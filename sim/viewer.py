"""Interactive preview: ``mujoco.viewer.launch_passive`` playing a trajectory in real time.

Only with a display (``sim.has_display``): without one a GLFW start would kill the process,
so we refuse before trying and point at the offscreen video instead.
"""
from __future__ import annotations

import sim  # noqa: F401  (GL back end before mujoco)

import time

import mujoco
import numpy as np

from capture.cliutil import has_display
from sim.model import DogModel, load_dog
from sim.render import RenderUnavailableError
from t2f.convention import FPS


def play(qpos: np.ndarray, fps: float = FPS, dog: DogModel | None = None,
         loop: bool = True) -> None:
    """Play a (F, nq) trajectory until the viewer window is closed (looping by default)."""
    if not has_display():
        raise RenderUnavailableError("no display (DISPLAY / WAYLAND_DISPLAY unset): use --video")
    import mujoco.viewer
    dog = dog or load_dog()
    data = mujoco.MjData(dog.model)
    with mujoco.viewer.launch_passive(dog.model, data) as viewer:
        while viewer.is_running():
            t0 = time.perf_counter()
            for f in range(len(qpos)):
                if not viewer.is_running():
                    return
                data.qpos[:] = qpos[f]
                mujoco.mj_forward(dog.model, data)
                viewer.sync()
                delay = t0 + (f + 1) / fps - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            if not loop:
                return
