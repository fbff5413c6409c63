"""Memory over a long input (issue 15): peak resident memory of t2f-retarget on a long human
BVH and of t2f-live replaying a long recorded session, and how it grows over the run.

    python tests/memory_bench.py --minutes 10 --json mem10.json
    python tests/memory_bench.py --minutes 60 --steps 2 --only retarget

The inputs are built from committed fixtures, looped with the root carried on (the BVH) or the
clock carried on (the session), into a scratch folder.  Each command runs as a child process
whose peak resident set is the kernel's (ru_maxrss); its resident set is also read from /proc
every 0.5 s for the growth from the first quarter of the run to the end (a leak shows there;
a constant-memory stream stays flat).
``--steps`` only changes the time taken, not the memory (the networks are the same size).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
HUMAN = ROOT / "tests" / "fixtures" / "human" / "bandai_walk_excerpt.bvh"
SESSION = ROOT / "tests" / "fixtures" / "sessions" / "tennis_jump.jsonl"


def long_bvh(path: Path, minutes: float) -> int:
    """The Bandai walk looped for ``minutes``, each loop moved on by the clip's own travel."""
    from t2f.bvh import read_bvh, write_bvh
    b = read_bvh(HUMAN)
    reps = int(np.ceil(minutes * 60 * b.fps / b.n_frames))
    sl = b.channel_slices()[0]
    m = b.motion
    step = m[-1, sl] - m[0, sl] + (m[-1, sl] - m[-2, sl])
    loops = []
    for k in range(reps):
        r = m.copy()
        for i, c in enumerate(b.joints[0].channels):
            if c in ("Xposition", "Zposition"):
                r[:, sl.start + i] += k * step[i]
        loops.append(r)
    b.motion = np.concatenate(loops)
    write_bvh(path, b, precision=4)
    return b.n_frames


def long_session(path: Path, minutes: float) -> int:
    """The tennis session played forwards and backwards for ``minutes``, its clock carried on."""
    lines = SESSION.read_text().splitlines()
    head, frames = lines[0], [json.loads(x) for x in lines[1:]]
    dt = float(np.median(np.diff([f["t"] for f in frames])))
    n = int(minutes * 60 / dt)
    order = frames + frames[::-1]
    with open(path, "w") as f:
        f.write(head + "\n")
        for i in range(n):
            rec = dict(order[i % len(order)])
            rec["i"], rec["t"] = i, round(i * dt, 4)
            f.write(json.dumps(rec, separators=(",", ":")) + "\n")
    return n


def rss_run(cmd: list[str], log: Path) -> dict:
    """Run ``cmd``; its resident set (MB) every 0.5 s."""
    t0 = time.perf_counter()
    with open(log, "w") as out:
        p = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT)
        samples = []
        while True:
            done, status, usage = os.wait4(p.pid, os.WNOHANG)
            if done:
                break
            try:
                for line in open(f"/proc/{p.pid}/status"):
                    if line.startswith("VmRSS"):
                        samples.append((time.perf_counter() - t0, int(line.split()[1]) / 1024))
            except OSError:
                pass
            time.sleep(0.5)
    rc = os.waitstatus_to_exitcode(status)
    p.returncode = rc
    if rc != 0:
        raise SystemExit(f"{cmd[0]} failed (exit {rc}):\n{log.read_text()[-3000:]}")
    t = np.array([s[0] for s in samples])
    mb = np.array([s[1] for s in samples])
    q = len(mb) // 4
    # the kernel's own peak of the child (ru_maxrss, KiB), not the sampled one
    return {"command": " ".join(map(str, cmd)), "wall_s": time.perf_counter() - t0,
            "peak_rss_mb": usage.ru_maxrss / 1024, "rss_sampled_max_mb": float(mb.max()) if len(mb) else None,
            "rss_quarter_mb": float(mb[q]) if len(mb) else None, "rss_end_mb": float(mb[-1]) if len(mb) else None,
            "growth_mb_per_min": float(np.polyfit(t[q:], mb[q:], 1)[0] * 60) if len(mb) - q > 2 else None}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0, help="input length (default 10)")
    ap.add_argument("--steps", type=int, default=2, help="DDIM steps (time only; default 2)")
    ap.add_argument("--only", choices=("retarget", "session"), default=None)
    ap.add_argument("--dir", default=None, help="scratch folder for the inputs and outputs (default: a temp one)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--make", nargs=2, metavar=("bvh|session", "PATH"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.make:                      # (the child that builds an input, see below)
        kind, path = a.make
        print((long_bvh if kind == "bvh" else long_session)(Path(path), a.minutes))
        return 0
    work = Path(a.dir or tempfile.mkdtemp(prefix="t2f_mem_"))
    work.mkdir(parents=True, exist_ok=True)
    res = {"minutes": a.minutes, "steps": a.steps}

    def build(kind: str, path: Path) -> int:
        # in a child: a forked command inherits this process's peak (ru_maxrss counts memory
        # from before exec), so this one must stay small
        out = subprocess.run([sys.executable, __file__, "--minutes", str(a.minutes), "--make", kind, str(path)],
                             capture_output=True, text=True, check=True)
        return int(out.stdout.split()[-1])

    if a.only in (None, "retarget"):
        src = work / f"walk_{a.minutes:g}min.bvh"
        res["retarget_input_frames"] = build("bvh", src)
        res["retarget"] = rss_run([BIN / "t2f-retarget", src, "-o", work / "dog_retarget.bvh", "--steps", str(a.steps),
                                   "--json", work / "retarget.json"], work / "retarget.log")
        print("retarget", json.dumps(res["retarget"]), flush=True)
    if a.only in (None, "session"):
        src = work / f"tennis_{a.minutes:g}min.jsonl"
        res["session_input_frames"] = build("session", src)
        res["session"] = rss_run([BIN / "t2f-live", "--quiet", "--source", src, "--bvh", work / "dog_live.bvh",
                                  "--steps", str(a.steps), "--json", work / "live.json"], work / "live.log")
        print("session", json.dumps(res["session"]), flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
