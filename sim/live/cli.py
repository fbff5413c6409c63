"""t2f-live: puppeteer the dog with your body, from a webcam, a phone or IP camera, an OAK camera, a video or a recorded session.

usage: t2f-live --source 0|/dev/videoN|URL|oak|VIDEO|SESSION.jsonl [--mode MODE] [--viewer]
                [--video OUT.mp4] [--rerun] [--rerun-save S.rrd] [--bvh OUT.bvh]
                [--record FILE.jsonl] [--json STATS.json] [--rig RIG.toml --port PORT [--protocol P]]
                [--camera-size WxH] [--camera-fps FPS] [--realtime] [--seed N]
                [--pose-runtime auto|cv2|litert] [--fov DEG] [--intrinsics K.json]

examples:
  t2f-live --source 0 --rerun                          # the first webcam, watched in Rerun
  t2f-live --source /dev/video2 --camera-size 640x480 --camera-fps 30 --video p.mp4
  t2f-live --source http://192.168.1.20:8080/video --bvh dog.bvh    # a phone camera app (MJPEG)
  t2f-live --source rtsp://user:pass@192.168.1.30:554/stream1 --viewer
  t2f-live --source tennis.mp4 --realtime --video p.mp4 --rerun-save s.rrd --json s.json
  t2f-live --source tennis.mp4 --realtime --commit-frames 20 --runtime torch --json s.json
  t2f-live --recover dog.bvh.partial --bvh dog.bvh     # after a kill -9: the BVH so far

The pipeline runs capture -> pose (BlazePose) -> 3D human -> two-stage diffusion -> outputs in
threads with bounded queues; a status line shows input fps, pose ms, generation ms,
end-to-end latency and the current mode.  --rerun opens a Rerun viewer (or, without a display,
serves the stream and prints the address for `rerun --connect`) with the camera and its
landmarks, the 3D person, the dog, the mode and the timings; --rerun-save writes the same as an
.rrd.  The preview mp4 is H.264 (browsers play it) written in fragments, so even a killed run
leaves a playable file; its dog is rendered 10 times a second, the BVH keeps every frame.  Ctrl-C stops and flushes every output: the BVH, the
preview video (camera with landmarks beside the MuJoCo dog), the recording and the stats JSON
hold everything up to that moment.  A camera drops stale frames when pose estimation falls
behind; a file or a session uses every frame (as fast as the CPU allows, or at its own pace with
--realtime).  MODE as in t2f-retarget (default auto).  Without any output option the dog
motion goes to SOURCE-NAME_dog.bvh in the current folder.  A camera that stops sending for 3 s
ends the run with everything written (exit 1); one that is absent or unreachable is a one-line
error (exit 2).

Stops: Ctrl-C at any moment, start-up included, writes every output and exits 130; SIGTERM
does the same and exits 143 (128 + the signal, as a shell reports it); a second Ctrl-C quits at
once.  While the run goes, the dog is also appended to OUT.bvh.partial (flushed per window) and
--record flushes every line, so after a kill -9 the recording replays and
`t2f-live --recover OUT.bvh.partial --bvh OUT.bvh` writes the BVH so far.  Live (a camera or
--realtime) each window is planned 32 frames ahead and only its first --commit-frames are kept
before planning again on the newest pose (t2f.transfer.stream.ReplanConfig), so the dog reacts
in ~0.2 s plus compute instead of a window; the networks run on ONNX Runtime when installed
(--runtime, t2f.runtime).
"""
from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import argparse

from capture.cliutil import doc_parser, fail, has_display
from t2f.cli.args import (SEED_RANGE, STEPS_RANGE, add_runtime_arg, float_in, int_in, mode_arg, output_file, seed_arg,
                          steps_arg, threads_arg)

#: exit statuses of a run stopped by a signal (the shell's 128 + signal number); every output is
#: written first
EXIT_SIGINT, EXIT_SIGTERM = 130, 143


