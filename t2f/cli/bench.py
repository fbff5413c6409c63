"""t2f-bench: generation speed on this machine, of the shipped checkpoints or any others.

usage: t2f-bench [--json FILE] [--windows N] [--steps K] [--threads T] [--checkpoints DIR]
                 [--human CLIP] [--retarget-threads T] [--no-physics]

Milliseconds per 32-frame window for stage 1, stage 2 and both (25 DDIM steps, batch 1,
torch.inference_mode, median of N >= 20 windows; "both" is Generator.window, with the
physics guidance of stage 2 unless --no-physics), the wall time of a 10-second
autoregressive rollout (20 windows with blending), and of retargeting the first 10 s of a
human clip as t2f-retarget does (auto mode, smoothing and paw pinning, 2 threads).  The paper:
203 ms per window for both stages and 4 s per 10 s clip on an RTX 4090; our bars are 200 ms
and 4 s on this 2-core CPU.  --checkpoints DIR times DIR/trajectory.pt and DIR/fullbody.pt
(any size, e.g. t2f-train --model paper); the JSON records each stage's model config.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from capture.cliutil import doc_parser, fail, write_json
from t2f.data import SHARED_DIR

DEFAULT_HUMAN = SHARED_DIR / "data" / "human" / "sit_chair" / "samp_chair_mo_full.npz"


def main(argv: list[str] | None = None) -> int:
    ap = doc_parser("t2f-bench", __doc__)
    ap.add_argument("--json", default=None)
    ap.add_argument("--windows", type=int, default=20)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--checkpoints", default=None, help="folder with trajectory.pt and fullbody.pt (default: shipped)")
    ap.add_argument("--human", default=str(DEFAULT_HUMAN),
                    help="human clip whose first 10 s are retargeted (default: the SAMP chair clip: "
                         "walk to a chair, sit)")
    ap.add_argument("--retarget-threads", type=int, default=2, help="torch threads for the retarget (default 2)")
    ap.add_argument("--no-physics", action="store_true", help="the paper's plain sampler (no t2f.physics guidance)")
    a = ap.parse_args(argv)
    if a.windows < 1:
        fail("t2f-bench", "--windows must be positive")
    import torch

    from t2f.features import FULL_CH, STAGE1_CH, WINDOW
    from t2f.generator import Generator, WindowRequest
    from t2f.rollout import default_pose, run
    from t2f.unet import config_name, n_params
    torch.set_num_threads(a.threads)
    try:
        gen = Generator.from_dir(a.checkpoints, steps=a.steps, physics=not a.no_physics)
    except FileNotFoundError as e:
        fail("t2f-bench", str(e))
    pose = default_pose("stand")

    def stage(model, ch, cond_ch):
        c = torch.zeros(1, WINDOW, cond_ch)
        g = torch.Generator().manual_seed(0)
        with torch.inference_mode():
            p = model.prepare(c, c)       # as the generator does: condition features once a window
            gen.sched.sample(lambda x, t: model(x, t, prepared=p), (1, WINDOW, ch), a.steps, g)

    def timed(fn, n):
        fn()  # warm-up
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            fn()
            ts.append(1000 * (time.perf_counter() - t0))
        return float(np.median(ts)), float(np.percentile(ts, 90))

    req = WindowRequest(pose.positions, pose.rotations, pose.contacts,
                        target_xy=pose.positions[-1, 0, :2] + np.array([0.6, 0.1]), target_heading=0.3,
                        head_rot=np.repeat(pose.rotations[-1:, 4], WINDOW, axis=0))
    s1 = timed(lambda: stage(gen.trajectory_net, STAGE1_CH, gen.trajectory_stage.cond_ch), a.windows)
    s2 = timed(lambda: stage(gen.fullbody_net, FULL_CH, gen.fullbody_stage.cond_ch), a.windows)
    both = timed(lambda: gen.window(req), a.windows)

    class Forward:
        def request(self, k, start, ctx):
            if k >= 20:
                return None
            p = ctx.positions[-1, 0, :2]
            return WindowRequest(ctx.positions, ctx.rotations, ctx.contacts, target_xy=p + np.array([0.5, 0.0]),
                                 target_heading=0.0)
    t0 = time.perf_counter()
    run(gen, Forward(), pose)
    roll = time.perf_counter() - t0
    rt = None
    if Path(a.human).is_file():
        from t2f.human import load_human
        from t2f.transfer.retarget import retarget
        h = load_human(a.human)
        h.positions = h.positions[:600]
        torch.set_num_threads(a.retarget_threads)
        rt = retarget(gen, h).metrics
        torch.set_num_threads(a.threads)
    else:
        print(f"t2f-bench: {a.human} not found; the retarget timing is skipped", file=sys.stderr)
    res = {
        "threads": a.threads, "ddim_steps": a.steps, "windows": a.windows, "physics": not a.no_physics,
        "stage1_params": n_params(gen.trajectory_net), "stage2_params": n_params(gen.fullbody_net),
        "stage1_ms_p50": s1[0], "stage1_ms_p90": s1[1], "stage2_ms_p50": s2[0], "stage2_ms_p90": s2[1],
        "checkpoints": a.checkpoints or "shipped",
        "stage1_model": config_name(gen.trajectory_ckpt["unet"], "trajectory"), "stage1_unet": gen.trajectory_ckpt["unet"],
        "stage2_model": config_name(gen.fullbody_ckpt["unet"], "fullbody"), "stage2_unet": gen.fullbody_ckpt["unet"],
        "window_ms_p50": both[0], "window_ms_p90": both[1], "rollout_10s_wall_s": roll,
    }
    if rt is not None:
        res.update({"retarget_clip": str(a.human), "retarget_seconds": rt["seconds"],
                    "retarget_wall_s": rt["wall_s"], "retarget_threads": a.retarget_threads})
    print(f"models: stage 1 {res['stage1_model']} ({res['stage1_params']:,} params), "
          f"stage 2 {res['stage2_model']} ({res['stage2_params']:,} params)")
    print(f"{'':12s}{'p50 ms':>9s}{'p90 ms':>9s}")
    for k, v in (("stage 1", s1), ("stage 2", s2), ("both", both)):
        print(f"{k:12s}{v[0]:9.1f}{v[1]:9.1f}")
    print(f"10 s rollout: {roll:.2f} s wall ({10.0 / roll:.1f}x real time); threads {a.threads}, {a.steps} DDIM steps")
    if rt is not None:
        print(f"retarget {rt['seconds']:.1f} s of {Path(a.human).name}: {rt['wall_s']:.2f} s wall "
              f"({a.retarget_threads} threads, smoothing + paw pinning)")
    if a.json:
        write_json(a.json, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
