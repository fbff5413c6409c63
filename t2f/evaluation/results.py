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
        out += ["", f"Ours / baseline FID = {fr:.2f} (goal <= 0.5, paper 0.56); ours / GT foot sliding = {sr:.2f} "
                f"(goal <= 1.4, paper 1.38).", ""]
    return out + ["![table 3](img/table3.png)", ""]


#: what the person does in each shared video (their READMEs' timings), beside the dog's modes
VIDEO_CONTENT = {
    "gvhmr_tennis": "stands, serves (jumps at the serve), walks",
    "fall_sit": "empty room, a man walks in, sits on the sofa, gets up, sits again (5 fps)",
    "musepose_dance": "dances on the spot, arms up and around",
    "jumping_jacks_indoor": "stands 0-0.4 s, ~12 jumping jacks (arms overhead early on) to 10.2 s, stands",
    "vertical_jump_one_arm_raised": "right arm up all along; stands 0-3.1 s, dips, jumps 3.4-3.9 s, stands",
    "walk_side_turnaround_indoor": "enters ~1 s, walks 1-5.2 s, turns on the spot 5.3-6.3 s, walks back, leaves 11.5 s",
    "lunges_dumbbell_front_then_back": "lunges (bottoms ~0.6, 2.1, 3.3, 4.5 s), cut at 4.55 s, more lunges facing away",
    "demo_tennis_session": "make demo's recorded tennis session: stands, serves, walks",
}


def _plaus_line(name: str, t) -> str:
    if not t:
        return f"| {name} | - | - | - | - | - | - |"
    c, sm = t["summary"]["counts"], t["summary"]
    rf = sm.get("residual_force_bw") or {}
    fr = [r["floating_fraction"] for r in t["rows"] if r.get("floating_fraction") is not None]
    hv = [r.get("hover_fraction", float("nan")) for r in t["rows"] if r.get("floating_fraction") is not None]
    hover = "-" if not hv or any(h != h for h in hv) else (
        f"{100 * max(hv):.1f} % ({sum(not r.get('airborne_ok', True) for r in t['rows'])} clips not ballistic)")
    return (f"| {name} | {sm['done']} | ok {c['ok']}, warn {c['warn']}, fail {c['fail']}, error {c['error']} | "
            f"{_f(rf.get('median'), '.3f')} / {_f(rf.get('max'), '.3f')} | {100 * max(fr, default=0.0):.0f} % | "
            f"{sum(f > 0.05 for f in fr)} | {hover} |")


