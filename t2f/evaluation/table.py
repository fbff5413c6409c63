"""The paper's Table 3 (FID and foot sliding): rows, ratios, markdown and plot.

The rows are computed by ``t2f-eval table`` (t2f.cli.table, which says what each row is);
this module turns them into the figures every report shows, so the results page and the
command cannot disagree.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from capture.cliutil import save_figure

#: the paper's Table 3 (FID, foot sliding m/s), for the side-by-side column
PAPER = {"gt_validation": (0.6838, 0.055), "ours_reconstruct": (0.9668, 0.059),
         "baseline_retarget": (14.734, 0.626), "ours_retarget": (8.185, 0.076)}
LABELS = {"gt_validation": "GT validation", "ours_reconstruct": "Ours (reconstruct)",
          "baseline_retarget": "Baseline (retarget, motion matching)", "ours_retarget": "Ours (retarget)"}
#: issue 17's goals (the paper's own ratios: FID 0.56, sliding 1.38)
FID_RATIO_GOAL, SLIDING_RATIO_GOAL = 0.5, 1.4


def human_clip_paths(folder: Path) -> list[Path]:
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such folder of human clips")
    paths = sorted(p for p in folder.rglob("*") if p.suffix.lower() in (".bvh", ".npz") and p.is_file())
    if not paths:
        raise FileNotFoundError(f"{folder}: no .bvh or .npz human clips")
    return paths


def frame_weighted_sliding(motions: dict) -> float:
    """Foot sliding (m/s) over clips, each weighted by its frames (as the rows')."""
    from t2f.metrics import foot_sliding
    frames = np.array([m.n_frames for m in motions.values()], dtype=float)
    return float(np.sum(frames * [foot_sliding(m) for m in motions.values()]) / max(frames.sum(), 1.0))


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
    ours = next((r for r in rows if r["name"] == "ours_retarget" and "raw_foot_sliding_m_s" in r), None)
    if ours is not None and gt is not None:
        raw = ours["raw_foot_sliding_m_s"]
        lines.append(f"- ours (retarget), the raw network output (no smoothing, paw pinning or grounding, as "
                     f"`--no-smooth --no-footlock`): foot sliding {raw:.3f} m/s "
                     f"({raw / max(gt['foot_sliding_m_s'], 1e-12):.2f}x GT)")
    lines += floor_lines(rows)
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


def floor_lines(rows: list[dict]) -> list[str]:
    """The content floor beside the FIDs (t2f.evaluation.fid.ContentFloor)."""
    r = {x["name"]: x for x in rows}
    ours, base = r.get("ours_retarget"), r.get("baseline_retarget")
    if not (ours and base and ours.get("content_floor") and base.get("content_floor")):
        return []
    fo, fb = ours["content_floor"]["fid"], base["content_floor"]["fid"]
    return [f"- content floor: real MANN training windows drawn to each retarget row's mix of root speed and "
            f"root height score FID {fo:.2f} (ours' mix) and {fb:.2f} (the baseline's): what a perfectly natural "
            f"dog doing the same would score.  Ours is {ours['fid'] - fo:+.2f} above its floor, the baseline "
            f"{base['fid'] - fb:+.2f}; at its floor ours / baseline would be {fo / max(base['fid'], 1e-12):.2f}"]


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
    save_figure(fig, path)
