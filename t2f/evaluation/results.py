"""The results page (docs/RESULTS.md) from the JSON files `make report` produced, so no figure
on it is typed by hand.  ``t2f-eval results`` writes it.
"""
from __future__ import annotations

import json
from pathlib import Path

from t2f.data import SHARED_DIR


def _load(d: Path, name: str):
    p = d / name
    return json.loads(p.read_text()) if p.is_file() else None


def _f(v, fmt=".2f", none="-"):
    return none if v is None else format(v, fmt)


def data_section(st) -> list[str]:
    if not st:
        return []
    sp = st["speed_percentiles_m_s"]
    return [
        "## Dog dataset (`t2f-data stats`)", "",
        f"{st['clips']} clips, {st['frames']} frames, {st['minutes']:.2f} min at 60 fps; {st['spike_frames_removed']} "
        f"one-frame spikes (frame, joint) removed; validation {100 * st['validation_frames_fraction']:.1f} % of frames.", "",
        "| root height (m) | ours | paper Table 1 |", "|---|---|---|",
        f"| median (walking) | {st['root_height_median_m']:.3f} | 0.47 |",
        f"| minimum (lying) | {st['root_height_min_m']:.3f} | 0.05 |",
        f"| maximum (jump peak) | {st['root_height_max_m']:.3f} | 1.24 |", "",
        "Root speed percentiles (m/s): " + ", ".join(f"{k} {v:.2f}" for k, v in sp.items()) + ". Contact ratio: " +
        ", ".join(f"{k} {v:.2f}" for k, v in st["contact_ratio"].items()) + ".",
        f"Processed cache: {_f(st['cache_mb'], '.1f')} MB, cold build {st['cold_build_s']:.1f} s.", "",
        "![dataset](img/data_stats.png)", "", "Despiking, before/after: ![spikes](img/spikes_D1_053_KAN01_002.png)", ""]


def human_section() -> list[str]:
    from t2f.human import load_human
    root = SHARED_DIR / "data" / "human"
    if not root.is_dir():
        return []
    out = ["## Human clips on the canonical skeleton", "",
           "| clip | convention | frames @60 | standing height m | min toe m | floor shift m |", "|---|---|---|---|---|---|"]
    for f in sorted(root.glob("*/*.bvh")) + sorted(root.glob("sit_chair/*.npz")):
        h = load_human(f)
        out.append(f"| {f.parent.name}/{f.name} | {h.convention} | {h.n_frames} | {h.stature_m():.2f} | "
                   f"{h.min_toe_height_m():+.3f} | {h.floor_shift_m:+.2f} |")
    return out + [""]


def reconstruct_section(r) -> list[str]:
    if not r:
        return []
    out = ["## Reconstruction (`t2f-eval reconstruct`, validation clips, 10 s each)", "",
           "| clip | root error cm (median) | heading error deg (median) | foot sliding m/s | raw model | GT |",
           "|---|---|---|---|---|---|"]
    for n, m in r["per_clip"].items():
        out.append(f"| {n} | {m['root_error_cm_median']:.1f} | {m['heading_error_deg_median']:.1f} | "
                   f"{m['foot_sliding_m_s']:.3f} | {m['foot_sliding_raw_m_s']:.3f} | {m['gt_foot_sliding_m_s']:.3f} |")
    out.append(f"| **all** | **{r['root_error_cm_median']:.1f}** | **{r['heading_error_deg_median']:.1f}** | "
               f"**{r['foot_sliding_m_s']:.3f}** | {r['foot_sliding_raw_m_s']:.3f} | {r['gt_foot_sliding_m_s']:.3f} |")
    out += ["", f"Foot sliding ratio to ground truth: {r['foot_sliding_ratio']:.2f} (post-processed: temporal smoothing + "
            f"paw pinning), {r['foot_sliding_raw_m_s'] / max(r['gt_foot_sliding_m_s'], 1e-9):.2f} for the raw model "
            f"output. All finite: {r['all_finite']}.", "", "![paths](img/reconstruct_paths.png)", ""]
    return out


def transfer_section(t, d: Path) -> list[str]:
    if not t:
        return []
    rows = t["rows"]
    ok = sum(r["check_passed"] is True for r in rows)
    n = sum(r["check_passed"] is not None for r in rows)
    md = d / "transfer.md"
    out = [f"## Human -> dog on every human clip (`t2f-eval transfer`, auto mode): {ok} of {n} behaviour checks pass", ""]
    out += md.read_text().splitlines() if md.is_file() else []
    out += ["", "Plots (top view, heights with mode bands, paw contacts):", "",
            "![walk](img/retarget_dataset-2_walk_normal_001.png)", "![jump](img/retarget_002_04.png)",
            "![hop](img/retarget_131_03.png)",
            "![sit](img/retarget_samp_chair_mo_full.png)", ""]
    return out


