"""MuJoCo dog: model, retargeting, preview (viewer / offscreen video) and plausibility checks;
the live app in its own wing, sim.live.

MuJoCo reads ``MUJOCO_GL`` once, when it is first imported, and a GLFW start without a display
kills the process; so before anything here imports ``mujoco`` we pick EGL when there is no
display (``DISPLAY`` / ``WAYLAND_DISPLAY`` unset) and the user chose no backend.
"""
import os as _os

from capture.cliutil import has_display

if not has_display():
    _os.environ.setdefault("MUJOCO_GL", "egl")
