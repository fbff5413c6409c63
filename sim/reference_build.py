"""Build ``sim/mann_reference.json`` from the MANN clips: the per-paw ground calibration and
every report number over real MANN windows (see sim.reference for what it holds).

usage: python -m sim.reference_build [--data ../shared/data/mann] [--out sim/mann_reference.json]
                                     [--window-frames N] [--per-clip K]
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from capture.cliutil import doc_parser
from sim.reference import CONTACT_TARGET_M, DEFAULT_DATA, REFERENCE_PATH, mann_stance_mask


def mann_paw_stance(motions) -> np.ndarray:
    from t2f.skeleton import DOG
    zs = [[] for _ in range(4)]
    for mo in motions:
        mask = mann_stance_mask(mo.positions, mo.fps)
        for i, j in enumerate(DOG.paws):
            zs[i].append(mo.positions[mask[:, i], j, 2])
    return np.array([np.percentile(np.concatenate(z), 25) for z in zs])


def calibrate_paw_offsets(dog, motions, stance: np.ndarray, rounds: int = 4) -> np.ndarray:
    from sim import checks
    from sim.floor import mujoco_paw_stance
    from sim.retarget import RetargetConfig, retarget
    off = mujoco_paw_stance(dog) - dog.scale * stance        # first guess: flat default paws
    for r in range(rounds):
        hs = [[] for _ in range(4)]
        for mo in motions:
            cfg = RetargetConfig(paw_offset_m=tuple(off), mann_paw_stance_m=tuple(stance))
            sw = checks.sweep(dog, retarget(mo, dog, cfg).qpos, mo.fps)
            mask = mann_stance_mask(mo.positions, mo.fps)
            for p in range(4):
                hs[p].append(sw.paw_height[mask[:, p], p])
        med = np.array([np.median(np.concatenate(h)) for h in hs])
        off = off - (med - CONTACT_TARGET_M)
        print(f"calibration round {r + 1}: median stance paw height (cm) "
              f"{np.round(med * 100, 2).tolist()}", file=sys.stderr)
    return off


def summarise(values: list, worse: str) -> dict:
    v = np.array([x for x in values if x is not None], dtype=float)
    if v.size == 0:
        return {"n": 0}
    s = {"n": int(v.size), "mean": float(v.mean()), "p5": float(np.percentile(v, 5)),
         "p50": float(np.median(v)), "p95": float(np.percentile(v, 95)),
         "min": float(v.min()), "max": float(v.max())}
    s["warn"], s["worst"] = ((s["p95"], s["max"]) if worse == "higher" else (s["p5"], s["min"]))
    return {k: (round(x, 4) if isinstance(x, float) else x) for k, x in s.items()}


def build(data_dir: Path, window_frames: int = 300, per_clip: int = 6) -> dict:
    from tqdm import tqdm

    from sim.clips import is_elevated, window_stats
    from sim.model import load_dog
    from sim.report import METRICS, evaluate
    from sim.retarget import RetargetConfig
    from t2f.dogmotion import load_dog_bvh
    dog = load_dog()
    paths = sorted(Path(data_dir).glob("*.bvh"))
    if not paths:
        raise FileNotFoundError(f"no MANN .bvh files in {data_dir}")
    motions = {p.stem: load_dog_bvh(p) for p in tqdm(paths, desc="load MANN")}
    skipped = [k for k, m in motions.items() if is_elevated(m)]
    motions = {k: m for k, m in motions.items() if k not in skipped}
    stance = mann_paw_stance(motions.values())
    # calibration windows: the first standing/walking 5 s of each clip
    calib = []
    for name, m in motions.items():
        for a in range(0, m.n_frames - 300 + 1, 300):
            if window_stats(m, name, a, a + 300).root_z_median > 0.4:
                calib.append(m.slice(a, a + 300))
                break
    offset = calibrate_paw_offsets(dog, calib[:12], stance)
    cfg = RetargetConfig(paw_offset_m=tuple(offset), mann_paw_stance_m=tuple(stance))
    jobs = []
    for name, m in motions.items():
        n = min(per_clip, m.n_frames // window_frames)
        for a in np.linspace(0, m.n_frames - window_frames, n).astype(int) if n else []:
            jobs.append((name, int(a), int(a) + window_frames))
    windows = []
    for name, a, b in tqdm(jobs, desc="reference windows"):
        ev = evaluate(motions[name].slice(a, b), dog, cfg)
        nums = {k: v for k, v in ev.numbers.items() if not isinstance(v, dict)}
        windows.append({"clip": name, "start": a, "stop": b, **nums})
    metrics = {m.name: summarise([w[m.name] for w in windows], m.worse or "higher")
               for m in METRICS}
    falls = [w["fall_time_s"] for w in windows]
    fell = float(np.mean([f is not None for f in falls]))
    metrics["fall_time_s"]["fell_fraction"] = round(fell, 4)
    return {"about": "report numbers over ground-truth MANN windows; built by sim/reference_build.py",
            "model": dog.summary(), "window_frames": window_frames,
            "skipped_elevated_clips": skipped,
            "mann_paw_stance_m": [round(float(x), 5) for x in stance],
            "paw_offset_m": [round(float(x), 5) for x in offset],
            "metrics": metrics, "windows": windows}


def dumps(ref: dict) -> str:
    """The reference as JSON, one line per window (keeps the committed file small)."""
    head = {k: v for k, v in ref.items() if k != "windows"}
    text = json.dumps(head, indent=1)[:-2]
    rows = ",\n  ".join(json.dumps(w, separators=(",", ":")) for w in ref.get("windows", []))
    return text + ',\n "windows": [\n  ' + rows + "\n ]\n}\n"


def main(argv: list[str] | None = None) -> int:
    ap = doc_parser("python -m sim.reference_build", __doc__)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="folder of MANN .bvh clips")
    ap.add_argument("--out", type=Path, default=REFERENCE_PATH)
    ap.add_argument("--window-frames", type=int, default=300)
    ap.add_argument("--per-clip", type=int, default=6)
    a = ap.parse_args(argv)
    ref = build(a.data, a.window_frames, a.per_clip)
    a.out.write_text(dumps(ref))
    print(f"wrote {a.out} ({len(ref['windows'])} windows)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
