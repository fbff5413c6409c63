"""Scoring commands (issue 17): ``t2f-eval fid`` and ``t2f-eval plausibility`` end to end on the
committed MANN excerpts, and the floating figures (t2f.evaluation.floating)."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import FIXTURES, ROOT

from t2f.cli.eval import main as eval_main
from t2f.dogmotion import load_dog_bvh, save_dog_bvh
from t2f.evaluation.floating import floating

DOG_CLIPS = sorted((FIXTURES / "dog").glob("*.bvh"))
STAND = FIXTURES / "rig" / "mann_stand_120.bvh"
HUMAN = FIXTURES / "human" / "bandai_walk_excerpt.bvh"


def lifted(m, dz):
    m.positions = m.positions.copy()
    m.positions[..., 2] += dz
    return m


@pytest.mark.parametrize("path", DOG_CLIPS + [STAND], ids=lambda p: p.name)
def test_floating_real_clips_and_lifted(path):
    m = load_dog_bvh(path)
    f = floating(m)
    assert set(f) == {"fraction", "longest_s", "paws_median_height_m"}
    assert f["fraction"] <= 0.01 and f["longest_s"] <= 0.05          # real dogs stand / walk on the floor
    assert len(f["paws_median_height_m"]) == 4 and all(0 <= h < 0.05 for h in f["paws_median_height_m"])
    up = floating(lifted(m, 0.10))
    assert up["fraction"] == 1.0
    assert up["longest_s"] == pytest.approx(m.n_frames / m.fps)
    assert up["paws_median_height_m"] == pytest.approx(np.array(f["paws_median_height_m"]) + 0.10)


def test_floating_longest_stretch_and_threshold():
    m = load_dog_bvh(STAND)                                          # 120 frames at 60 fps
    m.positions = m.positions.copy()
    m.positions[10:40, :, 2] += 0.10                                 # 30 frames off the floor
    m.positions[70:85, :, 2] += 0.10                                 # 15 more
    f = floating(m)
    assert f["fraction"] == pytest.approx(45 / 120)
    assert f["longest_s"] == pytest.approx(0.5)
    assert floating(m, threshold_m=0.5)["fraction"] == 0.0           # everything is "near" a 50 cm floor band
    assert floating(m.slice(0, 0)) == {"fraction": 0.0, "longest_s": 0.0, "paws_median_height_m": [0.0] * 4}


@pytest.fixture()
def dog_folder(tmp_path):
    """Two real MANN excerpts, a garbage file, a human (non-MANN) BVH and a 20-frame clip."""
    d = tmp_path / "dogs"
    d.mkdir()
    for p in DOG_CLIPS:
        shutil.copy(p, d / p.name)
    (d / "broken.bvh").write_text("garbage\n")
    shutil.copy(HUMAN, d / "human.bvh")
    save_dog_bvh(d / "short.bvh", load_dog_bvh(STAND).slice(0, 20))
    return d


def test_fid_folder_rows_gt_ratios_and_skips(dog_folder, tmp_path, fixture_cache, capsys):
    out, md = tmp_path / "fid.json", tmp_path / "fid.md"
    rc = eval_main(["fid", str(dog_folder), "--data", str(FIXTURES / "dog"), "--json", str(out),
                    "--markdown", str(md)])
    assert rc == 0
    cap = capsys.readouterr()
    d = json.loads(out.read_text())
    assert sorted(d["rows"]) == [p.name for p in DOG_CLIPS]
    for r in d["rows"].values():
        assert {"fid", "windows", "frames", "foot_sliding_m_s", "paw_accel_median_m_s2", "floating_fraction",
                "floating_longest_s", "x_gt"} <= set(r)
        assert r["windows"] >= 2 and np.isfinite(r["fid"]) and r["fid"] >= 0
        assert r["floating_fraction"] <= 0.01
        assert set(r["x_gt"]) == {"fid", "foot_sliding_m_s", "paw_accel_median_m_s2"}
    ov, gt = d["overall"], d["gt_validation"]
    assert ov["windows"] == sum(r["windows"] for r in d["rows"].values())
    assert ov["fid"] >= 0 and gt["fid"] is not None and gt["fid"] >= 0
    assert ov["x_gt"]["foot_sliding_m_s"] == pytest.approx(ov["foot_sliding_m_s"] / gt["foot_sliding_m_s"])
    # what real dogs doing the same would score (t2f.evaluation.fid.ContentFloor)
    assert ov["content_floor"]["windows"] == ov["windows"] and ov["content_floor"]["fid"] >= 0
    # broken and non-MANN files are skipped and counted; the short clip is named as too short
    assert sorted(s["clip"] for s in d["skipped"]["unreadable"]) == ["broken.bvh", "human.bvh"]
    assert d["skipped"]["too_short"] == [{"clip": "short.bvh", "frames": 20}]
    assert "broken.bvh" in cap.err and "not a MANN dog BVH" in cap.err and "32-frame window" in cap.err
    assert "Traceback" not in cap.err
    text = md.read_text()
    assert text == cap.out and "Content floor" in text
    assert "| GT validation |" in text and "**all 2 clips**" in text and "x)" in text
    assert all(p.name in text for p in DOG_CLIPS)


@pytest.mark.parametrize("which,needle", [("broken.bvh", "broken.bvh:1"), ("human.bvh", "not a MANN dog BVH"),
                                          ("short.bvh", "short.bvh: 20 frames, shorter than one 32-frame window"),
                                          ("missing.bvh", "no such file")])
def test_fid_named_file_errors_are_one_line(dog_folder, fixture_cache, capsys, which, needle):
    with pytest.raises(SystemExit) as e:
        eval_main(["fid", str(dog_folder / which), "--data", str(FIXTURES / "dog"), "--no-gt-fid"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("t2f-eval: error:") and needle in err[-1]
    assert not any("Traceback" in ln for ln in err)


def test_empty_folder_exits_2(tmp_path, capsys):
    for cmd in ("fid", "plausibility"):
        with pytest.raises(SystemExit) as e:
            eval_main([cmd, str(tmp_path), "--json", str(tmp_path / "x.json")])
        assert e.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("t2f-eval: error:") and str(tmp_path) in err and "\n" not in err


def test_plausibility_table_with_a_broken_clip(tmp_path, capsys):
    d = tmp_path / "dogs"
    d.mkdir()
    shutil.copy(STAND, d / "stand.bvh")
    (d / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    out, md = tmp_path / "p.json", tmp_path / "p.md"
    rc = eval_main(["plausibility", str(d), "--no-rollout", "--json", str(out), "--markdown", str(md)])
    assert rc == 0
    cap = capsys.readouterr()
    res = json.loads(out.read_text())
    assert res["complete"] is True and res["rollout"] is False
    rows = {r["clip"]: r for r in res["rows"]}
    assert list(rows) == ["broken.bvh", "stand.bvh"]
    bad, ok = rows["broken.bvh"], rows["stand.bvh"]
    assert bad["verdict"] == "error" and "broken.bvh" in bad["error"] and "\n" not in bad["error"]
    assert ok["verdict"] in ("ok", "warn", "fail")
    assert ok["frames"] == 120 and ok["residual_force_bw"] >= 0 and ok["residual_force_bw_p95"] >= 0
    assert set(ok["status"]) >= {"residual_force_bw", "penetration_max_cm", "paw_sliding_cm_s"}
    assert "fall_time_s" not in ok["status"] and ok["upright_fraction"] is None    # --no-rollout
    assert ok["floating_fraction"] == 0.0 and ok["floats"] is False
    assert ok["not_ok"] == {k: v for k, v in ok["status"].items() if v != "ok"}
    assert os.path.isfile(ok["report"])                                             # the full t2f-sim report
    s = res["summary"]
    assert s["clips"] == 2 and s["done"] == 2 and s["counts"]["error"] == 1 and sum(s["counts"].values()) == 2
    assert s["residual_force_bw"]["median"] == pytest.approx(ok["residual_force_bw"])
    assert s["residual_force_bw"]["max"] == s["residual_force_bw"]["p95"] == s["residual_force_bw"]["median"]
    text = md.read_text()
    assert text == cap.out and "| stand.bvh | 2.0 |" in text and "**error**" in text and "residual" in text
    assert "Traceback" not in cap.err


def test_plausibility_ctrl_c_keeps_rows_and_exits_130(tmp_path):
    d = tmp_path / "dogs"
    d.mkdir()
    (d / "a_broken.bvh").write_text("garbage\n")       # sorted first: its row is written at once
    shutil.copy(STAND, d / "b_stand.bvh")                # then a t2f-sim run, interrupted
    out = tmp_path / "p.json"
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    p = subprocess.Popen([sys.executable, "-m", "t2f.cli.eval", "plausibility", str(d), "--no-rollout",
                          "--json", str(out)], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True,
                         # a terminal's Ctrl-C: a suite run from a background job inherits SIGINT
                         # ignored, and Python then never raises KeyboardInterrupt
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t = time.time()
    while not out.exists() and time.time() - t < 60 and p.poll() is None:
        time.sleep(0.1)
    time.sleep(0.2)                                      # t2f-sim on the second clip takes seconds
    os.killpg(p.pid, signal.SIGINT)                      # like Ctrl-C in a terminal: the whole group
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    res = json.loads(out.read_text())
    assert res["complete"] is False and [r["clip"] for r in res["rows"]] == ["a_broken.bvh"]
    assert res["summary"]["clips"] == 2 and res["summary"]["done"] == 1
    assert "interrupted; 1 of 2 rows" in err and "Traceback" not in err
