"""The MuJoCo dog in Rerun, beside the skeleton ``t2f.rerun_log`` draws: the model's skin (the
surface MuJoCo renders) as a mesh whose triangles are logged once and whose vertices follow
the retargeted trajectory.

Why the skin and why decimated: what the viewer and the preview show is the dm_control dog's
skin (24,000 vertices), not its geoms.  MuJoCo deforms it on the CPU (``mjv_updateScene``,
~3 ms, no GL needed); logged every frame it would be ~17 MB per second of motion, so it goes
at ``MESH_FPS`` (a ~3 MB/s recording) while the skeleton keeps every 60 fps frame.  The live
app does not retarget every frame, so it logs the skeleton only.
"""
from __future__ import annotations

import mujoco
import numpy as np
import rerun as rr

from sim.model import DogModel
from t2f.convention import FPS
from t2f.rerun_log import DOG_PATH, TIMELINE, send_dog

SKIN_PATH = f"{DOG_PATH}/skin"
MESH_FPS = 10.0


class SkinPoser:
    """Deformed skin vertices (V, 3) metres for a qpos, through MuJoCo's own skinning."""

    def __init__(self, dog: DogModel):
        m = dog.model
        if m.nskin < 1:
            raise ValueError("the dog model has no skin to log")
        self.model, self.data = m, mujoco.MjData(m)
        self.scene = mujoco.MjvScene(m, maxgeom=4 * m.ngeom + 100)
        self.opt, self.cam, self.pert = mujoco.MjvOption(), mujoco.MjvCamera(), mujoco.MjvPerturb()
        self.faces = m.skin_face[m.skin_faceadr[0]:m.skin_faceadr[0] + m.skin_facenum[0]].copy()
        self.n_vert = int(m.skin_vertnum[0])
        self.rgba = m.skin_rgba[0].copy()

    def pose(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(V, 3) vertices and (V, 3) normals of skin 0."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mjv_updateScene(self.model, self.data, self.opt, self.pert, self.cam,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        v = np.asarray(self.scene.skinvert)[:3 * self.n_vert].reshape(-1, 3)
        n = np.asarray(self.scene.skinnormal)[:3 * self.n_vert].reshape(-1, 3)
        return v.copy(), n.copy()


def send_skin(rec: rr.RecordingStream, dog: DogModel, qpos: np.ndarray, t0_s: float = 0.0, fps: float = FPS,
              mesh_fps: float = MESH_FPS) -> int:
    """(F, nq) qpos at ``fps`` from t0_s: the skin at ``mesh_fps`` (every k-th frame); returns
    how many skin frames were logged."""
    poser = SkinPoser(dog)
    rec.log(SKIN_PATH, rr.Mesh3D.from_fields(triangle_indices=poser.faces,
                                             albedo_factor=(np.clip(poser.rgba, 0, 1) * 255).astype(np.uint8)),
            static=True)
    step = max(1, int(round(fps / mesh_fps)))
    frames = range(0, len(qpos), step)
    for f in frames:
        v, n = poser.pose(qpos[f])
        rec.set_time(TIMELINE, duration=t0_s + f / fps)
        rec.log(SKIN_PATH, rr.Mesh3D.from_fields(vertex_positions=v.astype(np.float32),
                                                 vertex_normals=n.astype(np.float32)))
    return len(frames)


def log_clip(rec: rr.RecordingStream, dog: DogModel, qpos: np.ndarray, positions: np.ndarray,
             t0_s: float = 0.0, fps: float = FPS, modes=None, mesh_fps: float = MESH_FPS) -> int:
    """A retargeted clip: the MANN skeleton (F, 27, 3) and its modes if known at every frame,
    the MuJoCo skin at ``mesh_fps``; returns the skin frames logged."""
    send_dog(rec, positions, t0_s, modes, fps)
    return send_skin(rec, dog, qpos, t0_s, fps, mesh_fps)