def dog_section(d: Path) -> list[str]:
    """Issue 17's figures: the whole dog on the tuning set, the untuned check set and the
    videos, side by side."""
    t_h, t_c = _load(d, "table3.json"), _load(d, "table3_check.json")
    p = {k: _load(d, f"plausibility_{k}.json") for k in ("human", "check", "live")}
    if not (t_c or any(p.values())):
        return []
    out = ["## The whole dog on seen and unseen input", "",
           "Tuning set `../shared/data/human` beside the check set `../shared/data/human_check` (24 clips, "
           "nothing tuned on it) and the seven shared videos through `t2f-live`.", ""]
    if t_h and t_c:
        def ratios(t):
            r = {x["name"]: x for x in t["rows"]}
            gt, ours, base = r.get("gt_validation"), r.get("ours_retarget"), r.get("baseline_retarget")
            if not (gt and ours and base):
                return None
            raw = ours.get("raw_foot_sliding_m_s")
            return (ours["fid"] / base["fid"], ours["foot_sliding_m_s"] / gt["foot_sliding_m_s"],
                    ours.get("paw_accel_median_m_s2", float("nan")) / max(gt.get("paw_accel_median_m_s2", 1e-9), 1e-9),
                    ours["fid"], base["fid"], raw, None if raw is None else raw / gt["foot_sliding_m_s"])
        rh, rc = ratios(t_h), ratios(t_c)
        out += ["| Table 3 (gamma = 1) | human (tuning) | human_check (untuned) | goal |", "|---|---|---|---|"]
        if rh and rc:
            out += [f"| FID ours / baseline | {rh[3]:.2f} / {rh[4]:.2f} = **{rh[0]:.2f}** | {rc[3]:.2f} / {rc[4]:.2f} = **{rc[0]:.2f}** | <= 0.5 |",
                    f"| foot sliding ours / GT | {rh[1]:.2f}x | {rc[1]:.2f}x | <= 1.4x |",
                    f"| paw acceleration median ours / GT | {rh[2]:.2f}x | {rc[2]:.2f}x | <= 2x |"]
            ms = [{x["name"]: x for x in t["rows"]} for t in (t_h, t_c)]
            if all(m["ours_retarget"].get("content_floor") for m in ms):
                cell = [f"{m['ours_retarget']['content_floor']['fid']:.2f} (ours / baseline at it: "
                        f"{m['ours_retarget']['content_floor']['fid'] / m['baseline_retarget']['fid']:.2f})"
                        for m in ms]
                out.append(f"| content floor: FID of real MANN windows with ours' mix of speed and root height | "
                           f"{cell[0]} | {cell[1]} | - |")
            if rh[5] is not None and rc[5] is not None:
                out.append(f"| raw network output's sliding (no smoothing, pinning or grounding) | {rh[5]:.3f} m/s "
                           f"({rh[6]:.2f}x) | {rc[5]:.3f} m/s ({rc[6]:.2f}x) | - |")
            out.append("")
    tr = {k: _load(d, f) for k, f in (("human", "transfer.json"), ("check", "transfer_check.json"))}
    if all(tr.values()):
        def passed(t):
            rows = t["rows"]
            return f"{sum(r['check_passed'] is True for r in rows)} of {sum(r['check_passed'] is not None for r in rows)}"
        out += [f"`t2f-eval transfer` behaviour checks (each with the whole-dog check): human {passed(tr['human'])} pass, "
                f"human_check {passed(tr['check'])} ([the check set's table](results/transfer_check.md)).", ""]
    out += ["| `t2f-eval plausibility` | clips | t2f-sim verdicts | residual force median / max (body weights) | "
            "most frames off the floor | clips over 5 % off the floor | most frames hovering (off the floor "
            "longer than ballistic) |", "|---|---|---|---|---|---|---|",
            _plaus_line("human (tuning)", p["human"]), _plaus_line("human_check (untuned)", p["check"]),
            _plaus_line("videos + demo (`t2f-live`)", p["live"]), "",
            "Goals: no fail, residual force median <= 0.10 and max <= 0.35; at most 5 % of frames with no paw "
            "within 3 cm of the floor outside ballistic flights (a jump's flight is off the floor by nature).", ""]
    vm = _load(d, "video_modes.json")
    videos = vm["videos"] if vm else {f.stem[len("live_"):]: _load(d, f.name) for f in sorted(d.glob("live_*.json"))}
    if videos:
        out += ["Modes over time on the videos (`t2f-live`, auto mode) beside what the person does:", "",
                "| video | dog modes (s) | the person |", "|---|---|---|"]
        for name, j in videos.items():
            modes = ", ".join(f"{m['mode']} {m['start_s']:.1f}-{m['end_s']:.1f}" for m in j.get("modes", [])
                              if m["end_s"] - m["start_s"] >= 0.2)
            out.append(f"| {name} | {modes} | {VIDEO_CONTENT.get(name, '')} |")
        out.append("")
    sheets = ("walk", "run", "jump", "sit", "lie", "puppeteer", "both", "look")
    out += ["Contact sheets (MuJoCo; `make sheets`), one per behaviour:", ""]
    out += [f"![{n}](img/sheet_{n}.png)" for n in sheets] + [""]
    return out


