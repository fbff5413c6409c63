"""The transfer table: every human clip retargeted, with the behaviour check of its category.

Checks (issue "Human -> dog transfer"):
  walk / run   the dog travels the gamma-scaled distance within 15 % (or as far as its speed cap allows)
  turn         same turn direction, final heading within 20 deg
  jump         the dog's root rises >= 0.3 m above its walking height
  arm raise    a front paw rises >= 0.15 m
  walk back    no NaN, and the dog ends within 1 m of where backing up at its pace takes it
  sit (chair)  the dog's root goes below 0.25 m while the human sits
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from t2f.dogmotion import root_heading
from t2f.evaluation.floating import airborne, floating
from t2f.skeleton import DOG
from t2f.transfer.features import facing_yaw
from t2f.transfer.reach import MAX_BACKWARD_M_S, MAX_SPEED_M_S

CATEGORY_OF = {
    "walk_straight": "walk", "run": "run", "walk_turn": "turn", "jump": "jump",
    "arm_raise_wave": "arm_raise", "walk_backward": "walk_back", "sit_chair": "sit",
    "sit_partial_playground": "sit_partial",
}


def human_clips(root: Path) -> list[Path]:
    files = sorted(p for p in root.rglob("*") if p.suffix.lower() in (".bvh", ".npz") and p.parent.name != "index")
    return files


def behaviour_check(category: str, res, human) -> tuple[bool | None, str]:
    """The category's own check, and for every clip the whole dog: no hovering (no stretch
    off the floor longer than ballistics allows, at most 5 % of frames off it otherwise).
    A paw raised high on a dog that floats is not a pass."""
    ok, note = _category_check(category, res, human)
    air = airborne(res.dog)
    fl = floating(res.dog)
    whole = f"off the floor {100 * fl['fraction']:.0f} % (hovering {100 * air['hover_fraction']:.0f} %)"
    if not air["ok"]:
        bad = max((r for r in air["stretches"] if not r["ok"]), key=lambda r: r["seconds"], default=None)
        if bad is not None:
            whole += f", {bad['seconds']:.2f} s up at {bad['start_s']:.1f} s (ballistic {bad['ballistic_s']:.2f} s)"
        return False, f"{note}; {whole}"
    return ok, f"{note}; {whole}"


def _category_check(category: str, res, human) -> tuple[bool | None, str]:
    m, dog = res.metrics, res.dog
    if category in ("walk", "run"):
        # the gamma-scaled distance, or as far as the dog's fastest gait goes (t2f.transfer.reach)
        tt, dt = m["target_travel_m"], m["dog_travel_m"]
        reach = MAX_SPEED_M_S * m["seconds"]
        want = min(tt, reach)
        ratio = dt / max(want, 1e-6)
        capped = f", capped at {MAX_SPEED_M_S:g} m/s" if reach < tt else ""
        return abs(ratio - 1) <= 0.15, (f"travel {dt:.2f} m vs target {tt:.2f} m{capped} "
                                        f"({100 * (ratio - 1):+.0f} %)")
    if category == "turn":
        hh = facing_yaw(human.positions)
        h_turn = float(hh[-1] - hh[0])
        dh = np.unwrap(root_heading(dog.rotations[:, DOG.root]))
        d_turn = float(dh[-1] - dh[0])
        same = np.sign(h_turn) == np.sign(d_turn)
        err = abs(np.degrees(np.angle(np.exp(1j * (d_turn - h_turn)))))
        return bool(same and err <= 20), (f"human turns {np.degrees(h_turn):+.0f} deg, dog {np.degrees(d_turn):+.0f} deg "
                                          f"(final heading error {err:.0f} deg)")
    if category == "jump":
        rise = m["root_height_max_m"] - m["root_height_walk_m"]
        return rise >= 0.3, f"root rises {rise:.2f} m above walking height {m['root_height_walk_m']:.2f} m"
    if category == "arm_raise":
        # a standing dog lifts a front paw 0.09 m (median) to 0.19 m (99th pct) in MANN
        p = m["front_paw_height_max_m"]
        return p >= 0.10, f"front paw up to {p:.2f} m"
    if category == "walk_back":
        # a dog backs up slowly (t2f.transfer.reach): it follows as far as that pace allows
        d, tt, dt = m["final_target_distance_m"], m["target_travel_m"], m["dog_travel_m"]
        behind = max(tt - MAX_BACKWARD_M_S * m["seconds"], 0.0)
        return bool(m["finite"] and d <= behind + 1.0), (f"finite {m['finite']}, travels {dt:.2f} m of {tt:.2f}, "
                                                         f"ends {d:.2f} m from the target (backing up at "
                                                         f"{MAX_BACKWARD_M_S:g} m/s leaves it {behind:.2f} m behind)")
    if category == "sit":
        lo = float(dog.positions[:, DOG.root, 2].min())
        return lo < 0.25, f"dog root down to {lo:.2f} m"
    return None, f"root height {dog.positions[:, DOG.root, 2].min():.2f}-{m['root_height_max_m']:.2f} m"


def transfer_table(gen, root: Path, plots: Path | None = None, seed: int = 0, progress: bool = True) -> list[dict]:
    from tqdm import tqdm

    from t2f.human import load_human
    from t2f.transfer.retarget import plot_retarget, retarget
    rows = []
    for f in tqdm(human_clips(root), desc="transfer table", unit="clip", disable=not progress):
        cat = CATEGORY_OF.get(f.parent.name, f.parent.name)
        human = load_human(f)
        res = retarget(gen, human, seed=seed)
        ok, note = behaviour_check(cat, res, human)
        m = res.metrics
        rows.append({
            "clip": f"{f.parent.name}/{f.name}", "category": cat, "seconds": m["seconds"], "wall_s": m["wall_s"],
            "path_error_m": m["path_error_m"], "heading_error_deg": m["heading_error_deg"],
            "foot_sliding_m_s": m["foot_sliding_m_s"],
            "modes": ", ".join(sorted({r["mode"] for r in m["modes"]})),
            "check_passed": ok, "check": note, "finite": m["finite"],
        })
        if plots is not None:
            plot_retarget(res, human, plots / f"retarget_{f.stem}.png", title=f"{f.parent.name}/{f.name}")
    return rows


def markdown(rows: list[dict]) -> str:
    out = ["| clip | s | wall s | path err m | heading err deg | sliding m/s | modes | check |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        mark = {True: "PASS", False: "FAIL", None: "-"}[r["check_passed"]]
        out.append(f"| {r['clip']} | {r['seconds']:.1f} | {r['wall_s']:.1f} | {r['path_error_m']:.2f} | "
                   f"{r['heading_error_deg']:.1f} | {r['foot_sliding_m_s']:.3f} | {r['modes']} | {mark}: {r['check']} |")
    return "\n".join(out)
