"""t2f-eval: how well the generator obeys its conditions and how natural the motion is.

usage:
  t2f-eval reconstruct [--seconds S] [--clips NAME ...] [--json FILE] [--plot FILE]
                       [--checkpoints DIR] [--seed N]
  t2f-eval transfer [--clips DIR] [--json FILE] [--markdown FILE] [--plots DIR]
  t2f-eval table [--clips DIR] [--json FILE] [--plot FILE] [--markdown FILE]
                 [--checkpoints DIR] [--max-clips N] [--seconds S]
  t2f-eval results [--dir docs/results] [-o docs/RESULTS.md]
  t2f-eval fid DOG.bvh ...|DIR [--json FILE] [--markdown FILE] [--stride N] [--no-gt-fid]
  t2f-eval plausibility DIR [--json FILE] [--markdown FILE] [--no-rollout] [--jobs N]

reconstruct  drives the generator with conditions from the validation dog clips (target root
             xy and heading every window, head orientation every frame), rolls out
             autoregressively for S seconds (default 10) per clip and reports the root error at
             each window's last frame (cm), the heading error (deg) and foot sliding next to the
             ground truth's; plots ground-truth vs generated root paths.
transfer     retargets every human clip (default ../shared/data/human) in auto mode and checks
             the behaviour of its category (walk/run distance, turn direction, jump height,
             paw raise, recovery after walking backwards, sitting).
results      writes docs/RESULTS.md from the JSON files of make report (no figure typed by hand).
table        the paper's Table 3 with gamma = 1: FID (features of our motion VAE) and foot
             sliding for GT validation, ours (reconstruct), the motion-matching baseline
             (retarget) and ours (retarget), on the human clips.
fid          scores any dog BVHs (files or folders: generated, retargeted, live output) against
             the MANN validation reference: FID, foot sliding, paw acceleration, floating, each
             with its ratio to the ground truth (t2f.cli.score).
plausibility runs every dog BVH of a folder through t2f-sim (one process per clip) and
             tabulates verdicts, residual forces and floating (t2f.cli.score).
`t2f-eval COMMAND --help` has each command's details and examples.
"""
from __future__ import annotations

import shlex
import sys
import time
from pathlib import Path

import numpy as np

from capture.cliutil import doc_parser, fail, save_figure, write_json
from t2f.cli.args import add_generator_args
from t2f.cli.fid import add_fid_parser
from t2f.cli.plausibility import add_plausibility_parser
from t2f.cli.table import add_table_parser
from t2f.data import SHARED_DIR


def cmd_reconstruct(a) -> int:
    import torch
    from tqdm import tqdm

    from t2f.data.mann import load_dataset, validation_clips
    from t2f.evaluation.reconstruct import reconstruct_clip
    from t2f.generator import Generator
    torch.set_num_threads(a.threads)
    try:
        gen = Generator.from_dir(a.checkpoints, steps=a.steps, physics=not a.no_physics)
        ds = load_dataset(a.data, progress=False)
    except (FileNotFoundError, ValueError) as e:
        fail("t2f-eval", str(e))
    names = a.clips or validation_clips()
    bad = [n for n in names if n not in ds.clip_names]
    if bad:
        fail("t2f-eval", f"unknown clip {bad[0]!r}; validation clips: {', '.join(validation_clips())}")
    per, outs = {}, {}
    t0 = time.perf_counter()
    for n in tqdm(names, desc="reconstruct", unit="clip"):
        out, m = reconstruct_clip(gen, ds.motion(n), a.seconds, a.seed, footlock=not a.no_footlock,
                                  smooth=not a.no_smooth)
        per[n], outs[n] = m, out
    errs = np.concatenate([per[n]["root_error_cm"] for n in names])
    herr = np.concatenate([per[n]["heading_error_deg"] for n in names])
    fs = float(np.mean([per[n]["foot_sliding_m_s"] for n in names]))
    fs_raw = float(np.mean([per[n]["foot_sliding_raw_m_s"] for n in names]))
    gfs = float(np.mean([per[n]["gt_foot_sliding_m_s"] for n in names]))
    summary = {
        "clips": names, "seconds_per_clip": a.seconds, "wall_s": time.perf_counter() - t0,
        "root_error_cm_median": float(np.median(errs)), "root_error_cm_mean": float(errs.mean()),
        "heading_error_deg_median": float(np.median(herr)), "heading_error_deg_mean": float(herr.mean()),
        "foot_sliding_m_s": fs, "gt_foot_sliding_m_s": gfs, "foot_sliding_ratio": fs / max(gfs, 1e-9),
        "foot_sliding_raw_m_s": fs_raw, "postprocess": {"smooth": not a.no_smooth, "footlock": not a.no_footlock},
        "all_finite": all(per[n]["finite"] for n in names),
        "per_clip": {n: {k: v for k, v in per[n].items() if not isinstance(v, list)} for n in names},
    }
    print(f"{'clip':22s} {'root err cm (median)':>20s} {'heading err deg':>16s} {'sliding m/s':>12s} {'GT sliding':>11s}")
    for n in names:
        m = per[n]
        print(f"{n:22s} {m['root_error_cm_median']:20.1f} {m['heading_error_deg_median']:16.1f} "
              f"{m['foot_sliding_m_s']:12.3f} {m['gt_foot_sliding_m_s']:11.3f}")
    print(f"{'overall':22s} {summary['root_error_cm_median']:20.1f} {summary['heading_error_deg_median']:16.1f} "
          f"{fs:12.3f} {gfs:11.3f}   (finite: {summary['all_finite']}; raw model sliding {fs_raw:.3f})")
    if a.json:
        write_json(a.json, summary)
    if a.plot:
        plot_paths(ds, outs, names[:3], Path(a.plot))
    return 0


