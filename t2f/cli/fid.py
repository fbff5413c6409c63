"""t2f-eval fid: FID, sliding, paw acceleration and floating of any dog clips (see FID_DOC)."""
from __future__ import annotations

import shlex
import time

import numpy as np

from capture.cliutil import doc_parser, fail, write_json
from t2f.cli.score import PROG, fmt_num, warn, write_text, collect_bvhs, load_clip
from t2f.evaluation.floating import FLOAT_THRESHOLD_M, REAL_MAX_FRACTION, REAL_MAX_LONGEST_S, floating

FID_DOC = """t2f-eval fid: FID, foot sliding, paw acceleration and floating of any dog clips, next to the ground truth.

usage: t2f-eval fid DOG.bvh ...|DIR ... [--json OUT.json] [--markdown OUT.md] [--vae PATH]
                    [--data DIR] [--stride N] [--no-gt-fid] [--threads T]

Every 32-frame window (cut every --stride frames, default 8) of the clips is encoded by the
motion VAE (t2f/checkpoints/motion_vae.pt) and the set is scored against the MANN validation
clips' windows (the reference of t2f-eval table).  Per clip and over all clips: FID (per
clip: that clip's windows alone, noisy under ~64 windows), foot sliding (t2f.metrics, m/s),
the median paw acceleration (m/s^2, a jitter readout), the floating figures (fraction of
frames with no paw within 3 cm of the floor, longest such stretch; real dogs on flat ground:
at most 3.3 %, 1.1 s), and each one's ratio to the ground truth (x GT).  The GT row: the
validation clips' own sliding / acceleration / floating; its FID is the training clips'
windows against the reference (as in Table 3; ~10 s, --no-gt-fid skips it), and the content
floor: the FID of real training windows drawn to the scored clips' mix of root speed and root
height (t2f.evaluation.fid.ContentFloor), what a perfectly natural dog doing the same would
score (the reference is mostly dogs at rest, so walks score high however real).
A folder is searched recursively for *.bvh; its unreadable or non-MANN files and clips
shorter than one window (32 frames, 0.53 s) are skipped with a warning and counted; a file
named on the command line that cannot be read or is too short is an error.  The MANN data load is cached
(T2F_CACHE, default ~/.cache/two2four; the first build takes ~20 s).

examples:
  t2f-eval fid out/walk.bvh                                   # one generated clip
  t2f-eval fid runs/live/ --json fid.json --markdown fid.md   # every BVH under a folder
  t2f-retarget ../shared/data/human/walk_straight/002_01.bvh -o /tmp/dog/walk.bvh
  t2f-eval fid /tmp/dog --no-gt-fid                          # quicker: no training-set FID
"""


def _clip_figures(m) -> dict:
    from t2f.evaluation.table import paw_accel
    from t2f.metrics import foot_sliding
    fl = floating(m)
    return {"frames": int(m.n_frames), "seconds": m.n_frames / float(m.fps), "foot_sliding_m_s": foot_sliding(m),
            "paw_accel_median_m_s2": paw_accel(m), "floating_fraction": fl["fraction"],
            "floating_longest_s": fl["longest_s"], "paws_median_height_m": fl["paws_median_height_m"]}


def _pooled(per: dict) -> dict:
    """Over clips: sliding weighted by frames, acceleration the median of the clip medians,
    floating over all frames (fraction) and the longest stretch of any clip."""
    fr = np.array([p["frames"] for p in per.values()], float)
    return {"frames": int(fr.sum()), "seconds": float(sum(p["seconds"] for p in per.values())),
            "foot_sliding_m_s": float(np.sum(fr * [p["foot_sliding_m_s"] for p in per.values()]) / fr.sum()),
            "paw_accel_median_m_s2": float(np.median([p["paw_accel_median_m_s2"] for p in per.values()])),
            "floating_fraction": float(np.sum(fr * [p["floating_fraction"] for p in per.values()]) / fr.sum()),
            "floating_longest_s": float(max(p["floating_longest_s"] for p in per.values()))}


RATIO_KEYS = ("fid", "foot_sliding_m_s", "paw_accel_median_m_s2")


