"""Measure the MuJoCo dog pipeline and write docs/sim_report.md (+ docs/img/*.png).

    python -m sim.benchmark [--data ../shared/data/mann] [--docs docs]

* five MANN windows picked by behaviour (``sim.clips``: walk, trot, sit, lie, jump), each
  retargeted our way and the naive way (``sim.retarget.naive_config``), every report number;
* the four deliberately broken versions of the walk window, with their verdicts;
* retarget speed (frames/s, one thread) for 1 and 2 QP steps per frame;
* a frame grid read back from the offscreen mp4 of each window, and the checks plot of the walk.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

READING = """## Reading this

- "ours" on real MANN motion should be ok or warn; a warn on the fastest trot / highest jump only
  says that window is at the edge of the real distribution (the reference is 169 real 5 s
  windows, `sim/mann_reference.json`, built by `python -m sim.reference_build`).
- The lie window fails on paw error and mean penetration: the MANN dog lies flatter (Hips 6 cm
  above the floor) than the MuJoCo dog's collision body allows (torso ellipsoid 11 cm half
  height), so the floor keeps the body ~2 cm higher than the targets. A real limit of mapping
  this skeleton onto this model, not noise.
- The PD-tracking rollout has no balance controller: even real walks tip over after ~1 s
  (median first fall 0.9 s over the reference), so read `falls_per_min` and
  `upright_fraction` (with restarts) relative to the reference, and trust the inverse-dynamics
  residual more: it is the check that separates floating, jittering and teleporting motion
  from real motion by an order of magnitude.
- Self-collisions are frequent in real motion too (the suite's torso ellipsoid touches the
  thigh capsules): the number is there to compare, not to pass.
- Naive retargeting puts the sitting / lying dog 10-18 cm into the floor and the walking dog
  ~2-3 cm; ours keeps every window under 2.5 cm (the floor is a constraint inside the IK, the
  remainder is lifted out).