def plot_paths(ds, outs, names, path: Path) -> None:
    from t2f.plots import plt
    from t2f.skeleton import DOG
    fig, axs = plt.subplots(1, len(names), figsize=(4.2 * len(names), 4), dpi=90)
    for ax, n in zip(np.atleast_1d(axs), names):
        gen = outs[n]
        gt = ds.motion(n).slice(0, gen.n_frames)
        ax.plot(gt.positions[:, DOG.root, 0], gt.positions[:, DOG.root, 1], "k--", label="ground truth")
        ax.plot(gen.positions[:, DOG.root, 0], gen.positions[:, DOG.root, 1], label="generated")
        lasts = np.arange(31, gen.n_frames, 30)
        ax.plot(gt.positions[lasts, DOG.root, 0], gt.positions[lasts, DOG.root, 1], "k.", ms=4, label="window targets")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(n, fontsize=9)
        ax.legend(fontsize=7)
    save_figure(fig, path)


def cmd_transfer(a) -> int:
    import torch

    from t2f.evaluation.transfer import markdown, transfer_table
    from t2f.generator import Generator
    torch.set_num_threads(a.threads)
    root = Path(a.clips) if a.clips else SHARED_DIR / "data" / "human"
    if not root.is_dir():
        fail("t2f-eval", f"{root}: no such folder of human clips")
    try:
        gen = Generator.from_dir(a.checkpoints, steps=a.steps, physics=not a.no_physics)
    except FileNotFoundError as e:
        fail("t2f-eval", str(e))
    rows = transfer_table(gen, root, Path(a.plots) if a.plots else None, a.seed)
    md = markdown(rows)
    print(md)
    if a.markdown:
        Path(a.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(a.markdown).write_text(md + "\n")
    if a.json:
        write_json(a.json, {"rows": rows})
    return 0


def cmd_results(a) -> int:
    from t2f.evaluation.results import results_page
    d = Path(a.dir)
    if not d.is_dir():
        fail("t2f-eval", f"{d}: no such folder of results (make report writes docs/results)")
    out = Path(a.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(results_page(d))
    print(f"wrote {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = doc_parser("t2f-eval", __doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("reconstruct", help="condition-following check on validation dog clips")
    s.add_argument("--seconds", type=float, default=10.0)
    s.add_argument("--clips", nargs="*", default=None)
    s.add_argument("--json", default=None)
    s.add_argument("--plot", default=None)
    s.add_argument("--data", default=None)
    add_generator_args(s)
    s.add_argument("--no-footlock", action="store_true", help="no paw pinning (t2f.footlock)")
    s.add_argument("--no-smooth", action="store_true", help="no temporal smoothing (t2f.smooth)")
    s.set_defaults(fn=cmd_reconstruct)
    s = sub.add_parser("transfer", help="retarget every human clip and check its behaviour")
    s.add_argument("--clips", default=None, help="folder of human clips, one sub-folder per category")
    s.add_argument("--json", default=None)
    s.add_argument("--markdown", default=None)
    s.add_argument("--plots", default=None, help="folder for one retarget plot per clip")
    add_generator_args(s)
    s.set_defaults(fn=cmd_transfer)
    add_table_parser(sub)
    s = sub.add_parser("results", help="write the results page (docs/RESULTS.md) from make report's JSON files")
    s.add_argument("--dir", default="docs/results", help="folder of result JSON files (default %(default)s)")
    s.add_argument("-o", "--output", default="docs/RESULTS.md", help="markdown page to write (default %(default)s)")
    s.set_defaults(fn=cmd_results)
    add_fid_parser(sub)
    add_plausibility_parser(sub)
    argv = sys.argv[1:] if argv is None else list(argv)
    a = ap.parse_args(argv)
    a.command_line = shlex.join(["t2f-eval", *argv])
    return a.fn(a)


if __name__ == "__main__":
    sys.exit(main())
