"""Capture front end on its own: a video, an OAK camera or a recorded session -> pose -> 3D human.

usage: python -m capture.cli SOURCE [--record FILE] [--json STATS.json] [--plot PLOT.png]
                             [--preview OUT.mp4] [--snapshot FRAME.png --snapshot-at S]
                             [--intrinsics K.json | --fov DEG] [--pitch DEG]
                             [--start S] [--end S] [--max-frames N] [--threads N] [--runtime cv2|litert]

SOURCE is a video file, `oak` (or `oak:DEVICE_ID`) for a Luxonis OAK camera, or a recorded
session (*.jsonl, written by --record).  Every frame's pose is estimated (BlazePose GHUM 3D
full) or, for a session, replayed; the 3D human is built from it.  Outputs are written as the
run goes (the recording line by line), and Ctrl-C keeps everything written so far.

examples:
  python -m capture.cli ../shared/data/video/gvhmr_tennis.mp4 --json tennis.json --plot tennis.png
  python -m capture.cli ../shared/data/video/fall_sit.mp4 --start 20 --end 40 --record sit.jsonl
  python -m capture.cli sit.jsonl --plot sit.png            # replay: same numbers every time
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2

from capture.cliutil import doc_parser
from capture.draw import draw_pose
from capture.human3d import Human3DConfig, HumanTracker, track_human
from capture.pose.blazepose import BlazePoseConfig, BlazePoseEstimator
from capture.pose.landmark_model import ModelFileError
from capture.report import plot_track, save_small_png, summarize
from capture.run import CaptureStep, run_capture
from capture.session import SessionError
from capture.sources import SessionSource, SourceError, open_source
from capture.types import DEFAULT_FOV_DEG, Intrinsics, IntrinsicsError

__all__ = ["main", "run", "run_capture", "CaptureStep"]

PROG = "capture"


def build_parser() -> argparse.ArgumentParser:
    ap = doc_parser(f"python -m {PROG}.cli", __doc__)
    ap.add_argument("source", help="video file, 'oak' / 'oak:DEVICE_ID', or a session .jsonl")
    ap.add_argument("--record", metavar="FILE", help="write every frame's capture result to this session file")
    ap.add_argument("--json", metavar="STATS", help="write a stats summary (JSON)")
    ap.add_argument("--plot", metavar="PNG", help="plot root and hand heights over time")
    ap.add_argument("--preview", metavar="MP4", help="write the frames with the landmarks drawn")
    ap.add_argument("--snapshot", metavar="PNG", help="save one frame with the landmarks drawn (small PNG, 360 px high)")
    ap.add_argument("--snapshot-at", type=float, default=0.0, metavar="S", help="time of --snapshot (s)")
    ap.add_argument("--intrinsics", metavar="JSON", help="camera intrinsics file {fx, fy, cx, cy, width, height}")
    ap.add_argument("--fov", type=float, default=DEFAULT_FOV_DEG,
                    help=f"field of view across the longer image side when the camera is unknown (deg, default {DEFAULT_FOV_DEG:g})")
    ap.add_argument("--pitch", type=float, default=None, help="camera pitch, + = looking down (deg; default: estimated)")
    ap.add_argument("--start", type=float, default=0.0, help="video: start time (s)")
    ap.add_argument("--end", type=float, default=None, help="video: end time (s)")
    ap.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    ap.add_argument("--threads", type=int, default=None,
                    help="OpenCV threads (default: OpenCV's choice) and LiteRT's (default 1)")
    ap.add_argument("--runtime", choices=("cv2", "litert"), default="cv2",
                    help="landmark network runtime: OpenCV DNN (default) or LiteRT (needs ai-edge-litert)")
    return ap


def run(args: argparse.Namespace) -> dict:
    from tqdm import tqdm

    if args.threads:
        cv2.setNumThreads(args.threads)
    k = Intrinsics.load(args.intrinsics) if args.intrinsics else None
    source = open_source(args.source, intrinsics=k, start_s=args.start, end_s=args.end)
    source.open()
    total = getattr(source, "frame_count", None) or None
    origin = getattr(source, "header", {}).get("source", {}).get("path") or args.source   # a replay's video
    results, pose_ms = [], []
    live = HumanTracker(Human3DConfig(fov_deg=args.fov, camera_pitch_deg=args.pitch))
    writer = None
    try:
        bar = tqdm(total=total, unit="frame", desc="capture", disable=None)
        estimator = None if isinstance(source, SessionSource) else \
            BlazePoseEstimator(BlazePoseConfig(runtime=args.runtime, threads=args.threads or 1))
        for step in run_capture(source, estimator, record=args.record, fov_deg=args.fov, max_frames=args.max_frames):
            results.append(step.result)
            pose_ms.append(step.pose_ms)
            h = live.update(step.result)
            bar.update(1)
            bar.set_postfix_str(f"person={'yes' if h.present else 'no'} root={h.root_height_m:.2f}m "
                                f"pose={step.pose_ms:.0f}ms", refresh=False)
            image = step.frame.image
            if image is None or not (args.preview or args.snapshot):
                continue
            drawn = draw_pose(image, step.result.pose)
            if args.preview:
                if writer is None:
                    fps = source.fps if source.is_open else 30.0
                    writer = cv2.VideoWriter(args.preview, cv2.VideoWriter_fourcc(*"mp4v"), fps or 30.0,
                                             (drawn.shape[1], drawn.shape[0]))
                writer.write(drawn)
            if args.snapshot and step.frame.t_s >= args.snapshot_at:
                save_small_png(drawn, args.snapshot)
                args.snapshot = None
        bar.close()
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted after {len(results)} frames; writing what we have", file=sys.stderr)
    finally:
        if writer is not None:
            writer.release()
        source.close()
    if not results:
        raise SourceError(f"no frames read from {args.source}")
    track = track_human(results, Human3DConfig(fov_deg=args.fov, camera_pitch_deg=args.pitch))
    stats = {"source": args.source, **summarize(track, pose_ms)}
    if args.json:
        Path(args.json).write_text(json.dumps(stats, indent=2) + "\n")
    if args.plot:
        title = Path(origin).name + ("" if origin == args.source else " (replayed session)")
        plot_track(track, args.plot, title=title)
    return stats


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        stats = run(args)
    except (SourceError, SessionError, IntrinsicsError, ModelFileError, ImportError, ValueError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    keys = ("frames", "person_fraction", "pose_ms_p50", "camera_pitch_deg", "root_height_m", "root_rise_above_median_m")
    print(json.dumps({k: stats.get(k) for k in keys}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
