"""t2f-eval table: the paper's Table 3 (FID and foot sliding), measured side by side.

usage: t2f-eval table [--clips DIR] [--json OUT.json] [--plot OUT.png] [--markdown OUT.md]
                      [--checkpoints DIR] [--vae PATH] [--max-clips N] [--seconds S]
                      [--steps K] [--seed N] [--threads T]

Rows (gamma = 1 for every retarget row, as in the paper's comparison):
  gt_validation      ground truth: the TRAINING clips' windows scored against the reference
                     (a real-dog set other than the reference; the JSON adds
                     fid_val_half_split, first vs second half of each validation clip);
                     foot sliding of the validation clips (the reference value)
  ours_reconstruct   the generator driven by the validation clips' own conditions
                     (t2f.evaluation.reconstruct.reconstruct_clip)
  baseline_retarget  the Walk-the-Dog protocol on the human clips: root xy + heading copied
                     from the human, the rest by motion matching over the training clips
  ours_retarget      t2f.transfer.retarget(gen, human, gamma=1) on the human clips
FID: the motion VAE's encoder means (t2f/checkpoints/motion_vae.pt) of 32-frame windows cut
every 8 frames, against the validation ground-truth windows (the reference).  Both retarget
rows add their content floor (t2f.evaluation.fid.ContentFloor): the FID of real MANN
training windows drawn to that row's mix of root speed and root height, i.e. what a perfectly
natural dog doing the same things would score (the reference is mostly dogs at rest).
Foot sliding: t2f.metrics.foot_sliding per clip, averaged over clips weighted by their frames.
--clips DIR takes any folder of human clips (.bvh / SAMP-layout .npz, searched recursively;
default ../shared/data/human).  --max-clips and --seconds bound the run (clips per row,
seconds per clip).  The JSON ({"rows": [{"name", "fid", "foot_sliding_m_s", ...}]}) is
rewritten after every row, so an interrupted run keeps the rows done.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from capture.cliutil import doc_parser, fail, write_json
from t2f.cli.args import add_generator_args
from t2f.convention import FPS
from t2f.data import SHARED_DIR
from t2f.evaluation.table import frame_weighted_sliding, human_clip_paths, markdown, plot_table, ratios, row_of

PROG = "t2f-eval"
DEFAULT_CLIPS = SHARED_DIR / "data" / "human"


def cmd_table(a) -> int:
    import torch
    from tqdm import tqdm

    from t2f.bvh import BvhError
    from t2f.data.mann import load_dataset
    from t2f.evaluation.fid import ContentFloor, FidScorer, Gaussian, frechet_distance
    from t2f.evaluation.motion_matching import MotionMatcher
    from t2f.evaluation.reconstruct import reconstruct_clip
    from t2f.evaluation.vae import load_vae
    from t2f.generator import Generator
    from t2f.human import load_human
    from t2f.transfer.retarget import retarget
    torch.set_num_threads(a.threads)
    if a.max_clips is not None and a.max_clips < 1:
        fail(PROG, f"--max-clips must be >= 1; got {a.max_clips}")
    if a.stride < 1:
        fail(PROG, f"--stride must be >= 1; got {a.stride}")
    if a.seconds is not None and a.seconds <= 0:
        fail(PROG, f"--seconds must be positive; got {a.seconds}")
    try:
        paths = human_clip_paths(Path(a.clips))[: a.max_clips]
        vae = load_vae(a.vae)
        gen = Generator.from_dir(a.checkpoints, steps=a.steps, physics=not a.no_physics)
        ds = load_dataset(a.data, progress=True)
        humans = {}
        for p in paths:
            try:
                h = load_human(p)
            except (BvhError, ValueError, KeyError, OSError) as e:
                print(f"{PROG} table: warning: skipping {p}: {e}", file=sys.stderr)
                continue
            if a.seconds is not None:
                h.positions = h.positions[: max(2, int(round(a.seconds * FPS)))]
            humans[str(p.relative_to(a.clips)) if p.is_relative_to(a.clips) else p.name] = h
        if not humans:
            raise ValueError(f"{a.clips}: no readable human clip")
    except (FileNotFoundError, ValueError, BvhError) as e:
        fail(PROG, str(e))
    val = [ds.clip_names[i] for i in ds.clip_indices("val")]
    train = [ds.clip_names[i] for i in ds.clip_indices("train")]
    scorer = FidScorer(vae, [ds.motion(n) for n in val], stride=a.stride)
    meta = {"trajectory_step": gen.trajectory_ckpt.get("step"), "fullbody_step": gen.fullbody_ckpt.get("step"), "gamma": 1.0,
            "vae_val": vae.info.get("val"), "stride": a.stride, "reference_windows": scorer.ref.n,
            "human_clips": list(humans), "validation_clips": val, "seconds_per_clip": a.seconds,
            "steps": a.steps, "seed": a.seed,
            "gt_note": "fid: the training clips' windows vs the validation reference; fid_val_half_split: "
                       "first vs second half of each validation clip; foot sliding of the validation clips"}
    opts = [f"--{k.replace('_', '-')} {v}" for k, v in (("clips", a.clips), ("checkpoints", a.checkpoints),
            ("max_clips", a.max_clips), ("seconds", a.seconds), ("steps", a.steps), ("seed", a.seed)) if v is not None]
    meta["command"] = " ".join(["t2f-eval table"] + opts)
    rows: list[dict] = []

    def save(done: bool = False) -> None:
        meta["ratios"] = ratios(rows)
        if a.json:
            write_json(a.json, {"rows": rows, **meta, "complete": done})

    t0 = time.perf_counter()
    try:
        from t2f.metrics import foot_sliding
        gt_row = row_of("gt_validation", scorer, {n: ds.motion(n) for n in train}, 0.0)
        vfs = {n: ds.motion(n) for n in val}
        gt_row["train_foot_sliding_m_s"] = gt_row["foot_sliding_m_s"]
        gt_row["foot_sliding_m_s"] = frame_weighted_sliding(vfs)
        gt_row["per_clip"] = {n: {"frames": m.n_frames, "foot_sliding_m_s": foot_sliding(m)} for n, m in vfs.items()}
        # a second GT reading: first vs second half of every validation clip (same behaviours)
        halves = [[m.slice(0, m.n_frames // 2) for m in vfs.values()],
                  [m.slice(m.n_frames // 2, m.n_frames) for m in vfs.values()]]
        ga, gb = (Gaussian.fit(scorer.features(h)) for h in halves)
        gt_row["fid_val_half_split"] = frechet_distance(ga, gb)
        rows.append(gt_row)
        save()
        t = time.perf_counter()
        floor = ContentFloor(scorer, (ds.motion(n) for n in train))
        mm = MotionMatcher.from_dataset(ds, "train")
        base = {k: mm.animate(h) for k, h in tqdm(humans.items(), desc="baseline (motion matching)", unit="clip")}
        rows.append(row_of("baseline_retarget", scorer, base, time.perf_counter() - t,
                           content_floor=floor.of(base.values(), seed=a.seed)))
        save()
        t = time.perf_counter()
        rec = {}
        for n in tqdm(val[: a.max_clips], desc="ours (reconstruct)", unit="clip"):
            rec[n] = reconstruct_clip(gen, ds.motion(n), a.seconds if a.seconds else 1e9, a.seed)[0]
        rows.insert(1, row_of("ours_reconstruct", scorer, rec, time.perf_counter() - t))
        save()
        t = time.perf_counter()
        res = {k: retarget(gen, h, mode="auto", gamma=1.0, seed=a.seed)
               for k, h in tqdm(humans.items(), desc="ours (retarget)", unit="clip")}
        ours = {k: r.dog for k, r in res.items()}
        raw = {k: r.stream.motion(post=False) for k, r in res.items()}
        rows.append(row_of("ours_retarget", scorer, ours, time.perf_counter() - t,
                           raw_foot_sliding_m_s=frame_weighted_sliding(raw),
                           content_floor=floor.of(ours.values(), seed=a.seed)))
    except KeyboardInterrupt:
        save()
        print(f"{PROG} table: interrupted; {len(rows)} rows written" + (f" to {a.json}" if a.json else ""), file=sys.stderr)
        return 130
    meta["wall_s"] = time.perf_counter() - t0
    save(done=True)
    md = markdown(rows, meta)
    print(md, end="")
    if a.markdown:
        Path(a.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(a.markdown).write_text(md)
    if a.plot:
        plot_table(rows, Path(a.plot), f"Table 3 on {len(humans)} human clips, gamma = 1; checkpoints: trajectory step "
                   f"{meta['trajectory_step']}, fullbody step {meta['fullbody_step']}")
    return 0


def add_table_parser(subparsers) -> None:
    s = doc_parser("table", __doc__, add_to=subparsers, help="the paper's Table 3: FID and foot sliding, 4 rows")
    s.add_argument("--clips", type=Path, default=DEFAULT_CLIPS, help="folder of human clips (default %(default)s)")
    s.add_argument("--json", default=None, help="rows and per-clip details (rewritten after each row)")
    s.add_argument("--plot", default=None, help="bar plot PNG")
    s.add_argument("--markdown", default=None, help="write the markdown table here too")
    s.add_argument("--vae", default=None, help="motion VAE checkpoint (default t2f/checkpoints/motion_vae.pt)")
    s.add_argument("--data", default=None, help="MANN BVH folder")
    s.add_argument("--max-clips", type=int, default=None, help="at most N clips per row")
    s.add_argument("--seconds", type=float, default=None, help="at most S seconds per clip (default: whole clips)")
    s.add_argument("--stride", type=int, default=8, help="frames between FID windows (default 8)")
    add_generator_args(s)
    s.set_defaults(fn=cmd_table)
