"""--data DIR (issue 16): any folder of BVHs on the MANN dog skeleton; a clear error otherwise."""
from __future__ import annotations

import json
import shutil

import pytest
import torch
from conftest import FIXTURES

from t2f.bvh import read_bvh
from t2f.cli import data as data_cli
from t2f.cli import train as train_cli
from t2f.data.mann import (
    SkeletonError,
    check_skeleton,
    choose_validation,
    load_dataset,
    skeleton_differences,
)

TINY = ["--stage", "trajectory", "--steps", "4", "--batch", "4", "--width", "16", "--val-every", "2",
        "--ckpt-every", "2", "--val-windows", "16", "--normalizer-windows", "64", "--device", "cpu"]


def _one_line_error(capsys, fn, *args) -> str:
    with pytest.raises(SystemExit) as e:
        fn(*args)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_the_mann_fixture_matches():
    for f in sorted((FIXTURES / "dog").glob("*.bvh")):
        assert skeleton_differences(read_bvh(f)) == []


def test_what_differs_is_said(tmp_path):
    src = (FIXTURES / "dog" / "D1_009_KAN01_001_excerpt.bvh").read_text()
    f = tmp_path / "renamed.bvh"
    f.write_text(src.replace("JOINT Tail1", "JOINT Tailtip").replace("JOINT LeftForeArm", "JOINT LeftElbow"))
    diffs = skeleton_differences(read_bvh(f))
    assert any("missing 3 MANN joint(s): LeftForeArm, Tail1, Tail1_End" in d for d in diffs), diffs
    assert any("MANN does not have" in d and "LeftElbow" in d and "Tailtip" in d for d in diffs), diffs
    assert any("different hierarchy" in d and "LeftHand (parent LeftElbow, MANN: LeftForeArm)" in d for d in diffs)
    with pytest.raises(SkeletonError, match="not the MANN dog skeleton"):
        check_skeleton(read_bvh(f), f)


def test_human_folder_is_refused(capsys, fixture_cache, tmp_path):
    human = FIXTURES / "human"
    msg = _one_line_error(capsys, train_cli.main, [*TINY, "--data", str(human), "--out", str(tmp_path)])
    assert msg.startswith("t2f-train: error: ") and "not the MANN dog skeleton" in msg
    assert "missing" in msg and "Spine1" in msg and "MANN does not have" in msg, msg
    msg = _one_line_error(capsys, data_cli.main, ["stats", "--data", str(human)])
    assert msg.startswith("t2f-data: error: ") and "not the MANN dog skeleton" in msg
    assert not any(tmp_path.iterdir())


def test_a_folder_of_own_dog_clips_trains(capsys, fixture_cache, tmp_path):
    """Clips that are not named like MANN's: the validation clip is chosen from the folder."""
    d = tmp_path / "studio"
    d.mkdir()
    shutil.copy(FIXTURES / "dog" / "D1_009_KAN01_001_excerpt.bvh", d / "take_a.bvh")
    shutil.copy(FIXTURES / "dog" / "D1_005_KAN01_001_excerpt.bvh", d / "take_b.bvh")
    ds = load_dataset(d, progress=False)
    assert ds.validation == ["take_b"] and [ds.clip_names[i] for i in ds.clip_indices("train")] == ["take_a"]
    out = tmp_path / "run"
    assert train_cli.main([*TINY, "--data", str(d), "--out", str(out)]) == 0
    ck = torch.load(out / "trajectory.pt", weights_only=False)
    assert ck["step"] == 4 and ck["val_clips"] == ["take_b"] and ck["config"]["data"] == str(d)
    js = tmp_path / "stats.json"
    assert data_cli.main(["stats", "--data", str(d), "--json", str(js)]) == 0
    st = json.loads(js.read_text())
    assert st["clips"] == 2 and 0.3 < st["validation_frames_fraction"] < 0.6
    (d / "validation.txt").write_text("take_a  # the folder's own split\n")
    assert choose_validation(d, ds.clip_names, ds.clip_len) == ["take_a"]
