"""t2f-data: the MANN dog dataset — statistics, spike plot, default poses.

usage:
  t2f-data stats [--data DIR] [--json FILE] [--plot FILE] [--no-cache]
  t2f-data spikes CLIP.bvh [--plot FILE]
  t2f-data poses [--data DIR] [-o FILE]

stats   clips, frames, minutes, root height median/min/max (m), root speed percentiles (m/s),
        contact ratio per paw, processed-cache size and build time; histograms of root height
        and speed.  Compare with the paper's Table 1: walking 0.47 m, lowest 0.05 m, jump
        peak 1.24 m.  --data DIR: any folder of BVH clips on the MANN dog skeleton (a clip
        on another skeleton is refused, saying what differs).
spikes  before/after root and paw speed of one clip with the one-frame spikes removed.
poses   re-extract the default standing / sitting start poses from the training clips.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from capture.cliutil import doc_parser, fail, save_figure, write_json
from t2f.convention import FPS


def dataset_stats(ds) -> dict:
    from t2f.skeleton import DOG, PAW_NAMES
    root = ds.positions[:, DOG.root]
    speeds, heights = [], []
    for s, n in zip(ds.clip_start, ds.clip_len):
        p = root[s:s + n]
        speeds.append(np.linalg.norm(np.gradient(p[:, :2], axis=0), axis=-1) * FPS)
        heights.append(p[:, 2])
    sp, h = np.concatenate(speeds), np.concatenate(heights)
    cache = ds.cache_path
    return {
        "clips": len(ds.clip_names), "frames": ds.n_frames, "minutes": ds.n_frames / FPS / 60.0,
        "root_height_median_m": float(np.median(h)), "root_height_min_m": float(h.min()),
        "root_height_max_m": float(h.max()),
        "root_height_p5_p95_m": [float(np.percentile(h, 5)), float(np.percentile(h, 95))],
        "speed_percentiles_m_s": {f"p{q}": float(np.percentile(sp, q)) for q in (10, 50, 90, 99)},
        "contact_ratio": {n: float(ds.contacts[:, i].mean()) for i, n in enumerate(PAW_NAMES)},
        "spike_frames_removed": int(ds.spikes_removed.sum()),
        "validation_frames_fraction": float(ds.clip_len[ds.clip_indices("val")].sum() / ds.n_frames)
        if ds.clip_indices("val") else 0.0,
        "cache_file": str(cache) if cache else None,
        "cache_mb": (cache.stat().st_size / 1e6) if cache and cache.is_file() else None,
        "cold_build_s": ds.build_seconds,
        "_h": h, "_sp": sp,
    }


def plot_stats(st: dict, path: Path) -> None:
    from t2f.plots import plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2), dpi=100)
    ax[0].hist(st["_h"], bins=80, color="tab:blue")
    for v, lab in ((0.47, "walk 0.47"), (0.05, "lowest 0.05"), (1.24, "jump 1.24")):
        ax[0].axvline(v, color="k", ls="--", lw=0.8)
        ax[0].text(v, ax[0].get_ylim()[1] * 0.9, lab, fontsize=7, rotation=90, ha="right")
    ax[0].set_xlabel("root height (m)  [dashed: paper Table 1]")
    ax[0].set_ylabel("frames")
    ax[1].hist(np.clip(st["_sp"], 0, 6), bins=80, color="tab:orange")
    ax[1].set_xlabel("root horizontal speed (m/s)")
    ax[1].set_yscale("log")
    fig.suptitle(f"MANN: {st['clips']} clips, {st['minutes']:.1f} min")
    save_figure(fig, path)


def cmd_stats(a) -> int:
    from t2f.data.mann import load_dataset
    try:
        ds = load_dataset(a.data, use_cache=not a.no_cache)
    except (FileNotFoundError, ValueError) as e:
        fail("t2f-data", str(e))
    st = dataset_stats(ds)
    pub = {k: v for k, v in st.items() if not k.startswith("_")}
    print(f"clips {pub['clips']}, frames {pub['frames']}, {pub['minutes']:.2f} min")
    print(f"root height median {pub['root_height_median_m']:.3f} m, min {pub['root_height_min_m']:.3f} m, "
          f"max {pub['root_height_max_m']:.3f} m  (paper Table 1: walk 0.47, lowest 0.05, jump 1.24)")
    print("root speed m/s " + ", ".join(f"{k} {v:.2f}" for k, v in pub["speed_percentiles_m_s"].items()))
    print("contact ratio " + ", ".join(f"{k} {v:.2f}" for k, v in pub["contact_ratio"].items()))
    print(f"spike frames removed {pub['spike_frames_removed']}; validation {100 * pub['validation_frames_fraction']:.1f} % of frames")
    if pub["cache_mb"] is not None:
        print(f"cache {pub['cache_file']} ({pub['cache_mb']:.1f} MB), cold build {pub['cold_build_s']:.1f} s")
    if a.json:
        write_json(a.json, pub)
    if a.plot:
        plot_stats(st, Path(a.plot))
    return 0


def cmd_spikes(a) -> int:
    from t2f.bvh import BvhError, read_bvh
    from t2f.convention import CM
    from t2f.data import clean
    from t2f.kinematics import fk_numpy
    from t2f.plots import plt
    from t2f.skeleton import DOG
    try:
        bvh = read_bvh(a.clip)
        order = [bvh.index(n) for n in DOG.names]
    except (FileNotFoundError, BvhError, KeyError) as e:
        fail("t2f-data", str(e))
    rot, trans = bvh.local_transforms()
    rot, trans = rot[:, order], trans[:, order]
    _, before = fk_numpy(rot, trans, DOG.parents)
    sp = clean.find_spikes(rot, trans[:, 0] * CM)
    rot2, root2 = clean.despike(rot, trans[:, 0], sp)
    trans[:, 0] = root2
    _, after = fk_numpy(rot2, trans, DOG.parents)
    if len(sp) == 0:
        print(f"no spikes in {a.clip}")
        return 0
    # show the 2 s around the largest excursion, and the clip-wide speed of that joint's child
    ang = clean._rot_angle_deg(rot[:-1], rot[1:])                       # (F-1, J) deg/frame
    t_big, j_big = max(sp.tolist(), key=lambda tj: ang[tj[0] - 1, tj[1]])
    kids = DOG.children(j_big)
    j_pos = kids[0] if kids else j_big
    lo, hi = max(0, t_big - int(FPS)), min(rot.shape[0] - 1, t_big + int(FPS))   # +-1 s
    fig, axs = plt.subplots(2, 1, figsize=(9, 5), dpi=100)
    t = np.arange(lo, hi) / FPS
    ang2 = clean._rot_angle_deg(rot2[:-1], rot2[1:])
    axs[0].plot(t, ang[lo:hi, j_big] * FPS, lw=1.5, label="before")
    axs[0].plot(t, ang2[lo:hi, j_big] * FPS, lw=1.0, label="after despiking")
    axs[0].set_ylabel(f"{DOG.names[j_big]}\nangular speed (deg/s)")
    axs[0].legend(fontsize=8)
    for p, lab in ((before, "before"), (after, "after despiking")):
        v = np.linalg.norm(np.diff(p[:, j_pos] * CM, axis=0), axis=-1) * FPS
        axs[1].plot(t, v[lo:hi], lw=1.2, label=lab)
    axs[1].set_ylabel(f"{DOG.names[j_pos]}\nspeed (m/s)")
    axs[1].set_xlabel("time (s)")
    axs[1].legend(fontsize=8)
    fig.suptitle(f"{Path(a.clip).name}: {len(sp)} spikes (frame, joint) removed; largest at "
                 f"{t_big / FPS:.2f} s")
    out = save_figure(fig, a.plot or "spikes.png")
    print(f"{len(sp)} spikes in {a.clip}; plot {out}")
    return 0


#: where the default start poses come from (training clips, frames inspected by hand)
POSE_SOURCES = {"stand": ("D1_001_KAN01_001", 300), "sit": ("D1_045_KAN01_001", 600)}


def head_offset(ds) -> np.ndarray:
    """The dog's neutral head orientation in its own heading frame: the rotation average
    (mean matrix projected onto SO(3)) of yaw(-heading) @ R_head over the training frames
    where the dog stands or walks (root above 0.4 m, slower than 0.5 m/s).  Human head
    yaw/pitch are applied on top of it (t2f.transfer): a human looking straight ahead makes the
    dog hold its head as dogs do when looking ahead, slightly nose-down."""
    from t2f.dogmotion import root_heading
    from t2f.rotations import sixd_to_matrix, yaw_matrix
    from t2f.skeleton import DOG
    acc = np.zeros((3, 3))
    for c in ds.clip_indices("train"):
        sl = slice(int(ds.clip_start[c]), int(ds.clip_start[c] + ds.clip_len[c]))
        rot = sixd_to_matrix(ds.rot6d[sl][:, [DOG.root, DOG.head]].astype(np.float64))
        p = ds.positions[sl, DOG.root]
        speed = np.linalg.norm(np.gradient(p[:, :2], axis=0), axis=-1) * FPS
        sel = (p[:, 2] > 0.4) & (speed < 0.5)
        if sel.any():
            m = yaw_matrix(-root_heading(rot[sel, 0])) @ rot[sel, 1]
            acc += m.sum(0)
    u, _, vt = np.linalg.svd(acc)
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return r


def cmd_poses(a) -> int:
    from t2f.data.mann import load_dataset
    from t2f.rollout import POSES_FILE
    from t2f.rotations import sixd_to_matrix
    ds = load_dataset(a.data)
    out = {}
    for kind, (clip, f) in POSE_SOURCES.items():
        s = ds.clip(clip).start + f
        out[f"{kind}_pos"] = ds.positions[s:s + 2].astype(np.float32)
        out[f"{kind}_rot"] = sixd_to_matrix(ds.rot6d[s:s + 2].astype(np.float64)).astype(np.float32)
        out[f"{kind}_contacts"] = ds.contacts[s:s + 2]
        print(f"{kind}: {clip} frame {f}, root height {ds.positions[s, 0, 2]:.3f} m, contacts {ds.contacts[s]}")
    out["head_offset"] = head_offset(ds).astype(np.float32)
    print("head offset (dog neutral head orientation in its heading frame):\n", np.round(out["head_offset"], 3))
    path = Path(a.output or POSES_FILE)
    np.savez(path, **out)
    print(f"wrote {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = doc_parser("t2f-data", __doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("stats", help="dataset statistics (JSON + histogram PNG)")
    s.add_argument("--data", default=None,
                   help="folder of BVH clips on the MANN dog skeleton (default ../shared/data/mann)")
    s.add_argument("--json", default=None)
    s.add_argument("--plot", default=None)
    s.add_argument("--no-cache", action="store_true", help="rebuild, do not read or write the cache")
    s.set_defaults(fn=cmd_stats)
    s = sub.add_parser("spikes", help="before/after speed plot of despiking one clip")
    s.add_argument("clip")
    s.add_argument("--plot", default=None)
    s.set_defaults(fn=cmd_spikes)
    s = sub.add_parser("poses", help="re-extract the default start poses")
    s.add_argument("--data", default=None)
    s.add_argument("-o", "--output", default=None)
    s.set_defaults(fn=cmd_poses)
    a = ap.parse_args(argv)
    return a.fn(a)


if __name__ == "__main__":
    sys.exit(main())