class _Stopper:
    """Ctrl-C (SIGINT) and SIGTERM, from the first moment of a run: the first asks for a clean
    stop -- during start-up it is held until the pipeline exists, which then stops at once and
    writes every output -- and sets the exit status (130 / 143); a second Ctrl-C quits at once,
    writing nothing more.  Why: a KeyboardInterrupt raised inside start-up (torch, the pose
    model, the preview's GL thread) gave a traceback and a segfault and lost the recording."""

    def __init__(self):
        self.signum: int | None = None
        self.pipe = None
        self._old: dict = {}

    def install(self) -> "_Stopper":
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}

    def attach(self, pipe) -> None:
        self.pipe = pipe
        if self.signum is not None:
            pipe.stop()

    def _handle(self, signum, frame) -> None:
        if self.signum is not None and signum == signal.SIGINT:
            print("\nt2f-live: stopped at once; outputs not written", file=sys.stderr)
            os._exit(EXIT_SIGINT)
        self.signum = signum
        print(f"\nt2f-live: {signal.Signals(signum).name}: stopping and writing the outputs "
              "(Ctrl-C again quits at once)", file=sys.stderr)
        if self.pipe is not None:
            self.pipe.stop()

    @property
    def exit_code(self) -> int | None:
        return None if self.signum is None else (EXIT_SIGINT if self.signum == signal.SIGINT else EXIT_SIGTERM)


def main(argv: list[str] | None = None) -> int:
    stopper = _Stopper().install()     # first: a Ctrl-C from here on is a clean stop
    try:
        return _main(argv, stopper)
    finally:
        stopper.restore()


