"""Generator API: context + conditions (+ optional inpainting) -> a 32-frame window of dog motion.

Loads both stages from checkpoints, builds their conditions in the window frame, samples
stage 1 then stage 2 with DDIM, and returns world-coordinate positions, rotations and
contacts.  All inputs and outputs are in the kit convention (metres, Z up, 60 fps).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from t2f.convention import FPS
from t2f.diffusion import DiffusionSchedule
from t2f.dogmotion import DogMotion
from t2f.features import (CONTACT_SLICE, CONTEXT, FULL_CH, N_JOINTS, STAGE1_CH, STAGE1_PAW_Z, STAGE1_ROOT_Z, WINDOW,
                          Normalizer,
                          from_window, pack, to_window, unpack, window_frame)
from t2f.kinematics import fk_torch, global_to_local_rot
from t2f.physics import (PhysicsConfig, PhysicsGuide, RootReachGuide, Target, flight_allowed, float_fraction,
                         key_points)
from t2f.rotations import yaw_matrix
from t2f.runtime import make_runner, one_thread, resolve_runtime
from t2f.skeleton import DOG
from t2f.stages import FullBodyStage, TrajectoryStage
from t2f.unet import TemporalUNet, UNetConfig

CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"


@dataclass
class WindowRequest:
    """What a window is asked to do; every field is optional except the context.

    context_pos (2, J, 3) / context_rot (2, J, 3, 3): the last 2 frames of the motion so far
    (world).  target_xy (2,) world root position and target_heading (rad) at the window's last
    frame.  head_rot (32, 3, 3) world head orientations per frame.  inpaint: targets, each
    with ``.stage`` ("trajectory" or "fullbody"), an optional ``.tau`` (the fraction of the
    steps it is imposed for; default the generator's) and ``target(x0_hat) -> (values, mask)``:
    given the current x0 estimate of that stage, denormalised, in the window frame (None
    before the first step), the values to impose and a 0/1 mask, both (1, 32, stage channels)
    in the same frame and units (see t2f.transfer.targets)."""
    context_pos: np.ndarray
    context_rot: np.ndarray
    context_contacts: np.ndarray | None = None
    target_xy: np.ndarray | None = None
    target_heading: float | None = None
    head_rot: np.ndarray | None = None
    inpaint: list = field(default_factory=list)   # targets: .stage, optional .tau, __call__
    #: stage 1 is sampled again (fresh noise, at most RETRIES times) while its root height
    #: falls below this on a generated frame; the highest of the tries is kept
    min_root_z: float | None = None
    #: the new frames (after the context) that ``min_root_z`` looks at; None: all of them.  A
    #: replanned window commits only its first frames, and a dip in the others is never shown
    #: (the next window plans them again), so it is no reason to sample again
    min_root_frames: int | None = None


#: extra stage-1 samples a window may take to satisfy ``WindowRequest.min_root_z``
RETRIES = 3


def _load_model(path: Path) -> tuple[TemporalUNet, Normalizer, dict]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no checkpoint (train one with t2f-train)")
    ck = torch.load(path, map_location="cpu", weights_only=False)
    cfg = UNetConfig(**ck["unet"])
    model = TemporalUNet(cfg)
    model.load_state_dict(ck["ema"])
    model.eval().requires_grad_(False)
    return model, Normalizer.from_state(ck["normalizer"]), ck


class Generator:
    def __init__(self, trajectory_ckpt: str | Path | None = None, fullbody_ckpt: str | Path | None = None,
                 steps: int = 25, tau: float = 0.8, physics: PhysicsConfig | bool | None = True,
                 device: str | torch.device = "cpu", runtime: str = "torch"):
        """``physics``: guidance of stage 2 by t2f.physics (True: the default PhysicsConfig);
        False or None: the paper's plain sampler.  ``device``: where the two networks run
        (default the CPU); sampling, guidance and every input / output stay on the CPU.
        ``runtime``: "torch" (the reference, default), "onnx" (ONNX Runtime, ~1.5x faster on a
        CPU) or "auto" (the fastest available, see t2f.runtime); ``self.runtime_note`` says
        when auto fell back to torch."""
        t1 = Path(trajectory_ckpt) if trajectory_ckpt else CHECKPOINT_DIR / "trajectory.pt"
        t2 = Path(fullbody_ckpt) if fullbody_ckpt else CHECKPOINT_DIR / "fullbody.pt"
        self.trajectory_net, n1, self.trajectory_ckpt = _load_model(t1)
        self.fullbody_net, n2, self.fullbody_ckpt = _load_model(t2)
        self.device = torch.device(device)
        self.trajectory_net.to(self.device)
        self.fullbody_net.to(self.device)
        self.runtime, self.runtime_note = resolve_runtime(runtime, self.device)
        self._runners = {id(n): make_runner(self.runtime, n, self.device)
                         for n in (self.trajectory_net, self.fullbody_net)}
        self.norm = n2
        self.trajectory_stage, self.fullbody_stage = TrajectoryStage(n1), FullBodyStage(n2)
        self.sched = DiffusionSchedule(1000)
        self.steps, self.tau = steps, tau
        self.offsets = torch.tensor(DOG.offsets, dtype=torch.float32)
        self.retries = 0        # stage-1 resamples taken for WindowRequest.min_root_z so far
        if physics is True:
            physics = PhysicsConfig()
        if physics is not None and physics is not False and not isinstance(physics, PhysicsConfig):
            raise TypeError(f"physics must be a PhysicsConfig, True, False or None; got {physics!r}")
        self.physics: PhysicsConfig | None = physics or None
        self.physics_resamples = 0   # stage-2 resamples taken for PhysicsConfig.resample_float_frac

    @classmethod
    def from_dir(cls, folder: str | Path | None = None, steps: int = 25, tau: float = 0.8,
                 physics: PhysicsConfig | bool | None = True, device: str | torch.device = "cpu",
                 runtime: str = "torch") -> "Generator":
        """Both stages from ``folder``/trajectory.pt and fullbody.pt (default: the shipped ones)."""
        d = Path(folder) if folder else CHECKPOINT_DIR
        return cls(d / "trajectory.pt", d / "fullbody.pt", steps=steps, tau=tau, physics=physics, device=device,
                   runtime=runtime)

    def denoiser(self, net: TemporalUNet, cond: torch.Tensor, mask: torch.Tensor) -> Callable:
        """The denoiser ``(x_t, t) -> x0`` of ``net`` with the conditions ``cond`` / ``mask``
        (B, T, cond_ch) on the generator's runtime and device, taking and giving CPU tensors."""
        r = self._runners[id(net)]
        return r.denoiser(r.prepare(cond, mask))

    def warm_up(self, context: DogMotion) -> float:
        """Generate one throwaway window from ``context`` (its last 2 frames), so that the
        first real window runs at full speed; returns its wall seconds.  The first window of a
        process pays one-off costs (ONNX Runtime and torch allocate and pick their kernels on
        their first runs): 208 ms against 71-81 ms for the next ones (a standing start, one
        thread).  A live run pays them before its source starts instead of in its first
        latency.  Nothing is kept: windows are seeded one by one, and the counters are restored."""
        import time
        counters = self.retries, self.physics_resamples
        t0 = time.perf_counter()
        c = context.slice(context.n_frames - CONTEXT, context.n_frames)
        self.window(WindowRequest(c.positions, c.rotations, c.contacts,
                                  target_xy=c.positions[-1, DOG.root, :2] + np.array([0.3, 0.0])), seed=0)
        self.retries, self.physics_resamples = counters
        return time.perf_counter() - t0

    # ------------------------------------------------------------------------------------
    @torch.inference_mode()
    def window(self, req: WindowRequest, seed: int = 0) -> DogMotion:
        """Generate one 32-frame window (frames 0-1 reproduce the context), on one torch thread
        whatever the caller's count (the same output for any count: t2f.runtime)."""
        with one_thread():
            return self._window(req, seed)

    def _window(self, req: WindowRequest, seed: int) -> DogMotion:
        gen = torch.Generator().manual_seed(seed)
        cpos = torch.as_tensor(req.context_pos, dtype=torch.float32)[None]    # (1, 2, J, 3)
        crot = torch.as_tensor(req.context_rot, dtype=torch.float32)[None]    # (1, 2, J, 3, 3)
        origin, yaw = window_frame(cpos[:, 0, 0], crot[:, 0, 0])
        wpos, wrot = to_window(cpos, crot, origin, yaw)
        ccon = torch.zeros(1, CONTEXT, 4) if req.context_contacts is None else \
            torch.as_tensor(req.context_contacts, dtype=torch.float32)[None]
        ctx = self.norm.norm(pack(wpos, wrot, ccon))                          # (1, 2, 247)

        traj, full = self.trajectory_stage, self.fullbody_stage
        # ---- stage 1 conditions
        g1 = traj.groups.slices
        cond1 = torch.zeros(1, WINDOW, traj.cond_ch)
        mask1 = torch.zeros_like(cond1)
        cond1[:, :CONTEXT, g1["context"]] = traj.sample_from_full(ctx)
        mask1[:, :CONTEXT, g1["context"]] = 1
        rt = yaw_matrix(-yaw)[0]
        if req.target_xy is not None:
            d = torch.tensor([float(req.target_xy[0]), float(req.target_xy[1]), 0.0]) - origin[0]
            local = (rt @ d)[:2]
            cond1[:, -1, g1["target_xy"]] = (local - traj.norm.mean[:2]) / traj.norm.std[:2]
            mask1[:, -1, g1["target_xy"]] = 1
        if req.target_heading is not None:
            h = float(req.target_heading) - float(yaw[0])
            cond1[:, -1, g1["target_heading"]] = torch.tensor([np.cos(h), np.sin(h)], dtype=torch.float32)
            mask1[:, -1, g1["target_heading"]] = 1
        inp1 = self._inpainter("trajectory", req.inpaint, traj.norm, STAGE1_CH)
        denoise1 = self.denoiser(self.trajectory_net, cond1, mask1)
        allow = None if self.physics is None else self._root_allowance(inp1, traj.norm)
        guide1 = None if allow is None else RootReachGuide(self.physics, traj.norm, allow)
        best, best_z = None, -np.inf
        floor_end = WINDOW if req.min_root_frames is None else CONTEXT + max(1, int(req.min_root_frames))
        for k in range(1 + (RETRIES if req.min_root_z is not None else 0)):
            self.retries += k > 0        # counted when taken (the last try may fail too)
            y = self.sched.sample(denoise1, (1, WINDOW, STAGE1_CH),
                                  self.steps, gen, inp1, 1.0, guide=guide1)
            z = float(traj.norm.denorm(y)[0, CONTEXT:floor_end, STAGE1_ROOT_Z].min())
            if z > best_z:
                best, best_z = y, z
            if req.min_root_z is None or z >= req.min_root_z:
                break
        y = best
        hard = [] if self.physics is None else [(t, *t(None)) for t in req.inpaint
                                                if t.stage == "trajectory" and getattr(t, "guide", False)]
        for _, v, m in hard:     # the network is only told them through x_t, and its x0 drifts
            y = torch.where(m > 0, traj.norm.norm(v), y)       # back (a lone 0.19 m paw came out flat)

        # ---- stage 2 conditions
        g2 = full.groups.slices
        cond2 = torch.zeros(1, WINDOW, full.cond_ch)
        mask2 = torch.zeros_like(cond2)
        cond2[..., g2["trajectory"]] = y            # same per-channel statistics in both stages
        mask2[..., g2["trajectory"]] = 1
        if req.head_rot is not None:
            hr = rt @ torch.as_tensor(req.head_rot, dtype=torch.float32)        # (32, 3, 3)
            h6 = torch.cat([hr[..., :, 0], hr[..., :, 1]], -1)
            hn = self.norm.subset(list(range(DOG.head * 9 + 3, DOG.head * 9 + 9)))
            cond2[0, :, g2["head"]] = hn.norm(h6)
            mask2[..., g2["head"]] = 1
        cond2[:, :CONTEXT, g2["context"]] = ctx
        mask2[:, :CONTEXT, g2["context"]] = 1
        inp2 = self._inpainter("fullbody", req.inpaint, self.norm, FULL_CH)
        denoise2 = self.denoiser(self.fullbody_net, cond2, mask2)
        if self.physics is None:
            x = self.sched.sample(denoise2, (1, WINDOW, FULL_CH), self.steps, gen, inp2, 1.0)
        else:
            x = self._physical_sample(denoise2, traj.norm.denorm(y)[..., STAGE1_ROOT_Z], allow, gen, inp2,
                                      self._hard_target(hard))
        return self._to_world(x, origin, yaw)

    def _root_allowance(self, inpaint: Callable | None, norm: Normalizer) -> torch.Tensor:
        """(1, 32) the highest root stage 1 may have under physics: the hind legs' reach, or
        what the caller's inpainting imposes on the root (a jump arc) where that is higher."""
        allow = torch.full((1, WINDOW), self.physics.max_root_height_m)
        if inpaint is not None:
            z, m = inpaint(None, 0.0)
            c = STAGE1_ROOT_Z
            want = norm.denorm(z)[..., c]
            allow = torch.where(m[..., c] > 0, torch.maximum(allow, want), allow)
        return allow

    @staticmethod
    def _hard_target(hard: list) -> Target | None:
        """Stage 2's guidance target from the hard stage-1 targets (``.guide``), given with their
        values and masks ``(target, values, mask)``: root and front-paw heights from their
        stage-1 channels, hind paws from the target's ``hind()`` when it has one (see
        t2f.physics.Target).  Their values are also written into stage 1's sample (window())."""
        if not hard:
            return None
        z, m = torch.zeros(1, WINDOW, 5), torch.zeros(1, WINDOW, 5)
        for t, v, mask in hard:
            for k, c in enumerate((STAGE1_ROOT_Z, *STAGE1_PAW_Z)):
                z[..., k] = torch.where(mask[..., c] > 0, v[..., c], z[..., k])
                m[..., k] = torch.maximum(m[..., k], mask[..., c])
            if hasattr(t, "hind"):
                hz, hm = (torch.as_tensor(a, dtype=torch.float32)[None] for a in t.hind())
                z[..., 3:] = torch.where(hm > 0, hz, z[..., 3:])
                m[..., 3:] = torch.maximum(m[..., 3:], hm)
        return Target(z, m)

    def _physical_sample(self, denoise: Callable, root_z: torch.Tensor, allow: torch.Tensor,
                         gen: torch.Generator, inpaint: Callable | None, target: Target | None = None) -> torch.Tensor:
        """Stage 2 with physics guidance; sampled again (fresh noise, at most
        ``resample_tries`` times) while too many new frames float off a jump; the best is kept."""
        cfg = self.physics
        flight_ok = flight_allowed(root_z, cfg, allow)
        best, best_f = None, np.inf
        for k in range(1 + int(cfg.resample_tries)):
            self.physics_resamples += k > 0
            x = self.sched.sample(denoise, (1, WINDOW, FULL_CH), self.steps, gen, inpaint, 1.0,
                                  guide=PhysicsGuide(cfg, self.norm, flight_ok, self.steps, target))
            paws = key_points(x, self.norm)[0]
            f = float(float_fraction(paws[:, CONTEXT:], flight_ok[:, CONTEXT:], cfg)[0])
            if f < best_f:
                best, best_f = x, f
            if f <= cfg.resample_float_frac:
                break
        return best

    def _inpainter(self, stage: str, targets: list, norm: Normalizer, ch: int) -> Callable | None:
        mine = [t for t in targets if t.stage == stage]
        if not mine:
            return None
        taus = [self.tau if t.tau is None else t.tau for t in mine]
        # targets that never read the estimate (``static``) give the same values every step:
        # composed once per set of targets still imposed (~0.2 ms a step otherwise)
        static = all(getattr(t, "static", False) for t in mine)
        done_sets: dict[tuple[bool, ...], tuple[torch.Tensor, torch.Tensor]] = {}

        def fn(x0_hat, done: float):
            on = tuple(done < tau for tau in taus)      # a released target: the model restores realism
            if static and on in done_sets:
                return done_sets[on]
            z = torch.zeros(1, WINDOW, ch)
            m = torch.zeros_like(z)
            d = None if x0_hat is None or static else norm.denorm(x0_hat)
            for tgt, live in zip(mine, on):
                if live:
                    vals, mask = tgt(d)
                    z = torch.where(mask > 0, vals, z)
                    m = torch.maximum(m, mask)
            out = norm.norm(z), m
            if static:
                done_sets[on] = out
            return out
        return fn

    def _to_world(self, x: torch.Tensor, origin: torch.Tensor, yaw: torch.Tensor) -> DogMotion:
        d = self.norm.denorm(x)                                              # (1, 32, 247)
        pos, rot = unpack(d, N_JOINTS)
        # positions from the rotations with the fixed MANN bone lengths (what a BVH shows)
        local = global_to_local_rot(rot, DOG.parents)
        _, fk_pos = fk_torch(local, self.offsets, DOG.parents, pos[..., 0, :])
        wpos, wrot = from_window(fk_pos, rot, origin, yaw)
        contacts = d[..., CONTACT_SLICE].clamp(0, 1)
        return DogMotion(wpos[0].double().numpy(), wrot[0].double().numpy(), FPS,
                         contacts[0].double().numpy())
