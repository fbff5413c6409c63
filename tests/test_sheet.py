"""Contact sheets (sim.sheet) through the real t2f-sim command line: MuJoCo rendering (EGL)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from sim.cli import main
from sim.model import load_dog
from sim.sheet import TITLE_PX, mode_at

TROT = Path(__file__).resolve().parent / "fixtures" / "dog" / "D1_009_KAN01_001_excerpt.bvh"


@pytest.fixture(scope="module")
def gl():
    from sim.render import DogRenderer, RenderUnavailableError
    try:
        DogRenderer(load_dog(), 32, 24).close()
    except RenderUnavailableError as e:
        pytest.skip(f"no offscreen OpenGL here: {e}")


def test_sheet_has_the_tile_grid_and_the_dog_moves(gl, tmp_path, capsys):
    modes = tmp_path / "metrics.json"
    modes.write_text(json.dumps({"modes": [{"mode": "walk", "start_s": 0.0, "end_s": 5.0}]}))
    out = tmp_path / "sheet.png"
    assert main([str(TROT), "--sheet", str(out), "--sheet-frames", "4", "--sheet-start", "1",
                 "--sheet-end", "2.5", "--sheet-front", "--modes", str(modes)]) == 0
    cap = capsys.readouterr()
    assert cap.out == ""                                 # the sheet alone: no report summary
    assert "4 x 2 tiles" in cap.err
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert img.shape == (TITLE_PX + 2 * 180, 4 * 240, 3)
    side = [img[TITLE_PX + 20:TITLE_PX + 160, c * 240:(c + 1) * 240] for c in range(4)]
    dog = [(t[..., 0] > t[..., 2] + 20) for t in side]   # the orange dog on the blue scene
    assert all(0.02 < d.mean() < 0.6 for d in dog)
    for a, b in zip(dog, dog[1:]):                       # consecutive tiles differ: it trots
        assert (a ^ b).mean() > 0.005
    front = img[TITLE_PX + 180 + 20:TITLE_PX + 340, :240]
    assert (front[..., 0] > front[..., 2] + 20).mean() > 0.01   # the front row sees it too


def test_sheet_errors_are_one_line(tmp_path, capsys):
    assert main([str(tmp_path / "nope.bvh"), "--sheet", str(tmp_path / "s.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("t2f-sim: error:") and "no such file" in err[0]
    assert main([str(TROT), "--sheet", str(tmp_path / "s.png"), "--sheet-start", "99"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "outside the clip" in err[0]
    assert not (tmp_path / "s.png").exists()


def test_mode_at():
    modes = [{"mode": "walk", "start_s": 0.0, "end_s": 1.5}, {"mode": "sit", "start_s": 1.5,
                                                                "end_s": 4.0}]
    assert [mode_at(modes, t) for t in (0.0, 1.6, 4.0, 9.0)] == ["walk", "sit", "sit", None]
    assert mode_at(None, 1.0) is None
