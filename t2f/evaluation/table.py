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
                     (t2f.reconstruct.reconstruct_clip)
  baseline_retarget  the Walk-the-Dog protocol on the human clips: root xy + heading copied
                     from the human, the rest by motion matching over the training clips
  ours_retarget      t2f.transfer.retarget(gen, human, gamma=1) on the human clips
FID: the motion VAE's encoder means (t2f/checkpoints/motion_vae.pt) of 32-frame windows cut
every 8 frames, against the validation ground-truth windows (the reference).  Foot sliding:
t2f.metrics.foot_sliding per clip, averaged over clips weighted by their frames.
--clips DIR takes any folder of human clips (.bvh / SAMP-layout .npz, searched recursively;
default ../shared/data/human).  --max-clips and --seconds bound the run (clips per row,
seconds per clip).  The JSON ({"rows": [{"name", "fid", "foot_sliding_m_s", ...}]}) is
rewritten after every row, so an interrupted run keeps the rows done.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from t2f.cli import add_generator_args, doc_parser, fail, write_json
from t2f.data import SHARED_DIR

PROG = "t2f-eval"
DEFAULT_CLIPS = SHARED_DIR / "data" / "human"
#: the paper's Table 3 (FID, foot sliding m/s), for the side-by-side column
PAPER = {"gt_validation": (0.6838, 0.055), "ours_reconstruct": (0.9668, 0.059),
         "baseline_retarget": (14.734, 0.626), "ours_retarget": (8.185, 0.076)}
LABELS = {"gt_validation": "GT validation", "ours_reconstruct": "Ours (reconstruct)",
          "baseline_retarget": "Baseline (retarget, motion matching)", "ours_retarget": "Ours (retarget)"}
FID_RATIO_GOAL, SLIDING_RATIO_GOAL = 0.56, 1.4


def human_clip_paths(folder: Path) -> list[Path]:
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such folder of human clips")
    paths = sorted(p for p in folder.rglob("*") if p.suffix.lower() in (".bvh", ".npz") and p.is_file())
    if not paths:
        raise FileNotFoundError(f"{folder}: no .bvh or .npz human clips")
    return paths


def row_of(name: str, scorer, motions: dict, wall: float, **extra) -> dict:
    from t2f.metrics import foot_sliding
    fid, n_win = scorer.fid(motions.values())
    per = {k: {"frames": m.n_frames, "foot_sliding_m_s": foot_sliding(m), "paw_accel_median_m_s2": paw_accel(m)}
           for k, m in motions.items()}
    frames = np.array([p["frames"] for p in per.values()], dtype=float)
    fs = float(np.sum(frames * [p["foot_sliding_m_s"] for p in per.values()]) / max(frames.sum(), 1.0))
    acc = float(np.median([p["paw_accel_median_m_s2"] for p in per.values()]))
    return {"name": name, "fid": fid, "foot_sliding_m_s": fs, "windows": n_win, "frames": int(frames.sum()),
            "paw_accel_median_m_s2": acc,
            "wall_s": wall, "paper_fid": PAPER[name][0], "paper_foot_sliding_m_s": PAPER[name][1],
            "per_clip": per, **extra}


def paw_accel(m) -> float:
    """Median paw acceleration (m/s^2): a jitter readout beside foot sliding (real dogs ~1)."""
    from t2f.skeleton import DOG
    p = m.positions[:, list(DOG.paws)]                                      # (F, 4, 3)
    if p.shape[0] < 3:
        return 0.0
    return float(np.median(np.linalg.norm(np.diff(p, 2, axis=0), axis=-1)) * m.fps ** 2)