def table3_section(t) -> list[str]:
    if not t:
        return []
    paper = {"gt_validation": (0.6838, 0.055), "ours_reconstruct": (0.9668, 0.059),
             "baseline_retarget": (14.734, 0.626), "ours_retarget": (8.185, 0.076)}
    out = ["## The paper's Table 3 (`t2f-eval table`, gamma = 1)", "",
           "| row | FID (our motion VAE) | foot sliding m/s | paper FID / sliding |", "|---|---|---|---|"]
    for r in t["rows"]:
        p = paper.get(r["name"], (None, None))
        out.append(f"| {r['name']} | {r['fid']:.3f} | {r['foot_sliding_m_s']:.3f} | {_f(p[0], '.3f')} / {_f(p[1], '.3f')} |")
    rows = {r["name"]: r for r in t["rows"]}
    if "ours_retarget" in rows and "baseline_retarget" in rows and "gt_validation" in rows:
        fr = rows["ours_retarget"]["fid"] / rows["baseline_retarget"]["fid"]
        sr = rows["ours_retarget"]["foot_sliding_m_s"] / rows["gt_validation"]["foot_sliding_m_s"]
        out += ["", f"Ours / baseline FID = {fr:.2f} (goal <= 0.56, paper 0.56); ours / GT foot sliding = {sr:.2f} "
                f"(goal <= 1.4, paper 1.38).", ""]
    return out + ["![table 3](img/table3.png)", ""]


def bench_section(g, live) -> list[str]:
    out = []
    if g:
        out += ["## Speed on this 2-core CPU (`make bench`)", "",
                f"Generator, batch 1, {g['ddim_steps']} DDIM steps, {g['threads']} torch thread(s), median of {g['windows']} windows "
                f"(stage 1 {g['stage1_params']:,} parameters, stage 2 {g['stage2_params']:,}):", "",
                "| | p50 ms | p90 ms |", "|---|---|---|",
                f"| stage 1 | {g['stage1_ms_p50']:.1f} | {g['stage1_ms_p90']:.1f} |",
                f"| stage 2 | {g['stage2_ms_p50']:.1f} | {g['stage2_ms_p90']:.1f} |",
                f"| both (one 32-frame window) | **{g['window_ms_p50']:.1f}** | {g['window_ms_p90']:.1f} |", "",
                f"10 s autoregressive rollout: {g['rollout_10s_wall_s']:.2f} s wall (paper: 203 ms per window, a 10 s clip "
                "in ~4 s, on an RTX 4090).", ""]
        if "retarget_wall_s" in g:
            out += [f"Retargeting the first {g['retarget_seconds']:.0f} s of `{Path(g['retarget_clip']).name}` as "
                    f"`t2f-retarget` does (auto mode, smoothing and paw pinning, {g['retarget_threads']} threads): "
                    f"**{g['retarget_wall_s']:.2f} s** (bar: 4 s).", ""]
    if live:
        b = live["budget_ms_per_input_s"]
        out += [f"Live pipeline on `{Path(live['video']).name}` ({live['input_fps']:.1f} fps, pose runtime "
                f"{live['pose_runtime']}): realtime factor **{live['realtime_factor']:.2f}**; paced like a camera: latency "
                f"p50 **{live['latency_s_p50']:.2f} s**, p95 {live['latency_s_p95']:.2f} s, {live['dropped_frames_paced']} "
                f"frames dropped. Budget per second of input: pose {b['pose_ms_per_s']:.0f} ms "
                f"({live['pose_ms_p50']:.0f} ms/frame), generation {b['generation_ms_per_s']:.0f} ms "
                f"({live['gen_ms_p50']:.0f} ms/window).", ""]
    return out


def live_section(d: Path) -> list[str]:
    files = sorted(d.glob("live_*.json"))
    if not files:
        return []
    out = ["## `t2f-live` on the shared videos", "",
           "| video | frames | person | realtime factor | pose ms | gen ms | modes |", "|---|---|---|---|---|---|---|"]
    for f in files:
        s = json.loads(f.read_text())
        modes = ", ".join(f"{m['mode']} {m['start_s']:.1f}-{m['end_s']:.1f}s" for m in s["modes"] if m["end_s"] - m["start_s"] >= 0.3)
        out.append(f"| {f.stem[5:]} | {s['frames']} | {100 * s['person_fraction']:.0f} % | {_f(s['realtime_factor'])} | "
                   f"{_f(s['pose_ms_p50'], '.0f')} | {_f(s['gen_ms_p50'], '.0f')} | {modes} |")
    return out + ["", "Tennis serve jump, and the man on the sofa (preview video stills):", "",
                  "![preview](img/live_preview.png)", "![sofa](img/live_preview_sofa.png)", ""]


def results_page(d: Path) -> str:
    """The whole markdown page from the JSON files in ``d`` (sections with no file are left out)."""
    lines = ["# Two2Four kit: measured results", "",
             "Every figure below was produced on this project's 2-core CPU machine by `make report` and",
             "`make bench`; this page is written from their JSON files by `t2f-eval results`.", ""]
    lines += data_section(_load(d, "data_stats.json"))
    lines += human_section()
    lines += ["## Training", "", "See [the model card](../t2f/checkpoints/MODEL_CARD.md) and its loss curves:", "",
              "![stage 1](../t2f/checkpoints/trajectory_loss.png) ![stage 2](../t2f/checkpoints/fullbody_loss.png)", ""]
    lines += reconstruct_section(_load(d, "reconstruct.json"))
    lines += transfer_section(_load(d, "transfer.json"), d)
    lines += table3_section(_load(d, "table3.json"))
    lines += bench_section(_load(d, "bench_generator.json"), _load(d, "bench_live.json"))
    if _load(d, "bench_live_litert.json"):
        lines += bench_section(None, _load(d, "bench_live_litert.json"))
    lines += live_section(d)
    lines += ["## MuJoCo dog", "", "See [sim_report.md](sim_report.md) (retargeting, plausibility, broken motions).", ""]
    return "\n".join(lines) + "\n"
