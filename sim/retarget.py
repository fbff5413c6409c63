"""Retarget MANN-skeleton motion onto the MuJoCo dog with mink (differential IK).

Per frame: the MANN world positions (27, 3) metres are scaled by one global factor (the
MuJoCo / MANN limb-length ratio, ``DogModel.scale``), the four paws (and the joint above each)
are raised by a per-paw ground calibration (the offset that puts the MuJoCo paw on the floor
when the MANN paw stands; measured on MANN clips by ``sim.reference``), and one mink position
task per keypoint pulls the keypoint's site there, with a posture task as regularisation, the
joint limits and the floor (``sim.floor.FloorLimit``) as constraints.  Each frame warm-starts
from the previous one, so 1-2 QP steps suffice; a frame whose paws stay far off (a teleport,
the first frame) gets more.  A last pass lifts the root out of any floor penetration left.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

import mink
import mujoco
import numpy as np
from mink.lie import SE3

from sim.floor import FloorLimit, floor_penetration
from sim.model import DogModel, load_dog
from t2f.convention import FPS
from t2f.dogmotion import DogMotion
from t2f.skeleton import DOG

# the joint above each paw (same order as DOG.paws): moved with the paw by the calibration
_PAW_PARENTS = tuple(int(DOG.parents[j]) for j in DOG.paws)


@dataclass
class RetargetConfig:
    """``scale`` None = the model's limb-length ratio; ``paw_offset_m`` (4,) metres added to the
    paw targets' height and ``mann_paw_stance_m`` (4,) MANN paw heights in stance (None = the
    stored calibration, ``sim/mann_reference.json``);
    ``iterations`` QP steps per frame, up to ``max_iterations`` while the worst paw is more
    than ``paw_tolerance_m`` off; ``floor_constraint`` keeps every collision geom out of the
    floor inside the IK; ``fix_penetration`` lifts the root out of what is left."""
    scale: float | None = None
    ground_calibration: bool = True
    paw_offset_m: tuple[float, float, float, float] | None = None
    mann_paw_stance_m: tuple[float, float, float, float] | None = None
    posture_cost: float = 0.05
    iterations: int = 1
    max_iterations: int = 6
    first_frame_iterations: int = 80
    paw_tolerance_m: float = 0.01
    damping: float = 3e-2
    floor_constraint: bool = True
    penetration_tolerance_m: float = 0.003
    fix_penetration: bool = True
    solver: str = "daqp"

    def __post_init__(self):
        if self.scale is not None and not 0.2 < self.scale < 5.0:
            raise ValueError(f"scale must be in (0.2, 5); got {self.scale}")
        if self.iterations < 1 or self.max_iterations < self.iterations:
            raise ValueError("need 1 <= iterations <= max_iterations; got "
                             f"{self.iterations}, {self.max_iterations}")
        if self.posture_cost < 0 or self.damping < 0:
            raise ValueError("posture_cost and damping must be >= 0")
        for name in ("paw_offset_m", "mann_paw_stance_m"):
            v = getattr(self, name)
            if v is not None and len(v) != 4:
                raise ValueError(f"{name} needs 4 heights (one per paw); got {v}")


def naive_config() -> RetargetConfig:
    """The baseline we compare against: MANN metres as they are (scale 1), no ground
    calibration, no posture regularisation, no floor in the IK and no floor clean-up (same
    keypoint tasks, joint limits and solver)."""
    return RetargetConfig(scale=1.0, ground_calibration=False, posture_cost=0.0,
                          floor_constraint=False, fix_penetration=False)


class TargetMaker:
    """MANN world positions (..., 27, 3) -> keypoint targets (..., K, 3) on the MuJoCo dog."""

    def __init__(self, dog: DogModel, config: RetargetConfig):
        self.dog = dog
        self.scale = dog.scale if config.scale is None else float(config.scale)
        def stored(key: str) -> np.ndarray:
            from sim.reference import load_reference
            return np.asarray(load_reference()[key], dtype=np.float64)

        self.paw_offset = np.zeros(4)                      # (4,) metres added to paw targets z
        if config.ground_calibration:
            off = config.paw_offset_m
            self.paw_offset = stored("paw_offset_m") if off is None else np.asarray(off, float)
        stance = config.mann_paw_stance_m
        stance = stored("mann_paw_stance_m") if stance is None else np.asarray(stance, float)
        #: (4,) paw target height of a MANN paw standing on the floor (scaled, calibrated):
        #: targets below it ask the paw into the floor
        self.paw_floor_m = self.scale * stance + self.paw_offset
        self._lift = np.zeros(DOG.n_joints)
        for p, (j, parent) in enumerate(zip(DOG.paws, _PAW_PARENTS)):
            self._lift[j] = self._lift[parent] = self.paw_offset[p]

    def __call__(self, positions: np.ndarray) -> np.ndarray:
        t = positions * self.scale
        t[..., 2] += self._lift
        return t[..., self.dog.keypoint_mann, :]


def _heading_quat(targets: np.ndarray, dog: DogModel) -> np.ndarray:
    """(4,) wxyz yaw quaternion facing from the hip keypoints to the shoulder keypoints."""
    n = dog.keypoint_names
    back = 0.5 * (targets[n.index("LeftUpLeg")] + targets[n.index("RightUpLeg")])
    front = 0.5 * (targets[n.index("LeftArm")] + targets[n.index("RightArm")])
    yaw = np.arctan2(*(front - back)[[1, 0]])
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


class StreamingRetargeter:
    """Push one MANN frame of world positions (27, 3) metres, get a qpos (nq,).

    Keeps the previous solution as the warm start.  ``last_error`` (K,) metres per keypoint and
    ``last_penetration`` (m, left after the IK, before the root lift) describe the last frame."""

    def __init__(self, dog: DogModel | None = None, config: RetargetConfig | None = None):
        self.dog = dog or load_dog()
        self.config = config or RetargetConfig()
        m = self.dog.model
        self.targets = TargetMaker(self.dog, self.config)
        self._cfg = mink.Configuration(m)
        self._tasks = [mink.FrameTask(f"kp_{n}", "site", position_cost=w, orientation_cost=0.0)
                       for n, w in zip(self.dog.keypoint_names, self.dog.keypoint_weights)]
        self._posture = mink.PostureTask(m, cost=max(self.config.posture_cost, 0.0))
        self._posture.set_target(m.qpos0)
        self._all = self._tasks + ([self._posture] if self.config.posture_cost > 0 else [])
        self._limits = [mink.ConfigurationLimit(m)]
        self._relaxed = [self._limits[0]]
        if self.config.floor_constraint:
            self._limits.append(FloorLimit(self.dog))
            self._relaxed.append(FloorLimit(self.dog, relaxed=True))
        self._out = mujoco.MjData(m)
        self.last_error = np.zeros(len(self._tasks))
        self.last_penetration = 0.0
        self.last_lift = 0.0
        self.fallbacks = 0             # QP steps solved with the relaxed floor (infeasible else)
        self.reset()

    def reset(self) -> None:
        self._started = False

    def _start(self, tgt: np.ndarray) -> None:
        """First frame: face the hip->shoulder heading, put the Hips keypoint on its target,
        solve without the floor (the floor constraint cannot undo a start inside it), lift the
        pose out of the floor and let it settle with the floor constraint."""
        m, c = self.dog.model, self.config
        q = m.qpos0.copy()
        q[3:7] = _heading_quat(tgt, self.dog)
        self._cfg.update(q)
        hips = self.dog.keypoint_names.index("Hips")
        q[:3] += tgt[hips] - self._cfg.data.site_xpos[self.dog.keypoint_sites[hips]]
        self._cfg.update(q)
        for _ in range(c.first_frame_iterations):
            self._step(self._limits[:1])
        if len(self._limits) > 1:
            q = self._cfg.q.copy()
            q[2] += floor_penetration(self.dog, self._out, q)
            self._cfg.update(q)
            for _ in range(c.first_frame_iterations // 2):
                self._step()

    def _solve(self, limits: list | None = None) -> np.ndarray:
        """One QP: the tangent step (nv,) for the current targets."""
        c = self.config
        limits = self._limits if limits is None else limits
        try:
            return mink.solve_ik(self._cfg, self._all, 1.0, c.solver, damping=c.damping,
                                 limits=limits)
        except mink.NoSolutionFound:       # floor and joint limits at odds: only hold the floor
            self.fallbacks += 1
            return mink.solve_ik(self._cfg, self._all, 1.0, c.solver, damping=c.damping,
                                 limits=self._relaxed[:len(limits)])

    def _step(self, limits: list | None = None) -> None:
        self._cfg.integrate_inplace(self._solve(limits), 1.0)

    def _unpenetrate(self, pen: float) -> float:
        """Re-solve while a collision geom is in the floor, halving steps that make it worse
        (a full step can rotate a paw through the floor the linearised limit held)."""
        c = self.config
        for _ in range(4):
            if pen <= c.penetration_tolerance_m:
                break
            v = self._solve()
            for alpha in (1.0, 0.5, 0.25):
                q = self._cfg.integrate(v, alpha)
                p = floor_penetration(self.dog, self._out, q)
                if p < pen:
                    self._cfg.update(q)
                    pen = p
                    break
            else:
                break
        return pen

    def _paw_error(self, tgt: np.ndarray) -> float:
        d = self._cfg.data
        pk = self.dog.paw_keypoints
        off = d.site_xpos[self.dog.keypoint_sites[pk]] - tgt[pk]
        return float(np.linalg.norm(off, axis=1).max())

    def push_targets(self, tgt: np.ndarray) -> np.ndarray:
        """Keypoint targets (K, 3) metres -> qpos (nq,)."""
        c = self.config
        for task, p in zip(self._tasks, tgt):
            task.set_target(SE3.from_translation(p))
        if not self._started:
            self._start(tgt)
            self._started = True
        else:
            prev = np.inf
            for it in range(c.max_iterations):
                self._step()
                if it + 1 < c.iterations:
                    continue
                err = self._paw_error(tgt)
                # enough: close, or no longer improving (an unreachable target)
                if err <= c.paw_tolerance_m or err > 0.8 * prev:
                    break
                prev = err
        pen = floor_penetration(self.dog, self._out, self._cfg.q)
        self.last_penetration = self._unpenetrate(pen) if c.floor_constraint else pen
        q = self._cfg.q.copy()
        self.last_lift = self.last_penetration if c.fix_penetration else 0.0
        q[2] += self.last_lift
        self._out.qpos[:] = q
        mujoco.mj_kinematics(self.dog.model, self._out)
        self.last_error = np.linalg.norm(self._out.site_xpos[self.dog.keypoint_sites] - tgt, axis=1)
        return q

    def push(self, positions: np.ndarray) -> np.ndarray:
        """One MANN frame (27, 3) metres, Z up -> qpos (nq,)."""
        return self.push_targets(self.targets(np.asarray(positions, dtype=np.float64)))


@dataclass
class Retargeted:
    """A retargeted clip: qpos (F, nq); targets (F, K, 3) m; errors (F, K) m (keypoint to
    target, final pose); penetration_m (F,) before the floor pass; lift_m (F,) applied."""
    qpos: np.ndarray
    targets: np.ndarray
    errors: np.ndarray
    penetration_m: np.ndarray
    lift_m: np.ndarray
    fps: float                     # retarget speed, frames per second (wall clock)
    scale: float
    paw_keypoints: np.ndarray      # (4,) indices into the keypoints, DOG.paws order
    paw_floor_m: np.ndarray        # (4,) paw target height meaning "on the floor"
    config: RetargetConfig = field(default_factory=RetargetConfig)
    frame_rate: float = FPS       # of the motion

    @property
    def paw_error_m(self) -> np.ndarray:
        """(F, 4) paw keypoint errors, metres."""
        return self.errors[:, self.paw_keypoints]


def retarget(motion: DogMotion, dog: DogModel | None = None, config: RetargetConfig | None = None,
             progress: Callable[[Iterable], Iterable] = iter) -> Retargeted:
    """Retarget a whole clip; ``progress`` wraps the frame range (e.g. tqdm)."""
    dog = dog or load_dog()
    rt = StreamingRetargeter(dog, config)
    targets = rt.targets(motion.positions)              # (F, K, 3)
    f_n = motion.n_frames
    qpos = np.zeros((f_n, dog.model.nq))
    err = np.zeros((f_n, len(dog.keypoint_names)))
    pen, lift = np.zeros(f_n), np.zeros(f_n)
    t0 = time.perf_counter()
    for f in progress(range(f_n)):
        qpos[f] = rt.push_targets(targets[f])
        err[f], pen[f], lift[f] = rt.last_error, rt.last_penetration, rt.last_lift
    fps = f_n / max(time.perf_counter() - t0, 1e-9)
    return Retargeted(qpos, targets, err, pen, lift, fps, rt.targets.scale, dog.paw_keypoints,
                      rt.targets.paw_floor_m, rt.config, motion.fps)
