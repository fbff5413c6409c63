"""t2f-live: puppeteer the dog with your body, from a video, an OAK camera or a recorded session.

usage: t2f-live --source VIDEO|oak|SESSION.jsonl [--mode MODE] [--viewer] [--video OUT.mp4]
                [--bvh OUT.bvh] [--record FILE.jsonl] [--json STATS.json]
                [--rig RIG.toml --port PORT [--protocol P]] [--realtime] [--seed N]
                [--pose-runtime auto|cv2|litert] [--fov DEG] [--intrinsics K.json]

The pipeline runs capture -> pose (BlazePose) -> 3D human -> two-stage diffusion -> outputs in
threads with bounded queues; a status line shows input fps, pose ms, generation ms,
end-to-end latency and the current mode.  Ctrl-C stops and flushes every output: the BVH, the
preview video (camera with landmarks beside the MuJoCo dog), the recording and the stats JSON
hold everything up to that moment.  A camera drops stale frames when pose estimation falls
behind; a file or a session uses every frame (as fast as the CPU allows, or at its own pace with
--realtime).  MODE as in t2f-retarget (default auto).  Without any output option the dog
motion goes to SOURCE-NAME_dog.bvh in the current folder.
"""
from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

from capture.cliutil import doc_parser, fail, has_display
from t2f.cli.args import SEED_RANGE, STEPS_RANGE, float_in, mode_arg, output_file, seed_arg, steps_arg, threads_arg