def _ratios(x: dict, gt: dict) -> dict:
    return {k: (None if x.get(k) is None or not gt.get(k) else x[k] / gt[k]) for k in RATIO_KEYS}


def fid_markdown(rows: dict, overall: dict, gt: dict, meta: dict) -> str:
    def x(r, k):
        v = r.get("x_gt", {}).get(k)
        return "" if v is None else f" ({v:.1f}x)"

    lines = ["# FID and naturalness of dog clips", "",
             f"`{meta['command']}`: {meta['clips_scored']} clips scored ({meta['windows']} windows, stride "
             f"{meta['stride']}) against {meta['reference_windows']} MANN validation windows"
             + (f"; skipped {meta['n_skipped']} (see the warnings)" if meta["n_skipped"] else "")
             + f"; {meta['wall_s']:.0f} s.", "",
             ("| clip | s | windows | FID (x GT) | foot sliding m/s (x GT) | paw accel m/s² (x GT) "
             "| floating % | longest float s |"),
             "|---|---:|---:|---:|---:|---:|---:|---:|"]

    def line(name, r, bold=False):
        b = "**" if bold else ""
        fid = fmt_num(r.get("fid"), ".2f")
        lines.append(f"| {b}{name}{b} | {r['seconds']:.1f} | {r.get('windows', '-')} | {fid}{x(r, 'fid')} "
                     f"| {r['foot_sliding_m_s']:.3f}{x(r, 'foot_sliding_m_s')} "
                     f"| {r['paw_accel_median_m_s2']:.2f}{x(r, 'paw_accel_median_m_s2')} "
                     f"| {100 * r['floating_fraction']:.1f} | {r['floating_longest_s']:.2f} |")

    for n, r in rows.items():
        line(n, r)
    line(f"all {len(rows)} clips", overall, bold=True)
    line("GT validation", gt)
    fl = overall.get("content_floor")
    if fl:
        lines += ["", f"Content floor: real MANN training windows drawn to these clips' mix of root speed and root "
                  f"height score FID {fl['fid']:.2f}, what a perfectly natural dog doing the same would score "
                  f"(the reference is mostly dogs at rest); these clips are "
                  f"{overall['fid'] - fl['fid']:+.2f} above it."]
    lines += ["", "FID per clip: that clip's windows alone (noisy under ~64 windows); the pooled row is the "
              "number to compare.  GT FID: the MANN training clips against the validation reference"
              + (" (skipped: --no-gt-fid)" if gt.get("fid") is None else "") + ".  Floating: no paw within "
              f"{FLOAT_THRESHOLD_M * 100:.0f} cm of the floor (real dogs on flat ground: <= "
              f"{REAL_MAX_FRACTION * 100:.1f} %, <= {REAL_MAX_LONGEST_S:.1f} s).", ""]
    return "\n".join(lines)


