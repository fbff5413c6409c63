"""t2f-eval plausibility: t2f-sim verdicts over a folder of dog clips (see PLAUSIBILITY_DOC).

Every clip runs through ``t2f-sim`` as a subprocess: t2f never imports sim (the layer above),
and a subprocess isolates MuJoCo / GL state and memory per clip, so one bad clip costs one row."""
from __future__ import annotations

import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from capture.cliutil import doc_parser, fail, write_json
from t2f.cli.score import PROG, fmt_num, write_text, collect_bvhs, load_clip
from t2f.evaluation.floating import FLOAT_THRESHOLD_M, REAL_MAX_FRACTION, REAL_MAX_LONGEST_S, airborne, floating

PLAUSIBILITY_DOC = """t2f-eval plausibility: t2f-sim verdicts, residual forces and floating over a folder of dog BVHs.

usage: t2f-eval plausibility DIR|DOG.bvh ... [--json OUT.json] [--markdown OUT.md]
                             [--reports DIR] [--no-rollout] [--naive] [--start F] [--frames N]
                             [--jobs N] [--timeout S]

Each clip runs through `t2f-sim CLIP --report R.json` in its own process (MuJoCo retarget,
floor / collision / sliding checks, inverse-dynamics residual force, PD-tracking rollout).
The table has one row per clip: the sim verdict (ok / warn: worse than 95 % of real MANN
windows / fail: worse than all / error: the clip or the sim failed), the metrics that were
not ok, the residual root force (body weights, mean and p95), penetration, paw sliding, the
rollout's fall time, and the floating figures from the BVH positions (no sim: fraction of
frames with no paw within 3 cm of the floor and the longest such stretch; real dogs on flat
ground: at most 3.3 %, 1.1 s; above that the row is marked "float").  The summary counts
ok / warn / fail / error and gives the residual force's median / p95 / max over clips.
Timing on the 2-core machine: ~10 s per 5 s clip without the rollout, ~13 s with it (mostly
start-up); the rollout is on by default (it adds the fall metrics); --no-rollout skips it.
--jobs N runs N clips at once (default 1: the machine's 2 cores are shared).
The JSON (default plausibility.json; {"rows", "summary", "complete"}) is rewritten after each
clip, so Ctrl-C (exit 130) keeps the rows done; each clip's full t2f-sim report and log go
to --reports (default: <json stem>_reports/ beside the JSON).  The markdown is printed.

examples:
  t2f-eval plausibility /tmp/dog                              # every BVH under /tmp/dog
  t2f-eval plausibility /tmp/dog --no-rollout --jobs 2 --markdown plaus.md
  t2f-eval plausibility runs/live --frames 600 --json runs/live/plausibility.json
"""


# --------------------------------------------------------------------------- shared helpers


SIM_KEYS = ("frames", "residual_force_bw", "residual_force_bw_p95", "residual_torque_bw_m", "penetration_max_cm",
            "paw_sliding_cm_s", "nonpaw_floor_fraction", "self_collision_fraction", "paw_error_cm_mean",
            "fall_time_s", "falls_per_min", "upright_fraction")
VERDICTS = ("ok", "warn", "fail", "error")


def _report_name(name: str) -> str:
    return name.replace(os.sep, "__").replace("/", "__").removesuffix(".bvh").removesuffix(".BVH")


def _last_error(log: Path, rc: int) -> str:
    try:
        lines = [ln.strip() for ln in log.read_text(errors="replace").replace("\r", "\n").splitlines() if ln.strip()]
    except OSError:
        lines = []
    errs = [ln for ln in lines if "error:" in ln]
    if errs:
        return errs[-1]
    tb = [ln for ln in lines if not ln.startswith(("retarget", "inverse", "rollout")) or "Error" in ln]
    return f"t2f-sim exited {rc}" + (f": {tb[-1]}" if tb else "")


