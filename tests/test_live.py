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