def ratios(rows: list[dict]) -> dict:
    r = {x["name"]: x for x in rows}
    out = {}
    if "ours_retarget" in r and "baseline_retarget" in r:
        v = r["ours_retarget"]["fid"] / max(r["baseline_retarget"]["fid"], 1e-12)
        out["fid_ours_over_baseline"] = {"value": v, "goal_max": FID_RATIO_GOAL, "met": v <= FID_RATIO_GOAL}
    if "ours_retarget" in r and "gt_validation" in r:
        v = r["ours_retarget"]["foot_sliding_m_s"] / max(r["gt_validation"]["foot_sliding_m_s"], 1e-12)
        out["sliding_ours_over_gt"] = {"value": v, "goal_max": SLIDING_RATIO_GOAL, "met": v <= SLIDING_RATIO_GOAL}
    return out


def markdown(rows: list[dict], meta: dict) -> str:
    lines = ["# Table 3: naturalness of the dog motion (FID, foot sliding)", "",
             f"`{meta.get('command', 't2f-eval table')}`, {len(meta.get('human_clips', []))} human clips, "
             f"gamma = 1, {meta.get('wall_s', 0):.0f} s wall.", ""]
    lines += ["| row | FID (ours) | foot sliding m/s (ours) | FID (paper) | foot sliding m/s (paper) | windows "
             "| paw accel. median m/s^2 |", "|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {LABELS[r['name']]} | {r['fid']:.3f} | {r['foot_sliding_m_s']:.3f} | "
                     f"{r['paper_fid']:.4g} | {r['paper_foot_sliding_m_s']:.3f} | {r['windows']} "
                     f"| {r['paw_accel_median_m_s2']:.2f} |")
    lines.append("")
    gt = next((r for r in rows if r["name"] == "gt_validation"), None)
    if gt is not None:
        lines.append(f"- GT row: FID of the training clips vs the validation reference (first vs second half "
                     f"of each validation clip: {gt.get('fid_val_half_split', float('nan')):.3f}); foot sliding "
                     f"of the validation clips (training clips: {gt.get('train_foot_sliding_m_s', float('nan')):.3f})")
    for k, v in meta.get("ratios", {}).items():
        what = "retarget FID, ours / baseline" if k.startswith("fid") else "foot sliding, ours retarget / GT"
        lines.append(f"- {what}: {v['value']:.2f} (goal <= {v['goal_max']}; paper "
                     f"{8.185 / 14.734 if k.startswith('fid') else 0.076 / 0.055:.2f}): "
                     f"{'met' if v['met'] else 'NOT met'}")
    lines.append(f"- checkpoints: trajectory step {meta.get('trajectory_step')}, fullbody step "
                 f"{meta.get('fullbody_step')}; motion VAE val reconstruction "
                 f"{meta.get('vae_val', {}).get('joint_position_error_cm', float('nan')):.2f} cm; "
                 "FIDs use our VAE, so only ratios compare with the paper's")
    return "\n".join(lines) + "\n"