def _main(argv: list[str] | None, stopper: "_Stopper") -> int:
    ap = doc_parser("t2f-live", __doc__)
    ap.add_argument("--source", default=None,
                    help="(required unless --recover) a webcam (0, 1, ... or /dev/videoN), a network stream (http(s):// MJPEG, rtsp://), "
                         "'oak' / 'oak:ID', a video file, or a recorded session (.jsonl)")
    ap.add_argument("--camera-size", type=_size_arg, default=None, metavar="WxH",
                    help="ask a webcam or OAK camera for this size, e.g. 640x480 (default: the camera's)")
    ap.add_argument("--camera-fps", type=float_in(1.0, 240.0), default=None,
                    help="ask a webcam or OAK camera for this frame rate (default: the camera's)")
    ap.add_argument("--rerun", action="store_true",
                    help="live view in Rerun: spawns the viewer (without a display: serves the stream)")
    ap.add_argument("--rerun-save", default=None, type=output_file, metavar="S.rrd",
                    help="write the Rerun view as a recording (open it with `rerun S.rrd`)")
    # checked after the source (mode_arg loads torch: seconds an absent camera should not wait)
    ap.add_argument("--mode", default="auto", help="auto (default), a preset, presets joined with +, or "
                                                   "time ranges, e.g. 0:5=walk,5:9=sit (as in t2f-retarget)")
    ap.add_argument("--viewer", action="store_true",
                    help="MuJoCo viewer window tracking the dog, with the mode and timings (needs a display)")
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
                    help="threads for pose, OpenCV's and LiteRT's (default 1: one core for pose, one for "
                         "generation; a second pose thread only fights generation for its core)")
    ap.add_argument("--no-footlock", action="store_true", help="BVH without paw pinning (t2f.footlock)")
    ap.add_argument("--no-smooth", action="store_true", help="BVH without temporal smoothing (t2f.smooth)")
    ap.add_argument("--no-physics", action="store_true",
                    help="the paper's plain sampler, without physics guidance (t2f.physics)")
    ap.add_argument("--quiet", action="store_true", help="no status line")
    add_runtime_arg(ap)
    ap.add_argument("--commit-frames", type=int_in(1, 30), default=None, metavar="N",
                    help="receding horizon: keep the first N frames (60 fps) of each planned 32-frame window "
                         "and plan again on the newest pose; 1..30 (default 12 for a camera or --realtime: "
                         "the dog 0.2 s behind, 5 windows a second; else 30, whole windows)")
    ap.add_argument("--recover", default=None, metavar="OUT.bvh.partial",
                    help="turn the sidecar a killed run left beside its BVH into --bvh OUT.bvh, and exit")
    a = ap.parse_args(argv)
    if a.recover:
        return _recover(a)
    if a.source is None:
        fail("t2f-live", "--source is required (a webcam, stream, 'oak', video or session; or --recover SIDECAR)")
    if a.viewer and not has_display():
        fail("t2f-live", "--viewer needs a display (DISPLAY / WAYLAND_DISPLAY unset); use --video OUT.mp4 "
                         "or --rerun (which serves the view for a viewer elsewhere)")

    # the source first, before torch loads: an absent camera is an error within a second
    import cv2

    from capture.sources import SourceError, SourceStalledError, is_live, open_source
    from capture.sources.camera import LiveCameraSource
    from capture.types import Intrinsics, IntrinsicsError
    cv2.setNumThreads(a.pose_threads)

    is_camera = is_live(a.source) and not Path(a.source).is_file()
    if not is_camera and not Path(a.source).is_file():
        fail("t2f-live", f"{a.source}: no such file (give a video, a session .jsonl, a webcam 0 or /dev/videoN, "
                         "an http(s):// or rtsp:// stream, or 'oak')")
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
        k = Intrinsics.load(a.intrinsics) if a.intrinsics else None
        source = open_source(a.source, intrinsics=k, camera_size=a.camera_size, camera_fps=a.camera_fps)
        source.open()
        source_fps = source.fps or 30.0
    except (SourceError, IntrinsicsError, ValueError, FileNotFoundError) as e:
        fail("t2f-live", str(e).splitlines()[0])
    if isinstance(source, LiveCameraSource):
        # it works; closed while the models load (seconds), else they would be seconds of stale
        # frames; the capture thread opens it again when the run starts
        source.close()

    try:
        a.mode = mode_arg(a.mode)
    except argparse.ArgumentTypeError as e:
        source.close()
        fail("t2f-live", f"argument --mode: {e}")
    import torch
    from tqdm import tqdm

    from capture.run import human_samples
    from sim.live.contract import LiveMeta
    from sim.live.pipeline import Pipeline
    from sim.live.sinks import BvhSink, RigSink, SourceCountsSink, StatsSink, VideoSink, ViewerSink
    from t2f.generator import Generator
    from t2f.transfer.modes import parse_mode_spec
    from t2f.runtime import note
    from t2f.transfer.stream import LIVE_COMMIT_FRAMES, NEW_FRAMES, ReplanConfig, TransferStream
    torch.set_num_threads(a.threads)
    try:
        parse_mode_spec(a.mode)
        gen = Generator(steps=a.steps, physics=not a.no_physics, runtime=a.runtime)
    except (ValueError, FileNotFoundError, RuntimeError) as e:
        source.close()
        fail("t2f-live", str(e).splitlines()[0])
    note("t2f-live", gen.runtime_note)
    from t2f.rollout import default_pose
    gen.warm_up(default_pose("stand"))        # the first window at full speed (Generator.warm_up)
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
            estimator = BlazePoseEstimator(BlazePoseConfig(runtime=a.pose_runtime, threads=a.pose_threads))
        except (ImportError, RuntimeError, ValueError) as e:
            fail("t2f-live", f"pose estimator: {str(e).splitlines()[0]}")

    if not (a.bvh or a.video or a.rig or a.viewer or a.json or a.record or a.rerun or a.rerun_save):
        # nothing asked for: keep the dog motion anyway (a run should never end with nothing)
        stem = getattr(source, "kind", "camera") if is_camera else Path(a.source).stem
        a.bvh = f"{stem}_dog.bvh"
        print(f"t2f-live: no output given; writing the dog motion to {a.bvh} "
              "(choose with --bvh, --video, --rig, --viewer)", file=sys.stderr)
    sinks = []
    try:
        if a.bvh:
            sinks.append(BvhSink(a.bvh, post={"smooth": not a.no_smooth, "footlock": not a.no_footlock}))
        if a.video:
            sinks.append(VideoSink(a.video))
        if a.rerun or a.rerun_save:
            from sim.live.rerun_sink import RerunSink
            sinks.append(RerunSink(a.rerun_save, view=a.rerun))
        if a.rig:
            sinks.append(RigSink(a.rig, a.port, a.protocol))
        if a.viewer:
            sinks.append(ViewerSink())
        if hasattr(source, "counts"):
            sinks.append(SourceCountsSink(source.counts))
        extra = {"source": a.source, "mode_arg": a.mode, "seed": a.seed, "pose_runtime": a.pose_runtime,
                 "realtime_paced": a.realtime, "threads": a.threads, "runtime": gen.runtime}
        if a.json:
            sinks.append(StatsSink(a.json, extra))     # last: it holds the other sinks' reports
        commit = a.commit_frames or (LIVE_COMMIT_FRAMES if (a.realtime or is_camera) else NEW_FRAMES)
        extra["commit_frames"] = commit
        stream = TransferStream(gen, mode=a.mode, seed=a.seed, footlock=not a.no_footlock,
                                smooth=not a.no_smooth, replan=ReplanConfig(commit), streaming=True)
        samples = human_samples(source, estimator, a.record, a.fov,
                                preview_h=VideoSink.HEIGHT if (a.video or a.rerun or a.rerun_save) else None)
        meta = LiveMeta(a.source, source_fps, is_camera, paced=a.realtime)
        pipe = Pipeline(samples, stream, sinks, meta)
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
    stopper.attach(pipe)
    t0 = time.perf_counter()
    stalled = None
    try:
        st = pipe.run()
    except SourceStalledError as e:     # the sinks are closed: every output holds the run so far
        stalled, st = e, pipe.stats
    except (SourceError, IntrinsicsError) as e:
        fail("t2f-live", str(e).splitlines()[0])
    finally:
        bar.close()
        source.close()
    s = st.summary()
    if st.person_frames == 0 and stopper.exit_code is None:       # not a run stopped before anyone came
        print("t2f-live: no person in view in the whole input; the dog stood idle", file=sys.stderr)
    print(f"{s['frames']} frames ({s['seconds']:.1f} s) in {time.perf_counter() - t0:.1f} s: realtime factor "
          f"{s['realtime_factor'] or 0:.2f}, latency p50 {s['latency_s_p50'] or 0:.2f} s, pose {s['pose_ms_p50'] or 0:.0f} ms, "
          f"generation {s['gen_ms_p50'] or 0:.0f} ms/window (busy {100 * (s['gen_busy_fraction'] or 0):.0f} % of the run), "
          f"dropped {s['dropped_frames']}")
    outs = [x for x in (a.bvh, a.video, a.rerun_save, a.json, a.record) if x]
    if outs:
        print("wrote " + ", ".join(outs))
    if stalled is not None:
        print(f"t2f-live: {str(stalled).splitlines()[0]}; the run ended there, outputs hold everything until then",
              file=sys.stderr)
        return 1
    return stopper.exit_code or 0


def _recover(a) -> int:
    """--recover SIDECAR --bvh OUT.bvh: the BVH a killed run would have written (sim.live.sidecar)."""
    from sim.live.sidecar import SidecarError, recover
    if not a.bvh:
        fail("t2f-live", "--recover needs --bvh OUT.bvh (where to write the recovered dog)")
    try:
        m = recover(a.recover, a.bvh)
    except SidecarError as e:
        fail("t2f-live", str(e))
    print(f"wrote {a.bvh}: {m.n_frames} frames ({m.n_frames / m.fps:.1f} s) recovered from {a.recover}")
    return 0


def _size_arg(text: str) -> tuple[int, int]:
    from capture.sources.camera import parse_size
    try:
        return parse_size(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


if __name__ == "__main__":
    sys.exit(main())