def main(argv: list[str] | None = None) -> int:
    ap = doc_parser("t2f-live", __doc__)
    ap.add_argument("--source", required=True, help="a video file, 'oak' / 'oak:ID', or a recorded session (.jsonl)")
    ap.add_argument("--mode", default="auto", type=mode_arg)
    ap.add_argument("--viewer", action="store_true", help="MuJoCo viewer window (needs a display)")
    ap.add_argument("--video", default=None, type=output_file, help="preview mp4: the person with landmarks beside the dog")
    ap.add_argument("--bvh", default=None, type=output_file, help="dog motion BVH (MANN skeleton, cm, Y up)")
    ap.add_argument("--record", default=None, type=output_file, help="record the capture as a session (.jsonl) for replay")
    ap.add_argument("--json", default=None, type=output_file, help="stats JSON")
    ap.add_argument("--rig", default=None, help="servo rig TOML (see drivers/example_rig.toml)")
    ap.add_argument("--port", default=None, help="serial port or pyserial URL for --rig")
    ap.add_argument("--protocol", default=None, help="maestro, ssc32 or dynamixel (default: the rig file's)")
    ap.add_argument("--realtime", action="store_true", help="play a file at its own frame rate, like a camera")
    ap.add_argument("--seed", type=seed_arg, default=0, help=f"random seed, 0..{SEED_RANGE[1]}")
    ap.add_argument("--steps", type=steps_arg, default=25,
                    help=f"DDIM steps per stage, {STEPS_RANGE[0]}..{STEPS_RANGE[1]} (default 25)")
    ap.add_argument("--pose-runtime", default="auto", choices=("auto", "cv2", "litert"),
                    help="landmark network runtime: OpenCV DNN or LiteRT (same model, outputs agree to "
                         "~0.002 px; LiteRT is ~2.5x faster here). auto (default): LiteRT when installed")
    ap.add_argument("--fov", type=float_in(1.0, 179.0), default=60.0, help="camera field of view across the long side (deg)")
    ap.add_argument("--intrinsics", default=None, help="camera intrinsics JSON (fx, fy, cx, cy, width, height)")
    ap.add_argument("--threads", type=threads_arg, default=1, help="torch threads for generation (default 1)")
    ap.add_argument("--pose-threads", type=threads_arg, default=1,
                    help="OpenCV threads for pose (default 1: one core for pose, one for generation)")
    ap.add_argument("--no-footlock", action="store_true", help="BVH without paw pinning (t2f.footlock)")
    ap.add_argument("--no-smooth", action="store_true", help="BVH without temporal smoothing (t2f.smooth)")
    ap.add_argument("--no-physics", action="store_true",
                    help="the paper's plain sampler, without physics guidance (t2f.physics)")
    ap.add_argument("--quiet", action="store_true", help="no status line")
    a = ap.parse_args(argv)

    import cv2
    import torch
    from tqdm import tqdm

    from capture.run import human_samples
    from capture.sources import SourceError, open_source
    from capture.types import Intrinsics, IntrinsicsError
    from sim.live.contract import LiveMeta
    from sim.live.pipeline import Pipeline
    from sim.live.sinks import BvhSink, RigSink, StatsSink, VideoSink, ViewerSink
    from t2f.generator import Generator
    from t2f.transfer.modes import parse_mode_spec
    from t2f.transfer.stream import TransferStream
    torch.set_num_threads(a.threads)
    cv2.setNumThreads(a.pose_threads)

    is_camera = a.source == "oak" or a.source.startswith("oak:")
    if not is_camera and not Path(a.source).is_file():
        fail("t2f-live", f"{a.source}: no such file (give a video, a session .jsonl or 'oak')")
    if a.source.endswith((".jsonl", ".session")):
        from capture.session import SessionError, SessionReader
        try:
            reader = SessionReader(a.source)
            try:
                empty = next(reader.results(), None) is None
            finally:
                reader.close()
        except SessionError as e:
            fail("t2f-live", str(e).splitlines()[0])
        if empty:
            fail("t2f-live", f"{a.source}: the session holds only its header, no frames (was the "
                             "recording stopped before the first frame?)")
    try:
        parse_mode_spec(a.mode)
        k = Intrinsics.load(a.intrinsics) if a.intrinsics else None
        source = open_source(a.source, intrinsics=k)
        source.open()
        gen = Generator(steps=a.steps, physics=not a.no_physics)
    except (SourceError, IntrinsicsError, ValueError, FileNotFoundError, RuntimeError) as e:
        fail("t2f-live", str(e).splitlines()[0])
    estimator = None
    if not a.source.endswith((".jsonl", ".session")):
        from capture.pose.blazepose import BlazePoseConfig, BlazePoseEstimator
        if a.pose_runtime == "auto":
            import importlib.util
            a.pose_runtime = "litert" if importlib.util.find_spec("ai_edge_litert") else "cv2"
            if a.pose_runtime == "cv2":
                print("t2f-live: note: LiteRT (ai-edge-litert) is not installed; the pose network runs "
                      "on OpenCV DNN, ~2.5x slower (~45-60 ms a frame: a 30 fps camera will not keep "
                      "up); pip install ai-edge-litert", file=sys.stderr)
        try:
            estimator = BlazePoseEstimator(BlazePoseConfig(runtime=a.pose_runtime))
        except (ImportError, RuntimeError, ValueError) as e:
            fail("t2f-live", f"pose estimator: {str(e).splitlines()[0]}")

    if not (a.bvh or a.video or a.rig or a.viewer or a.json or a.record):
        # nothing asked for: keep the dog motion anyway (a run should never end with nothing)
        stem = "oak" if is_camera else Path(a.source).stem
        a.bvh = f"{stem}_dog.bvh"
        print(f"t2f-live: no output given; writing the dog motion to {a.bvh} "
              "(choose with --bvh, --video, --rig, --viewer)", file=sys.stderr)
    sinks = []
    try:
        if a.bvh:
            sinks.append(BvhSink(a.bvh))
        if a.video:
            sinks.append(VideoSink(a.video))
        if a.rig:
            sinks.append(RigSink(a.rig, a.port, a.protocol))
        if a.viewer:
            if has_display():
                sinks.append(ViewerSink())
            else:
                print("t2f-live: no display for --viewer; use --video OUT.mp4 for an offscreen preview",
                      file=sys.stderr)
        extra = {"source": a.source, "mode_arg": a.mode, "seed": a.seed, "pose_runtime": a.pose_runtime,
                 "realtime_paced": a.realtime, "threads": a.threads}
        if a.json:
            sinks.append(StatsSink(a.json, extra))     # last: it holds the other sinks' reports
        stream = TransferStream(gen, mode=a.mode, seed=a.seed, footlock=not a.no_footlock,
                                smooth=not a.no_smooth)
        samples = human_samples(source, estimator, a.record, a.fov,
                                preview_h=VideoSink.HEIGHT if a.video else None)
        meta = LiveMeta(a.source, source.fps or 30.0, is_camera)
        pipe = Pipeline(samples, stream, sinks, meta, realtime=a.realtime or is_camera)
        pipe.open()
    except Exception as e:  # a sink that cannot start (GL, rig file) is a set-up error
        source.close()
        fail("t2f-live", f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")

    total = getattr(source, "frame_count", 0) or None
    bar = tqdm(total=total, desc="t2f-live", unit="frame", disable=a.quiet, dynamic_ncols=True)

    def status(st, fields):
        bar.set_postfix(fields, refresh=False)
        bar.update(st.frames - bar.n)          # tqdm redraws at most 10 times a second

    pipe.status = status
    signal.signal(signal.SIGINT, lambda *_: pipe.stop())
    signal.signal(signal.SIGTERM, lambda *_: pipe.stop())
    t0 = time.perf_counter()
    try:
        st = pipe.run()
    except (SourceError, IntrinsicsError) as e:
        fail("t2f-live", str(e).splitlines()[0])
    finally:
        bar.close()
        source.close()
    s = st.summary()
    if st.person_frames == 0:
        print("t2f-live: no person in view in the whole input; the dog stood idle", file=sys.stderr)
    print(f"{s['frames']} frames ({s['seconds']:.1f} s) in {time.perf_counter() - t0:.1f} s: realtime factor "
          f"{s['realtime_factor'] or 0:.2f}, latency p50 {s['latency_s_p50'] or 0:.2f} s, pose {s['pose_ms_p50'] or 0:.0f} ms, "
          f"generation {s['gen_ms_p50'] or 0:.0f} ms/window, dropped {s['dropped_frames']}")
    outs = [x for x in (a.bvh, a.video, a.json, a.record) if x]
    if outs:
        print("wrote " + ", ".join(outs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
