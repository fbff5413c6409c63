"""Preview: offscreen frames of the MuJoCo dog (follow camera), mp4 writing, the passive viewer.

``DogRenderer`` turns a retargeted qpos (or, with a streaming retargeter, one DogMotion frame)
into an RGB image (H, W, 3) uint8; ``write_video`` streams a whole trajectory to an mp4 through
OpenCV, frame by frame (``sim.viewer`` plays it interactively when there is a display).
"""
from __future__ import annotations

import sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import cv2
import mujoco
import numpy as np

from capture.cliutil import has_display
from sim.h264 import H264Writer
from sim.model import DogModel, load_dog
from t2f.convention import FPS

OFFSCREEN_HELP = ("offscreen rendering needs EGL (apt-get install -y libegl1 libegl-mesa0 "
                  "libgl1-mesa-dri) or OSMesa (apt-get install -y libosmesa6, then run with "
                  "MUJOCO_GL=osmesa)")


#: the floor plane's grid when rendered (a plane's third size is its rendering grid only:
#: collisions ignore it).  With the model's 0.1 m the floor alone took 17 of a dog frame's 28 ms
#: on software GL (480x360); at 1 m the frame takes 19-20 ms and no pixel differs by more than 1
#: of 255 (the checker lines are the texture's, and the light falls evenly on a flat floor)
FLOOR_RENDER_GRID_M = 1.0


def coarse_floor(dog: DogModel) -> None:
    """Give the floor plane the rendering grid FLOOR_RENDER_GRID_M.  Call it before a GL context
    is made for the model, which takes the plane's grid when it is made.  The model may be the
    process's shared one (sim.model.load_dog): its physics does not change."""
    f = dog.floor
    dog.model.geom_size[f, 2] = max(float(dog.model.geom_size[f, 2]), FLOOR_RENDER_GRID_M)


class RenderUnavailableError(RuntimeError):
    """No OpenGL context could be made for offscreen rendering."""


def _headless_backend() -> None:
    """Without a display, make mujoco's offscreen context EGL (or OSMesa) even when mujoco was
    imported before ``sim`` could choose: its GLFW default would abort the process."""
    if has_display():
        return
    from mujoco.rendering.classic import gl_context
    current = getattr(getattr(gl_context, "GLContext", None), "__module__", "")
    if current.startswith(("mujoco.egl", "mujoco.osmesa")):
        return
    try:
        from mujoco.egl import GLContext
    except Exception:                       # no libEGL: try OSMesa
        try:
            from mujoco.osmesa import GLContext
        except Exception as e:
            raise RenderUnavailableError(f"no display and no EGL/OSMesa: {OFFSCREEN_HELP}") from e
    gl_context.GLContext = GLContext


