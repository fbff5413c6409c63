"""The plausibility report: retarget a motion, run every check, compare with real MANN motion.

``evaluate`` returns an ``Evaluation`` (the numbers and the time series behind them);
``compare`` puts each number beside the same number over the ground-truth MANN windows
(``sim/mann_reference.json``) and marks it ``ok`` / ``warn`` (worse than 95 % of the real
windows) / ``fail`` (worse than every real window); ``plot`` draws the time series.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from capture.cliutil import save_figure
from sim import checks
from sim.model import DogModel, load_dog
from sim.retarget import RetargetConfig, Retargeted, retarget
from sim.rollout import RolloutConfig, pd_rollout
from t2f.convention import FPS
from t2f.dogmotion import DogMotion


@dataclass(frozen=True)
class Metric:
    name: str
    unit: str
    worse: str                       # "higher" or "lower" is worse; "" = information only
    help: str


METRICS = (
    Metric("paw_error_cm_mean", "cm", "higher", "paw keypoint to its target, mean"),
    Metric("keypoint_error_cm_mean", "cm", "", "all keypoints to their targets, mean (the two"
           " skeletons differ: a fit measure, not a plausibility one)"),
    Metric("penetration_max_cm", "cm", "higher", "deepest the motion asks the dog into the floor"
           " (paw targets below floor level, or geoms in the floor before the clean-up pass)"),
    Metric("penetration_mean_cm", "cm", "higher", "the same, mean over frames"),
    Metric("floor_lift_max_cm", "cm", "", "root lift applied by the clean-up pass"),
    Metric("nonpaw_floor_fraction", "", "higher", "frames where a non-paw body touches the floor"),
    Metric("self_collision_fraction", "", "higher", "frames with interpenetrating dog bodies"),
    Metric("self_collision_max_cm", "cm", "higher", "deepest self-collision"),
    Metric("stance_fraction", "", "", "paw-frames in stance (paw within 5 mm of the floor)"),
    Metric("paw_sliding_cm_s", "cm/s", "higher", "slip speed of paws in stance (on the floor and"
           " carrying >= 5 % of the body weight by the inverse dynamics), mean"),
    Metric("residual_force_bw", "bw", "higher", "root force no floor contact can supply, mean"),
    Metric("residual_force_bw_p95", "bw", "higher", "the same, 95th percentile over frames"),
    Metric("residual_torque_bw_m", "bw·m", "higher", "unexplained root torque / body weight"),
    Metric("root_speed_max_m_s", "m/s", "higher", "fastest root speed"),
    Metric("fall_time_s", "s", "lower", "PD-tracking rollout: time until a fall (null: never)"),
    Metric("falls_per_min", "1/min", "higher", "PD-tracking rollout: falls per minute (each"
           " followed by a restart from the reference)"),
    Metric("upright_fraction", "", "lower", "PD-tracking rollout: fraction of time upright"),
    Metric("retarget_fps", "frames/s", "", "retarget speed on this machine, one thread"),
)
METRIC_NAMES = tuple(m.name for m in METRICS)


@dataclass
class Evaluation:
    numbers: dict
    series: dict = field(default_factory=dict)     # name -> (F,) or (F, 4) arrays
    fps: float = FPS


def evaluate(motion: DogMotion, dog: DogModel | None = None,
             config: RetargetConfig | None = None, rollout: bool = True,
             rollout_config: RolloutConfig | None = None,
             progress: Callable[[Iterable], Iterable] = iter,
             retargeted: Retargeted | None = None) -> Evaluation:
    """Retarget ``motion`` (unless ``retargeted`` is given) and run every check."""
    dog = dog or load_dog()
    rt = retargeted or retarget(motion, dog, config, progress=progress)
    fps = motion.fps
    sw = checks.sweep(dog, rt.qpos, fps)
    tp = checks.target_penetration(rt.targets, dog.paw_keypoints, rt.paw_floor_m)
    pen = np.maximum(tp, rt.penetration_m)
    idr = checks.inverse_dynamics(dog, rt.qpos, fps)
    speed = checks.root_speed(rt.qpos, fps)
    n = {
        "frames": int(motion.n_frames),
        "retarget_fps": round(rt.fps, 1),
        "scale": round(rt.scale, 4),
        "paw_error_cm_mean": float(rt.paw_error_m.mean() * 100),
        "keypoint_error_cm_mean": float(rt.errors.mean() * 100),
        "penetration_max_cm": float(pen.max() * 100),
        "penetration_mean_cm": float(pen.mean() * 100),
        "floor_lift_max_cm": float(rt.lift_m.max() * 100),
        "nonpaw_floor_fraction": float(sw.nonpaw_touch.mean()),
        "nonpaw_floor_bodies": dict(sw.nonpaw_bodies.most_common(5)),
        "self_collision_fraction": float((sw.self_depth > 0).mean()),
        "self_collision_max_cm": float(sw.self_depth.max() * 100),
        "self_collision_pairs": dict(sw.self_pairs.most_common(5)),
        "stance_fraction": float(sw.stance.mean()),
        "paw_sliding_cm_s": checks.paw_sliding(sw, idr.paw_force_bw) * 100,
        "residual_force_bw": float(idr.residual_force_bw.mean()),
        "residual_force_bw_p95": float(np.percentile(idr.residual_force_bw, 95)),
        "residual_torque_bw_m": float(idr.residual_torque_bw_m.mean()),
        "root_speed_max_m_s": float(speed.max()) if len(speed) else 0.0,
        "fall_time_s": None, "falls_per_min": None, "upright_fraction": None,
    }
    loaded = idr.paw_force_bw >= checks.LOADED_BW
    series = {"penetration_cm": pen * 100, "paw_height_cm": sw.paw_height * 100,
              "paw_slip_cm_s": np.where(loaded, sw.paw_slip, np.nan) * 100,
              "paw_error_cm": rt.paw_error_m * 100,
              "residual_force_bw": idr.residual_force_bw, "support_force_bw": idr.support_force_bw}
    if rollout:
        ro = pd_rollout(dog, rt.qpos, fps, idr.tau_ff, rollout_config)
        n["fall_time_s"] = ro.fall_time_s
        n["falls_per_min"] = ro.falls / (motion.n_frames / fps / 60.0)
        n["upright_fraction"] = ro.upright_fraction
        series["tilt_deg"], series["upright"] = ro.tilt_deg, ro.upright.astype(float)
    n = {k: (round(v, 4) if isinstance(v, float) else v) for k, v in n.items()}
    return Evaluation(n, series, fps)


def compare(numbers: dict, reference: dict) -> dict:
    """numbers + "reference" (the MANN statistics of each metric), "status" (metric -> ok /
    warn: worse than 95 % of the real windows / fail: worse than all of them) and "verdict"."""
    ref = reference["metrics"]
    out_ref, status = {}, {}
    for m in METRICS:
        r, v = ref.get(m.name), numbers.get(m.name)
        if not r or r.get("n", 0) == 0 and m.name != "fall_time_s":
            continue
        out_ref[m.name] = r
        if not m.worse:
            continue
        if m.name == "fall_time_s":          # never falling is best; real windows mostly fall
            if numbers.get("upright_fraction") is None:
                continue                         # no rollout was run
            if v is None or r.get("n", 0) == 0:
                status[m.name] = "ok" if v is None else "fail"
                continue
        elif v is None:
            continue
        sign = 1.0 if m.worse == "higher" else -1.0
        status[m.name] = ("fail" if sign * (v - r["worst"]) > 1e-9 else
                          "warn" if sign * (v - r["warn"]) > 1e-9 else "ok")
    res = dict(numbers)
    res["reference"] = out_ref
    res["status"] = status
    res["verdict"] = ("fail" if "fail" in status.values() else
                      "warn" if "warn" in status.values() else "ok")
    return res


def plot(path: str | os.PathLike, ev: Evaluation, reference: dict | None = None,
         title: str = "") -> None:
    """A figure of the checks over time (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    s = ev.series
    t = np.arange(len(s["penetration_cm"])) / ev.fps
    rows = 5 if "tilt_deg" in s else 4
    fig, ax = plt.subplots(rows, 1, figsize=(9, 1.9 * rows), sharex=True)
    ref = (reference or {}).get("metrics", {})

    def refline(a, name, scale=1.0):
        if name in ref:
            a.axhline(ref[name]["p95"] * scale, ls="--", c="grey", lw=1, label="MANN p95")

    paws = ("front L", "front R", "hind L", "hind R")
    ax[0].plot(t, s["penetration_cm"], c="C3")
    refline(ax[0], "penetration_max_cm")
    ax[0].set_ylabel("penetration\n(cm)")
    for i in range(4):
        ax[1].plot(t, s["paw_height_cm"][:, i], lw=1, label=paws[i])
    ax[1].axhline(checks.STANCE_HEIGHT_M * 100, ls=":", c="k", lw=1)
    ax[1].set_ylabel("paw height\n(cm)")
    ax[1].legend(fontsize=7, ncol=4, loc="upper right")
    for i in range(4):
        ax[2].plot(t, s["paw_slip_cm_s"][:, i], ".", ms=2)
    refline(ax[2], "paw_sliding_cm_s")
    ax[2].set_ylabel("stance slip\n(cm/s)")
    ax[3].plot(t, s["residual_force_bw"], c="C4", label="residual")
    ax[3].plot(t, s["support_force_bw"], c="C2", lw=1, alpha=0.6, label="contact force")
    refline(ax[3], "residual_force_bw")
    ax[3].set_ylabel("force\n(body weights)")
    ax[3].legend(fontsize=7, loc="upper right")
    if rows == 5:
        ax[4].plot(t, s["tilt_deg"], c="C0")
        ax[4].fill_between(t, 0, s["upright"] * 90, color="C2", alpha=0.15, label="upright")
        ax[4].set_ylabel("rollout tilt\n(deg)")
        ax[4].legend(fontsize=7, loc="upper right")
    ax[-1].set_xlabel("time (s)")
    fig.suptitle(title or "MuJoCo dog plausibility", fontsize=10)
    save_figure(fig, path, dpi=80)
