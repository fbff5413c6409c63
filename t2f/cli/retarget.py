"""t2f-retarget: turn a human clip into dog motion on the MANN skeleton.

usage: t2f-retarget HUMAN.bvh|HUMAN.npz -o DOG.bvh [--mode MODE] [--gamma G] [--tau T]
                    [--seed N] [--steps K] [--start stand|sit] [--json METRICS.json] [--plot PLOT.png]
                    [--no-physics] [--runtime onnx|torch] [--threads T] [--rerun-save OUT.rrd]

MODE is `auto` (default: chosen per moment from the human signal), a preset
(walk, run, jump, sit, lie, puppeteer, look, nolook; combine with +, e.g. walk+puppeteer),
or time ranges in seconds, e.g. `0:5=walk,5:9=sit` (the rest stays automatic).
The BVH opens in Blender and any BVH reader (cm, Y up, 60 fps, like the MANN clips). If the run
is interrupted, the frames generated so far are written.
"""
from __future__ import annotations

import sys
from pathlib import Path

from capture.cliutil import doc_parser, fail, write_json
from t2f.cli.args import (GAMMA_RANGE, SEED_RANGE, STEPS_RANGE, add_runtime_arg, gamma_arg, mode_arg, output_file,
                          seed_arg, steps_arg, tau_arg, threads_arg)


def main(argv: list[str] | None = None) -> int:
    ap = doc_parser("t2f-retarget", __doc__)
    ap.add_argument("human", help="human clip: BVH (Bandai, CMU, iClone) or SAMP-layout npz")
    ap.add_argument("-o", "--output", required=True, type=output_file, help="dog BVH to write")
    ap.add_argument("--mode", default="auto", type=mode_arg)
    ap.add_argument("--gamma", type=gamma_arg, default=None,
                    help=f"override the presets' locomotion scale, in ({GAMMA_RANGE[0]:g}, {GAMMA_RANGE[1]:g}]")
    ap.add_argument("--tau", type=tau_arg, default=0.8, help="inpainting stops after this fraction of steps (0..1)")
    ap.add_argument("--steps", type=steps_arg, default=25,
                    help=f"DDIM steps, {STEPS_RANGE[0]}..{STEPS_RANGE[1]} (default 25)")
    ap.add_argument("--seed", type=seed_arg, default=0, help=f"random seed, 0..{SEED_RANGE[1]}")
    ap.add_argument("--start", choices=("stand", "sit"), default="stand",
                    help="the dog's pose before the first frame (from the MANN data; default stand)")
    ap.add_argument("--json", default=None, type=output_file, help="metrics JSON")
    ap.add_argument("--plot", default=None, type=output_file, help="top view, heights with mode bands, paw contacts")
    ap.add_argument("--rerun-save", default=None, type=output_file, metavar="OUT.rrd",
                    help="a Rerun recording of the human and the dog skeletons and the modes (`rerun OUT.rrd`)")
    ap.add_argument("--no-footlock", action="store_true", help="no paw pinning (t2f.footlock)")
    ap.add_argument("--no-smooth", action="store_true", help="no temporal smoothing (t2f.smooth)")
    ap.add_argument("--no-physics", action="store_true",
                    help="the paper's plain sampler: no physics guidance of stage 2 (t2f.physics)")
    ap.add_argument("--threads", type=threads_arg, default=1,
                    help="torch threads outside the networks, which always run on one, so the BVH is the same "
                         "for any count (default 1: one core for each role; 2 gain nothing here and collapse "
                         "when the other core is busy)")
    add_runtime_arg(ap)
    ap.add_argument("--checkpoints", default=None, help="folder with trajectory.pt and fullbody.pt")
    a = ap.parse_args(argv)

    import torch

    from t2f.bvh import BvhError
    from t2f.convention import FPS
    from t2f.dogmotion import DogBvhWriter
    from t2f.generator import Generator
    from t2f.human import load_human
    from t2f.transfer.modes import parse_mode_spec
    from t2f.runtime import note
    from t2f.transfer.retarget import plot_retarget, retarget
    torch.set_num_threads(a.threads)
    if not 0.0 <= a.tau <= 1.0:
        fail("t2f-retarget", f"--tau must be within 0..1; got {a.tau}")
    if a.gamma is not None and a.gamma <= 0:
        fail("t2f-retarget", f"--gamma must be positive; got {a.gamma}")
    try:
        parse_mode_spec(a.mode)
        human = load_human(a.human)
        gen = Generator.from_dir(a.checkpoints, steps=a.steps, tau=a.tau, physics=not a.no_physics,
                                 runtime=a.runtime)
    except (FileNotFoundError, BvhError, ValueError) as e:
        fail("t2f-retarget", str(e))
    note("t2f-retarget", gen.runtime_note)
    if human.n_frames < 2:
        fail("t2f-retarget", f"{a.human}: clip too short ({human.n_frames} frames)")

    # the motion streams out: the BVH (valid at any moment: a killed run leaves the frames so
    # far) and the Rerun recording get each post-processed frame once, and nothing is kept
    rec = None
    if a.rerun_save:
        from t2f.rerun_log import close_recording, open_recording, send_dog, send_human, send_modes
        rec = open_recording("t2f-retarget", a.rerun_save, camera=False)
        send_human(rec, human.positions, 0.0, human.fps)
    writer = DogBvhWriter(a.output).open()

    def out(m):
        if rec is not None:
            send_dog(rec, m.positions, writer.n_frames / FPS)
        writer.write(m)

    try:
        res = retarget(gen, human, mode=a.mode, gamma=a.gamma, seed=a.seed, progress=True, keep=False, on_post=out,
                       footlock=not a.no_footlock, smooth=not a.no_smooth, start=a.start)
    except KeyboardInterrupt:
        writer.close()
        if rec is not None:
            close_recording(rec)
        print(f"t2f-retarget: interrupted; wrote the {writer.n_frames} frames generated so far to {a.output}",
              file=sys.stderr)
        return 130
    writer.close()
    m = res.metrics
    print(f"{a.output}: {m['frames']} frames ({m['seconds']:.1f} s) in {m['wall_s']:.1f} s; "
          f"path error {m['path_error_m']:.3f} m, heading error {m['heading_error_deg']:.1f} deg, "
          f"foot sliding {m['foot_sliding_m_s']:.3f} m/s (raw model output {m['foot_sliding_raw_m_s']:.3f})")
    print("modes: " + ", ".join(f"{r['mode']} {r['start_s']:.1f}-{r['end_s']:.1f}s" for r in m["modes"]))
    if a.json:
        write_json(a.json, m)
    if a.plot:
        plot_retarget(res, human, a.plot, title=Path(a.human).name)
    if rec is not None:
        send_modes(rec, res.stream.modes[:writer.n_frames])
        close_recording(rec)
        print(f"wrote {a.rerun_save} (Rerun: {writer.n_frames} dog frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