def sim_row(name: str, path: Path, report: Path, log: Path, rc: int, wall: float, fl: dict) -> dict:
    import json
    row = {"clip": name, "path": str(path), "report": str(report), "log": str(log), "sim_wall_s": wall, **fl}
    if rc == 0 and report.is_file():
        try:
            rep = json.loads(report.read_text())
        except (OSError, ValueError) as e:
            return {**row, "verdict": "error", "error": f"{report}: unreadable report ({e})"}
        status = rep.get("status", {})
        row.update({k: rep.get(k) for k in SIM_KEYS})
        row.update({"verdict": rep.get("verdict", "error"), "status": status,
                    "not_ok": {k: v for k, v in status.items() if v != "ok"}})
        return row
    return {**row, "verdict": "error", "error": _last_error(log, rc) if rc != 0 else "t2f-sim wrote no report"}


def _float_figures(m) -> dict:
    """Floating from the BVH alone: off the floor at all (a ballistic flight included), and
    hovering (off the floor longer than a throw of that height stays up, t2f.evaluation.floating)."""
    fl, air = floating(m), airborne(m)
    return {"seconds": m.n_frames / float(m.fps), "floating_fraction": fl["fraction"],
            "floating_longest_s": fl["longest_s"], "paws_median_height_m": fl["paws_median_height_m"],
            "floats": fl["fraction"] > REAL_MAX_FRACTION or fl["longest_s"] > REAL_MAX_LONGEST_S,
            "hover_fraction": air["hover_fraction"], "airborne_ok": air["ok"]}


def plausibility_summary(rows: list[dict], n_total: int) -> dict:
    """Verdict counts, the residual force (each clip's mean) over clips, how often each metric
    was not ok, and the floating extremes."""
    res = np.array([r["residual_force_bw"] for r in rows if r.get("residual_force_bw") is not None], float)
    not_ok: dict[str, dict] = {}
    for r in rows:
        for k, v in r.get("not_ok", {}).items():
            c = not_ok.setdefault(k, {"warn": 0, "fail": 0})
            c[v] = c.get(v, 0) + 1
    fl = [r for r in rows if r.get("floating_fraction") is not None]
    out = {"clips": n_total, "done": len(rows), "counts": {v: sum(r["verdict"] == v for r in rows) for v in VERDICTS},
           "residual_force_bw": None, "not_ok_metrics": dict(sorted(not_ok.items())), "floating": None}
    if len(res):
        out["residual_force_bw"] = {"median": float(np.median(res)), "p95": float(np.percentile(res, 95)),
                                    "max": float(res.max()), "n": len(res)}
    if fl:
        out["floating"] = {"fraction_max": max(r["floating_fraction"] for r in fl),
                           "hover_fraction_max": max(r.get("hover_fraction", 0.0) for r in fl),
                           "clips_not_ballistic": sum(not r.get("airborne_ok", True) for r in fl),
                           "longest_s_max": max(r["floating_longest_s"] for r in fl),
                           "clips_above_real": sum(bool(r["floats"]) for r in fl),
                           "real_max_fraction": REAL_MAX_FRACTION, "real_max_longest_s": REAL_MAX_LONGEST_S}
    return out


def _plausibility_line(r: dict) -> str:
    fl = ("-", "-", "-")
    if r.get("floating_fraction") is not None:
        mark = " float" if r["floats"] else ""
        hov = r.get("hover_fraction")
        fl = (f"{100 * r['floating_fraction']:.1f}{mark}", f"{r['floating_longest_s']:.2f}",
              "-" if hov is None else f"{100 * hov:.1f}" + ("" if r.get("airborne_ok", True) else " **hover**"))
    sec = fmt_num(r.get("seconds"), ".1f")
    if r["verdict"] == "error":
        msg = r.get("error", "").replace("|", "\\|")
        return f"| {r['clip']} | {sec} | **error** | {msg} | | | | | {fl[0]} | {fl[1]} | {fl[2]} |"
    bad = ", ".join(f"{k} ({v})" for k, v in r["not_ok"].items()) or "-"
    rolled = r.get("upright_fraction") is not None
    fall = "never" if rolled and r.get("fall_time_s") is None else fmt_num(r.get("fall_time_s"), ".2f")
    v = r["verdict"] if r["verdict"] == "ok" else f"**{r['verdict']}**"
    return (f"| {r['clip']} | {sec} | {v} | {bad} | {fmt_num(r.get('residual_force_bw'))} "
            f"({fmt_num(r.get('residual_force_bw_p95'))}) | {fmt_num(r.get('penetration_max_cm'), '.2f')} "
            f"| {fmt_num(r.get('paw_sliding_cm_s'), '.1f')} | {fall} | {fl[0]} | {fl[1]} | {fl[2]} |")


