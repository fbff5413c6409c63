"""Offscreen frames and mp4 (EGL), and the t2f-sim command line."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from sim.cli import main
from sim.model import load_dog

FIX = Path(__file__).resolve().parent / "fixtures"
TROT = FIX / "dog" / "D1_009_KAN01_001_excerpt.bvh"
HUMAN = FIX / "human" / "bandai_walk_excerpt.bvh"


@pytest.fixture(scope="module")
def renderer():
    from sim.render import DogRenderer, RenderUnavailableError
    try:
        r = DogRenderer(load_dog(), 160, 120)
    except RenderUnavailableError as e:
        pytest.skip(f"no offscreen OpenGL here: {e}")
    yield r
    r.close()


def _dog_pixels(rgb: np.ndarray) -> np.ndarray:
    """(H, W) bool: the orange dog against the blue floor and sky."""
    c = rgb.astype(int)
    return c[..., 0] > c[..., 2] + 20


def test_renderer_draws_the_dog_and_follows_it(renderer):
    dog = load_dog()
    q = dog.model.qpos0.copy()
    a = renderer.render(q)
    assert a.shape == (120, 160, 3) and a.dtype == np.uint8
    mask = _dog_pixels(a)
    assert 0.02 < mask.mean() < 0.5
    q_far = q.copy()
    q_far[0] += 3.0                                     # the dog walks 3 m away ...
    for _ in range(40):
        b = renderer.render(q_far)
    moved = _dog_pixels(b)
    assert moved.mean() > 0.02                          # ... and the camera kept it in view,
    cols = np.flatnonzero(moved.any(axis=0))
    assert abs(cols.mean() - 80) < 30                   # near the middle
    from t2f.dogmotion import load_dog_bvh
    renderer.reset_camera()
    c = renderer.render_positions(load_dog_bvh(TROT).positions[0])   # streaming retarget
    assert c.shape == (120, 160, 3) and _dog_pixels(c).mean() > 0.02


def test_coarse_floor_grid_draws_the_same_floor(renderer):
    """The renderer lights the floor on a 1 m grid (sim.render.FLOOR_RENDER_GRID_M), not the
    model's 0.1 m: the same frame to within 1 of 255 in every pixel."""
    import mujoco

    from sim.model import DogModel
    from sim.render import FLOOR_RENDER_GRID_M
    dog = DogModel()                                     # a fresh compile, not the shared one
    assert dog.model.geom_size[dog.floor, 2] < FLOOR_RENDER_GRID_M
    assert renderer.dog.model.geom_size[renderer.dog.floor, 2] == FLOOR_RENDER_GRID_M
    renderer.reset_camera()
    q = dog.model.qpos0.copy()
    ours = renderer.render(q)
    fine = mujoco.Renderer(dog.model, 120, 160)          # the model's own grid
    try:
        fine.update_scene(renderer._data, camera=renderer._cam)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
            fine.scene.flags[flag] = False
        ref = fine.render()
    finally:
        fine.close()
    assert np.abs(ours.astype(int) - ref.astype(int)).max() <= 1


def test_cli_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for word in ("--video", "--viewer", "--report", "--plot", "EGL"):
        assert word in out


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize("make, expect", [
    (lambda p: p / "nope.bvh", "no such file"),
    (lambda p: _write(p / "bad.bvh", "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n"), "bad.bvh"),
    (lambda p: HUMAN, "not a MANN dog BVH"),
])
def test_cli_errors_are_one_line(tmp_path, capsys, make, expect):
    assert main([str(make(tmp_path))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("t2f-sim: error:") and expect in err[0]


def test_cli_report_plot_and_video(tmp_path, capsys):
    from sim.render import DogRenderer, RenderUnavailableError
    try:
        DogRenderer(load_dog(), 32, 24).close()
    except RenderUnavailableError as e:
        pytest.skip(f"no offscreen OpenGL here: {e}")
    rep, png, mp4 = tmp_path / "r.json", tmp_path / "p.png", tmp_path / "v.mp4"
    code = main([str(TROT), "--frames", "60", "--report", str(rep), "--plot", str(png),
                 "--video", str(mp4), "--width", "160", "--height", "120"])
    assert code == 0, capsys.readouterr().err
    r = json.loads(rep.read_text())
    for k in ("retarget_fps", "paw_error_cm_mean", "penetration_max_cm", "paw_sliding_cm_s",
              "residual_force_bw", "fall_time_s", "upright_fraction", "status", "reference"):
        assert k in r
    assert r["frames"] == 60 and r["reference"]["residual_force_bw"]["n"] > 10
    assert png.stat().st_size > 10_000
    import av                               # H.264, which browsers play (sim.h264)
    with av.open(str(mp4)) as c:
        assert c.streams.video[0].codec_context.name == "h264"
        assert sum(1 for _ in c.decode(video=0)) == 60
    cap = cv2.VideoCapture(str(mp4))
    ok, frame = cap.read()
    assert ok and frame.shape == (120, 160, 3)


def test_viewer_without_a_display_is_a_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main([str(TROT), "--frames", "10", "--viewer"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("t2f-sim: error:") and "display" in err[-1]