"""

COLUMNS = (("paw_error_cm_mean", "paw err cm"), ("penetration_max_cm", "pen. max cm"),
           ("penetration_mean_cm", "pen. mean cm"), ("nonpaw_floor_fraction", "non-paw floor"),
           ("self_collision_fraction", "self-coll."), ("paw_sliding_cm_s", "slide cm/s"),
           ("residual_force_bw", "resid. bw"), ("residual_force_bw_p95", "resid. p95 bw"),
           ("root_speed_max_m_s", "root max m/s"), ("fall_time_s", "fall s"),
           ("falls_per_min", "falls/min"), ("upright_fraction", "upright"))


def _fmt(v) -> str:
    if v is None:
        return "never"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"
    return str(v)


def _row(label: str, n: dict, status: dict | None = None) -> str:
    cells = []
    for k, _ in COLUMNS:
        c = _fmt(n.get(k))
        if status and status.get(k) == "fail":
            c = f"**{c}** ✗"
        elif status and status.get(k) == "warn":
            c = f"{c} (!)"
        cells.append(c)
    return f"| {label} | " + " | ".join(cells) + " |"


def _header(first: str) -> list[str]:
    return [f"| {first} | " + " | ".join(h for _, h in COLUMNS) + " |",
            "|---|" + "---|" * len(COLUMNS)]


def frame_grid_from_video(mp4: Path, n: int = 6) -> list[np.ndarray]:
    import cv2
    cap = cv2.VideoCapture(str(mp4))
    total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    out = []
    for f in np.linspace(0, total - 1, n).astype(int):
        cap.set(cv2.CAP_PROP_POS_FRAMES, int(f))
        ok, bgr = cap.read()
        if ok:
            out.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    cap.release()
    return out


def save_small_png(path: Path, rgb: np.ndarray, colors: int = 96) -> None:
    """A palette PNG (keeps docs images small)."""
    from PIL import Image
    Image.fromarray(rgb).quantize(colors=colors, method=Image.Quantize.MEDIANCUT).save(
        path, optimize=True)


def size_ratios(dog, motions) -> dict:
    """MuJoCo / MANN size by three measures: summed limb lengths (what retargeting uses), the
    standing hip-joint height, and the hip-to-neck length (MANN: median over standing frames)."""
    import mujoco

    from t2f.skeleton import DOG
    d = dog.new_data()
    mujoco.mj_kinematics(dog.model, d)
    kp = dict(zip(dog.keypoint_names, dog.keypoints(d)))
    p = np.concatenate([m.positions[m.positions[:, 0, 2] > 0.42] for m in motions])
    hip = np.median(p[:, [DOG.index("LeftUpLeg"), DOG.index("RightUpLeg")], 2])
    neck = np.median(np.linalg.norm(p[:, DOG.index("Neck")] - p[:, DOG.index("Hips")], axis=-1))
    mj_neck = np.linalg.norm(d.xpos[dog.model.body("C_7").id] - d.xpos[dog.pelvis])
    return {"limb_length": round(dog.scale, 3),
            "standing_hip_height": round(float(kp["LeftUpLeg"][2] / hip), 3),
            "pelvis_to_neck": round(float(mj_neck / neck), 3)}


def metric_table() -> list[str]:
    from sim.report import METRICS
    out = ["| number | unit | worse when | what |", "|---|---|---|---|"]
    for m in METRICS:
        out.append(f"| `{m.name}` | {m.unit} | {m.worse or '(info)'} | {m.help} |")
    return out


def main(argv: list[str] | None = None) -> int:
    from sim.reference import DEFAULT_DATA
    ap = argparse.ArgumentParser(prog="python -m sim.benchmark", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--docs", type=Path, default=Path(__file__).resolve().parents[1] / "docs")
    a = ap.parse_args(argv)
    from sim import broken
    from sim.clips import pick_windows
    from sim.model import load_dog
    from sim.reference import load_reference
    from sim.render import frame_grid, write_video
    from sim.report import compare, evaluate, plot
    from sim.retarget import RetargetConfig, naive_config, retarget
    from t2f.dogmotion import load_dog_bvh

    img = a.docs / "img"
    img.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    dog = load_dog()
    ref = load_reference()
    wins = pick_windows(a.data)
    sizes = size_ratios(dog, [load_dog_bvh(p) for p in sorted(Path(a.data).glob("*.bvh"))[:12]])
    lines = ["# MuJoCo dog: retargeting and plausibility, measured", "",
             "Written by `python -m sim.benchmark` (one CPU thread of this 2-core machine, "
             "shared with a training run, so speeds are conservative). Model: "
             + json.dumps(dog.summary()) + ".", "",
             "Size MuJoCo / MANN: " + ", ".join(f"{k.replace('_', ' ')} {v}"
                                                  for k, v in sizes.items())
             + ". The retarget scale is the limb-length ratio (legs must reach the paw "
             "targets); the MuJoCo dog stands on straighter legs, hence the larger height "
             "ratio.", "",
             "## Five MANN windows (5 s each), ours vs naive retarget", "",
             "Windows picked by `sim.clips` rules on root speed / height:", ""]
    for name, w in wins.items():
        lines.append(f"- **{name}**: {w['clip']} frames {w['start']}-{w['stop']} (median root "
                     f"speed {w['speed_median']:.2f} m/s, root height {w['root_z_median']:.2f} m,"
                     f" max {w['root_z_max']:.2f} m, nose {w['nose_z_median']:.2f} m)")
    lines += ["", "Naive = MANN metres as they are (scale 1), no ground calibration, no posture "
              "regularisation, no floor in the IK, no floor clean-up (same keypoint tasks, joint "
              "limits, solver). Status marks compare with the MANN reference windows "
              "(✗ worse than every real window, (!) worse than 95 %).", ""]
    lines += _header("window")
    grids, results = [], {}
    for name, w in wins.items():
        m = load_dog_bvh(Path(a.data) / f"{w['clip']}.bvh").slice(w["start"], w["stop"])
        for label, cfg in (("ours", RetargetConfig()), ("naive", naive_config())):
            rt = retarget(m, dog, cfg)
            ev = evaluate(m, dog, cfg, retargeted=rt)
            res = compare(ev.numbers, ref)
            results[f"{name}/{label}"] = res
            lines.append(_row(f"{name} {label}", res, res["status"]))
            if label == "ours":
                with tempfile.TemporaryDirectory() as tmp:
                    mp4 = Path(tmp) / f"{name}.mp4"
                    write_video(mp4, rt.qpos, m.fps, dog, 320, 240)
                    grids.append(frame_grid(frame_grid_from_video(mp4, 6), cols=6, scale=0.6))
                if name == "walk":
                    plot(img / "sim_checks_walk.png", ev, ref, title="walk window: ours")
                    walk = m
            print(f"{name} {label}: {res['verdict']}", file=sys.stderr)
    save_small_png(img / "sim_frames.png", np.concatenate(grids, axis=0))
    lines += ["", "MANN reference (all windows): " + ", ".join(
        f"{h} mean {_fmt(ref['metrics'][k].get('mean'))} / p95 {_fmt(ref['metrics'][k].get('p95'))}"
        for k, h in COLUMNS if ref["metrics"].get(k, {}).get("n")), ""]
    lines += ["## Broken versions of the walk window", ""] + _header("motion")
    lines.append(_row("walk (real)", results["walk/ours"], results["walk/ours"]["status"]))
    for label, fn in broken.BROKEN.items():
        res = compare(evaluate(fn(walk), dog).numbers, ref)
        results[f"broken/{label}"] = res
        fails = [k for k, s in res["status"].items() if s == "fail"]
        lines.append(_row(f"{label} → **{res['verdict']}** ({', '.join(fails)})", res,
                          res["status"]))
    lines += ["", "## Retarget speed", "", "| QP steps / frame | frames/s | paw err cm |",
              "|---|---|---|"]
    long = load_dog_bvh(Path(a.data) / f"{wins['walk']['clip']}.bvh")
    long = long.slice(0, min(long.n_frames, 1200))
    for it in (1, 2):
        rt = retarget(long, dog, RetargetConfig(iterations=it, max_iterations=max(6, it)))
        lines.append(f"| {it} (up to 6 when a paw is > 1 cm off) | {rt.fps:.0f} | "
                     f"{rt.paw_error_m.mean() * 100:.2f} |")
    lines += ["", READING.rstrip(), "", "## The numbers", ""] + metric_table()
    lines += ["", "![frames](img/sim_frames.png)", "",
              "Rows: walk, trot, sit, lie, jump (offscreen EGL video, follow camera).", "",
              "![checks](img/sim_checks_walk.png)", "",
              f"Total time {time.perf_counter() - t0:.0f} s."]
    (a.docs / "sim_report.md").write_text("\n".join(lines) + "\n")
    (a.docs / "sim_report.json").write_text(json.dumps(results, indent=1, default=float) + "\n")
    print(f"wrote {a.docs / 'sim_report.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