def bench_section(g, live) -> list[str]:
    out = []
    if g:
        phys = {True: ", physics guidance on", False: ", no physics guidance"}.get(g.get("physics"), "")
        out += ["## Speed on this 2-core CPU (`make bench`)", "",
                f"Generator, batch 1, {g['ddim_steps']} DDIM steps, {g['threads']} torch thread(s), runtime "
                f"{g.get('runtime', 'torch')}{phys}, median of {g['windows']} windows "
                f"(stage 1 {g['stage1_params']:,} parameters, stage 2 {g['stage2_params']:,}):", "",
                "| | p50 ms | p90 ms |", "|---|---|---|",
                f"| stage 1 | {g['stage1_ms_p50']:.1f} | {g['stage1_ms_p90']:.1f} |",
                f"| stage 2 | {g['stage2_ms_p50']:.1f} | {g['stage2_ms_p90']:.1f} |",
                f"| both (one 32-frame window) | **{g['window_ms_p50']:.1f}** | {g['window_ms_p90']:.1f} |", "",
                f"10 s autoregressive rollout: {g['rollout_10s_wall_s']:.2f} s wall (paper: 203 ms per window, a 10 s clip "
                "in ~4 s, on an RTX 4090).", ""]
        rt = g.get("runtimes") or {}
        if len(rt) > 1:
            out += ["Both stages per window by runtime: " + ", ".join(
                f"{k} {v['window_ms_p50']:.1f} ms p50" for k, v in rt.items()) + ".", ""]
        ul = g.get("under_load")
        if ul:
            out += [f"With a busy core beside it (`{ul['busy']}`): {ul['window_ms_p50']:.1f} ms per window "
                    f"({ul['window_slowdown']:.2f}x), retarget {ul['retarget_wall_s']:.2f} s "
                    f"({ul['retarget_slowdown']:.2f}x).", ""]
        if "retarget_wall_s" in g:
            out += [f"Retargeting the first {g['retarget_seconds']:.0f} s of `{Path(g['retarget_clip']).name}` as "
                    f"`t2f-retarget` does (auto mode, smoothing and paw pinning, {g.get('retarget_threads', g['threads'])} thread(s)): "
                    f"**{g['retarget_wall_s']:.2f} s** (bar: 4 s).", ""]
    if live:
        b = live["budget_ms_per_input_s"]
        rounds = live.get("rounds", {})

        def spread(run: str, key: str, digits: int = 2) -> str:
            """A paced figure's range over the rounds (the figure itself is their median)."""
            v = rounds.get(run, {}).get(key)
            return f" ({min(v):.{digits}f}-{max(v):.{digits}f})" if v and len(v) > 1 else ""
        n = len(rounds.get("paced", {}).get("realtime_factor", [])) or 1
        med = f" (paced figures: the median of {n} rounds, range in brackets)" if n > 1 else ""
        out += [f"Live pipeline on `{Path(live['video']).name}` ({live['input_fps']:.1f} fps, pose runtime "
                f"{live['pose_runtime']}){med}: realtime factor **{live['realtime_factor']:.2f}**; paced like a camera: "
                f"latency p50 **{live['latency_s_p50']:.2f} s**{spread('paced', 'latency_s_p50')}, p95 "
                f"{live['latency_s_p95']:.2f} s{spread('paced', 'latency_s_p95')}, {live['dropped_frames_paced']} "
                f"frames dropped. Budget per second of input: pose {b['pose_ms_per_s']:.0f} ms "
                f"({live['pose_ms_p50']:.0f} ms/frame), generation {b['generation_ms_per_s']:.0f} ms "
                f"({live['gen_ms_p50']:.0f} ms/window).", ""]
        pv = live.get("paced_video")
        if pv:
            # paced, the realtime factor sits within a few thousandths of 1: three decimals, so
            # that 0.997 does not read as 1.00
            out += [f"Paced with the preview video as well (`--realtime --video`): realtime factor "
                    f"**{pv['realtime_factor']:.3f}**{spread('paced_video', 'realtime_factor', 3)}, latency p50 "
                    f"**{pv['latency_s_p50']:.2f} s**{spread('paced_video', 'latency_s_p50')}, p95 "
                    f"{pv['latency_s_p95']:.2f} s{spread('paced_video', 'latency_s_p95')}, {pv['dropped_frames']} frames "
                    f"dropped; the preview wrote {pv['preview_frames']} frames ({pv['preview_frames_dropped']} dropped) "
                    f"and rendered the dog {pv['preview_dog_renders']} times.", ""]
    return out


def memory_section(d: Path) -> list[str]:
    """bench_memory*.json (tests/memory_bench.py): peak memory over long inputs."""
    files = sorted(d.glob("bench_memory*.json"))
    if not files:
        return []
    out = ["## Memory", "",
           "Peak resident memory (the kernel's, `ru_maxrss`) of whole commands on long inputs, built from the "
           "committed fixtures by `tests/memory_bench.py` (goal: <= 500 MB for 10 minutes and an hour):", "",
           "| input | command | peak MB | MB at a quarter / at the end | growth MB/min | wall s |", "|---|---|---|---|---|---|"]
    runs = [json.loads(f.read_text()) for f in files]
    for r in runs:
        for kind, what in (("retarget", "`t2f-retarget` a looped Bandai walk"),
                           ("session", "`t2f-live` replaying a looped recorded session")):
            m = r.get(kind)
            if m:
                out.append(f"| {r['minutes']:g} min | {what} | **{m['peak_rss_mb']:.0f}** | {_f(m['rss_quarter_mb'], '.0f')} / "
                           f"{_f(m['rss_end_mb'], '.0f')} | {_f(m['growth_mb_per_min'], '.1f')} | {m['wall_s']:.0f} |")
    return out + ["", f"DDIM steps as run (memory does not depend on them; time does): "
                  + ", ".join(f"{r['steps']}" for r in runs) + ".", ""]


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
    lines += dog_section(d)
    lines += bench_section(_load(d, "bench_generator.json"), _load(d, "bench_live.json"))
    if _load(d, "bench_live_litert.json"):
        lines += bench_section(None, _load(d, "bench_live_litert.json"))
    lines += memory_section(d)
    lines += live_section(d)
    lines += ["## MuJoCo dog", "", "See [sim_report.md](sim_report.md) (retargeting, plausibility, broken motions).", ""]
    return "\n".join(lines) + "\n"
