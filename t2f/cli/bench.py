"""t2f-bench: generation speed on this machine, of the shipped checkpoints or any others.

usage: t2f-bench [--json FILE] [--windows N] [--steps K] [--threads T] [--checkpoints DIR]
                 [--runtime onnx|torch] [--human CLIP] [--no-load] [--no-physics]

Milliseconds per 32-frame window for stage 1, stage 2 and both (25 DDIM steps, batch 1,
torch.inference_mode, median of N >= 20 windows; "both" is Generator.window, with the
physics guidance of stage 2 unless --no-physics), the wall time of a 10-second
autoregressive rollout (20 windows with blending), and of retargeting the first 10 s of a
human clip as t2f-retarget does (auto mode, smoothing and paw pinning).  The networks run on
--runtime (default: ONNX Runtime when installed, see t2f.runtime); "both" is also timed on
every other installed runtime, for comparison.  Unless --no-load, "both" and the retarget are
timed again with a busy core beside them (a `python -c "while True: pass"` process, as another
program would), and the JSON says how much slower they got (issue 13: at most 1.3x).  The paper:
203 ms per window for both stages and 4 s per 10 s clip on an RTX 4090; our bars are 200 ms
and 4 s on this 2-core CPU.  --checkpoints DIR times DIR/trajectory.pt and DIR/fullbody.pt
(any size, e.g. t2f-train --model paper); the JSON records each stage's model config.

examples:
  t2f-bench                                  # the shipped models, fastest runtime, with a load run
  t2f-bench --runtime torch --no-load        # the torch reference alone
  t2f-bench --windows 40 --json bench.json   # more windows, figures as JSON
"""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from capture.cliutil import doc_parser, fail, int_in, write_json
from t2f.cli.args import add_runtime_arg, steps_arg, threads_arg
from t2f.data import SHARED_DIR

DEFAULT_HUMAN = SHARED_DIR / "data" / "human" / "sit_chair" / "samp_chair_mo_full.npz"
#: the busy core of the load run: a process that spins and never sleeps
BUSY_LOOP = "while True: pass"


def timed(fn, n: int) -> tuple[float, float]:
    """(median, 90th percentile) milliseconds of ``fn()`` over ``n`` runs after one warm-up."""
    fn()
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(1000 * (time.perf_counter() - t0))
    return float(np.median(ts)), float(np.percentile(ts, 90))


class BusyCore:
    """A spinning Python process beside the benchmark for the ``with`` block (killed after)."""

    def __enter__(self) -> "BusyCore":
        self.p = subprocess.Popen([sys.executable, "-c", BUSY_LOOP])
        time.sleep(0.5)                  # let it get scheduled
        return self

    def __exit__(self, *exc) -> None:
        self.p.kill()
        self.p.wait()