def plot_table(rows: list[dict], path: Path, note: str = "") -> None:
    from t2f.plots import plt
    names = [LABELS[r["name"]].replace(" (", "\n(") for r in rows]
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2), dpi=100)
    colors = ["#777777", "#4c9be8", "#e8894c", "#2f6fb5"][: len(rows)]
    for ax, key, title in ((axs[0], "fid", "FID vs validation GT (lower is better)"),
                           (axs[1], "foot_sliding_m_s", "foot sliding, m/s (lower is better)")):
        vals = [r[key] for r in rows]
        bars = ax.bar(range(len(rows)), vals, color=colors)
        for b, v in zip(bars, vals):
            ax.text(b.get_x() + b.get_width() / 2, b.get_height(), f"{v:.3g}", ha="center", va="bottom", fontsize=8)
        ax.set_xticks(range(len(rows)), names, fontsize=7)
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    r = {x["name"]: x for x in rows}
    if "baseline_retarget" in r:
        axs[0].axhline(FID_RATIO_GOAL * r["baseline_retarget"]["fid"], color="k", ls="--", lw=1,
                       label=f"goal for ours (retarget): {FID_RATIO_GOAL} x baseline")
        axs[0].legend(fontsize=7)
    if "gt_validation" in r:
        axs[1].axhline(SLIDING_RATIO_GOAL * r["gt_validation"]["foot_sliding_m_s"], color="k", ls="--", lw=1,
                       label=f"goal for ours (retarget): {SLIDING_RATIO_GOAL} x GT")
        axs[1].legend(fontsize=7)
    if note:
        fig.suptitle(note, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def cmd_table(a) -> int:
    import torch
    from tqdm import tqdm

    from t2f.bvh import BvhError
    from t2f.data.mann import load_dataset
    from t2f.evaluation.fid import FidScorer, Gaussian, frechet_distance
    from t2f.evaluation.motion_matching import MotionMatcher
    from t2f.evaluation.vae import load_vae
    from t2f.generator import Generator
    from t2f.human import load_human
    from t2f.reconstruct import reconstruct_clip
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
        gen = Generator.from_dir(a.checkpoints, steps=a.steps)
        ds = load_dataset(a.data, progress=True)
        humans = {}
        for p in paths:
            try:
                h = load_human(p)
            except (BvhError, ValueError, KeyError, OSError) as e:
                print(f"{PROG} table: warning: skipping {p}: {e}", file=sys.stderr)
                continue
            if a.seconds is not None:
                h.positions = h.positions[: max(2, int(round(a.seconds * 60)))]
            humans[str(p.relative_to(a.clips)) if p.is_relative_to(a.clips) else p.name] = h
        if not humans:
            raise ValueError(f"{a.clips}: no readable human clip")
    except (FileNotFoundError, ValueError, BvhError) as e:
        fail(PROG, str(e))
    val = [ds.clip_names[i] for i in ds.clip_indices("val")]
    train = [ds.clip_names[i] for i in ds.clip_indices("train")]
    scorer = FidScorer(vae, [ds.motion(n) for n in val], stride=a.stride)
    meta = {"trajectory_step": gen.ck1.get("step"), "fullbody_step": gen.ck2.get("step"), "gamma": 1.0,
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
        fr = np.array([m.n_frames for m in vfs.values()], float)
        gt_row["train_foot_sliding_m_s"] = gt_row["foot_sliding_m_s"]
        gt_row["foot_sliding_m_s"] = float(np.sum(fr * [foot_sliding(m) for m in vfs.values()]) / fr.sum())
        gt_row["per_clip"] = {n: {"frames": m.n_frames, "foot_sliding_m_s": foot_sliding(m)} for n, m in vfs.items()}
        # a second GT reading: first vs second half of every validation clip (same behaviours)
        halves = [[m.slice(0, m.n_frames // 2) for m in vfs.values()],
                  [m.slice(m.n_frames // 2, m.n_frames) for m in vfs.values()]]
        ga, gb = (Gaussian.fit(scorer.features(h)) for h in halves)
        gt_row["fid_val_half_split"] = frechet_distance(ga, gb)
        rows.append(gt_row)
        save()
        t = time.perf_counter()
        mm = MotionMatcher.from_dataset(ds, "train")
        base = {k: mm.animate(h) for k, h in tqdm(humans.items(), desc="baseline (motion matching)", unit="clip")}
        rows.append(row_of("baseline_retarget", scorer, base, time.perf_counter() - t))
        save()
        t = time.perf_counter()
        rec = {}
        for n in tqdm(val[: a.max_clips], desc="ours (reconstruct)", unit="clip"):
            rec[n] = reconstruct_clip(gen, ds.motion(n), a.seconds if a.seconds else 1e9, a.seed)[0]
        rows.insert(1, row_of("ours_reconstruct", scorer, rec, time.perf_counter() - t))
        save()
        t = time.perf_counter()
        ours = {k: retarget(gen, h, mode="auto", gamma=1.0, seed=a.seed).dog
                for k, h in tqdm(humans.items(), desc="ours (retarget)", unit="clip")}
        rows.append(row_of("ours_retarget", scorer, ours, time.perf_counter() - t))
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
