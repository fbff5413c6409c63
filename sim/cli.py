"""t2f-sim: drive the MuJoCo dog with a MANN-skeleton BVH; preview it and check its physics.

usage:
  t2f-sim DOG.bvh                              # retarget + checks, summary on stdout
  t2f-sim DOG.bvh --video out.mp4              # offscreen video, camera following the dog
  t2f-sim DOG.bvh --viewer                     # interactive viewer, real time (needs a display)
  t2f-sim DOG.bvh --rerun-save dog.rrd         # Rerun recording: skeleton, MuJoCo skin (`rerun dog.rrd`)
  t2f-sim DOG.bvh --rerun                      # the same, live in a Rerun viewer
  t2f-sim DOG.bvh --report REPORT.json --plot PLOT.png
  t2f-sim DOG.bvh --start 600 --frames 300 --naive --video naive.mp4
  t2f-sim DOG.bvh --sheet sheet.png            # contact sheet: 8 frames over the clip (no report)
  t2f-sim DOG.bvh --sheet sit.png --sheet-frames 6 --sheet-start 12 --sheet-end 20
          --sheet-front --modes METRICS.json   # a span, side + front rows, t2f-retarget's modes

DOG.bvh is a MANN-skeleton BVH (a MANN clip, or the generator's output).  It is retargeted
onto dm_control's dog with mink (scale from limb lengths, per-paw ground calibration, posture
regularisation, joint limits, floor).  The report holds every plausibility number (floor
penetration, non-paw floor contact, self-collisions, paw sliding, contact-consistent inverse
dynamics, a PD-tracking physics rollout) beside the same number over real MANN motion, with a
status per number: ok, warn (worse than 95 % of real windows) or fail (worse than all).
A contact sheet (--sheet, sim.sheet) is one PNG of N MuJoCo frames from the dog's side, each
captioned with its time, mode and the lowest front / hind paw's height above the floor (red
above 5 cm: a floating dog); with only --sheet, the slow report is skipped.
Offscreen video needs EGL (Debian: apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from capture.cliutil import doc_parser, output_path  # noqa: E402

PROG = "t2f-sim"


def threading_main() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


def _parser() -> argparse.ArgumentParser:
    ap = doc_parser(PROG, __doc__)
    ap.add_argument("bvh", type=Path, help="MANN-skeleton dog BVH")
    ap.add_argument("--video", type=output_path, help="write an mp4 preview (offscreen rendering)")
    ap.add_argument("--viewer", action="store_true", help="play in the MuJoCo viewer")
    ap.add_argument("--rerun-save", type=output_path, metavar="OUT.rrd",
                    help="write a Rerun recording: the dog's skeleton every frame, its MuJoCo skin 10 times a second")
    ap.add_argument("--rerun", action="store_true",
                    help="show the same in a Rerun viewer (without a display: serve it for `rerun --connect`)")
    ap.add_argument("--report", type=output_path, help="write the plausibility report (JSON)")
    ap.add_argument("--plot", type=output_path, help="write the checks over time (PNG)")
    ap.add_argument("--start", type=int, default=0, help="first frame (60 fps)")
    ap.add_argument("--frames", type=int, default=0, help="number of frames (0: to the end)")
    ap.add_argument("--naive", action="store_true",
                    help="naive retarget: no scale, no ground calibration, no posture term, "
                         "no floor")
    ap.add_argument("--no-rollout", action="store_true", help="skip the physics rollout")
    ap.add_argument("--width", type=int, default=640, help="video width (px)")
    ap.add_argument("--height", type=int, default=480, help="video height (px)")
    ap.add_argument("--markers", action="store_true", help="draw the retarget targets in the video")
    ap.add_argument("--hq", action="store_true",
                    help="video with shadows and floor reflections (~4x slower on software GL)")
    ap.add_argument("--sheet", type=output_path, metavar="OUT.png",
                    help="write a contact sheet (PNG): frames evenly spaced over the clip")
    ap.add_argument("--sheet-frames", type=int, default=8, metavar="N",
                    help="tiles in the sheet (default 8)")
    ap.add_argument("--sheet-start", type=float, metavar="SEC",
                    help="sheet span start, seconds of the clip (default: its start)")
    ap.add_argument("--sheet-end", type=float, metavar="SEC",
                    help="sheet span end, seconds of the clip (default: its end)")
    ap.add_argument("--sheet-front", action="store_true",
                    help="add a second row seen from the front")
    ap.add_argument("--modes", type=Path, metavar="METRICS.json",
                    help="caption the sheet with the modes of t2f-retarget --json METRICS.json")
    return ap


#: a dog root moving more than this between two 60 fps frames (30 m/s) is a cut or a teleport,
#: not motion (MANN's fastest dogs: ~4 m/s); retargeting it would make mink fail
MAX_ROOT_STEP_M = 0.5


def _load(args) -> "object":
    from t2f.bvh import BvhError  # noqa: F401  (imported for the except clause in main)
    from t2f.dogmotion import load_dog_bvh
    if not args.bvh.is_file():
        raise FileNotFoundError(f"no such file: {args.bvh}")
    motion = load_dog_bvh(args.bvh)
    a = args.start
    b = motion.n_frames if args.frames <= 0 else min(motion.n_frames, a + args.frames)
    if not 0 <= a < motion.n_frames or b - a < 2:
        raise ValueError(f"--start/--frames select no frames: the clip has {motion.n_frames}")
    motion = motion.slice(a, b)
    import numpy as np
    if not np.all(np.isfinite(motion.positions)):
        raise ValueError(f"{args.bvh}: NaN or infinite joint positions")
    step = np.linalg.norm(np.diff(motion.positions[:, 0], axis=0), axis=-1)
    if step.max() > MAX_ROOT_STEP_M:
        i = int(step.argmax())
        raise ValueError(f"{args.bvh}: the root jumps {step[i]:.2f} m between frames {a + i} and "
                         f"{a + i + 1} ({step[i] * motion.fps:.0f} m/s; at most {MAX_ROOT_STEP_M} m a "
                         "frame): a cut or a teleport, not continuous motion; split the clip there")
    return motion


def run(args) -> dict | None:
    from tqdm import tqdm

    import sim  # noqa: F401  (GL back end before mujoco)
    from sim.model import load_dog
    from sim.retarget import RetargetConfig, naive_config, retarget

    motion = _load(args)
    rerun = args.rerun or args.rerun_save
    if args.sheet and not (args.video or args.viewer or args.report or args.plot or rerun):
        _sheet(args, motion)                     # retargets the sheet's span only
        return None
    if args.viewer and not sim.has_display():
        from sim.render import RenderUnavailableError
        raise RenderUnavailableError("--viewer needs a display (DISPLAY / WAYLAND_DISPLAY "
                                     "unset); use --video OUT.mp4")
    dog = load_dog()
    config = naive_config() if args.naive else RetargetConfig()
    rt = retarget(motion, dog, config,
                  progress=lambda it: tqdm(it, desc="retarget", unit="frame", leave=False))
    print(f"{PROG}: retargeted {motion.n_frames} frames at {rt.fps:.0f} frames/s, "
          f"paw error {rt.paw_error_m.mean() * 100:.2f} cm", file=sys.stderr)
    if args.video:
        from sim.render import write_video
        n = write_video(args.video, rt.qpos, motion.fps, dog, args.width, args.height,
                        rt.targets if args.markers else None,
                        progress=lambda it: tqdm(it, desc="video", unit="frame", leave=False),
                        shadows_reflections=args.hq)
        print(f"{PROG}: wrote {args.video} ({n} frames)", file=sys.stderr)
    if rerun:
        from sim.rerun_log import log_clip
        from t2f.rerun_log import close_recording, open_recording
        rec = open_recording(PROG, args.rerun_save, view=args.rerun, camera=False)
        try:
            n = log_clip(rec, dog, rt.qpos, motion.positions, args.start / motion.fps, motion.fps)
        finally:
            close_recording(rec)
        print(f"{PROG}: logged {motion.n_frames} dog frames and {n} skin frames to Rerun"
              + (f" ({args.rerun_save})" if args.rerun_save else ""), file=sys.stderr)
    if args.sheet:
        _sheet(args, motion, rt.qpos, dog)
    result = None
    if args.report or args.plot or not (args.video or args.viewer or args.sheet or rerun):
        from capture.cliutil import write_json
        from sim.reference import load_reference
        from sim.report import compare, evaluate, plot
        ref = load_reference()
        ev = evaluate(motion, dog, config, rollout=not args.no_rollout, retargeted=rt)
        result = compare(ev.numbers, ref)
        result["source"] = str(args.bvh)
        result["retarget"] = "naive" if args.naive else "default"
        if args.report:
            write_json(args.report, result)
            print(f"{PROG}: wrote {args.report} (verdict: {result['verdict']})", file=sys.stderr)
        if args.plot:
            plot(args.plot, ev, ref, title=f"{args.bvh.name}: verdict {result['verdict']}")
            print(f"{PROG}: wrote {args.plot}", file=sys.stderr)
    if args.viewer:
        from sim.viewer import play
        play(rt.qpos, motion.fps, dog)
    return result


def _sheet(args, motion, qpos=None, dog=None) -> None:
    from sim.sheet import load_modes, write_sheet
    t0 = args.start / motion.fps         # --start cut the clip; sheet times stay the clip's
    shift = (lambda s: None if s is None else s - t0)
    modes = load_modes(args.modes) if args.modes else None
    sheet = write_sheet(args.sheet, motion, frames=args.sheet_frames,
                        start_s=shift(args.sheet_start), end_s=shift(args.sheet_end),
                        modes=modes, front=args.sheet_front, qpos=qpos, dog=dog,
                        time_offset_s=t0, title=args.bvh.name)
    w, h = sheet.size
    print(f"{PROG}: wrote {args.sheet} ({sheet.columns} x {sheet.rows} tiles, {w}x{h} px)",
          file=sys.stderr)


def _terminate_as_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt      # unwind, so the video writer closes a playable file


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    import signal
    old = signal.signal(signal.SIGTERM, _terminate_as_interrupt) if threading_main() else None
    try:
        return _main(args)
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)


def _main(args) -> int:
    from sim.model import ModelNotFoundError
    from sim.reference import ReferenceMissingError
    from sim.render import RenderUnavailableError
    from t2f.bvh import BvhError
    from t2f.rerun_log import RerunError
    import mink
    try:
        result = run(args)
    except mink.NoSolutionFound as e:
        print(f"{PROG}: error: {args.bvh}: the retarget found no solution ({str(e).splitlines()[0] if str(e) else 'mink'}): "
              "is this a continuous MANN-skeleton clip?", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted (outputs written so far are closed and playable)",
              file=sys.stderr)
        return 130
    except (FileNotFoundError, BvhError, ValueError, RenderUnavailableError, ModelNotFoundError, RerunError,
            ReferenceMissingError, OSError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"{PROG}: error: {msg}", file=sys.stderr)
        return 2
    if result is not None and not args.report:
        keys = ("verdict", "retarget_fps", "paw_error_cm_mean", "penetration_max_cm",
                "paw_sliding_cm_s", "residual_force_bw", "fall_time_s", "upright_fraction")
        print(json.dumps({k: result.get(k) for k in keys} | {"status": result["status"]},
                         indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
