"""Rerun recordings read back with Rerun's own reader (rerun.chunk.RrdReader): the entities the
kit promises, with as many rows as the run had frames -- t2f-sim, t2f-retarget, and the live
sink's drop-preview-first policy."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import FIXTURES, ROOT

rr = pytest.importorskip("rerun")

from t2f.rerun_log import entity_rows  # noqa: E402

CKPT = ROOT / "t2f" / "checkpoints"
DOG_BVH = FIXTURES / "dog" / "D1_005_KAN01_001_excerpt.bvh"


def _run(*args):
    return subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True, cwd=ROOT, timeout=600)


def test_sim_rerun_save_has_the_skeleton_every_frame_and_the_skin(tmp_path):
    out = tmp_path / "dog.rrd"
    r = _run("-m", "sim.cli", DOG_BVH, "--frames", "120", "--rerun-save", out)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = entity_rows(out)
    assert rows == {"/world/dog/joints": 120, "/world/dog/bones": 120, "/world/dog/skin": 20}
    # the skin is the surface MuJoCo draws: every vertex moves with the dog
    chunks = [c for c in rr.chunk.RrdReader(str(out)).stream() if c.entity_path == "/world/dog/skin"]
    assert any(c.is_static for c in chunks)          # triangles and colour once


def test_retarget_rerun_save_has_human_dog_and_modes(tmp_path):
    if not (CKPT / "fullbody.pt").is_file():
        pytest.skip("no committed checkpoints")
    out, metrics = tmp_path / "r.rrd", tmp_path / "m.json"
    r = _run("-m", "t2f.cli.retarget", FIXTURES / "human" / "bandai_walk_excerpt.bvh", "-o", tmp_path / "dog.bvh",
             "--rerun-save", out, "--json", metrics)
    assert r.returncode == 0, r.stderr[-2000:]
    m = json.loads(metrics.read_text())
    rows = entity_rows(out)
    from t2f.human import load_human
    human = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    assert rows["/world/human/joints"] == rows["/world/human/bones"] == human.n_frames
    assert rows["/world/dog/joints"] == rows["/world/dog/bones"] == rows["/mode"] == m["frames"]


def test_live_sink_drops_camera_images_first_never_the_dog(tmp_path):
    """From a camera, images that come faster than they can be logged are dropped (counted);
    every dog frame and every status row is still logged."""
    from sim.live.contract import LiveMeta, LiveResult, LiveStatus, PreviewFrame
    from sim.live.rerun_sink import RerunSink
    from t2f.dogmotion import load_dog_bvh
    from t2f.transfer.stream import DogChunk

    motion = load_dog_bvh(DOG_BVH)
    out = tmp_path / "live.rrd"
    sink = RerunSink(out)
    sink.open(LiveMeta("camera", 30.0, is_camera=True))
    image = np.random.default_rng(0).integers(0, 255, (360, 480, 3), dtype=np.uint8)   # slow to JPEG
    n_dog = 0
    for k in range(200):
        t = k / 30
        if k % 16 == 0:
            part = motion.slice(k, k + 32)
            sink.dog(DogChunk(part, 2 * k, t, ("walk",) * part.n_frames))
            n_dog += part.n_frames
        sink.status(LiveStatus(t, 12.0, 100.0, 0.4, 30.0, "walk"))
        sink.preview(PreviewFrame(t, image, motion.positions[k], "walk",
                                  human=np.zeros((19, 3)), landmarks_px=np.full((33, 2), 10.0)))
    rep = sink.close(LiveResult(motion.n_frames, (), {}))
    rows = entity_rows(out)
    assert rep["rerun_camera_frames_dropped"] > 0
    assert rep["rerun_camera_frames"] + rep["rerun_camera_frames_dropped"] == 200
    assert rows["/camera/image"] == rows["/camera/landmarks"] == rows["/world/human/joints"] == rep["rerun_camera_frames"]
    assert rows["/world/dog/joints"] == rows["/mode"] == n_dog == rep["rerun_dog_frames"]
    assert rows["/timing/pose_ms"] == rows["/timing/gen_ms"] == rows["/timing/latency_s"] == 200


def test_file_runs_keep_every_image(tmp_path):
    from sim.live.contract import LiveMeta, LiveResult, PreviewFrame
    from sim.live.rerun_sink import RerunSink
    from t2f.dogmotion import load_dog_bvh

    motion = load_dog_bvh(DOG_BVH)
    out = tmp_path / "file.rrd"
    sink = RerunSink(out)
    sink.open(LiveMeta("clip.mp4", 30.0, is_camera=False))
    image = np.random.default_rng(1).integers(0, 255, (360, 480, 3), dtype=np.uint8)
    for k in range(60):
        sink.preview(PreviewFrame(k / 30, image, motion.positions[k], "sit"))      # nobody: no landmarks
    rep = sink.close(LiveResult(motion.n_frames, (), {}))
    rows = entity_rows(out)
    assert rep["rerun_camera_frames_dropped"] == 0
    assert rows["/camera/image"] == rows["/camera/landmarks"] == rows["/world/human/joints"] == 60


def test_rerun_options_are_validated():
    from sim.live.rerun_sink import RerunSink
    with pytest.raises(ValueError, match="save=PATH, view=True"):
        RerunSink()
    with pytest.raises(ValueError, match="jpeg_quality"):
        RerunSink("x.rrd", jpeg_quality=0)