def plausibility_markdown(rows: list[dict], summary: dict, meta: dict) -> str:
    c = summary["counts"]
    head = (f"`{meta['command']}`: {summary['done']} of {summary['clips']} clips; verdicts ok {c['ok']}, "
            f"warn {c['warn']}, fail {c['fail']}, error {c['error']}"
            + ("" if meta["rollout"] else "; no PD rollout (--no-rollout)") + f"; {meta['wall_s']:.0f} s.")
    lines = ["# Physical plausibility of dog clips (t2f-sim)", "", head, ""]
    rf = summary["residual_force_bw"]
    if rf:
        lines += [(f"Residual root force over clips (body weights, each clip's mean): median {rf['median']:.3f}, "
                  f"p95 {rf['p95']:.3f}, max {rf['max']:.3f}."), ""]
    lines += [("| clip | s | verdict | not ok | residual F bw (p95) | penetration cm | paw slide cm/s | fall s "
              "| floating % | longest float s | hovering % |"),
              "|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    lines += [_plausibility_line(r) for r in rows]
    foot = ("verdict: ok / warn (a metric worse than 95 % of real MANN windows) / fail (worse than all) / error; "
            f"floating: no paw within {FLOAT_THRESHOLD_M * 100:.0f} cm of the floor, from the BVH (real dogs on "
            f"flat ground: <= {REAL_MAX_FRACTION * 100:.1f} %, <= {REAL_MAX_LONGEST_S:.1f} s; \"float\" marks a "
            "clip above); hovering: frames off the floor in stretches longer than a ballistic throw of their "
            "rise allows (\"hover\" marks a clip with such a stretch).")
    return "\n".join(lines + ["", foot, ""])


def cmd_plausibility(a) -> int:
    from tqdm import tqdm
    if a.jobs < 1:
        fail(PROG, f"--jobs must be >= 1; got {a.jobs}")
    if a.start < 0 or a.frames < 0:
        fail(PROG, "--start and --frames must be >= 0")
    clips = collect_bvhs(a.clips)
    jpath = Path(a.json)
    rdir = Path(a.reports) if a.reports else jpath.with_name(jpath.stem + "_reports")
    rdir.mkdir(parents=True, exist_ok=True)
    flags = (["--no-rollout"] if a.no_rollout else []) + (["--naive"] if a.naive else []) + \
        (["--start", str(a.start)] if a.start else []) + (["--frames", str(a.frames)] if a.frames else [])
    env = dict(os.environ)
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(k, "1")
    cmd_line = getattr(a, "command_line", None) or shlex.join(["t2f-eval", "plausibility", *a.clips])
    meta = {"command": cmd_line, "rollout": not a.no_rollout, "sim_flags": flags, "jobs": a.jobs,
            "reports": str(rdir), "wall_s": 0.0}
    done: dict[int, dict] = {}
    t0 = time.perf_counter()

    def rows_sorted() -> list[dict]:
        return [done[i] for i in sorted(done)]

    def save(complete: bool) -> dict:
        rows = rows_sorted()
        meta["wall_s"] = time.perf_counter() - t0
        summary = plausibility_summary(rows, len(clips))
        write_json(jpath, {"rows": rows, "summary": summary, **meta, "complete": complete})
        return summary

    todo = list(enumerate(clips))
    running: dict[int, tuple] = {}       # index -> (Popen, log file, start time, floating figures)
    bar = tqdm(total=len(clips), desc="plausibility", unit="clip")

    def finish(i: int, row: dict) -> None:
        done[i] = row
        save(complete=False)
        bar.update(1)
        bar.set_postfix({v: sum(r["verdict"] == v for r in done.values()) for v in VERDICTS})

    try:
        while todo or running:
            while todo and len(running) < a.jobs:
                i, (name, path, _) = todo.pop(0)
                try:
                    m = load_clip(path)
                    m = m.slice(a.start, m.n_frames if a.frames <= 0 else min(m.n_frames, a.start + a.frames))
                    if m.n_frames < 2:
                        raise ValueError(f"{path}: --start/--frames select no frames")
                except ValueError as e:       # broken file: one row, no sim process
                    finish(i, {"clip": name, "path": str(path), "verdict": "error", "error": str(e)})
                    continue
                rep, log = rdir / f"{_report_name(name)}.json", rdir / f"{_report_name(name)}.log"
                rep.unlink(missing_ok=True)
                lf = open(log, "w")  # noqa: SIM115  (closed when its process ends)
                p = subprocess.Popen([sys.executable, "-m", "sim.cli", str(path), "--report", str(rep), *flags],
                                     stdout=lf, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)
                running[i] = (p, lf, time.perf_counter(), _float_figures(m), rep, log)
            time.sleep(0.05)
            for i in list(running):
                p, lf, ts, fl, rep, log = running[i]
                wall = time.perf_counter() - ts
                rc = p.poll()
                if rc is None and a.timeout and wall > a.timeout:
                    p.kill()
                    p.wait()
                    lf.close()
                    del running[i]
                    finish(i, {**sim_row(clips[i][0], clips[i][1], rep, log, -9, wall, fl),
                               "error": f"t2f-sim timed out after {a.timeout:g} s"})
                    continue
                if rc is None:
                    continue
                lf.close()
                del running[i]
                if rc == 130:
                    raise KeyboardInterrupt
                finish(i, sim_row(clips[i][0], clips[i][1], rep, log, rc, wall, fl))
    except KeyboardInterrupt:
        for p, lf, *_ in running.values():
            if p.poll() is None:
                p.terminate()
        for p, lf, *_ in running.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            lf.close()
        bar.close()
        save(complete=False)
        print(f"{PROG} plausibility: interrupted; {len(done)} of {len(clips)} rows written to {jpath}", file=sys.stderr)
        return 130
    bar.close()
    summary = save(complete=True)
    md = plausibility_markdown(rows_sorted(), summary, meta)
    print(md, end="")
    if a.markdown:
        write_text(a.markdown, md)
    return 0


def add_plausibility_parser(sub) -> None:
    s = doc_parser("plausibility", PLAUSIBILITY_DOC, add_to=sub,
                   help="t2f-sim verdicts, residual forces and floating over a folder of dog BVHs")
    s.add_argument("clips", nargs="+", help="folder(s) of dog BVHs (searched recursively) and/or BVH files")
    s.add_argument("--json", default="plausibility.json", help="rows + summary, rewritten after each clip "
                   "(default %(default)s)")
    s.add_argument("--markdown", default=None, help="write the markdown table here too")
    s.add_argument("--reports", default=None, help="folder for each clip's t2f-sim report and log "
                   "(default <json stem>_reports/ beside the JSON)")
    s.add_argument("--no-rollout", action="store_true",
                   help="skip t2f-sim's PD rollout (~25 %% faster; no fall metrics)")
    s.add_argument("--naive", action="store_true", help="t2f-sim's naive retarget (no scale, calibration, floor)")
    s.add_argument("--start", type=int, default=0, help="first frame of each clip (60 fps; default 0)")
    s.add_argument("--frames", type=int, default=0, help="at most N frames per clip (default 0: whole clips)")
    s.add_argument("--jobs", type=int, default=1, help="clips at once (default 1: the 2 cores are shared)")
    s.add_argument("--timeout", type=float, default=0.0,
                   help="seconds per clip before it is an error row (default 0: none)")
    s.set_defaults(fn=cmd_plausibility)
