"""Live-pipeline benchmark: does t2f-live keep up with a 30 fps camera on this machine?

usage: python -m sim.live.bench [--video ../shared/data/video/gvhmr_tennis.mp4] [--json FILE]
                                [--pose-runtime cv2|litert] [--rounds N]

examples:
  python -m sim.live.bench --pose-runtime litert --json b.json
  python -m sim.live.bench --pose-runtime litert --rounds 5    # the paced runs 5 times: median, range

Three runs of the real pipeline on a shared video (BlazePose -> 3D human -> both diffusion
stages): (1) as fast as possible, giving the realtime factor (seconds of dog generated per
wall second, sim.live.pipeline.Stats); (2) paced at the video's own frame rate like a camera
(--realtime), giving end-to-end latency (a dog frame's output time minus the capture time of
the human frame of the same moment: the receding horizon's commit plus compute and queueing)
and dropped frames; (3) paced with the preview video as well (--realtime --video), as issues
13 and 14 measure it.  Prints the per-stage budget per second of input.  ``--rounds N`` repeats
the two paced runs N times and reports each figure's median and range: on a shared 2-core VM the
same run's generation time moves by up to 1.5x from one minute to the next, so one round says
little about the next.
"""
from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

from capture.cliutil import doc_parser, fail, int_in, write_json
from t2f.data import SHARED_DIR

DEFAULT_VIDEO = SHARED_DIR / "data" / "video" / "gvhmr_tennis.mp4"
#: the figures a run repeated ``--rounds`` times reports as medians (and ranges); dropped
#: frames as the worst round's
ROUND_KEYS = ("realtime_factor", "latency_s_p50", "latency_s_p95", "gen_ms_p50", "gen_busy_fraction", "pose_ms_p50",
              "dropped_frames")


def main(argv: list[str] | None = None) -> int:
    ap = doc_parser("python -m sim.live.bench", __doc__)
    ap.add_argument("--video", default=str(DEFAULT_VIDEO))
    ap.add_argument("--json", default=None)
    ap.add_argument("--pose-runtime", default="cv2", choices=("cv2", "litert"))
    ap.add_argument("--rounds", type=int_in(1, 50), default=1, help="paced runs, each N times (default 1)")
    a = ap.parse_args(argv)
    if not Path(a.video).is_file():
        fail("bench_live", f"{a.video}: no such video (the shared videos live in ../shared/data/video)")
    from sim.live.cli import main as live
    res, rounds = {}, {"paced": [], "paced_video": []}
    with tempfile.TemporaryDirectory() as d:
        runs = [("fast", [])] + [(name, extra) for _ in range(a.rounds) for name, extra in (
            ("paced", ["--realtime"]), ("paced_video", ["--realtime", "--video", str(Path(d) / "preview.mp4")]))]
        for name, extra in tqdm(runs, desc="bench_live", unit="run", leave=False):
            out = Path(d) / f"{name}.json"
            rc = live(["--source", a.video, "--json", str(out), "--quiet", "--pose-runtime", a.pose_runtime, *extra])
            if rc != 0:
                return rc
            res[name] = json.loads(out.read_text())
            if name in rounds:
                rounds[name].append(res[name])
    # each paced figure over the rounds, and its median: the figures below (dropped frames: the
    # worst round's)
    per = {name: {k: [r[k] for r in rs] for k in ROUND_KEYS} for name, rs in rounds.items()}
    med = {name: {k: float(np.median(v)) for k, v in vals.items()} for name, vals in per.items()}
    if a.rounds > 1:
        for name, rs in rounds.items():
            res[name] = {**rs[-1], **med[name], "dropped_frames": max(per[name]["dropped_frames"])}
    f, p, pv = res["fast"], res["paced"], res["paced_video"]
    fps = f["input_fps"]
    budget = {
        "pose_ms_per_s": (f["pose_ms_p50"] or 0) * fps,
        "generation_ms_per_s": (f["gen_ms_p50"] or 0) * 2.0,     # one window per 0.5 s (unpaced: commit 30)
    }
    summary = {
        "video": a.video, "pose_runtime": a.pose_runtime, "input_fps": fps,
        "realtime_factor": f["realtime_factor"], "latency_s_p50": p["latency_s_p50"],
        "latency_s_p95": p["latency_s_p95"], "dropped_frames_paced": p["dropped_frames"],
        "paced_video": {k: pv[k] for k in ("realtime_factor", "latency_s_p50", "latency_s_p95",
                                           "dropped_frames", "preview_frames", "preview_frames_dropped",
                                           "preview_dog_renders", "preview_dog_held")},
        "pose_ms_p50": f["pose_ms_p50"], "gen_ms_p50": f["gen_ms_p50"], "budget_ms_per_input_s": budget,
        "runs": res,
    }
    if a.rounds > 1:
        summary["rounds"] = per
        for name, vals in per.items():
            print(f"{name}, {a.rounds} rounds: " + "; ".join(
                f"{k} {med[name][k]:.3f} ({min(v):.3f}..{max(v):.3f})" for k, v in vals.items()))
    print(f"input {fps:.1f} fps; realtime factor {f['realtime_factor']:.2f} (>= 1 keeps up); "
          f"paced latency p50 {p['latency_s_p50']:.2f} s, p95 {p['latency_s_p95']:.2f} s, dropped {p['dropped_frames']}")
    print(f"paced with --video: realtime factor {pv['realtime_factor']:.2f}, latency p50 {pv['latency_s_p50']:.2f} s, "
          f"p95 {pv['latency_s_p95']:.2f} s, dropped {pv['dropped_frames']}; preview {pv['preview_frames']} frames "
          f"({pv['preview_frames_dropped']} dropped), the dog rendered {pv['preview_dog_renders']} times")
    print(f"budget per second of input on 2 cores: pose {budget['pose_ms_per_s']:.0f} ms "
          f"({f['pose_ms_p50']:.0f} ms x {fps:.0f} frames), generation {budget['generation_ms_per_s']:.0f} ms "
          f"({f['gen_ms_p50']:.0f} ms x 2 windows)")
    if a.json:
        write_json(a.json, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