@dataclass
class FollowCamera:
    """A camera that trails the dog's torso: smoothed look-at point and, with
    ``follow_heading``, an azimuth relative to the dog's smoothed heading (degrees; MuJoCo's
    azimuth is the viewing direction: 0 looks along the dog's nose, 120 sees it front-right)."""
    distance_m: float = 2.0
    azimuth_deg: float = 120.0
    elevation_deg: float = -15.0
    height_m: float = 0.35           # look-at height above the floor for a standing dog ...
    standing_torso_m: float = 0.55   # ... whose torso is this high; a jumping / rearing dog
                                     # lifts the look-at point by as much as its torso rises
    smoothing: float = 0.2           # per frame: 1 = rigid follow, small = lazy
    follow_heading: bool = True
    heading_smoothing: float = 0.03

    def __post_init__(self):
        for name in ("smoothing", "heading_smoothing"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in (0, 1]; got {getattr(self, name)}")
        if self.distance_m <= 0:
            raise ValueError(f"distance_m must be > 0; got {self.distance_m}")


class DogRenderer:
    """Offscreen RGB frames of the dog.  Use as a context manager or call ``close()``.

    ``render(qpos)`` -> (H, W, 3) uint8; ``render_positions(pos)`` retargets one MANN frame
    (27, 3) metres with a ``StreamingRetargeter`` first.  ``markers`` (N, 3) metres draw small
    spheres (e.g. the retarget targets).  ``shadows_reflections`` off by default: on a software
    GL (llvmpipe) they cost ~4x the frame time.
    """

    def __init__(self, dog: DogModel | None = None, width: int = 640, height: int = 480,
                 camera: FollowCamera | None = None, shadows_reflections: bool = False,
                 msaa: int | None = None):
        self.dog = dog or load_dog()
        self.shadows_reflections = shadows_reflections
        self.width, self.height = int(width), int(height)
        self.camera_config = camera or FollowCamera()
        m = self.dog.model
        if msaa is not None:     # multisampling: 0 renders 1.8x faster on software GL (jaggier)
            m.vis.quality.offsamples = int(msaa)
        coarse_floor(self.dog)           # before the GL context (it takes the grid when made)
        m.vis.global_.offwidth = max(m.vis.global_.offwidth, self.width)
        m.vis.global_.offheight = max(m.vis.global_.offheight, self.height)
        _headless_backend()
        try:
            self._renderer = mujoco.Renderer(m, self.height, self.width)
        except Exception as e:  # GL back ends raise many kinds (ImportError, FatalError, ...)
            raise RenderUnavailableError(
                f"cannot start offscreen rendering (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}:"
                f" {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}); "
                f"{OFFSCREEN_HELP}") from e
        self._data = mujoco.MjData(m)
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._lookat: np.ndarray | None = None
        self._heading = 0.0                  # radians, smoothed
        self._retargeter = None

    # ---- camera -----------------------------------------------------------------------------
    def reset_camera(self) -> None:
        self._lookat = None

    def _follow(self) -> None:
        c = self.camera_config
        target = self._data.xpos[self.dog.torso].copy()
        target[2] = c.height_m + max(0.0, float(target[2]) - c.standing_torso_m)
        fwd = self._data.xmat[self.dog.torso].reshape(3, 3)[:, 0]
        heading = float(np.arctan2(fwd[1], fwd[0])) if c.follow_heading else 0.0
        if self._lookat is None:
            self._lookat, self._heading = target, heading
        else:
            self._lookat = self._lookat + c.smoothing * (target - self._lookat)
            turn = (heading - self._heading + np.pi) % (2 * np.pi) - np.pi
            self._heading += c.heading_smoothing * turn
        self._cam.lookat[:] = self._lookat
        self._cam.distance = c.distance_m
        self._cam.azimuth = np.degrees(self._heading) + c.azimuth_deg
        self._cam.elevation = c.elevation_deg

    # ---- frames -----------------------------------------------------------------------------
    def render(self, qpos: np.ndarray, markers: np.ndarray | None = None) -> np.ndarray:
        """(nq,) qpos -> (H, W, 3) uint8 RGB."""
        self._data.qpos[:] = qpos
        mujoco.mj_kinematics(self.dog.model, self._data)
        self._follow()
        r = self._renderer
        r.update_scene(self._data, camera=self._cam)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows_reflections
        r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.shadows_reflections
        if markers is not None:
            _add_spheres(r.scene, np.asarray(markers, dtype=np.float64))
        return r.render().copy()

    def render_positions(self, positions: np.ndarray) -> np.ndarray:
        """One MANN-skeleton frame (27, 3) metres, Z up -> (H, W, 3) RGB (streaming retarget)."""
        if self._retargeter is None:
            from sim.retarget import StreamingRetargeter
            self._retargeter = StreamingRetargeter(self.dog)
        return self.render(self._retargeter.push(positions))

    def close(self) -> None:
        r = getattr(self, "_renderer", None)
        if r is not None:
            r.close()
            self._renderer = None

    def __enter__(self) -> "DogRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _add_spheres(scene: mujoco.MjvScene, points: np.ndarray, radius: float = 0.012) -> None:
    rgba = np.array([1.0, 0.25, 0.1, 0.9], dtype=np.float32)
    eye = np.eye(3).ravel()
    for p in points[: max(0, scene.maxgeom - scene.ngeom)]:
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0, 0]), p, eye, rgba)
        scene.ngeom += 1


class Mp4Writer:
    """Frames to an H.264 mp4 (sim.h264: libx264 through PyAV, fragmented), one at a time, so
    browsers and editors play it and a run killed half way leaves a playable file; ``close()``
    (also on errors and Ctrl-C through the context manager) finishes it."""

    def __init__(self, path: str | os.PathLike, fps: float, width: int, height: int):
        self.path = Path(path)
        self.size = (int(width), int(height))
        try:
            self._w: H264Writer | None = H264Writer(self.path, fps)
        except ValueError as e:
            raise OSError(f"cannot write video {self.path}: {e}") from None
        self.frames = 0

    def write(self, rgb: np.ndarray) -> None:
        self._w.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        self.frames += 1

    def close(self) -> None:
        if self._w is not None:
            self._w.close()
            self._w = None

    def __enter__(self) -> "Mp4Writer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_video(path: str | os.PathLike, qpos: np.ndarray, fps: float = FPS,
                dog: DogModel | None = None, width: int = 640, height: int = 480,
                markers: np.ndarray | None = None,
                progress: Callable[[Iterable], Iterable] = iter,
                shadows_reflections: bool = False) -> int:
    """Render a (F, nq) trajectory to ``path``; returns the number of frames written.
    ``markers`` (F, N, 3) optional; ``progress`` wraps the frame range (e.g. tqdm)."""
    with DogRenderer(dog, width, height, shadows_reflections=shadows_reflections) as r, \
            Mp4Writer(path, fps, width, height) as w:
        for f in progress(range(len(qpos))):
            w.write(r.render(qpos[f], None if markers is None else markers[f]))
        return w.frames


def frame_grid(frames: list[np.ndarray], cols: int = 4, scale: float = 0.5) -> np.ndarray:
    """Tile RGB frames into one image (rows x cols), each shrunk by ``scale``."""
    small = [cv2.resize(f, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) for f in frames]
    h, w = small[0].shape[:2]
    rows = -(-len(small) // cols)
    grid = np.full((rows * h, cols * w, 3), 255, np.uint8)
    for i, f in enumerate(small):
        grid[(i // cols) * h:(i // cols + 1) * h, (i % cols) * w:(i % cols + 1) * w] = f
    return grid