def cmd_fid(a) -> int:
    import torch

    from t2f.data.mann import load_dataset
    from t2f.evaluation.fid import ContentFloor, FidScorer, Gaussian, frechet_distance
    from t2f.evaluation.vae import load_vae
    from t2f.features import WINDOW
    torch.set_num_threads(a.threads)
    if a.stride < 1:
        fail(PROG, f"--stride must be >= 1; got {a.stride}")
    t0 = time.perf_counter()
    motions, paths, skipped = {}, {}, {"unreadable": [], "too_short": []}
    for name, path, explicit in collect_bvhs(a.clips):
        try:
            m = load_clip(path)
        except ValueError as e:
            if explicit:
                fail(PROG, str(e))
            warn("fid", f"skipping {e}")
            skipped["unreadable"].append({"clip": name, "error": str(e)})
            continue
        if m.n_frames < WINDOW:
            msg = (f"{path}: {m.n_frames} frames, shorter than one {WINDOW}-frame window "
                   f"({WINDOW / m.fps:.2f} s): cannot be scored")
            if explicit:
                fail(PROG, msg)
            warn("fid", f"skipping {msg}")
            skipped["too_short"].append({"clip": name, "frames": int(m.n_frames)})
            continue
        motions[name], paths[name] = m, str(path)
    n_skip = sum(len(v) for v in skipped.values())
    if not motions:
        fail(PROG, f"no clip can be scored ({len(skipped['unreadable'])} unreadable, "
                   f"{len(skipped['too_short'])} shorter than {WINDOW} frames)")
    try:
        vae = load_vae(a.vae)
        ds = load_dataset(a.data, progress=True)
    except (FileNotFoundError, ValueError, KeyError, OSError) as e:
        fail(PROG, (str(e).strip().splitlines() or [type(e).__name__])[0])
    val = [ds.clip_names[i] for i in ds.clip_indices("val")]
    train = [ds.clip_names[i] for i in ds.clip_indices("train")]
    if not val:
        fail(PROG, f"{a.data or 'the MANN data'}: no validation clips for the reference")
    vmot = {n: ds.motion(n) for n in val}
    scorer = FidScorer(vae, vmot.values(), stride=a.stride)

    rows = {}
    feats_all = []
    for n, m in motions.items():
        f = scorer.features([m])
        feats_all.append(f)
        r = {"path": paths[n], **_clip_figures(m)}
        r["windows"] = int(f.shape[0])
        r["fid"] = frechet_distance(Gaussian.fit(f), scorer.ref) if f.shape[0] >= 2 else None
        rows[n] = r
    feats = np.concatenate(feats_all)
    overall = _pooled(rows)
    overall["windows"] = int(feats.shape[0])
    if feats.shape[0] < 2:
        fail(PROG, f"{feats.shape[0]} window in all: FID needs at least 2 (clips of at least "
                   f"{WINDOW + a.stride} frames, or a smaller --stride)")
    overall["fid"] = frechet_distance(Gaussian.fit(feats), scorer.ref)
    gt = _pooled({n: _clip_figures(m) for n, m in vmot.items()})
    gt["windows"] = scorer.ref.n
    gt["fid"] = None
    if not a.no_gt_fid and train:
        floor = ContentFloor(scorer, (ds.motion(n) for n in train))
        gt["fid"] = frechet_distance(Gaussian.fit(floor.features), scorer.ref)
        gt["fid_windows"] = int(floor.features.shape[0])
        overall["content_floor"] = floor.of(motions.values())
    for r in (*rows.values(), overall):
        r["x_gt"] = _ratios(r, gt)
    if overall["windows"] < 64:
        warn("fid", f"only {overall['windows']} windows: FID is biased upward with fewer windows than "
                     f"feature dimensions (64); compare it only with sets of similar size")
    meta = {"command": getattr(a, "command_line", None) or shlex.join(["t2f-eval", "fid", *a.clips]),
            "clips_scored": len(rows), "windows": overall["windows"], "stride": a.stride,
            "reference_windows": scorer.ref.n, "validation_clips": val, "vae": a.vae or "t2f/checkpoints/motion_vae.pt",
            "vae_val": vae.info.get("val"), "n_skipped": n_skip, "wall_s": time.perf_counter() - t0}
    out = {"rows": rows, "overall": overall, "gt_validation": gt, "skipped": skipped, **meta}
    md = fid_markdown(rows, overall, gt, meta)
    print(md, end="")
    if a.json:
        write_json(a.json, out)
    if a.markdown:
        write_text(a.markdown, md)
    return 0


def add_fid_parser(sub) -> None:
    s = doc_parser("fid", FID_DOC, add_to=sub, help="FID + foot sliding + floating of any dog BVHs vs ground truth")
    s.add_argument("clips", nargs="+", help="dog BVH files and/or folders (searched recursively)")
    s.add_argument("--json", default=None, help="rows, pooled row, GT row, skipped clips")
    s.add_argument("--markdown", default=None, help="write the markdown table here too")
    s.add_argument("--vae", default=None, help="motion VAE checkpoint (default t2f/checkpoints/motion_vae.pt)")
    s.add_argument("--data", default=None, help="MANN BVH folder for the reference (default ../shared/data/mann)")
    s.add_argument("--stride", type=int, default=8, help="frames between windows (default 8)")
    s.add_argument("--no-gt-fid", action="store_true", help="skip the GT FID (training clips, ~10 s)")
    s.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    s.set_defaults(fn=cmd_fid)


# --------------------------------------------------------------------------- plausibility

#: the t2f-sim numbers copied into each row (sim.report.METRICS names)