def main(argv: list[str] | None = None) -> int:
    ap = doc_parser("t2f-bench", __doc__)
    ap.add_argument("--json", default=None, help="write the figures here")
    ap.add_argument("--windows", type=int_in(1, 10 ** 4), default=20, help="windows timed per figure (default 20)")
    ap.add_argument("--steps", type=steps_arg, default=25, help="DDIM steps (default 25)")
    ap.add_argument("--threads", type=threads_arg, default=1,
                    help="torch threads outside the networks, which always run on one (default 1)")
    ap.add_argument("--checkpoints", default=None, help="folder with trajectory.pt and fullbody.pt (default: shipped)")
    add_runtime_arg(ap)
    ap.add_argument("--human", default=str(DEFAULT_HUMAN),
                    help="human clip whose first 10 s are retargeted (default: the SAMP chair clip: "
                         "walk to a chair, sit)")
    ap.add_argument("--no-load", action="store_true", help="skip the run with a busy core beside it")
    ap.add_argument("--no-physics", action="store_true", help="the paper's plain sampler (no t2f.physics guidance)")
    a = ap.parse_args(argv)
    import torch

    from t2f.features import FULL_CH, STAGE1_CH, WINDOW
    from t2f.generator import Generator, WindowRequest
    from t2f.rollout import default_pose, run
    from t2f.runtime import RUNTIMES, note, onnx_available
    from t2f.unet import config_name, n_params
    torch.set_num_threads(a.threads)
    try:
        gen = Generator.from_dir(a.checkpoints, steps=a.steps, physics=not a.no_physics, runtime=a.runtime)
    except (FileNotFoundError, ValueError) as e:
        fail("t2f-bench", str(e))
    note("t2f-bench", gen.runtime_note)
    pose = default_pose("stand")

    def stage(g, net, ch, cond_ch):
        c = torch.zeros(1, WINDOW, cond_ch)
        rng = torch.Generator().manual_seed(0)
        with torch.inference_mode():      # as the generator does: condition features once a window
            g.sched.sample(g.denoiser(net, c, c), (1, WINDOW, ch), a.steps, rng)

    req = WindowRequest(pose.positions, pose.rotations, pose.contacts,
                        target_xy=pose.positions[-1, 0, :2] + np.array([0.6, 0.1]), target_heading=0.3,
                        head_rot=np.repeat(pose.rotations[-1:, 4], WINDOW, axis=0))
    s1 = timed(lambda: stage(gen, gen.trajectory_net, STAGE1_CH, gen.trajectory_stage.cond_ch), a.windows)
    s2 = timed(lambda: stage(gen, gen.fullbody_net, FULL_CH, gen.fullbody_stage.cond_ch), a.windows)
    both = timed(lambda: gen.window(req), a.windows)
    per_runtime = {gen.runtime: {"window_ms_p50": both[0], "window_ms_p90": both[1]}}
    for other in RUNTIMES:
        if other == gen.runtime or (other == "onnx" and not onnx_available()):
            continue
        g = Generator.from_dir(a.checkpoints, steps=a.steps, physics=not a.no_physics, runtime=other)
        w = timed(lambda: g.window(req), a.windows)
        per_runtime[other] = {"window_ms_p50": w[0], "window_ms_p90": w[1]}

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
    human = None
    if Path(a.human).is_file():
        from t2f.human import load_human
        human = load_human(a.human)
        human.positions = human.positions[:600]
    else:
        print(f"t2f-bench: {a.human} not found; the retarget timing is skipped", file=sys.stderr)

    def retarget_wall():
        from t2f.transfer.retarget import retarget
        return retarget(gen, human).metrics

    rt = retarget_wall() if human is not None else None
    load = None
    if not a.no_load:
        with BusyCore():
            lw = timed(lambda: gen.window(req), a.windows)
            lrt = retarget_wall() if human is not None else None
        load = {"busy": f"{sys.executable} -c '{BUSY_LOOP}'", "window_ms_p50": lw[0], "window_ms_p90": lw[1],
                "window_slowdown": lw[0] / both[0]}
        if lrt is not None:
            load.update({"retarget_wall_s": lrt["wall_s"], "retarget_slowdown": lrt["wall_s"] / rt["wall_s"]})
    res = {
        "threads": a.threads, "ddim_steps": a.steps, "windows": a.windows, "physics": not a.no_physics,
        "runtime": gen.runtime, "runtimes": per_runtime,
        "stage1_params": n_params(gen.trajectory_net), "stage2_params": n_params(gen.fullbody_net),
        "stage1_ms_p50": s1[0], "stage1_ms_p90": s1[1], "stage2_ms_p50": s2[0], "stage2_ms_p90": s2[1],
        "checkpoints": a.checkpoints or "shipped",
        "stage1_model": config_name(gen.trajectory_ckpt["unet"], "trajectory"), "stage1_unet": gen.trajectory_ckpt["unet"],
        "stage2_model": config_name(gen.fullbody_ckpt["unet"], "fullbody"), "stage2_unet": gen.fullbody_ckpt["unet"],
        "window_ms_p50": both[0], "window_ms_p90": both[1], "rollout_10s_wall_s": roll, "under_load": load,
    }
    if rt is not None:
        res.update({"retarget_clip": str(a.human), "retarget_seconds": rt["seconds"], "retarget_wall_s": rt["wall_s"]})
    print(f"models: stage 1 {res['stage1_model']} ({res['stage1_params']:,} params), "
          f"stage 2 {res['stage2_model']} ({res['stage2_params']:,} params); runtime {gen.runtime}")
    print(f"{'':12s}{'p50 ms':>9s}{'p90 ms':>9s}")
    for k, v in (("stage 1", s1), ("stage 2", s2), ("both", both)):
        print(f"{k:12s}{v[0]:9.1f}{v[1]:9.1f}")
    for name, v in per_runtime.items():
        if name != gen.runtime:
            print(f"{'both, ' + name:12s}{v['window_ms_p50']:9.1f}{v['window_ms_p90']:9.1f}")
    print(f"10 s rollout: {roll:.2f} s wall ({10.0 / roll:.1f}x real time); threads {a.threads}, {a.steps} DDIM steps")
    if rt is not None:
        print(f"retarget {rt['seconds']:.1f} s of {Path(a.human).name}: {rt['wall_s']:.2f} s wall "
              "(smoothing + paw pinning)")
    if load is not None:
        line = f"with a busy core: both {load['window_ms_p50']:.1f} ms p50 ({load['window_slowdown']:.2f}x)"
        if "retarget_wall_s" in load:
            line += f", retarget {load['retarget_wall_s']:.2f} s ({load['retarget_slowdown']:.2f}x)"
        print(line)
    if a.json:
        write_json(a.json, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
