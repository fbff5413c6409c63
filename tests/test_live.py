"""t2f-live end to end on committed recorded sessions (real pose results, real generator)."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import FIXTURES, ROOT
from t2f.bvh import read_bvh
from t2f.dogmotion import load_dog_bvh
from t2f.skeleton import DOG

SESSIONS = FIXTURES / "sessions"
CKPT = ROOT / "t2f" / "checkpoints"


def _live(*args):
    return subprocess.run([sys.executable, "-m", "sim.live", "--quiet", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)


@pytest.fixture(scope="module")
def tennis_runs(tmp_path_factory):
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    d = tmp_path_factory.mktemp("live")
    outs = []
    for k in range(2):
        r = _live("--source", SESSIONS / "tennis_jump.jsonl", "--bvh", d / f"dog{k}.bvh", "--json", d / f"s{k}.json")
        assert r.returncode == 0, r.stderr[-2000:]
        outs.append((d / f"dog{k}.bvh", json.loads((d / f"s{k}.json").read_text())))
    return outs


def test_replay_gives_the_same_bvh_twice(tennis_runs):
    (a, sa), (b, sb) = tennis_runs
    assert a.read_bytes() == b.read_bytes()
    m = load_dog_bvh(a)
    assert m.n_frames > 250 and np.isfinite(m.positions).all()
    assert read_bvh(a).names == list(DOG.names)


def test_stats_json(tennis_runs):
    s = tennis_runs[0][1]
    for k in ("frames", "realtime_factor", "latency_s_p50", "latency_s_p95", "pose_ms_p50", "gen_ms_p50",
              "dropped_frames"):
        assert k in s
    assert s["frames"] == 150 and s["dropped_frames"] == 0 and s["person_fraction"] > 0.9
    assert any(r["mode"].startswith("jump") for r in s["modes"])
    # a replay runs as fast as it can: generation is most of its wall time
    assert 0.3 < s["gen_busy_fraction"] <= 1.0


def test_empty_room_leaves_the_dog_idle(tmp_path):
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    # the session starts at 15 s of fall_sit.mp4; until 22.8 s the room is empty
    src = SESSIONS / "fall_sit_enter_sit.jsonl"
    lines = src.read_text().splitlines()
    head = [lines[0]] + [ln for ln in lines[1:] if json.loads(ln)["t"] < 22.5]
    cut = tmp_path / "empty.jsonl"
    cut.write_text("\n".join(head) + "\n")
    r = _live("--source", cut, "--bvh", tmp_path / "dog.bvh", "--json", tmp_path / "s.json")
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["person_fraction"] == 0.0 and {m["mode"] for m in s["modes"]} == {"idle"}
    m = load_dog_bvh(tmp_path / "dog.bvh")
    root = m.positions[:, DOG.root]
    assert np.isfinite(m.positions).all()
    assert np.linalg.norm(root[-1, :2] - root[0, :2]) < 0.3       # stays put
    assert 0.35 < np.median(root[:, 2]) < 0.55                   # standing


def test_walking_in_and_sitting_down_is_no_jump(tmp_path):
    """The man walks in (legs cut off by the image at first) and sits on the sofa, at 5 fps.
    Regressions: the standing height calibrated low on the entry frames read standing up as a
    jump, the feet swinging up while sitting down read as a jump, and the network's guessed
    (crouched) legs while his feet were out of the picture read as sitting."""
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    r = _live("--source", SESSIONS / "fall_sit_enter_sit.jsonl", "--json", tmp_path / "s.json")
    assert r.returncode == 0, r.stderr[-2000:]
    modes = json.loads((tmp_path / "s.json").read_text())["modes"]
    assert not any(m["mode"].startswith("jump") for m in modes)
    seated = [m for m in modes if m["mode"].startswith("sit")]
    assert seated and seated[-1]["end_s"] - seated[-1]["start_s"] > 5     # seated from ~31 s to the end
    # walking in with the legs below the image is not sitting (session time 0 = video 15 s)
    assert all(m["start_s"] > 14.0 for m in seated)


def test_no_output_option_still_writes_the_bvh(tmp_path):
    """`t2f-live --source X` alone (the brief's command) keeps the dog motion on disk."""
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    src = tmp_path / "tennis.jsonl"
    src.write_text("\n".join((SESSIONS / "tennis_jump.jsonl").read_text().splitlines()[:40]) + "\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-m", "sim.live", "--quiet", "--source", str(src)],
                       capture_output=True, text=True, cwd=tmp_path, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "writing the dog motion to tennis_dog.bvh" in r.stderr
    m = load_dog_bvh(tmp_path / "tennis_dog.bvh")
    assert m.n_frames > 60 and np.isfinite(m.positions).all()


def test_preview_video_has_every_frame(tmp_path):
    """--video renders the dog in its own thread; from a file or session no frame is lost."""
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    import cv2
    src = tmp_path / "tennis.jsonl"
    src.write_text("\n".join((SESSIONS / "tennis_jump.jsonl").read_text().splitlines()[:61]) + "\n")
    r = _live("--source", src, "--video", tmp_path / "p.mp4", "--json", tmp_path / "s.json")
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads((tmp_path / "s.json").read_text())
    c = cv2.VideoCapture(str(tmp_path / "p.mp4"))
    n = int(c.get(cv2.CAP_PROP_FRAME_COUNT))
    ok, frame = c.read()
    assert ok and frame.shape[0] == 360 and frame.shape[1] > 480          # camera | dog side by side
    assert s["preview_frames_dropped"] == 0 and n == s["preview_frames"] >= 55     # 60 frames in


def test_bad_input_is_one_line(tmp_path):
    r = _live("--source", tmp_path / "missing.mp4")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().startswith("t2f-live: error:") and len(r.stderr.strip().splitlines()) == 1
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00not a video" * 100)
    r = _live("--source", bad)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr


# ---- stops: real subprocesses, real signals (issue 13) -------------------------------------------
def _start(tmp_path, *extra):
    """t2f-live on the tennis session with every file output; the child gets the default SIGINT
    (a suite run from a background job inherits it ignored, as a terminal's Ctrl-C would not)."""
    import signal
    outs = {k: tmp_path / n for k, n in (("bvh", "dog.bvh"), ("json", "s.json"), ("record", "rec.jsonl"))}
    p = subprocess.Popen([sys.executable, "-m", "sim.live", "--quiet", "--source", str(SESSIONS / "tennis_jump.jsonl"),
                          "--bvh", str(outs["bvh"]), "--json", str(outs["json"]), "--record", str(outs["record"]),
                          *map(str, extra)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, env={**os.environ, "OMP_NUM_THREADS": "1"},
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    return p, outs


def _wait_for_chunks(p, sidecar, n_bytes=100_000, timeout_s=300):
    """Until the dog sidecar holds a few windows (~40 KB each) or the run ended."""
    import time
    t = time.time()
    while p.poll() is None and time.time() - t < timeout_s:
        if sidecar.is_file() and sidecar.stat().st_size > n_bytes:
            return
        time.sleep(0.05)


def _check_written(outs, min_frames):
    from capture.session import SessionReader
    m = load_dog_bvh(outs["bvh"])
    assert read_bvh(outs["bvh"]).names == list(DOG.names) and m.n_frames >= min_frames
    assert np.isfinite(m.positions).all()
    s = json.loads(outs["json"].read_text())
    reader = SessionReader(outs["record"])          # the recording replays
    try:
        n = sum(1 for _ in reader.results())
    finally:
        reader.close()
    assert n >= 1
    return m, s, n


@pytest.mark.parametrize("delay_s,extra", [(2.0, ()), (3.0, ()), (2.0, ("--video", "p.mp4"))])
def test_ctrl_c_during_start_up_exits_130_with_outputs(tmp_path, delay_s, extra):
    """Ctrl-C while torch, the models and (--video) the preview's GL thread start: no traceback,
    no segfault; the start pose (2 frames) or the run so far is written, and the recording."""
    import signal
    import time
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    extra = tuple(str(tmp_path / e) if e.endswith(".mp4") else e for e in extra)
    p, outs = _start(tmp_path, *extra)
    time.sleep(delay_s)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 130, err[-2000:]
    assert "Traceback" not in err and "stopping and writing the outputs" in err
    _check_written(outs, 2)
    assert not (tmp_path / "dog.bvh.partial").exists()          # a clean stop removes the sidecar


@pytest.mark.parametrize("sig,code", [("SIGINT", 130), ("SIGTERM", 143)])
def test_signal_mid_run_writes_the_run_so_far(tmp_path, sig, code):
    import signal
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    p, outs = _start(tmp_path, "--realtime")
    _wait_for_chunks(p, tmp_path / "dog.bvh.partial")
    assert p.poll() is None, "the run ended before the signal"
    os.killpg(p.pid, getattr(signal, sig))
    _, err = p.communicate(timeout=300)
    assert p.returncode == code, err[-2000:]
    assert "Traceback" not in err
    m, s, n = _check_written(outs, 30)
    assert 0 < s["frames"] < 150 and s["frames"] <= n          # the recording holds every frame read
    assert not (tmp_path / "dog.bvh.partial").exists()


def test_kill_9_leaves_a_sidecar_that_recovers_to_a_bvh(tmp_path):
    import signal
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    p, outs = _start(tmp_path, "--realtime")
    side = tmp_path / "dog.bvh.partial"
    _wait_for_chunks(p, side)
    assert p.poll() is None, "the run ended before the kill"
    os.killpg(p.pid, signal.SIGKILL)
    p.communicate(timeout=60)
    assert side.is_file()
    r = _live("--recover", side, "--bvh", tmp_path / "recovered.bvh")
    assert r.returncode == 0, r.stderr[-2000:]
    m = load_dog_bvh(tmp_path / "recovered.bvh")
    assert read_bvh(tmp_path / "recovered.bvh").names == list(DOG.names)
    assert m.n_frames >= 24 and np.isfinite(m.positions).all()
    if outs["bvh"].exists():   # the BVH streamed so far (post-processed frames lag the sidecar's) opens too
        streamed = load_dog_bvh(outs["bvh"])
        assert streamed.n_frames <= m.n_frames and np.isfinite(streamed.positions).all()
    from capture.session import SessionReader
    reader = SessionReader(outs["record"])           # the recording, flushed per line, replays
    try:
        assert sum(1 for _ in reader.results()) >= m.n_frames // 2       # 30 fps input, 60 fps dog
    finally:
        reader.close()
    # a torn last record (killed mid-write) is dropped, not an error
    data = side.read_bytes()
    side.write_bytes(data[:-1000])
    assert _live("--recover", side, "--bvh", tmp_path / "torn.bvh").returncode == 0
    assert load_dog_bvh(tmp_path / "torn.bvh").n_frames < m.n_frames + 1
    bad = tmp_path / "bad.partial"
    bad.write_bytes(b"garbage" * 10)
    r = _live("--recover", bad, "--bvh", tmp_path / "x.bvh")
    assert r.returncode == 2 and r.stderr.startswith("t2f-live: error:") and "Traceback" not in r.stderr


# ---- cameras people have, and the live view (issue 14) ------------------------------------------

def _served(**kw):
    from mjpeg_server import MjpegServer, jpeg_frames
    frames, fps = jpeg_frames(FIXTURES / "capture" / "tennis_2s.mp4")
    return MjpegServer(frames, fps, **kw)


def test_network_camera_runs_the_whole_pipeline(tmp_path):
    """A real MJPEG-over-HTTP server on 127.0.0.1 streams the committed 2 s tennis clip; t2f-live
    reads it through OpenCV's FFmpeg backend and writes the H.264 preview, the Rerun recording
    and the stats, whose counts match each other."""
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    from sim.h264 import probe
    from t2f.rerun_log import entity_rows
    with _served() as server:
        r = _live("--source", server.url, "--video", tmp_path / "p.mp4", "--rerun-save", tmp_path / "s.rrd",
                  "--json", tmp_path / "s.json")
        sent = server.sent
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads((tmp_path / "s.json").read_text())
    assert sent == 60 and s["camera_frames"] == sent
    # every frame the camera sent is either used or dropped as stale, and counted; how many are
    # used depends on how busy the 2 cores are (measured in the closing note, not here)
    assert s["frames"] + s["dropped_frames"] == s["camera_frames_used"] == sent - s["camera_frames_dropped"]
    assert s["frames"] >= 10
    assert s["person_fraction"] >= 0.8
    v = probe(tmp_path / "p.mp4")
    assert (v["codec"], v["tag"], v["height"]) == ("h264", "avc1", 360)
    assert v["frames"] == s["preview_frames"] > 0
    rows = entity_rows(tmp_path / "s.rrd")
    assert rows["/camera/image"] == rows["/camera/landmarks"] == rows["/world/human/joints"] == s["rerun_camera_frames"]
    assert s["rerun_camera_frames"] + s["rerun_camera_frames_dropped"] == s["preview_frames"] + s["preview_frames_dropped"]
    assert rows["/world/dog/joints"] == rows["/world/dog/bones"] == rows["/mode"] == s["dog_frames"]
    assert rows["/timing/pose_ms"] == s["frames"]


def test_camera_that_stalls_ends_the_run_with_outputs(tmp_path):
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    with _served(stall_after=40, stall_s=20.0) as server:
        r = _live("--source", server.url, "--bvh", tmp_path / "dog.bvh", "--json", tmp_path / "s.json")
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert "sent no frame for 3.0 s after 40 frames" in r.stderr.strip().splitlines()[-1]
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["camera_frames"] == 40 and 0 < s["frames"] <= 40
    assert load_dog_bvh(tmp_path / "dog.bvh").n_frames > 30


def test_preview_plays_after_kill_9(tmp_path):
    """The preview is a fragmented H.264 mp4: a run killed mid-way leaves frames that decode."""
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    import signal
    import time

    from sim.h264 import probe
    out = tmp_path / "p.mp4"
    p = subprocess.Popen([sys.executable, "-m", "sim.live", "--quiet", "--realtime", "--source",
                          str(SESSIONS / "tennis_jump.jsonl"), "--video", str(out)],
                         cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and p.poll() is None:
            if out.is_file() and probe(out)["frames"] >= 30:      # more than one 1 s fragment is out
                break
            time.sleep(0.3)
        assert p.poll() is None, f"the run ended before it could be killed: {p.stderr.read()[-2000:]}"
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    v = probe(out)
    assert p.returncode == -signal.SIGKILL
    assert (v["codec"], v["tag"]) == ("h264", "avc1") and v["frames"] >= 30


def test_absent_webcam_and_no_display_are_one_line_errors(tmp_path):
    import time
    from pathlib import Path
    if Path("/dev/video0").exists():
        pytest.skip("a camera is attached")
    t = time.monotonic()
    r = _live("--source", "0")
    elapsed = time.monotonic() - t
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith("t2f-live: error: no camera at index 0: /dev/video0 does not exist")
    assert elapsed < 3.0
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run([sys.executable, "-m", "sim.live", "--source", str(SESSIONS / "tennis_jump.jsonl"),
                        "--viewer"], capture_output=True, text=True, cwd=ROOT, env=env, timeout=60)
    assert r.returncode == 2 and r.stderr.strip().startswith("t2f-live: error: --viewer needs a display")
    assert len(r.stderr.strip().splitlines()) == 1


def test_receding_horizon_commits_early_and_keeps_walking():
    """ReplanConfig(12): a window is planned once 12 new human frames are in (the dog follows
    0.2 s behind, not a window), every chunk is 12 frames, and the whole motion still covers the
    walk; the commit length is validated."""
    from t2f.convention import FPS
    from t2f.generator import Generator
    from t2f.human import load_human
    from t2f.transfer.stream import ReplanConfig, TransferStream
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    for bad in (0, 31, 12.5, True):
        with pytest.raises(ValueError, match="commit_frames must be an integer in 1..30"):
            ReplanConfig(bad)
    class Floors(Generator):             # the real generator, noting each window's root floor
        def window(self, req, seed=0):
            self.floors.append((req.min_root_z, req.min_root_frames))
            return super().window(req, seed)

    h = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    n = 150                                            # 2.5 s
    gen = Floors(steps=4, runtime="torch")
    gen.floors = []
    st = TransferStream(gen, replan=ReplanConfig(12))
    for i in range(n):
        for c in st.push(h.positions[i], i / FPS):
            assert c.n_frames == 12 and c.first_frame + 12 == i + 1     # its last frame is the newest input
    st.flush()
    m = st.motion()
    assert m.n_frames == n and np.isfinite(m.positions).all()
    walked = np.linalg.norm(m.positions[-1, DOG.root, :2] - m.positions[0, DOG.root, :2])
    human = np.linalg.norm(h.positions[n - 1, 0, :2] - h.positions[0, 0, :2])
    assert walked > 0.5 * human
    # a walking dog's root floor looks only at the frames each window keeps (12), not at the
    # planned frames the next window replaces; a whole-window commit looks at all 30
    floored = [f for z, f in gen.floors if z is not None]
    assert floored and set(floored[:-1]) == {12}
    gen.floors = []
    whole = TransferStream(gen)
    for i in range(n):
        whole.push(h.positions[i], i / FPS)
    assert {f for z, f in gen.floors if z is not None} == {30}


def test_replanned_windows_cross_fade_from_the_last_plan():
    """ReplanConfig.crossfade_frames: a replanned window's first 6 new frames blend from what
    the previous plan had for them to its own (root: weights 1/7 .. 6/7), the frames after are
    its own, and whole windows do not blend; the settings are validated."""
    from t2f.convention import FPS
    from t2f.generator import Generator
    from t2f.human import load_human
    from t2f.rollout import Rollout, default_pose
    from t2f.transfer.stream import CROSSFADE_FRAMES, ReplanConfig, TransferStream
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    for bad in (-1, 31, 2.5):
        with pytest.raises(ValueError, match="crossfade_frames must be an integer in 0..30"):
            ReplanConfig(12, crossfade_frames=bad)

    class Plans(Generator):            # the real generator, keeping every window it plans
        def window(self, req, seed=0):
            out = super().window(req, seed)
            self.plans.append(out)
            return out

    gen = Plans(steps=4, runtime="torch")
    with pytest.raises(ValueError, match="crossfade must be an integer"):
        Rollout(gen, default_pose("stand"), crossfade=-1)
    gen.plans = []
    h = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    st = TransferStream(gen, replan=ReplanConfig(12))
    chunks = []
    for i in range(90):
        chunks += st.push(h.positions[i], i / FPS)
    assert CROSSFADE_FRAMES == 6 and len(chunks) == len(gen.plans) >= 5
    n, w = CROSSFADE_FRAMES, np.arange(1, CROSSFADE_FRAMES + 1) / (CROSSFADE_FRAMES + 1)
    for k in (1, 3):                   # chunk k is plan k's first 12 new frames, faded in
        prev, new, got = gen.plans[k - 1].positions, gen.plans[k].positions, chunks[k].motion.positions
        want = (1 - w)[:, None] * prev[2 + 12:2 + 12 + n, DOG.root] + w[:, None] * new[2:2 + n, DOG.root]
        assert np.allclose(got[:n, DOG.root], want, atol=1e-9)
        assert np.allclose(got[n:], new[2 + n:2 + 12], atol=1e-9)
    assert TransferStream(gen).ro.crossfade == 0


VIEWER_SCRIPT = """
import time, mujoco
from sim.live.sinks import ViewerSink
from sim.live.contract import LiveMeta, LiveResult, LiveStatus
from t2f.dogmotion import load_dog_bvh
from t2f.transfer.stream import DogChunk
m = load_dog_bvh({bvh!r})
s = ViewerSink()
s.open(LiveMeta("x", 30.0, False))
assert s.viewer.cam.type == mujoco.mjtCamera.mjCAMERA_TRACKING and s.viewer.cam.trackbodyid == s.dog_model.torso
for k in range(0, 120, 32):
    part = m.slice(k, min(k + 32, 120))
    s.dog(DogChunk(part, k, k / 60, ("walk",) * part.n_frames))
    s.status(LiveStatus(k / 60, 12.0, 110.0, 0.4, 30.0, "walk"))
    time.sleep(0.5)
rep = s.close(LiveResult(m.n_frames, (), {{}}))
assert s._text[0] == ("mode", "walk") and rep["viewer_frames"] > 0, rep
print("ok", rep)
"""


def test_viewer_sink_on_a_virtual_display(tmp_path):
    """The MuJoCo viewer sink on Xvfb (skipped where Xvfb is not installed): tracking camera on
    the torso, the overlay text, frames shown from a thread of its own."""
    import shutil
    import time
    if not shutil.which("Xvfb"):
        pytest.skip("Xvfb is not installed")
    display = f":{90 + os.getpid() % 100}"
    xvfb = subprocess.Popen(["Xvfb", display, "-screen", "0", "1024x768x24"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        env = {**os.environ, "DISPLAY": display, "MUJOCO_GL": "glfw"}
        r = subprocess.run([sys.executable, "-c", VIEWER_SCRIPT.format(bvh=str(FIXTURES / "dog" / "D1_005_KAN01_001_excerpt.bvh"))],
                           capture_output=True, text=True, cwd=ROOT, env=env, timeout=180)
    finally:
        xvfb.kill()
        xvfb.wait()
    assert r.returncode == 0 and r.stdout.startswith("ok"), r.stderr[-2000:]


def test_live_drives_a_rig_through_a_pty(tmp_path):
    """t2f-live --rig end to end: real serial bytes through a pty reach the other end as Maestro
    commands, and the stats JSON says what the bus sent (issue 15)."""
    import pty
    import threading
    master, slave = pty.openpty()
    got = bytearray()
    done = threading.Event()

    def read():
        import select
        while not done.is_set():
            r, _, _ = select.select([master], [], [], 0.2)
            if r:
                try:
                    got.extend(os.read(master, 65536))
                except OSError:
                    return
    t = threading.Thread(target=read, daemon=True)
    t.start()
    try:
        r = _live("--source", SESSIONS / "tennis_jump.jsonl", "--rig", ROOT / "drivers" / "example_rig.toml",
                  "--port", os.ttyname(slave), "--protocol", "maestro", "--json", tmp_path / "s.json",
                  "--bvh", tmp_path / "d.bvh")
    finally:
        done.set()
        t.join(2)
        os.close(slave)
        os.close(master)
    assert r.returncode == 0, r.stderr[-2000:]
    rig = json.loads((tmp_path / "s.json").read_text())["rig"]
    assert rig["updates"] > 50 and rig["port_errors"] == 0 and rig["dropped"] == 0
    assert len(got) == rig["bytes_sent"] > 0
    # Maestro: set-target (0x84) or set-multiple-targets (0x9F) commands, servo values in 1/4 us
    assert got.count(0x84) + got.count(0x9F) >= rig["updates"]
